"""An info bar above the grid when most poses are practically unstable.

"62 of 64 poses are practically unstable (tip angle < 2°). [Hide poses under 2°]"

A pose whose tip angle is under a couple of degrees is one that a part set down
slightly off level, or nudged, leaves: planning through it is planning on luck,
and a grid full of them hides the poses that matter. The bar shows when more than
half the poses are under :data:`THRESHOLD_DEG` (or any is under the report's
fragile mark, :data:`FRAGILE_DEG`, and at least 5 are), offers the tip-angle
filter, and says what the filter removed once it is on. Not modal; it can be
closed.
"""
from __future__ import annotations

import math

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QFrame, QHBoxLayout, QLabel, QPushButton, QToolButton

__all__ = ["FRAGILE_DEG", "THRESHOLD_DEG", "FragileBanner", "fragile_summary"]

THRESHOLD_DEG = 2.0
FRAGILE_DEG = 0.2


def fragile_summary(poses, *, threshold_deg: float = THRESHOLD_DEG) -> tuple[int, int] | None:
    """``(n under threshold, n poses)`` when the bar should show, else None."""
    n = len(poses)
    if not n:
        return None
    tips = [math.degrees(p.tip_angle) for p in poses]
    under = sum(t < threshold_deg for t in tips)
    very = sum(t < FRAGILE_DEG for t in tips)
    if 2 * under > n or (very and under >= 5):
        return under, n
    return None


class FragileBanner(QFrame):
    """Emits ``filter_requested(degrees)`` (the button) and ``show_all_requested()``."""

    filter_requested = Signal(float)
    show_all_requested = Signal()

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setObjectName("fragile_banner")
        self.setStyleSheet("#fragile_banner { background: #fff3bf; border: 1px solid #fab005;"
                           " border-radius: 3px; }")
        self.label = QLabel(self)
        self.label.setWordWrap(True)
        self.button = QPushButton(self)
        self.close_button = QToolButton(self)
        self.close_button.setText("×")
        self.close_button.setAutoRaise(True)
        self.close_button.setToolTip("hide this note (it comes back for another part)")
        layout = QHBoxLayout(self)
        layout.setContentsMargins(6, 3, 3, 3)
        layout.addWidget(self.label, 1)
        layout.addWidget(self.button, 0, Qt.AlignVCenter)
        layout.addWidget(self.close_button, 0, Qt.AlignTop)
        self.button.clicked.connect(self._on_button_clicked)
        self.close_button.clicked.connect(self._on_close_clicked)
        self._mode = None
        self._dismissed = None  # the text the user closed
        self.hide()

    def update_for(self, poses, removed=(), min_tip_angle: float | None = None) -> None:
        """Show or hide the bar for the planned ``poses`` and the ``removed`` ones."""
        if removed and min_tip_angle is not None:
            n = len(removed)
            tips = [math.degrees(p.tip_angle) for p in removed]
            span = f", tip angles {min(tips):.2f}°–{max(tips):.2f}°"
            text = (f"{n} practically unstable pose{'s' if n != 1 else ''} left out of "
                    f"planning (min tip angle {min_tip_angle:g}°{span}); the grid shows "
                    f"the {len(poses)} others.")
            self._set("show", text, "Plan them all")
            return
        summary = fragile_summary(poses)
        if summary is None:
            self._set(None, "", "")
            return
        under, n = summary
        text = (f"{under} of {n} poses are practically unstable "
                f"(tip angle < {THRESHOLD_DEG:g}°): a part set down slightly off level "
                f"tips out of them.")
        self._set("hide", text, f"Hide poses under {THRESHOLD_DEG:g}°")

    def _set(self, mode, text, button) -> None:
        self._mode = mode
        self.label.setText(text)
        self.button.setText(button)
        self.button.setVisible(bool(button))
        self.setVisible(mode is not None and text != self._dismissed)

    def _on_button_clicked(self) -> None:
        if self._mode == "hide":
            self.filter_requested.emit(THRESHOLD_DEG)
        elif self._mode == "show":
            self.show_all_requested.emit()

    def _on_close_clicked(self) -> None:
        self._dismissed = self.label.text()
        self.hide()
