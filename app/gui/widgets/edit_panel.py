"""Boolean edit panel: the operation, the tool kind and a form built from the tool's fields.

The tool's centre and rotation are in the part file's coordinates (the frame
the file was drawn in), not the table's: the viewport shows the part resting
in a pose, with the tool placed where it is in the file, so the preview turns
with the part. Lengths carry the part's units (a label, :mod:`planner.units`).
"""
from __future__ import annotations

import hashlib
import math
from pathlib import Path

import numpy as np
from PySide6.QtCore import Signal
from PySide6.QtWidgets import (QCheckBox, QComboBox, QDoubleSpinBox, QFormLayout, QHBoxLayout,
                               QLabel, QPushButton, QSpinBox, QVBoxLayout, QWidget)

__all__ = ["EditPanel"]

OPS = (("difference", "Difference (cut)"), ("union", "Union (add)"),
       ("intersection", "Intersection (keep common)"))
_VECTORS = ("point", "size", "angles")
_LENGTHS = ("point", "size", "length")  # field kinds that carry the part's units
FRAME_NOTE = ("Centre and rotation are in the part file's coordinates ({units}), not the "
              "table's: the tool turns with the part in the view.")
FRAME_TIP = ("The part is shown resting in the selected pose, but the tool is placed in the "
             "frame the part file was drawn in: X, Y, Z are the file's axes and origin, the "
             "rotation (°) is about the file's axes. The preview draws the tool where the "
             "boolean will cut, in the pose shown.")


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


def _widget(field):
    """The form widget of a :class:`planner.plugin_api.Field`."""
    lo = -1e6 if field.minimum is None else float(field.minimum)
    hi = 1e6 if field.maximum is None else float(field.maximum)
    if field.kind in _VECTORS:
        w = _Vector(lo=0.0 if field.kind == "size" else -360.0 if field.kind == "angles" else lo,
                    suffix="°" if field.kind == "angles" else "")
        if field.default is not None:
            w.set_value(field.default)
    elif field.kind == "count":
        w = QSpinBox()
        w.setRange(int(lo) if field.minimum is not None else 0,
                   int(hi) if field.maximum is not None else 1_000_000)
        if field.default is not None:
            w.setValue(int(field.default))
    elif field.kind == "file":
        w = QPushButton("Choose a mesh file…")
    else:  # "length", "number" and kinds of plugins: a number
        w = _spin(lo=0.0 if field.kind == "length" else lo, hi=hi,
                  value=float(field.default or 0.0))
    if field.tooltip:
        w.setToolTip(field.tooltip)
    return w


def _spins(w):
    return w.spins if isinstance(w, _Vector) else [w] if isinstance(w, (QSpinBox, QDoubleSpinBox)) else []


