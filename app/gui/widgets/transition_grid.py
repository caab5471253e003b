"""The transition grid dock: friction control, criterion chooser, the m x m table and its legend.

Alike poses (:func:`planner.groups.pose_groups`) show as one row and column
("Group alike poses", on by default); double-clicking a group's header or cell
expands it, double-clicking a member's header collapses it again. "Sort by
probability" orders the rows by drop probability (the numbers stay). "Fit" shrinks
the cells to show the whole matrix in the dock: the colours stay, the numbers go
below a readable size, the header pictures go.
"""
from __future__ import annotations

from PySide6.QtCore import (QItemSelectionModel, QObject, QRunnable, QSignalBlocker, QSize, Qt,
                            QThreadPool, Signal)
from PySide6.QtWidgets import (QAbstractItemView, QButtonGroup, QCheckBox, QComboBox,
                               QHBoxLayout, QHeaderView, QLabel, QTableView, QToolButton, QVBoxLayout,
                               QWidget)

from planner.groups import known_pose_groups, pose_groups

from planner.criteria import DEFAULT_INFO, LEAST_FRICTION
from planner.types import DEFAULT_MU

from app.gui.models.transition_model import MODE_NAMES, MODES, CellRole, TransitionModel
from app.gui.widgets.cell_delegate import CellDelegate
from app.gui.widgets.fragile_banner import FragileBanner
from app.gui.widgets.friction_control import FrictionControl
from app.gui.widgets.legend import FrictionLegend

__all__ = ["TransitionGrid"]

CELL_SIZE = 46
THUMB = QSize(40, 30)


class _GroupsRelay(QObject):
    """Carries a worker thread's groups to the GUI thread (a queued signal)."""

    done = Signal(object, object)  # token, groups (or the exception)


