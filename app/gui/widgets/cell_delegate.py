"""Paints a transition cell: colour, number, "needs more friction" hatch, change highlight.

Small cells (the grid's fit-to-window overview) keep their colour and outlines,
thinner, and drop the number where it would not fit. A collapsed group's cell
(it stands for several pose cells) has a dark corner mark. A cell that only a
capturing pivot makes feasible at the current friction has a violet "C" triangle
in its top-left corner; in "best of both" mode, a cell whose capturing pivot is
still being planned has a grey one there.
"""
from __future__ import annotations

from PySide6.QtCore import QPoint, QSize, Qt
from PySide6.QtGui import QBrush, QColor, QFont, QPen
from PySide6.QtWidgets import QStyle, QStyledItemDelegate

from app.gui.models.transition_model import PaintRole

__all__ = ["CellDelegate"]

_RED = QColor(200, 0, 0)
_CHANGED = QColor(255, 140, 0)
CAPTURING_MARK = QColor(112, 72, 232)  # violet: apart from the friction scale and the red hatch
_PENDING_MARK = QColor(128, 128, 128, 150)


class CellDelegate(QStyledItemDelegate):
    def paint(self, painter, option, index):
        cell = index.data(PaintRole)
        painter.save()
        small = min(option.rect.width(), option.rect.height())
        gap = 1 if small >= 10 else 0
        rect = option.rect.adjusted(gap, gap, -gap, -gap)
        painter.fillRect(rect, cell.background)
        pen = max(1, min(3, small // 8))
        if cell.group > 1 and small >= 8:
            # A group's cell: a corner mark, the number stays readable.
            k = max(4, small // 5)
            corner = rect.topRight()
            painter.setPen(Qt.NoPen)
            painter.setBrush(QColor(40, 40, 40, 170))
            painter.drawPolygon([corner, corner - QPoint(k, 0), corner + QPoint(0, k)])
            painter.setBrush(Qt.NoBrush)
        picture = cell.picture
        if cell.mark and small >= 8:
            _corner_mark(painter, rect, cell.mark, small, option.font)
        if picture is not None:
            # Fig. 6 look: the grasp picture on a colour frame, the number in a corner.
            inner = rect.adjusted(4, 4, -4, -4)
            painter.drawPixmap(inner, picture.pixmap(inner.size()))
        if cell.infeasible:
            painter.fillRect(rect, QBrush(QColor(200, 0, 0, 90 if picture is not None else 150),
                                          Qt.BDiagPattern))
            painter.setPen(QPen(_RED, min(2, pen)))
            painter.drawRect(rect.adjusted(1, 1, -1, -1))
        if cell.changed:
            painter.setPen(QPen(_CHANGED, pen))
            painter.drawRect(rect.adjusted(1, 1, -1, -1))
        if option.state & QStyle.State_Selected:
            painter.setPen(QPen(QColor("#1c7ed6"), pen))
            painter.drawRect(rect.adjusted(1, 1, -1, -1))
        text = cell.text
        if text:
            font = QFont(option.font)
            font.setBold(cell.bold)
            painter.setFont(font)
            fm = painter.fontMetrics()
            if fm.horizontalAdvance(text) + 4 > rect.width() or fm.height() > rect.height():
                text = ""  # too small to read: the colour says it
        if text:
            if cell.infeasible and picture is None:
                # red on white plate, readable on any scale colour
                fm = painter.fontMetrics()
                tw, th = fm.horizontalAdvance(text) + 6, fm.height()
                plate = rect.adjusted((rect.width() - tw) // 2, (rect.height() - th) // 2,
                                      -(rect.width() - tw) // 2, -(rect.height() - th) // 2)
                painter.fillRect(plate, QColor(255, 255, 255, 230))
            painter.setPen(QPen(cell.foreground))
            if picture is not None:
                fm = painter.fontMetrics()
                corner = rect.adjusted(4, 4, 0, 0)
                corner.setSize(fm.size(0, text) + QSize(6, 2))
                painter.fillRect(corner, cell.background)
                painter.drawText(corner, Qt.AlignCenter, text)
            else:
                painter.drawText(rect, Qt.AlignCenter, text)
        painter.restore()


def _corner_mark(painter, rect, mark: str, small: int, font) -> None:
    """The capturing mark (a filled "C" triangle) or the pending one (hollow), top left."""
    k = max(7, small * 2 // 5)
    corner = rect.topLeft()
    triangle = [corner, corner + QPoint(k, 0), corner + QPoint(0, k)]
    if mark == "capturing":
        painter.setPen(Qt.NoPen)
        painter.setBrush(CAPTURING_MARK)
        painter.drawPolygon(triangle)
        if k >= 14:
            f = QFont(font)
            f.setPixelSize(max(7, k // 2))
            f.setBold(True)
            painter.setFont(f)
            painter.setPen(QPen(QColor(255, 255, 255)))
            painter.drawText(corner.x() + 1, corner.y() + 1, k // 2, k // 2, Qt.AlignCenter, "C")
    else:
        # Half-transparent grey with a light edge: seen on the darkest and the lightest
        # colours of the scale alike.
        painter.setPen(QPen(QColor(255, 255, 255, 200), 1))
        painter.setBrush(_PENDING_MARK)
        painter.drawPolygon(triangle)
    painter.setBrush(Qt.NoBrush)