class EditPanel(QWidget):
    """Emits ``edit_requested(edit_dict)`` (the format of :mod:`planner.editing`).

    The form is built from the edit tools' fields (``app.plugins.edit_tools()``
    unless ``tools`` is given): a plugin's tool appears among the kinds with
    its own fields. Widgets are shared between kinds where a field's name, kind
    and default agree (the centre stays put when the kind changes).
    """

    edit_requested = Signal(dict)
    edit_changed = Signal(object)
    """The fields changed: the edit dict, or None when the preview is off."""

    def __init__(self, parent=None, tools=None):
        super().__init__(parent)
        from app import plugins
        self.tools = plugins.edit_tools() if tools is None else dict(tools)
        self._quiet = False
        self.op = QComboBox(self)
        for key, text in OPS:
            self.op.addItem(text, key)
        self.kind = QComboBox(self)
        for key, tool in self.tools.items():
            self.kind.addItem(tool.name, key)
        self.form = QFormLayout()
        self.form.addRow("Operation", self.op)
        self.form.addRow("Primitive", self.kind)
        self.fields: dict[str, QWidget] = {}   # field name -> its (first) widget
        self._widgets: dict[tuple, QWidget] = {}  # (name, kind, default) -> widget
        self._toggles: dict[tuple, QCheckBox] = {}  # (tool kind, widget key): unset by default
        self._rows: dict[str, list[tuple]] = {}  # tool kind -> its widgets' keys
        self.meshes: dict[str, bytes] = {}      # sha256 -> bytes of the tool files chosen
        self.mesh_paths: dict[str, str] = {}    # sha256 -> path
        self._mesh: tuple[str, str] | None = None  # (name, sha256) of the current tool file
        for kind, tool in self.tools.items():
            self._rows[kind] = [self._add_field(kind, f) for f in tool.fields]
        self._units = "mm"
        self._labels: dict[int, str] = {}  # id of a vector widget -> its label without units
        self.frame_note = QLabel(self)
        self.frame_note.setWordWrap(True)
        self.frame_note.setToolTip(FRAME_TIP)
        self.frame_note.setStyleSheet("color: #555;")
        self.form.insertRow(2, self.frame_note)
        self.set_units(self._units)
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
        start = self.kind.findData("cylinder")  # a drilled hole: the usual first edit
        self.kind.setCurrentIndex(max(start, 0))
        self._on_kind_current_index_changed()
        self.op.currentIndexChanged.connect(self._emit_changed)
        self.kind.currentIndexChanged.connect(self._emit_changed)
        self.preview.toggled.connect(self._emit_changed)
        for toggle in self._toggles.values():
            toggle.toggled.connect(self._emit_changed)
        for w in self._widgets.values():
            for spin in _spins(w):
                spin.valueChanged.connect(self._emit_changed)

    def _add_field(self, tool_kind: str, field) -> tuple:
        key = (field.name, field.kind, repr(field.default))
        for other in self._widgets:
            # Shared where name and kind agree and the defaults do not contradict each
            # other (the mesh tool's unset centre is the box's centre).
            if other[:2] == key[:2] and "None" in (other[2], key[2]) or other == key:
                if not field.required and field.default is None:
                    self._add_toggle(tool_kind, other, field)
                return other
        w = self._widgets[key] = _widget(field)
        if field.kind == "file":
            w.clicked.connect(self._on_file_button_clicked)
        self.fields.setdefault(field.name, w)
        self.form.addRow(field.label, w)
        if not field.required and field.default is None:
            self._add_toggle(tool_kind, key, field)
        return key

    def _add_toggle(self, tool_kind: str, key: tuple, field) -> None:
        """A check box before an optional field whose default is unset: checked, it is used."""
        toggle = self._toggles[tool_kind, key] = QCheckBox(
            f"use the {field.label.split(' X')[0].lower()} below "
            f"(else keep the tool's own placement)")
        row = self.form.getWidgetPosition(self._widgets[key])[0]
        self.form.insertRow(max(row, 0), "", toggle)
        if field.name == "center":
            self.fields.setdefault("place", toggle)  # the mesh tool's name for it

    def set_units(self, units: str) -> None:
        """Label the centre, size and length fields with ``units`` (nothing is rescaled)."""
        self._units = units
        for (_, kind, _), w in self._widgets.items():
            if kind in _VECTORS:
                # Three narrow boxes: the unit goes on the row's label.
                label = self.form.labelForField(w)
                if label is not None:
                    base = self._labels.setdefault(id(w), label.text())
                    label.setText(f"{base} ({units})" if kind in _LENGTHS else base)
            elif kind in _LENGTHS:
                for spin in _spins(w):
                    spin.setSuffix(f" {units}")
        self.frame_note.setText(FRAME_NOTE.format(units=units))

    def _emit_changed(self, *_):
        if self._quiet:
            return
        self.edit_changed.emit(self.edit() if self.preview.isChecked() else None)

    def _tool_keys(self, kind=None) -> list[tuple]:
        return self._rows.get(kind or self.kind.currentData(), [])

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
        r = float(f"{0.1 * scale:.2g}")
        extent = np.ptp(np.asarray(part.vertices, float), axis=0)
        step = float(f"{0.02 * scale:.1g}")
        # Enough decimals for a step of 2% of the part, whatever its units (a part 0.2 m
        # across in metres needs more than the three of a part in millimetres).
        digits = int(min(6, max(3, 3 - math.floor(math.log10(scale)))))
        for (name, kind, _), w in self._widgets.items():
            if kind == "point" and name == "center":
                w.set_value(np.round(np.asarray(part.com, float), 3))
            elif kind == "length":
                # Through the part along Z for a height, a tenth of its size otherwise.
                w.setValue(float(f"{1.2 * extent[2]:.2g}") if name == "height" else r)
            elif kind == "size":
                w.set_value([2 * r] * 3)
            if kind in ("point", "size", "length"):
                for spin in _spins(w):
                    spin.setDecimals(digits)
                    spin.setSingleStep(step)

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
        for key in self._tool_keys(tool["kind"]):
            name, kind, _ = key
            value = tool.get(name)
            if (tool["kind"], key) in self._toggles:
                self._toggles[tool["kind"], key].setChecked(value is not None)
            if value is None:
                continue
            w = self._widgets[key]
            if kind == "file":
                self._set_file(name=value, sha=tool.get("sha256", ""), button=w)
            elif isinstance(w, _Vector):
                w.set_value(value)
            else:
                w.setValue(value)

    def set_center(self, center) -> None:
        """Move the tool (from the viewport handle); emits one ``edit_changed``."""
        self._quiet = True
        try:
            for (name, kind, _), w in self._widgets.items():
                if name == "center" and kind == "point":
                    # Rounded to what the boxes show (more decimals for a part in metres).
                    w.set_value([round(float(x), w.spins[0].decimals()) for x in center])
        finally:
            self._quiet = False
        self._emit_changed()

    def set_mesh_file(self, path) -> None:
        """Use a mesh file as the tool (its bytes go into the edit's project)."""
        path = Path(path)
        data = path.read_bytes()
        sha = hashlib.sha256(data).hexdigest()
        self.meshes[sha] = data
        self.mesh_paths[sha] = str(path)
        kind = self.kind.currentData()
        if not any(k[1] == "file" for k in self._tool_keys(kind)):
            kind = "mesh" if "mesh" in self._rows else next(
                (k for k, keys in self._rows.items() if any(x[1] == "file" for x in keys)), kind)
        self._quiet = True
        try:
            self.kind.setCurrentIndex(self.kind.findData(kind))
        finally:
            self._quiet = False
        button = next((self._widgets[k] for k in self._tool_keys(kind) if k[1] == "file"), None)
        self._set_file(path.name, sha, button, tooltip=str(path))
        self._emit_changed()

    def _set_file(self, name: str, sha: str, button, tooltip: str = "") -> None:
        self._mesh = (name, sha)
        if button is not None:
            button.setText(name)
            button.setToolTip(tooltip or name)

    def _on_file_button_clicked(self) -> None:
        from PySide6.QtWidgets import QFileDialog

        from app import plugins
        pattern = " ".join(f"*{s}" for s in plugins.mesh_suffixes())
        path, _ = QFileDialog.getOpenFileName(self, "Tool mesh", "", f"Meshes ({pattern})")
        if path:
            self.set_mesh_file(path)

    def edit(self) -> dict:
        """The edit the form shows (validated only when applied)."""
        kind = self.kind.currentData()
        tool = {"kind": kind}
        for key in self._tool_keys(kind):
            name, fkind, _ = key
            w = self._widgets[key]
            toggle = self._toggles.get((kind, key))
            if toggle is not None and not toggle.isChecked():
                tool[name] = None
            elif fkind == "file":
                # A file field gives the file's name and, under "sha256", its digest
                # (the bytes travel in ``meshes``).
                tool[name], tool["sha256"] = self._mesh or ("", "")
            elif isinstance(w, _Vector):
                tool[name] = w.value()
            elif isinstance(w, QSpinBox):
                tool[name] = int(w.value())
            else:
                tool[name] = float(w.value())
        return {"op": self.op.currentData(), "tool": tool}

    def _on_kind_current_index_changed(self, *_):
        shown = set(self._tool_keys())
        for key, widget in self._widgets.items():
            self.form.setRowVisible(widget, key in shown)
        kind = self.kind.currentData()
        for (tool_kind, _), toggle in self._toggles.items():
            self.form.setRowVisible(toggle, tool_kind == kind)

    def _on_apply_button_clicked(self):
        self.edit_requested.emit(self.edit())
