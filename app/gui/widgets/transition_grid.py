"""The transition grid dock: friction control, the m x m table and its legend."""
from __future__ import annotations

from PySide6.QtCore import QItemSelectionModel, QSize, Qt, Signal
from PySide6.QtWidgets import (QAbstractItemView, QCheckBox, QHBoxLayout, QHeaderView,
                               QTableView, QVBoxLayout, QWidget)

from app.gui.models.transition_model import CellRole, TransitionModel
from app.gui.widgets.cell_delegate import CellDelegate
from app.gui.widgets.friction_control import FrictionControl
from app.gui.widgets.legend import FrictionLegend

__all__ = ["TransitionGrid"]

CELL_SIZE = 46
THUMB = QSize(40, 30)


class TransitionGrid(QWidget):
    """Emits ``cell_selected(row, col)`` (model rows) when the user picks a cell."""

    cell_selected = Signal(int, int)
    PICTURE_SIZE = QSize(132, 104)

    def __init__(self, model: TransitionModel, mu: float | None = 0.5, parent=None):
        super().__init__(parent)
        self.model = model
        self.friction = FrictionControl(mu, self)
        self.pictures = QCheckBox("Pictures", self)
        self.pictures.setToolTip("show each cell as a picture of the grasp (the paper's Fig. 6); "
                                 "rendered in the background")
        self.view = QTableView(self)
        self.view.setModel(model)
        self.view.setItemDelegate(CellDelegate(self.view))
        self.view.setSelectionMode(QAbstractItemView.SingleSelection)
        self.view.setSelectionBehavior(QAbstractItemView.SelectItems)
        self.view.setShowGrid(False)
        self.view.setIconSize(THUMB)
        for header in (self.view.horizontalHeader(), self.view.verticalHeader()):
            header.setSectionResizeMode(QHeaderView.Stretch)
            header.setMinimumSectionSize(CELL_SIZE)
            header.setDefaultAlignment(Qt.AlignCenter)
        self.view.horizontalHeader().setMinimumHeight(THUMB.height() + 22)
        self.view.verticalHeader().setMinimumWidth(THUMB.width() + 30)
        self.view.setToolTip("")
        self.legend = FrictionLegend(self)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        top = QHBoxLayout()
        top.addWidget(self.friction, 1)
        top.addWidget(self.pictures)
        layout.addLayout(top)
        layout.addWidget(self.view, 1)
        layout.addWidget(self.legend)
        self.view.selectionModel().currentChanged.connect(self._on_selection_current_changed)
        self.view.clicked.connect(self._on_view_clicked)

    def set_pictures_mode(self, on: bool) -> None:
        size = self.PICTURE_SIZE if on else QSize(CELL_SIZE, CELL_SIZE)
        self.view.horizontalHeader().setMinimumSectionSize(size.width())
        self.view.verticalHeader().setMinimumSectionSize(size.height())
        for header in (self.view.horizontalHeader(), self.view.verticalHeader()):
            header.setSectionResizeMode(QHeaderView.Fixed if on else QHeaderView.Stretch)
        self.view.horizontalHeader().setDefaultSectionSize(size.width())
        self.view.verticalHeader().setDefaultSectionSize(size.height())

    def select(self, row: int, col: int) -> None:
        index = self.model.index(row, col)
        if index == self.view.currentIndex():
            self.view.selectionModel().select(index, QItemSelectionModel.ClearAndSelect)
            self._on_selection_current_changed(index, index)
        else:
            self.view.setCurrentIndex(index)

    def current_cell(self):
        index = self.view.currentIndex()
        return index.data(CellRole) if index.isValid() else None

    def _on_selection_current_changed(self, current, _previous):
        if current.isValid() and current.row() != current.column():
            self.cell_selected.emit(current.row(), current.column())

    def _on_view_clicked(self, index):
        if index.isValid() and index.row() != index.column():
            self.cell_selected.emit(index.row(), index.column())
