"""Colour legend of the transition grid: the viridis friction scale and the marks."""
from __future__ import annotations

from PySide6.QtCore import QRectF, QSize, Qt
from PySide6.QtGui import QBrush, QColor, QLinearGradient, QPainter, QPen
from PySide6.QtWidgets import QSizePolicy, QWidget

from app.render.scene import FRICTION_LEGEND, FRICTION_MU_MAX, NO_GRASP_COLOR, VIRIDIS

__all__ = ["FrictionLegend"]


def _q(rgb) -> QColor:
    return QColor.fromRgbF(*[float(c) for c in rgb[:3]])


class FrictionLegend(QWidget):
    """A horizontal colour bar 0 … ≥1.5 plus swatches for "no grasp" and "needs more μ"."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.setSizePolicy(QSizePolicy.Expanding, QSizePolicy.Fixed)
        self.setMinimumHeight(54)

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
        for mu, _ in FRICTION_LEGEND:
            x = bar.left() + bar.width() * mu / FRICTION_MU_MAX
            p.drawLine(int(x), int(bar.bottom()), int(x), int(bar.bottom()) + 3)
            text = f"≥{mu:g}" if mu >= FRICTION_MU_MAX else f"{mu:g}"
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
        p.drawText(8, h - 2, "minimum friction μ of the grasp (rows: from pose, columns: to pose)")
        p.end()
