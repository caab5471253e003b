"""Boolean edit panel: operation, primitive and its numeric placement."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Signal
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFormLayout, QHBoxLayout, QPushButton,
                               QSpinBox, QVBoxLayout, QWidget)

__all__ = ["EditPanel"]

OPS = (("difference", "Difference (cut)"), ("union", "Union (add)"),
       ("intersection", "Intersection (keep common)"))
KINDS = (("box", "Box"), ("cylinder", "Cylinder"), ("sphere", "Sphere"), ("prism", "Prism"),
         ("mesh", "Mesh file"))
_FIELDS = {"box": ("size", "center", "rotation"),
           "cylinder": ("radius", "height", "center", "rotation"),
           "sphere": ("radius", "center"),
           "prism": ("sides", "radius", "height", "center", "rotation"),
           "mesh": ("file", "place", "center", "rotation")}


def _spin(lo=-1e6, hi=1e6, value=0.0, decimals=3, step=1.0, suffix=""):
    s = QDoubleSpinBox()
    s.setRange(lo, hi)
    s.setDecimals(decimals)
    s.setSingleStep(step)
    s.setValue(value)
    s.setSuffix(suffix)
    s.setMinimumWidth(70)
    return s


class _Vector(QWidget):
    def __init__(self, lo=-1e6, suffix="", parent=None):
        super().__init__(parent)
        layout = QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        self.spins = [_spin(lo=lo, suffix=suffix) for _ in range(3)]
        for axis, s in zip("XYZ", self.spins):
            s.setToolTip(axis)
            layout.addWidget(s)

    def value(self) -> list[float]:
        return [float(s.value()) for s in self.spins]

    def set_value(self, v) -> None:
        for s, x in zip(self.spins, v):
            s.setValue(float(x))


class EditPanel(QWidget):
    """Emits ``edit_requested(edit_dict)`` (the format of :mod:`planner.editing`)."""

    edit_requested = Signal(dict)
    edit_changed = Signal(object)
    """The fields changed: the edit dict, or None when the preview is off."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.op = QComboBox(self)
        for key, text in OPS:
            self.op.addItem(text, key)
        self.kind = QComboBox(self)
        for key, text in KINDS:
            self.kind.addItem(text, key)
        self.fields = {
            "size": _Vector(lo=0.0),
            "radius": _spin(lo=0.0, value=5.0),
            "height": _spin(lo=0.0, value=10.0),
            "sides": QSpinBox(),
            "center": _Vector(),
            "rotation": _Vector(lo=-360.0, suffix="°"),
            "file": QPushButton("Choose a mesh file…"),
            "place": QCheckBox("centre it at the point below (else keep its placement)"),
        }
        self.fields["file"].clicked.connect(self._on_file_button_clicked)
        self.meshes: dict[str, bytes] = {}      # sha256 -> bytes of the tool files chosen
        self.mesh_paths: dict[str, str] = {}    # sha256 -> path (for the preview)
        self._mesh: tuple[str, str] | None = None  # (name, sha256) of the current tool file
        self.fields["sides"].setRange(3, 64)
        self.fields["sides"].setValue(6)
        self.fields["size"].set_value([10, 10, 10])
        self.form = QFormLayout()
        self.form.addRow("Operation", self.op)
        self.form.addRow("Primitive", self.kind)
        labels = {"size": "Size X Y Z", "radius": "Radius", "height": "Height", "sides": "Sides",
                  "center": "Centre X Y Z", "rotation": "Rotation X Y Z", "file": "Tool file",
                  "place": ""}
        for key, widget in self.fields.items():
            self.form.addRow(labels[key], widget)
        self.preview = QCheckBox("Show the tool in the viewport", self)
        self.preview.setChecked(True)
        self.form.addRow("", self.preview)
        self.apply_button = QPushButton("Apply", self)
        self.apply_button.setToolTip("apply the boolean edit to the part (undo: Ctrl+Z)")
        self.apply_button.setDefault(True)
        layout = QVBoxLayout(self)
        layout.addLayout(self.form)
        layout.addWidget(self.apply_button)
        layout.addStretch(1)
        self.kind.currentIndexChanged.connect(self._on_kind_current_index_changed)
        self.apply_button.clicked.connect(self._on_apply_button_clicked)
        self.kind.setCurrentIndex(self.kind.findData("cylinder"))  # a drilled hole: the usual first edit
        self._on_kind_current_index_changed()
        self.op.currentIndexChanged.connect(self._emit_changed)
        self.kind.currentIndexChanged.connect(self._emit_changed)
        self.preview.toggled.connect(self._emit_changed)
        self.fields["place"].toggled.connect(self._emit_changed)
        for w in self.fields.values():
            if isinstance(w, (QPushButton, QCheckBox)):
                continue
            for spin in (w.spins if isinstance(w, _Vector) else [w]):
                spin.valueChanged.connect(self._emit_changed)

    _quiet = False

    def _emit_changed(self, *_):
        if self._quiet:
            return
        self.edit_changed.emit(self.edit() if self.preview.isChecked() else None)

    def set_part(self, part) -> None:
        """Defaults sized and placed for ``part`` (tool centred on the COG)."""
        # Quiet: the tool appears in the viewport once the user touches a field.
        self._quiet = True
        try:
            self._set_part(part)
        finally:
            self._quiet = False

    def _set_part(self, part) -> None:
        scale = float(part.scale) or 1.0
        self.fields["center"].set_value(np.round(np.asarray(part.com, float), 3))
        r = float(f"{0.1 * scale:.2g}")
        self.fields["radius"].setValue(r)
        extent = np.ptp(np.asarray(part.vertices, float), axis=0)
        self.fields["height"].setValue(float(f"{1.2 * extent[2]:.2g}"))  # through the part along Z
        self.fields["size"].set_value([2 * r] * 3)
        for w in (self.fields["radius"], self.fields["height"], *self.fields["size"].spins,
                  *self.fields["center"].spins):
            w.setSingleStep(float(f"{0.02 * scale:.1g}"))

    def set_edit(self, edit: dict) -> None:
        self._quiet = True
        try:
            self._set_edit(edit)
        finally:
            self._quiet = False
        self._emit_changed()

    def _set_edit(self, edit: dict) -> None:
        self.op.setCurrentIndex(self.op.findData(edit["op"]))
        tool = edit["tool"]
        self.kind.setCurrentIndex(self.kind.findData(tool["kind"]))
        if tool["kind"] == "mesh":
            self.fields["place"].setChecked(tool.get("center") is not None)
        for key in _FIELDS.get(tool["kind"], ()):
            if key in ("file", "place"):
                continue
            if tool.get(key) is not None:
                w = self.fields[key]
                w.set_value(tool[key]) if isinstance(w, _Vector) else w.setValue(tool[key])

    def set_center(self, center) -> None:
        """Move the tool (from the viewport handle); emits one ``edit_changed``."""
        self._quiet = True
        try:
            self.fields["center"].set_value([round(float(x), 4) for x in center])
        finally:
            self._quiet = False
        self._emit_changed()

    def set_mesh_file(self, path) -> None:
        """Use a mesh file as the tool (its bytes go into the edit's project)."""
        import hashlib
        from pathlib import Path
        path = Path(path)
        data = path.read_bytes()
        sha = hashlib.sha256(data).hexdigest()
        self.meshes[sha] = data
        self.mesh_paths[sha] = str(path)
        self._mesh = (path.name, sha)
        self.fields["file"].setText(path.name)
        self.fields["file"].setToolTip(str(path))
        self.kind.setCurrentIndex(self.kind.findData("mesh"))
        self._emit_changed()

    def _on_file_button_clicked(self) -> None:
        from PySide6.QtWidgets import QFileDialog
        import planner
        pattern = " ".join(f"*{s}" for s in planner.MESH_FORMATS)
        path, _ = QFileDialog.getOpenFileName(self, "Tool mesh", "", f"Meshes ({pattern})")
        if path:
            self.set_mesh_file(path)

    def edit(self) -> dict:
        kind = self.kind.currentData()
        if kind == "mesh":
            name, sha = self._mesh or ("", "")
            return {"op": self.op.currentData(), "tool": {
                "kind": "mesh", "name": name, "sha256": sha,
                "center": self.fields["center"].value() if self.fields["place"].isChecked() else None,
                "rotation": self.fields["rotation"].value()}}
        tool = {"kind": kind}
        for key in _FIELDS[kind]:
            w = self.fields[key]
            tool[key] = w.value() if isinstance(w, _Vector) else (
                int(w.value()) if key == "sides" else float(w.value()))
        return {"op": self.op.currentData(), "tool": tool}

    def _on_kind_current_index_changed(self, *_):
        kind = self.kind.currentData()
        for key, widget in self.fields.items():
            self.form.setRowVisible(widget, key in _FIELDS[kind])

    def _on_apply_button_clicked(self):
        self.edit_requested.emit(self.edit())
