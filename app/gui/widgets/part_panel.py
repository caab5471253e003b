"""Part panel: what the part is, its units and COG, and the gripper options the planner uses.

Units are a label of the file's numbers (a CAD importer's "file units"):
choosing them relabels every length, it never rescales the part (frictions
and angles do not depend on units). When the file states none, a bar says
what is assumed and what the part's size suggests, without a modal dialog.
The COG field takes x, y, z in the part file's coordinates and units; a COG
the planner refuses (outside the convex hull) is shown in red beside it and
changes nothing.
"""
from __future__ import annotations

import math

import numpy as np
from PySide6.QtCore import QSignalBlocker, Qt, Signal
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFormLayout, QFrame,
                               QGroupBox, QHBoxLayout, QLabel, QLineEdit, QPushButton,
                               QScrollArea, QVBoxLayout, QWidget)

from planner import GripperOptions
from planner.units import UNIT_NAMES, UNITS, UnitsGuess

from app.render.report.formatting import decimals

__all__ = ["PartPanel"]

_OPTIONS = (("max_opening", "Max jaw opening", "widest jaw opening; wider grasps are dropped"),
            ("min_height", "Min contact height", "lowest contact above the table (finger clearance)"),
            ("edge_margin", "Edge margin", "contacts closer than this to a face edge are dropped"))


