"""Friction coefficient: slider + spin box + "∞" (infinite friction)."""
from __future__ import annotations

from PySide6.QtCore import QSignalBlocker, Qt, Signal
from PySide6.QtWidgets import QCheckBox, QDoubleSpinBox, QHBoxLayout, QLabel, QSlider, QWidget

from planner.types import DEFAULT_MU

__all__ = ["FrictionControl"]

_STEPS_PER_UNIT = 100
_SLIDER_MAX = 1.5


class FrictionControl(QWidget):
    """Emits ``mu_changed(value)``: a float, or None for infinite friction."""

    mu_changed = Signal(object)

    def __init__(self, mu: float | None = DEFAULT_MU, parent=None):
        super().__init__(parent)
        self.slider = QSlider(Qt.Horizontal, self)
        self.slider.setRange(0, int(_SLIDER_MAX * _STEPS_PER_UNIT))
        self.slider.setToolTip(f"friction coefficient μ between the jaws and the part (default "
                               f"{DEFAULT_MU:g}: what a rubber pad reaches on metal or ABS; the "
                               f"CLI and the reports start there too)")
        self.spin = QDoubleSpinBox(self)
        self.spin.setRange(0.0, 10.0)
        self.spin.setDecimals(2)
        self.spin.setSingleStep(0.05)
        self.spin.setToolTip(self.slider.toolTip())
        self.infinite = QCheckBox("∞", self)
        self.infinite.setToolTip("infinite friction: every exact pivot grasp counts")
        layout = QHBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.addWidget(QLabel("Friction μ", self))
        layout.addWidget(self.slider, 1)
        layout.addWidget(self.spin)
        layout.addWidget(self.infinite)
        self.slider.valueChanged.connect(self._on_slider_value_changed)
        self.spin.valueChanged.connect(self._on_spin_value_changed)
        self.infinite.toggled.connect(self._on_infinite_toggled)
        self.set_mu(mu)

    @property
    def mu(self) -> float | None:
        return None if self.infinite.isChecked() else float(self.spin.value())

    def set_mu(self, mu: float | None) -> None:
        """Show ``mu`` without emitting."""
        with QSignalBlocker(self.slider), QSignalBlocker(self.spin), QSignalBlocker(self.infinite):
            self.infinite.setChecked(mu is None)
            if mu is not None:
                self.spin.setValue(mu)
                self.slider.setValue(round(min(mu, _SLIDER_MAX) * _STEPS_PER_UNIT))
            self.slider.setEnabled(mu is not None)
            self.spin.setEnabled(mu is not None)

    def _on_slider_value_changed(self, value: int) -> None:
        with QSignalBlocker(self.spin):
            self.spin.setValue(value / _STEPS_PER_UNIT)
        self.mu_changed.emit(self.mu)

    def _on_spin_value_changed(self, value: float) -> None:
        with QSignalBlocker(self.slider):
            self.slider.setValue(round(min(value, _SLIDER_MAX) * _STEPS_PER_UNIT))
        self.mu_changed.emit(self.mu)

    def _on_infinite_toggled(self, checked: bool) -> None:
        self.slider.setEnabled(not checked)
        self.spin.setEnabled(not checked)
        self.mu_changed.emit(self.mu)
