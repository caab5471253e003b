"""The "Min tip angle" field: leave practically unstable poses out of planning.

Sets ``GripperOptions.min_tip_angle`` (degrees; None: off, the default). A pose
whose tip angle is below it rests so close to tipping over that a set-down lands
in it only by luck; the planner then lists it in ``matrix.removed_poses`` instead
of planning it.
"""
from __future__ import annotations

import dataclasses

from PySide6.QtCore import QSignalBlocker, Signal
from PySide6.QtWidgets import QCheckBox, QDoubleSpinBox, QFormLayout, QGroupBox

from planner import GripperOptions

__all__ = ["PoseFilter", "with_min_tip_angle"]

DEFAULT_DEG = 2.0


def with_min_tip_angle(options: GripperOptions, degrees: float | None) -> GripperOptions:
    """``options`` with ``min_tip_angle`` set (the same object when it already is)."""
    if options.min_tip_angle == degrees:
        return options
    return dataclasses.replace(options, min_tip_angle=degrees)


class PoseFilter(QGroupBox):
    """Emits ``changed(degrees or None)`` when the user sets or clears the field."""

    changed = Signal(object)

    def __init__(self, parent=None):
        super().__init__("Poses", parent)
        form = QFormLayout(self)
        tip = ("leave poses that tip over below this angle out of planning (they are "
               "listed as removed); off: plan every stable pose")
        self.check = QCheckBox("Min tip angle")
        self.spin = QDoubleSpinBox()
        self.spin.setRange(0.0, 90.0)
        self.spin.setDecimals(2)
        self.spin.setSingleStep(0.5)
        self.spin.setSuffix(" °")
        self.spin.setValue(DEFAULT_DEG)
        self.spin.setKeyboardTracking(False)
        self.spin.setEnabled(False)
        for w in (self.check, self.spin):
            w.setToolTip(tip)
        self.check.toggled.connect(self.spin.setEnabled)
        self.check.toggled.connect(self._emit)
        self.spin.valueChanged.connect(self._emit)
        form.addRow(self.check, self.spin)

    def value(self) -> float | None:
        """Degrees, or None when off."""
        return float(self.spin.value()) if self.check.isChecked() else None

    def set_value(self, degrees: float | None, *, emit: bool = False) -> None:
        with QSignalBlocker(self.check), QSignalBlocker(self.spin):
            self.check.setChecked(degrees is not None)
            self.spin.setEnabled(degrees is not None)
            if degrees is not None:
                self.spin.setValue(float(degrees))
        if emit:
            self._emit()

    def set_options(self, options) -> None:
        """Show the value of ``options`` (a project opened), without emitting."""
        self.set_value(options.min_tip_angle)

    def apply(self, options):
        """``options`` with this field's value."""
        return with_min_tip_angle(options, self.value())

    def _emit(self, *_):
        self.changed.emit(self.value())