class _GroupsTask(QRunnable):
    """``planner.groups.pose_groups`` off the GUI thread: 0.1-0.4 s on parts with
    hundreds of poses (an 80-tooth gear), which would stall the window once per edit."""

    def __init__(self, relay, token, part, poses):
        super().__init__()
        self.relay, self.token, self.part, self.poses = relay, token, part, poses

    def run(self):
        try:
            groups = pose_groups(self.part, self.poses)
        except Exception as exc:  # noqa: BLE001 - reported to the GUI thread, not lost
            groups = exc
        try:
            self.relay.done.emit(self.token, groups)
        except RuntimeError:  # the window closed meanwhile
            pass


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
    mode_changed = Signal(str)  # "exact", "capturing" or "best": what the cells show
    group_toggled = Signal(int, bool)  # a member's pose id, expanded
    groups_ready = Signal(object)  # the groups (planner.groups.PoseGroup) of the poses shown
    PICTURE_SIZE = QSize(132, 104)
    FIT_MIN = 6  # smallest cell in the fit-to-window overview, pixels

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
        self.grouping = QCheckBox("Group alike poses", self)
        self.grouping.setChecked(True)
        self.grouping.setToolTip("show poses that rest alike (same COG height and tip angle, "
                                 "the contact face turned about the COG) as one row and "
                                 "column; double-click a group to expand it")
        self.sort = QCheckBox("Sort by probability", self)
        self.sort.setToolTip("order the poses by drop probability, most likely first "
                             "(the pose numbers stay)")
        self.fit = QCheckBox("Fit", self)
        self.fit.setToolTip("an overview of the whole matrix: the cells shrink to fit, the "
                            "numbers hide when they no longer fit")
        # Exact / capturing / best of both: a segmented control above the grid.
        self.mode_buttons = QButtonGroup(self)
        self.mode_buttons.setExclusive(True)
        tips = {"exact": "the friction exact pivots need (the part swings to exactly the "
                         "target pose)",
                "capturing": "the friction capturing pivots need (the part swings into the "
                             "target's capture region and settles there by itself)",
                "best": "the lesser friction of the two kinds; cells only capturing makes "
                        "feasible carry a violet C mark in every mode"}
        self._mode_button = {}
        for k, mode in enumerate(MODES):
            button = QToolButton(self)
            button.setText(MODE_NAMES[mode])
            button.setCheckable(True)
            button.setToolTip(tips[mode])
            button.setAutoRaise(False)
            button.setStyleSheet("QToolButton:checked { font-weight: bold; }")
            self.mode_buttons.addButton(button, k)
            self._mode_button[mode] = button
        self._mode_button[model.mode].setChecked(True)
        self.mode_buttons.idToggled.connect(self._on_mode_buttons_id_toggled)
        self._part, self._poses = None, ()
        self._token = None          # (part key, pose ids) the groups are wanted for
        self._groups = (None, ())   # (token, groups) last known
        self._pool = QThreadPool(self)
        self._pool.setMaxThreadCount(1)
        self._relay = _GroupsRelay(self)
        self._relay.done.connect(self._on_relay_done)
        self._pictures_on = False
        self.banner = FragileBanner(self)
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
        modes = QHBoxLayout()
        modes.setSpacing(0)
        shown = QLabel("Pivots:", self)
        shown.setToolTip("which pivot grasps the cells' numbers and colours are of")
        modes.addWidget(shown)
        modes.addSpacing(6)
        for mode in MODES:
            modes.addWidget(self._mode_button[mode])
        modes.addStretch(1)
        layout.addLayout(modes)
        second = QHBoxLayout()
        for box in (self.grouping, self.sort, self.fit):
            second.addWidget(box)
        second.addStretch(1)
        layout.addLayout(second)
        layout.addWidget(self.banner)
        layout.addWidget(self.view, 1)
        layout.addWidget(self.legend)
        self.view.selectionModel().currentChanged.connect(self._on_selection_current_changed)
        self.view.clicked.connect(self._on_view_clicked)
        self.view.doubleClicked.connect(self._on_view_double_clicked)
        self.view.horizontalHeader().sectionDoubleClicked.connect(self._on_header_double_clicked)
        self.view.verticalHeader().sectionDoubleClicked.connect(self._on_header_double_clicked)
        self.grouping.toggled.connect(self._on_grouping_toggled)
        self.sort.toggled.connect(self._on_sort_toggled)
        self.fit.toggled.connect(self._on_fit_toggled)
        self.criterion.currentIndexChanged.connect(self._on_criterion_index_changed)
        model.modelReset.connect(self._update_compact)
        model.dataChanged.connect(self._update_legend)
        model.modelReset.connect(self._update_legend)

    @property
    def mode(self) -> str:
        return self.model.mode

    def set_mode(self, mode: str, *, emit: bool = False) -> None:
        """Show ``mode``'s friction (the button, the model, the legend)."""
        with QSignalBlocker(self.mode_buttons):
            self._mode_button[mode].setChecked(True)
        self.model.set_mode(mode)
        self.legend.set_mode(mode)
        if emit:
            self.mode_changed.emit(mode)

    def _on_mode_buttons_id_toggled(self, k: int, checked: bool) -> None:
        if checked:
            self.set_mode(MODES[k], emit=True)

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

    # -- groups, order, overview ----------------------------------------------
    def set_part_poses(self, part, poses) -> None:
        """Group the alike poses of ``part`` in the model (when grouping is on).

        Known groups apply at once; others are computed on a worker thread and
        apply when they come (``groups_ready`` then says so), unless the poses
        changed meanwhile.
        """
        poses = tuple(poses)
        self._part, self._poses = part, poses
        self.banner.update_for(poses)
        if part is None or not poses:
            self._token = None
            self._apply_groups(None, ())
            return
        token = (part.key, tuple((p.id, p.normal.tobytes()) for p in poses))
        if token == self._token:
            return
        self._token = token
        known = known_pose_groups(part, poses)
        if known is not None:
            self._apply_groups(token, known)
        else:
            self._pool.start(_GroupsTask(self._relay, token, part, poses))

    @property
    def groups(self) -> tuple:
        """The groups of the poses shown, () while they are being computed."""
        token, groups = self._groups
        return groups if token == self._token else ()

    def groups_pending(self) -> bool:
        """Groups asked for and not there yet."""
        return self._token is not None and self._groups[0] != self._token

    def wait_for_groups(self, msecs: int = 10000) -> bool:
        """Block until the worker is done (tests, shutdown)."""
        return self._pool.waitForDone(msecs)

    def _on_relay_done(self, token, groups) -> None:
        if token != self._token:
            return  # poses of a part no longer shown
        if isinstance(groups, Exception):
            groups = ()  # grouping is a convenience: the grid shows every pose
        self._apply_groups(token, groups)

    def _apply_groups(self, token, groups) -> None:
        self._groups = (token, tuple(groups))
        if self.grouping.isChecked():
            self._keep_current(lambda: self.model.set_groups(groups))
        self.groups_ready.emit(tuple(groups))

    def set_removed(self, poses, removed, min_tip_angle) -> None:
        """The fragile-poses bar for a finished matrix: its ``poses`` and the
        ``removed_poses`` the tip-angle filter left out."""
        self.banner.update_for(poses, removed, min_tip_angle)

    def set_expanded(self, pose_id: int, expanded: bool) -> None:
        """Open or close the group of ``pose_id`` (from the poses strip): no signal."""
        self._keep_current(lambda: self.model.set_expanded(pose_id, expanded))

    def _toggle(self, pose_id: int, expanded: bool) -> None:
        if self.model.group_of(pose_id) is None:
            return
        self.set_expanded(pose_id, expanded)
        self.group_toggled.emit(pose_id, expanded)

    def _on_header_double_clicked(self, section: int) -> None:
        members = self.model.members(section)
        if len(members) > 1:
            self._toggle(members[0], True)
        elif self.model.is_expanded(members[0]):
            self._toggle(members[0], False)

    def _on_view_double_clicked(self, index) -> None:
        for section in (index.row(), index.column()):
            members = self.model.members(section)
            if len(members) > 1:
                self._toggle(members[0], True)

    def _on_grouping_toggled(self, on: bool) -> None:
        groups = self.groups if on else ()
        self._keep_current(lambda: self.model.set_groups(groups))

    def _on_sort_toggled(self, on: bool) -> None:
        self._keep_current(lambda: self.model.set_sort(on))

    def _keep_current(self, change) -> None:
        """Run ``change`` (a reset or a relayout) and select again the pose cell that
        was selected, without telling anyone: the same cell stays on screen."""
        index = self.view.currentIndex()
        ids = None
        if index.isValid():
            cell = index.data(CellRole)
            ids = (cell.source, cell.target) if cell is not None else None
        change()
        if ids is None:
            return
        try:
            row, col = self.model.row_of(ids[0]), self.model.row_of(ids[1])
        except (KeyError, IndexError):
            return
        view = self.view
        with QSignalBlocker(view), QSignalBlocker(view.selectionModel()):
            self.select(row, col)
        view.viewport().update()

    def _on_fit_toggled(self, on: bool) -> None:
        self._apply_sizes()
        self._update_compact()

    def _update_compact(self, *_args) -> None:
        """Header pictures off in the overview, header numbers too where a section
        is narrower than a number."""
        if not self.fit.isChecked() or self._pictures_on:
            self.model.set_compact(False)
            return
        n = max(1, self.model.columnCount())
        width = self.view.viewport().width() / n
        height = self.view.viewport().height() / n
        fm = self.view.fontMetrics()
        readable = width >= fm.horizontalAdvance("▸888") + 6 and height >= fm.height() + 2
        self.model.set_compact(True if readable else "bare")

    def resizeEvent(self, event):
        super().resizeEvent(event)
        if self.fit.isChecked():
            self._update_compact()

    def _apply_sizes(self) -> None:
        """Section sizes for the current mode: pictures, fit to window, or numbers."""
        pictures = self._pictures_on
        fit = self.fit.isChecked() and not pictures
        hh, vh = self.view.horizontalHeader(), self.view.verticalHeader()
        if fit:
            size = QSize(self.FIT_MIN, self.FIT_MIN)
            self.view.setIconSize(QSize(0, 0))
            hh.setMinimumHeight(0)
            vh.setMinimumWidth(0)
        else:
            size = self.PICTURE_SIZE if pictures else QSize(CELL_SIZE, CELL_SIZE)
            self.view.setIconSize(THUMB)
            hh.setMinimumHeight(THUMB.height() + 22)
            vh.setMinimumWidth(THUMB.width() + 30)
        hh.setMinimumSectionSize(size.width())
        vh.setMinimumSectionSize(size.height())
        for header in (hh, vh):
            header.setSectionResizeMode(QHeaderView.Fixed if pictures else QHeaderView.Stretch)
        hh.setDefaultSectionSize(size.width())
        vh.setDefaultSectionSize(size.height())
        self.view.setHorizontalScrollBarPolicy(Qt.ScrollBarAlwaysOff if fit
                                               else Qt.ScrollBarAsNeeded)
        self.view.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff if fit
                                             else Qt.ScrollBarAsNeeded)

    def set_pictures_mode(self, on: bool) -> None:
        self._pictures_on = bool(on)
        self._apply_sizes()

    def select(self, row: int, col: int) -> None:
        index = self.model.index(row, col)
        if index == self.view.currentIndex():
            self.view.selectionModel().select(index, QItemSelectionModel.ClearAndSelect)
            self._on_selection_current_changed(index, index)
        else:
            self.view.setCurrentIndex(index)

    def select_pose_cell(self, source_id: int, target_id: int) -> None:
        """Select the cell from pose ``source_id`` to ``target_id`` itself: where a
        collapsed group's cell shows another of its cells, the groups open first
        (a plan's step must show its own grasp, not the group's best)."""
        model = self.model
        row, col = model.row_of(source_id), model.row_of(target_id)
        cell = model.index(row, col).data(CellRole)
        if cell is not None and (cell.source, cell.target) != (source_id, target_id):
            for pose_id in (source_id, target_id):
                if model.group_of(pose_id) is not None and not model.is_expanded(pose_id):
                    self._toggle(pose_id, True)
            row, col = model.row_of(source_id), model.row_of(target_id)
        self.select(row, col)

    def current_cell(self):
        index = self.view.currentIndex()
        return index.data(CellRole) if index.isValid() else None

    def _on_selection_current_changed(self, current, _previous):
        # Not the diagonal of a pose; a collapsed group's diagonal is its moves between
        # its own poses, selectable.
        if current.isValid() and current.flags() & Qt.ItemIsSelectable:
            self.cell_selected.emit(current.row(), current.column())

    def _on_view_clicked(self, index):
        if index.isValid() and index.flags() & Qt.ItemIsSelectable:
            self.cell_selected.emit(index.row(), index.column())
