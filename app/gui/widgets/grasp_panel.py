"""Grasp panel: the selected cell's recommended grasp in numbers, table and part frames.

What a robot programmer copies: the contacts, the axis (height above the table
and its angle about z), the jaw opening and the swing, in the start pose's
table frame (:mod:`planner.frames`), and the contacts and axis in the part
file's frame. Copy puts the same numbers on the clipboard as JSON (the plan
report's ``grasp`` with its ``table``).
"""
from __future__ import annotations

import json

from PySide6.QtCore import Qt
from PySide6.QtGui import QGuiApplication
from PySide6.QtWidgets import QLabel, QPushButton, QVBoxLayout, QWidget

from planner.frames import REFERENCE, grasp_in_table

from app.render.report.formatting import decimals

__all__ = ["GraspPanel"]


def _vec(v, d: int = 4) -> str:  # d decimals; -0 and noise below them shown as 0
    return "(" + ", ".join(f"{0.0 if abs(x) < 0.5 * 10 ** -d else x:.{d}f}" for x in v) + ")"


class GraspPanel(QWidget):
    """Shows one cell's grasp; :meth:`clear` when no cell is selected."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.text = QLabel("Select a cell of the grid to see its grasp in numbers.", self)
        self.text.setWordWrap(True)
        self.text.setTextInteractionFlags(Qt.TextSelectableByMouse)
        self.copy_button = QPushButton("Copy grasp (JSON)", self)
        self.copy_button.setToolTip("both frames, as in the plan report's JSON")
        self.copy_button.setEnabled(False)
        layout = QVBoxLayout(self)
        layout.addWidget(self.text)
        layout.addWidget(self.copy_button)
        layout.addStretch(1)
        self.copy_button.clicked.connect(self.copy)
        self._data: dict | None = None
        self._units = "mm"
        self._shown = None  # the arguments of the cell shown, to relabel it

    def set_units(self, units: str) -> None:
        """Label the lengths with ``units`` (the part's numbers are not rescaled)."""
        self._units = units
        if self._shown is not None:
            self.set_cell(*self._shown)

    def set_cell(self, part, poses, cell, labels: dict) -> None:
        """The grasp of ``cell`` (planner pose ids; ``labels`` give the display numbers)."""
        self._shown = (part, poses, cell, labels)
        u = self._units
        by_id = {p.id: p for p in poses}
        a, b = labels.get(cell.source, cell.source), labels.get(cell.target, cell.target)
        if cell.grasp is None:
            self._data = None
            self.copy_button.setEnabled(False)
            why = ("the normals are parallel: no pivot axis" if cell.parallel else
                   "no exact pivot grasp" if not cell.intervals else
                   "no grasp meets the grasp criterion at this friction")
            self.text.setText(f"<b>Pose {a} → pose {b}</b>: {why}.")
            return
        g = cell.grasp
        table = grasp_in_table(part, by_id[cell.source], by_id[cell.target], g)
        self._data = {"from": a, "to": b, "units": u, "table_frame": REFERENCE, **g.as_dict(),
                      "table": {**table, "lands_on": b}}
        axis = table["axis"]
        d = decimals(part.scale)  # about 1e-5 of the part, whatever its units
        self.text.setText(
            f"<b>Pose {a} → pose {b}</b>, needs μ ≥ {g.mu:.3f}<br>"
            f"<b>Table frame of pose {a}</b> (origin under the COG, z up; {u}):<br>"
            f"p1 {_vec(table['p1'], d)} {u}<br>p2 {_vec(table['p2'], d)} {u}<br>"
            f"axis at height {axis['height']:.{d}f} {u}, angle {axis['angle_deg']:.1f}° about "
            f"z<br>jaw opening {table['opening']:.{d}f} {u}; swing {table['swing_deg']:+.1f}° "
            f"about the axis, lands on pose {b}<br>"
            f"<b>Part file frame</b> ({u}):<br>p1 {_vec(g.p1, d)} {u}<br>p2 {_vec(g.p2, d)} {u}"
            f"<br>axis {_vec(g.axis, 3)} (unit), λ = {g.lam:.{d}f} {u}")
        self.copy_button.setEnabled(True)

    def set_capturing_cell(self, part, poses, cell, labels: dict) -> None:
        """The capturing grasp of ``cell`` (a :class:`planner.types.CapturingCell`)."""
        import dataclasses

        import numpy as np

        self._shown = None  # set_units re-shows exact cells only; this one is re-selected
        u = self._units
        by_id = {p.id: p for p in poses}
        a, b = labels.get(cell.source, cell.source), labels.get(cell.target, cell.target)
        g = cell.grasp
        if g is None:
            self._data = None
            self.copy_button.setEnabled(False)
            self.text.setText(f"<b>Pose {a} → pose {b}</b>: no capturing pivot grasp.")
            return
        target = by_id[cell.target]
        # Right after the swing the part hangs with gravity along q, not the target's normal.
        hanging = dataclasses.replace(target, normal=np.asarray(g.q, float))
        table = grasp_in_table(part, by_id[cell.source], hanging, g)
        off = float(np.degrees(np.arccos(np.clip(np.dot(g.q, target.normal), -1.0, 1.0))))
        self._data = {"from": a, "to": b, "kind": "capturing", "units": u,
                      "table_frame": REFERENCE, "min_mu": cell.min_mu, **g.as_dict(),
                      "table": {**table, "lands_on": b}}
        axis = table["axis"]
        d = decimals(part.scale)
        self.text.setText(
            f"<b>Pose {a} → pose {b}</b>, capturing pivot: needs μ ≥ {g.mu:.3f} "
            f"(the cell's least {cell.min_mu:.3f})<br>"
            f"<b>Table frame of pose {a}</b> (origin under the COG, z up; {u}):<br>"
            f"p1 {_vec(table['p1'], d)} {u}<br>p2 {_vec(table['p2'], d)} {u}<br>"
            f"axis at height {axis['height']:.{d}f} {u}, angle {axis['angle_deg']:.1f}° about "
            f"z<br>jaw opening {table['opening']:.{d}f} {u}; swing {table['swing_deg']:+.1f}° "
            f"about the axis: it hangs {off:.1f}° from pose {b}, inside its capture region, "
            f"and once set down settles on pose {b} by itself<br>"
            f"<b>Part file frame</b> ({u}):<br>p1 {_vec(g.p1, d)} {u}<br>p2 {_vec(g.p2, d)} {u}"
            f"<br>axis {_vec(g.axis, 3)} (unit), λ = {g.lam:.{d}f} {u}<br>"
            f"gravity after the swing q = {_vec(g.q, 4)}")
        self.copy_button.setEnabled(True)

    def clear(self) -> None:
        self._data = None
        self._shown = None
        self.copy_button.setEnabled(False)
        self.text.setText("Select a cell of the grid to see its grasp in numbers.")

    def copy(self) -> str:
        """Put the grasp on the clipboard as JSON; returns the text."""
        if self._data is None:
            return ""
        text = json.dumps(self._data, indent=2)
        QGuiApplication.clipboard().setText(text)
        return text