class PartPanel(QWidget):
    """Emits ``options_changed(GripperOptions)`` when the user changes an option.

    Also ``units_chosen(str)`` (the user relabelled the part's numbers) and
    ``com_requested(object)`` (x, y, z to set as the COG, or None for uniform
    density); the window answers a refused COG with :meth:`show_com_error`.
    """

    options_changed = Signal(object)
    units_chosen = Signal(str)
    com_requested = Signal(object)

    def __init__(self, parent=None):
        super().__init__(parent)
        self._units = UnitsGuess()
        self._part, self._path = None, None
        self._com_shown = None  # the COG the field was last filled with
        info = QGroupBox("Part", self)
        self.info = {}
        form = QFormLayout(info)
        for key, text in (("file", "File"), ("triangles", "Triangles"), ("faces", "Planar faces"),
                          ("size", "Size"), ("volume", "Volume"), ("com", "COG"),
                          ("poses", "Stable poses"), ("notes", "Notes")):
            label = QLabel("–")
            label.setWordWrap(True)
            label.setTextInteractionFlags(Qt.TextSelectableByMouse)
            self.info[key] = label
            form.addRow(text, label)
        opts = QGroupBox("Gripper limits (replan on change)", self)
        oform = QFormLayout(opts)
        self.checks, self.spins = {}, {}
        for key, text, tip in _OPTIONS:
            check = QCheckBox(text)
            check.setToolTip(tip)
            spin = QDoubleSpinBox()
            spin.setRange(0.0, 1e6)
            spin.setDecimals(3)
            spin.setEnabled(False)
            spin.setKeyboardTracking(False)
            spin.setToolTip(tip)
            spin.setSuffix(f" {self._units.units}")
            check.toggled.connect(spin.setEnabled)
            check.toggled.connect(self._emit)
            spin.valueChanged.connect(self._emit)
            self.checks[key], self.spins[key] = check, spin
            oform.addRow(check, spin)
        # In a scroll area: the dock is short beside the edit panel, and squeezed
        # form rows would overlap.
        content = QWidget(self)
        layout = QVBoxLayout(content)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(self._build_units_bar())
        layout.addWidget(info)
        layout.addWidget(self._build_com_box())
        layout.addWidget(opts)
        layout.addStretch(1)
        self._sections = layout  # add_section: more boxes under the gripper limits
        scroll = QScrollArea(self)
        scroll.setWidget(content)
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QFrame.NoFrame)
        scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        outer = QVBoxLayout(self)
        outer.setContentsMargins(0, 0, 0, 0)
        outer.addWidget(scroll)
        self._show_units()

    def set_part(self, part, path=None, *, compute: bool = False) -> None:
        """Show ``part``; ``compute=False`` leaves out what is not computed yet."""
        self._part, self._path = part, path
        name = str(path) if path is not None else (part.source or "(unsaved)")
        self.info["file"].setText(name)
        self.info["triangles"].setText(f"{part.n_triangles:,}")
        # Faces and volume are computed by the planner's worker; never on the GUI
        # thread (merging coplanar triangles of a big part takes tens of ms).
        faces_known = compute or part.cached("face_ids") is not None
        volume_known = compute or part.cached("volume") is not None
        self.info["faces"].setText(f"{part.n_faces:,}" if faces_known else "…")
        self.info["volume"].setText(f"{part.volume:.6g} {self._units.units}³" if volume_known
                                    else "…")
        self._show_lengths(part)
        self.info["notes"].setText("\n".join(part.notes) or "none")  # what loading repaired
        scale = float(part.scale) or 1.0
        digits = max(3, decimals(scale))  # a part in metres needs more than three
        for key, spin in self.spins.items():
            if not self.checks[key].isChecked() or digits > spin.decimals():
                with QSignalBlocker(spin):  # more decimals never round a value in use
                    spin.setDecimals(digits)
            if not self.checks[key].isChecked():
                with QSignalBlocker(spin):
                    spin.setValue(float(f"{(0.6 if key == 'max_opening' else 0.02) * scale:.2g}"))
            spin.setSingleStep(float(f"{0.01 * scale:.1g}"))

    def add_section(self, widget) -> None:
        """Another box under the gripper limits (the window's pose filter)."""
        self._sections.insertWidget(self._sections.count() - 1, widget)

    def set_n_poses(self, n: int) -> None:
        self.info["poses"].setText(str(n))

    def options(self) -> GripperOptions:
        return GripperOptions(**{k: (float(self.spins[k].value()) if self.checks[k].isChecked()
                                     else None) for k in self.checks})

    def set_options(self, options: GripperOptions) -> None:
        for key, value in options.as_dict().items():
            if key not in self.checks:  # min_tip_angle: the pose filter's (main_window)
                continue
            with QSignalBlocker(self.checks[key]), QSignalBlocker(self.spins[key]):
                self.checks[key].setChecked(value is not None)
                self.spins[key].setEnabled(value is not None)
                if value is not None:
                    self.spins[key].setValue(value)

    def _emit(self, *_):
        self.options_changed.emit(self.options())

    # -- units ---------------------------------------------------------------
    def _build_units_bar(self) -> QFrame:
        """``Units: [mm ▾]  not stated in the file; mm assumed  [Use m]``: asks, never blocks."""
        bar = self.units_bar = QFrame(self)
        bar.setObjectName("units_bar")
        col = QVBoxLayout(bar)
        col.setContentsMargins(6, 4, 6, 4)
        col.setSpacing(2)
        row = QHBoxLayout()
        col.addLayout(row)
        row.addWidget(QLabel("Units:"))
        self.units_combo = QComboBox(bar)
        for u in UNITS:
            self.units_combo.addItem(u, u)
            self.units_combo.setItemData(self.units_combo.count() - 1, UNIT_NAMES[u],
                                         Qt.ToolTipRole)
        self.units_combo.setToolTip("units of the part file's numbers: a label, the part is "
                                    "not rescaled (frictions and angles do not depend on it)")
        row.addWidget(self.units_combo)
        self.units_suggest = QPushButton(bar)
        self.units_suggest.hide()
        row.addWidget(self.units_suggest)
        row.addStretch(1)
        self.units_reason = QLabel(bar)
        self.units_reason.setWordWrap(True)
        col.addWidget(self.units_reason)
        self.units_combo.activated.connect(self._on_units_combo_activated)
        self.units_suggest.clicked.connect(self._on_units_suggest_clicked)
        return bar

    def set_units(self, guess: UnitsGuess) -> None:
        """Show ``guess`` (the document's units and why) and label every length with it."""
        self._units = guess
        self._show_units()
        if self._part is not None:
            self.set_part(self._part, self._path)

    def _show_units(self) -> None:
        guess = self._units
        with QSignalBlocker(self.units_combo):
            self.units_combo.setCurrentIndex(self.units_combo.findData(guess.units))
        ask = not guess.stated or guess.suggestion is not None
        reason = guess.reason[:1].upper() + guess.reason[1:] + "."
        if guess.suggestion is not None:
            reason += f" {guess.suggestion_reason[:1].upper()}{guess.suggestion_reason[1:]}."
        self.units_reason.setText(reason)
        self.units_bar.setStyleSheet(
            "#units_bar { background: #fff4d6; border: 1px solid #e0b84c; border-radius: 3px; }"
            if ask else "")
        self.units_suggest.setVisible(guess.suggestion is not None)
        if guess.suggestion is not None:
            self.units_suggest.setText(f"Use {guess.suggestion}")
            self.units_suggest.setToolTip(f"label the numbers as {UNIT_NAMES[guess.suggestion]} "
                                          "(nothing is rescaled)")
        for spin in self.spins.values():
            spin.setSuffix(f" {guess.units}")
        self.com_units.setText(guess.units)

    def _on_units_combo_activated(self, _index: int) -> None:
        self.units_chosen.emit(self.units_combo.currentData())

    def _on_units_suggest_clicked(self) -> None:
        if self._units.suggestion is not None:
            self.units_chosen.emit(self._units.suggestion)

    def _show_lengths(self, part) -> None:
        """Size and COG with their units."""
        u = self._units.units
        extent = np.ptp(np.asarray(part.vertices, float), axis=0)
        self.info["size"].setText(" × ".join(f"{x:.4g}" for x in extent) + f" {u}")
        self.info["com"].setText("(" + ", ".join(f"{x:.4g}" for x in part.com) + f") {u}"
                                 + ("  given" if part.com_given else "  uniform density"))
        com = tuple(float(x) for x in part.com)
        if com != self._com_shown:  # a new COG; else keep what the user is typing
            self._com_shown = com
            self.com_edit.setText(", ".join(f"{x:.6g}" for x in com))
            self.com_edit.setCursorPosition(0)
            self.com_error.hide()
        self.com_uniform.setEnabled(bool(part.com_given))

    # -- the COG field -------------------------------------------------------
    def _build_com_box(self) -> QGroupBox:
        box = QGroupBox("Centre of gravity", self)
        col = QVBoxLayout(box)
        row = QHBoxLayout()
        self.com_edit = QLineEdit(box)
        self.com_edit.setPlaceholderText("x, y, z")
        self.com_edit.setToolTip("x, y, z in the part file's coordinates and units (the frame "
                                 "of the file, not the table's); Enter sets it")
        self.com_units = QLabel(self._units.units, box)
        self.com_set = QPushButton("Set", box)
        self.com_set.setToolTip("set this COG (undo: Ctrl+Z); it must lie inside the part's "
                                "convex hull")
        self.com_uniform = QPushButton("Uniform density", box)
        self.com_uniform.setToolTip("back to the centroid of the solid (uniform density)")
        self.com_uniform.setEnabled(False)
        row.addWidget(self.com_edit, 1)
        row.addWidget(self.com_units)
        row.addWidget(self.com_set)
        col.addLayout(row)
        col.addWidget(self.com_uniform)
        self.com_error = QLabel(box)
        self.com_error.setWordWrap(True)
        self.com_error.setStyleSheet("color: #c92a2a;")
        self.com_error.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.com_error.hide()
        col.addWidget(self.com_error)
        self.com_edit.returnPressed.connect(self._on_com_set_clicked)
        self.com_set.clicked.connect(self._on_com_set_clicked)
        self.com_uniform.clicked.connect(self._on_com_uniform_clicked)
        self.com_edit.textEdited.connect(self._on_com_edit_text_edited)
        return box

    def _on_com_set_clicked(self) -> None:
        text = self.com_edit.text().replace(";", ",")
        try:
            values = [float(x) for x in text.replace(",", " ").split()]
        except ValueError:
            values = []
        if len(values) != 3 or not all(math.isfinite(v) for v in values):
            self.show_com_error(f"Type three numbers x, y, z (in {self._units.units}, the part "
                                "file's coordinates), not " + repr(self.com_edit.text()[:40]) + ".")
            return
        self.com_error.hide()
        self.com_requested.emit(values)

    def _on_com_uniform_clicked(self) -> None:
        self.com_error.hide()
        self.com_requested.emit(None)

    def _on_com_edit_text_edited(self, _text: str) -> None:
        self.com_error.hide()

    def show_com_error(self, message: str, hint: str = "") -> None:
        """A refused COG: the planner's message in red beside the field (nothing changed)."""
        self.com_error.setText(message + (f" {hint}" if hint else ""))
        self.com_error.show()
