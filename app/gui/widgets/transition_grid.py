"""The transition grid dock: friction control, criterion chooser, the m x m table and its legend."""
from __future__ import annotations

from PySide6.QtCore import QItemSelectionModel, QSignalBlocker, QSize, Qt, Signal
from PySide6.QtWidgets import (QAbstractItemView, QCheckBox, QComboBox, QHBoxLayout,
                               QHeaderView, QTableView, QVBoxLayout, QWidget)

from planner.criteria import DEFAULT_INFO, LEAST_FRICTION
from planner.types import DEFAULT_MU

from app.gui.models.transition_model import CellRole, TransitionModel
from app.gui.widgets.cell_delegate import CellDelegate
from app.gui.widgets.friction_control import FrictionControl
from app.gui.widgets.legend import FrictionLegend

__all__ = ["TransitionGrid"]

CELL_SIZE = 46
THUMB = QSize(40, 30)


class TransitionGrid(QWidget):
    """Emits ``cell_selected(row, col)`` (model rows) when the user picks a cell, and
    ``criterion_changed(id)`` when the user picks another grasp criterion.

    ``criteria`` are grasp-criterion objects (``app.plugins.grasp_criteria()``;
    default: least friction only). Picking one recolours the model and the
    legend at once; replanning with it is the listener's job (the cells'
    values come with the cells).
    """

    cell_selected = Signal(int, int)
    criterion_changed = Signal(str)
    PICTURE_SIZE = QSize(132, 104)

    def __init__(self, model: TransitionModel, mu: float | None = DEFAULT_MU, parent=None, *,
                 criteria=()):
        super().__init__(parent)
        self.model = model
        self._criteria: dict = {}
        self.friction = FrictionControl(mu, self)
        self.criterion = QComboBox(self)
        self.criterion.setToolTip("what the recommended grasp of a cell optimises, and what "
                                  "the grid colours")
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
        self.set_criteria(criteria)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(4, 4, 4, 4)
        top = QHBoxLayout()
        top.addWidget(self.friction, 1)
        top.addWidget(self.criterion)
        top.addWidget(self.pictures)
        layout.addLayout(top)
        layout.addWidget(self.view, 1)
        layout.addWidget(self.legend)
        self.view.selectionModel().currentChanged.connect(self._on_selection_current_changed)
        self.view.clicked.connect(self._on_view_clicked)
        self.criterion.currentIndexChanged.connect(self._on_criterion_index_changed)
        model.dataChanged.connect(self._update_legend)
        model.modelReset.connect(self._update_legend)

    def set_criteria(self, criteria) -> None:
        """List ``criteria`` (objects with ``id``, ``name``, ``description``) in the chooser.

        Least friction is always there, first when the list does not place it.
        The current choice is kept when it is still listed, else least friction.
        """
        items = {c.id: c for c in criteria}
        if LEAST_FRICTION not in items:
            items = {LEAST_FRICTION: DEFAULT_INFO, **items}
        current = self.current_criterion()
        self._criteria = items
        with QSignalBlocker(self.criterion):
            self.criterion.clear()
            for k, (cid, c) in enumerate(items.items()):
                self.criterion.addItem(getattr(c, "name", cid), cid)
                self.criterion.setItemData(k, getattr(c, "description", ""), Qt.ToolTipRole)
            index = self.criterion.findData(current if current in items else LEAST_FRICTION)
            self.criterion.setCurrentIndex(max(index, 0))
        self.model.set_criterion(self._criteria[self.current_criterion()])
        self._update_legend()

    def current_criterion(self) -> str:
        """Id of the criterion chosen (least friction before any is listed)."""
        cid = self.criterion.currentData()
        return cid if cid is not None else LEAST_FRICTION

    def set_criterion(self, criterion_id: str) -> None:
        """Show ``criterion_id`` as chosen (from settings or a project) without emitting."""
        index = self.criterion.findData(criterion_id)
        if index < 0:
            raise KeyError(f"no grasp criterion {criterion_id!r} is listed")
        with QSignalBlocker(self.criterion):
            self.criterion.setCurrentIndex(index)
        self.model.set_criterion(self._criteria[criterion_id])
        self._update_legend()

    def _on_criterion_index_changed(self, _index) -> None:
        cid = self.current_criterion()
        self.model.set_criterion(self._criteria[cid])
        self._update_legend()
        self.criterion_changed.emit(cid)

    def _update_legend(self, *_args) -> None:
        if not self.model.by_value():
            self.legend.set_friction_scale()
            return
        info = self.model.criterion
        self.legend.set_value_scale(info.value_label, info.unit, *self.model.value_range,
                                    info.higher_is_better)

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
