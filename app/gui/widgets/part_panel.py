"""Part panel: what the part is, and the gripper options the planner uses."""
from __future__ import annotations

from PySide6.QtCore import QSignalBlocker, Qt, Signal
from PySide6.QtWidgets import (QCheckBox, QDoubleSpinBox, QFormLayout, QGroupBox, QLabel,
                               QVBoxLayout, QWidget)

from planner import GripperOptions

__all__ = ["PartPanel"]

_OPTIONS = (("max_opening", "Max jaw opening", "widest jaw opening; wider grasps are dropped"),
            ("min_height", "Min contact height", "lowest contact above the table (finger clearance)"),
            ("edge_margin", "Edge margin", "contacts closer than this to a face edge are dropped"))


class PartPanel(QWidget):
    """Emits ``options_changed(GripperOptions)`` when the user changes an option."""

    options_changed = Signal(object)

    def __init__(self, parent=None):
        super().__init__(parent)
        info = QGroupBox("Part", self)
        self.info = {}
        form = QFormLayout(info)
        for key, text in (("file", "File"), ("triangles", "Triangles"), ("faces", "Planar faces"),
                          ("volume", "Volume"), ("com", "COG"), ("poses", "Stable poses")):
            label = QLabel("–")
            label.setWordWrap(True)
            label.setTextInteractionFlags(Qt.TextSelectableByMouse)
            self.info[key] = label
            form.addRow(text, label)
        opts = QGroupBox("Gripper limits (replan on change)", self)
        oform = QFormLayout(opts)
        self.checks, self.spins = {}, {}
        self._other = {}  # options without a field here (kept as set, e.g. min_tip_angle)
        for key, text, tip in _OPTIONS:
            check = QCheckBox(text)
            check.setToolTip(tip)
            spin = QDoubleSpinBox()
            spin.setRange(0.0, 1e6)
            spin.setDecimals(3)
            spin.setEnabled(False)
            spin.setKeyboardTracking(False)
            spin.setToolTip(tip)
            check.toggled.connect(spin.setEnabled)
            check.toggled.connect(self._emit)
            spin.valueChanged.connect(self._emit)
            self.checks[key], self.spins[key] = check, spin
            oform.addRow(check, spin)
        layout = QVBoxLayout(self)
        layout.addWidget(info)
        layout.addWidget(opts)
        layout.addStretch(1)

    def set_part(self, part, path=None, *, compute: bool = False) -> None:
        """Show ``part``; ``compute=False`` leaves out what is not computed yet."""
        name = str(path) if path is not None else (part.source or "(unsaved)")
        self.info["file"].setText(name)
        self.info["triangles"].setText(f"{part.n_triangles:,}")
        # Faces and volume are computed by the planner's worker; never on the GUI
        # thread (merging coplanar triangles of a big part takes tens of ms).
        faces_known = compute or part.cached("face_ids") is not None
        volume_known = compute or part.cached("volume") is not None
        self.info["faces"].setText(f"{part.n_faces:,}" if faces_known else "…")
        self.info["volume"].setText(f"{part.volume:.6g}" if volume_known else "…")
        self.info["com"].setText("(" + ", ".join(f"{x:.4g}" for x in part.com) + ")"
                                 + ("  given" if part.com_given else "  uniform density"))
        scale = float(part.scale) or 1.0
        for key, spin in self.spins.items():
            if not self.checks[key].isChecked():
                with QSignalBlocker(spin):
                    spin.setValue(float(f"{(0.6 if key == 'max_opening' else 0.02) * scale:.2g}"))
            spin.setSingleStep(float(f"{0.01 * scale:.1g}"))

    def set_n_poses(self, n: int) -> None:
        self.info["poses"].setText(str(n))

    def options(self) -> GripperOptions:
        return GripperOptions(**{k: (float(self.spins[k].value()) if self.checks[k].isChecked()
                                     else None) for k in self.checks}, **self._other)

    def set_options(self, options: GripperOptions) -> None:
        self._other = {k: v for k, v in options.as_dict().items() if k not in self.checks}
        for key, value in options.as_dict().items():
            if key in self._other:
                continue
            with QSignalBlocker(self.checks[key]), QSignalBlocker(self.spins[key]):
                self.checks[key].setChecked(value is not None)
                self.spins[key].setEnabled(value is not None)
                if value is not None:
                    self.spins[key].setValue(value)

    def _emit(self, *_):
        self.options_changed.emit(self.options())
