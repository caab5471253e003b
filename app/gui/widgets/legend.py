"""Colour legend of the transition grid: the viridis scale (friction, or a criterion's value) and the marks."""
from __future__ import annotations

from PySide6.QtCore import QPointF, QRectF, QSize, Qt
from PySide6.QtGui import QBrush, QColor, QLinearGradient, QPainter, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from app.render.scene import FRICTION_LEGEND, FRICTION_MU_MAX, NO_GRASP_COLOR, VIRIDIS

__all__ = ["FrictionLegend"]


def _q(rgb) -> QColor:
    return QColor.fromRgbF(*[float(c) for c in rgb[:3]])


class FrictionLegend(QWidget):
    """A horizontal colour bar 0 … ≥1.5 plus swatches for "no grasp" and "needs more μ".

    Under a criterion other than least friction (``set_value_scale``) the bar
    runs from the lowest to the highest value known, and the caption says what
    is measured and in which unit.
    """

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Fixed)
        self.setMinimumHeight(54)
        self._scale = None  # None: friction; else (label, unit, low, high, higher_is_better)
        self._mode = "exact"  # what the grid shows: "exact", "capturing" or "best"
        self.units = "mm"   # the label of a length scale (the document's units)
        self.setToolTip(self.caption())

    def set_friction_scale(self) -> None:
        """Back to the friction scale (least friction)."""
        if self._scale is not None:
            self._scale = None
            self._changed()

    def set_value_scale(self, label: str, unit: str, low: float, high: float,
                        higher_is_better: bool = False) -> None:
        """A value scale from ``low`` to ``high``; ``unit`` ``"length"`` or ``""``."""
        scale = (label, unit, float(low), float(high), bool(higher_is_better))
        if scale != self._scale:
            self._scale = scale
            self._changed()

    def set_mode(self, mode: str) -> None:
        """The grid's mode (exact, capturing or best of both pivots): the caption says it."""
        if mode != self._mode:
            self._mode = mode
            self._changed()

    def set_units(self, units: str) -> None:
        """The label of a length scale (the document's units; nothing is rescaled)."""
        if units != self.units:
            self.units = units
            self._changed()

    def _changed(self) -> None:
        self.setToolTip(self.caption())
        self.update()

    def caption(self) -> str:
        """The line under the bar: what the colours measure."""
        kind = {"exact": "exact pivot", "capturing": "capturing pivot",
                "best": "exact or capturing pivot (the lesser)"}.get(self._mode, "grasp")
        if self._scale is None or self._mode != "exact":
            return (f"minimum friction μ of the {kind} (rows: from pose, columns: to pose); "
                    f"C: only a capturing pivot is feasible at μ")
        label, unit, _, _, higher = self._scale
        unit_text = f" (a length, in {self.units})" if unit == "length" else ""
        better = "higher is better" if higher else "lower is better"
        return f"{label}{unit_text} of the recommended grasp; {better}"

    def ticks(self) -> list[tuple[float, str]]:
        """``(position 0..1 along the bar, text)`` of the tick labels."""
        if self._scale is None:
            return [(mu / FRICTION_MU_MAX, f"≥{mu:g}" if mu >= FRICTION_MU_MAX else f"{mu:g}")
                    for mu, _ in FRICTION_LEGEND]
        _, _, low, high, _ = self._scale
        if not high > low:
            return [(0.0, f"{low:.3g}")]
        return [(k / 4, f"{low + (high - low) * k / 4:.3g}") for k in range(5)]

    def sizeHint(self):
        return QSize(360, 54)

    def paintEvent(self, event):
        p = QPainter(self)
        p.setRenderHint(QPainter.Antialiasing)
        fm = p.fontMetrics()
        w, h = self.width(), self.height()
        swatch_w = 2 * 16 + fm.horizontalAdvance("no grasp") + fm.horizontalAdvance("needs > μ") + 24
        bar = QRectF(8, 4, max(60.0, w - swatch_w - 24), 14)
        grad = QLinearGradient(bar.topLeft(), bar.topRight())
        for k, rgb in enumerate(VIRIDIS):
            grad.setColorAt(k / (len(VIRIDIS) - 1), _q(rgb))
        p.fillRect(bar, QBrush(grad))
        p.setPen(QPen(QColor("#444")))
        p.drawRect(bar)
        for position, text in self.ticks():
            x = bar.left() + bar.width() * position
            p.drawLine(int(x), int(bar.bottom()), int(x), int(bar.bottom()) + 3)
            tw = fm.horizontalAdvance(text)
            p.drawText(int(min(max(x - tw / 2, 0), w - tw)), int(bar.bottom()) + 4 + fm.ascent(), text)
        x = bar.right() + 16
        box = QRectF(x, 4, 14, 14)
        p.fillRect(box, _q(NO_GRASP_COLOR))
        p.drawRect(box)
        p.drawText(int(box.right()) + 4, int(box.top()) + fm.ascent(), "no grasp")
        x = box.right() + 8 + fm.horizontalAdvance("no grasp") + 12
        box = QRectF(x, 4, 14, 14)
        p.fillRect(box, QColor(255, 255, 255))
        p.fillRect(box, QBrush(QColor(200, 0, 0, 140), Qt.BDiagPattern))
        p.setPen(QPen(QColor(200, 0, 0), 2))
        p.drawRect(box)
        p.setPen(QPen(QColor("#444")))
        p.drawText(int(box.right()) + 4, int(box.top()) + fm.ascent(), "needs > μ")
        # The capturing mark, as the cells draw it (cell_delegate.CAPTURING_MARK).
        x0, y0 = bar.right() + 16 + fm.horizontalAdvance("≥") / 2 + 4, 22.0
        p.setPen(Qt.NoPen)
        p.setBrush(QColor(112, 72, 232))
        p.drawPolygon([QPointF(x0, y0), QPointF(x0 + 14, y0), QPointF(x0, y0 + 14)])
        p.setBrush(Qt.NoBrush)
        p.setPen(QPen(QColor("#444")))
        p.drawText(int(x0) + 18, int(y0) + fm.ascent(), "C: only capturing")
        # A narrow dock elides the caption; the tooltip keeps it whole.
        p.drawText(8, h - 2, fm.elidedText(self.caption(), Qt.ElideRight, w - 12))
        p.end()
