"""``TransitionModel``: the m x m transition matrix as a Qt table model.

Rows are source poses, columns target poses, both in the order of their
display numbers (which survive edits where the pose's normal does). Cells
stream in row by row while the planner works; changing the friction only
re-evaluates feasibility (``dataChanged``), it never replans.

The grasp criterion (``set_criterion``) says what the cells are coloured by:
least friction (the default) keeps the friction scale; any other criterion
colours each cell by its value (``Cell.value``) on a sequential scale over the
values known, and shows the value as the cell's number.

Capturing cells (:class:`planner.types.CapturingCell`, Sec. 6 of the paper) arrive
after the exact ones (``set_capturing_cells``); ``set_mode`` chooses what a cell
shows: ``"exact"`` pivots, ``"capturing"`` pivots, or ``"best"`` of both (the
least friction either needs). Whatever the mode, a cell that only a capturing
pivot makes feasible at the current friction (capturing ``min_mu <= mu <``
exact ``min_mu``) carries a mark (``CapturingOnlyRole``, ``CellPaint.mark``).

Rows and columns are *sections*: a pose, or a group of alike poses
(:func:`planner.groups.pose_groups`, given with ``set_groups``) shown collapsed as
one row and one column. A collapsed cell stands for every cell between its
members and shows the best of them (the least friction, or the criterion's best
value); its ``CellRole`` is that best cell, so selecting it shows that grasp.
``set_expanded`` opens and closes a group (a model reset: the row count changes);
``set_sort`` orders the sections by drop probability (a layout change: the pose
numbers stay, only the order changes). Internally every array is indexed by pose
(in display-number order); ``_pair`` maps a section cell to the pose cell it shows.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from PySide6.QtCore import QAbstractTableModel, QModelIndex, Qt
from PySide6.QtGui import QBrush, QColor, QFont, QIcon

from planner.criteria import DEFAULT_INFO, LEAST_FRICTION, info_of
from planner.naming import describe_pose
from app.render.scene import NO_GRASP_COLOR, VIRIDIS, friction_color, text_color

__all__ = ["TransitionModel", "CellRole", "MuRole", "InfeasibleRole", "ChangedRole",
           "StateRole", "PoseIdRole", "PictureRole", "PaintRole", "ValueRole", "GroupRole",
           "CapturingRole", "CapturingOnlyRole", "MODES", "MODE_NAMES", "CellPaint",
           "value_color"]

CellRole = Qt.UserRole + 1        # planner.Cell or None (the "OverlayRole" of STYLE.md)
MuRole = Qt.UserRole + 2          # minimum friction: float, inf (no grasp), None (unknown/diagonal)
InfeasibleRole = Qt.UserRole + 3  # bool: a grasp exists but needs more than the current mu
ChangedRole = Qt.UserRole + 4     # bool: value changed by the last edit (highlight)
StateRole = Qt.UserRole + 5       # "diagonal" | "pending" | "none" | "ok" | "infeasible"
PoseIdRole = Qt.UserRole + 6      # header: planner pose id of the section
PictureRole = Qt.UserRole + 7     # QIcon of the cell (Fig. 6 look) when pictures are on
PaintRole = Qt.UserRole + 8       # CellPaint: all the delegate needs, cached per cell
ValueRole = Qt.UserRole + 9       # the criterion's value of the cell's grasp: float or None
GroupRole = Qt.UserRole + 10      # cell: (row's pose ids, column's pose ids); header: pose ids
CapturingRole = Qt.UserRole + 11  # the CapturingCell a cell shows (capturing/best mode), else None
CapturingOnlyRole = Qt.UserRole + 12  # bool: only a capturing pivot is feasible at the current mu

MODES = ("exact", "capturing", "best")
MODE_NAMES = {"exact": "Exact", "capturing": "Capturing", "best": "Best of both"}

PENDING_COLOR = QColor(245, 245, 245)
DIAGONAL_COLOR = QColor(255, 255, 255)


class CellPaint(NamedTuple):
    """What the cell delegate paints, gathered in one ``data()`` call.

    A grid repaint asks every cell for ~8 roles; in Python that cost ~0.7 ms
    a cell, a quarter of a second for an 18 x 18 grid, on the GUI thread.
    """

    background: QColor
    text: str
    foreground: QColor
    infeasible: bool
    changed: bool
    picture: object  # QIcon or None
    bold: bool
    group: int = 1  # cells a collapsed cell stands for (1: a pose cell)
    mark: str = ""  # "capturing": only a capturing pivot is feasible; "pending": not known yet


def qcolor(rgb) -> QColor:
    return QColor.fromRgbF(float(rgb[0]), float(rgb[1]), float(rgb[2]))


def value_color(value: float, low: float, high: float) -> tuple[float, float, float]:
    """Colour of a criterion's value on viridis, from ``low`` (dark) to ``high`` (bright)."""
    x = 0.0 if not high > low else min(max((value - low) / (high - low), 0.0), 1.0)
    x *= len(VIRIDIS) - 1
    k = min(int(x), len(VIRIDIS) - 2)
    w = x - k
    rgb = (1.0 - w) * VIRIDIS[k] + w * VIRIDIS[k + 1]
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]))


LIMIT_NAMES = {"max_opening": "the max jaw opening", "min_height": "the min contact height",
               "edge_margin": "the edge margin"}


def limit_names(limits) -> str:
    """``("max_opening", "edge_margin")`` -> "the max jaw opening and the edge margin"."""
    names = [LIMIT_NAMES.get(n, n) for n in limits]
    return names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]


class TransitionModel(QAbstractTableModel):
    """Cells of the current part; see the roles above."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self._poses = ()             # planner poses, in row order
        self.units = "mm"            # the label of lengths in tooltips (the document's units)
        self._labels: list[int] = []  # display number of each row
        self._cells: dict = {}       # (row, col) -> Cell
        self._min_mu = np.zeros((0, 0))
        self._values = np.zeros((0, 0))  # the criterion's value per cell, nan: none
        self._known = np.zeros((0, 0), bool)
        self._criterion = DEFAULT_INFO  # planner.criteria.CriterionInfo
        self._range = (0.0, 0.0)  # low and high of the values known
        self._mu: float | None = 0.5
        self._changed: dict = {}  # (row, col) -> (friction before or None, after) of the last change
        self._thumbs: dict[int, QIcon] = {}
        self._pictures: dict = {}         # (row, col) -> QIcon
        self._pictures_mode = False
        self._row_of_id: dict[int, int] = {}
        self._paint: dict = {}  # (row, col) -> CellPaint, dropped on every change
        self._groups: list[tuple[int, ...]] = []  # pose ids of each group (2+ members)
        self._expanded: set[int] = set()          # representative ids of open groups
        self._sort = False                        # by probability (else by number)
        self._sections: list[tuple[int, ...]] = []  # pose indices of each row
        self._section_of: list[int] = []          # pose index -> row
        self._pairs: dict = {}  # (row, col) -> (i, j) of a collapsed cell, dropped on changes
        self._compact = False   # no header pictures (fit to window)
        self._mode = "exact"    # what cells show: see MODES
        self._cap_cells: dict = {}  # (row, col) -> CapturingCell
        self._cap_mu = np.zeros((0, 0))
        self._cap_known = np.zeros((0, 0), bool)
        self._cap_status = "none"  # "none" | "pending" | "done" | "failed"
        self._cap_error = ""
        self._view = None  # (known, mu, capturing) arrays of the mode, dropped on changes
        self.dataChanged.connect(self._drop_paint)
        self.modelReset.connect(self._paint.clear)
        self.layoutChanged.connect(self._paint.clear)
        self.dataChanged.connect(self._drop_pairs)
        self.modelReset.connect(self._pairs.clear)
        self.layoutChanged.connect(self._pairs.clear)

    # -- Qt interface -------------------------------------------------------
    def rowCount(self, parent=QModelIndex()):
        return 0 if parent.isValid() else len(self._sections)

    def columnCount(self, parent=QModelIndex()):
        return 0 if parent.isValid() else len(self._sections)

    def flags(self, index):
        if not index.isValid():
            return Qt.NoItemFlags
        if index.row() == index.column() and len(self._sections[index.row()]) == 1:
            return Qt.ItemIsEnabled
        return Qt.ItemIsEnabled | Qt.ItemIsSelectable

    def data(self, index, role=Qt.DisplayRole):
        if not index.isValid():
            return None
        if role == PaintRole:
            key = (index.row(), index.column())
            paint = self._paint.get(key)
            if paint is None:
                paint = self._paint[key] = self._cell_paint(index)
            return paint
        if role == GroupRole:
            return self.members(index.row()), self.members(index.column())
        if role == Qt.ToolTipRole:
            return self._section_tooltip(index.row(), index.column())
        r, c = self._pair(index.row(), index.column())
        if role == ChangedRole:
            return self._section_changed(index.row(), index.column())
        state = self._state(r, c)
        if role == StateRole:
            return state
        if role == Qt.DisplayRole:
            if state == "diagonal":
                return ""
            if state == "pending":
                return "…"
            return self._text(r, c, state)
        if role == ValueRole:
            value = self._values[r, c] if self._known[r, c] and r != c else math.nan
            return None if math.isnan(value) else float(value)
        if role == MuRole:
            return (None if state in ("diagonal", "pending", "unavailable")
                    else float(self._shown_mu(r, c)))
        if role == PictureRole:
            return self._pictures.get((r, c)) if self._pictures_mode else None
        if role == CellRole:
            return self._cells.get((r, c))
        if role == CapturingRole:
            return self._cap_cells.get((r, c)) if self._shows_capturing(r, c) else None
        if role == CapturingOnlyRole:
            return self._capturing_only(r, c)
        if role == InfeasibleRole:
            return state == "infeasible"
        if role == Qt.BackgroundRole:
            return QBrush(self._background(r, c, state))
        if role == Qt.ForegroundRole:
            if state == "infeasible":
                return QBrush(QColor(200, 0, 0))
            return QBrush(qcolor(text_color(self._background(r, c, state).getRgbF()[:3])))
        if role == Qt.FontRole and state == "infeasible":
            font = QFont()
            font.setBold(True)
            return font
        if role == Qt.TextAlignmentRole:
            return int(Qt.AlignCenter)
        return None

    def _cell_paint(self, index) -> CellPaint:
        # Straight from the arrays: eight data() round trips cost ~0.3 ms a cell.
        r, c = self._pair(index.row(), index.column())
        state = self._state(r, c)
        background = self._background(r, c, state)
        text = self._text(r, c, state)
        infeasible = state == "infeasible"
        foreground = (QColor(200, 0, 0) if infeasible
                      else qcolor(text_color(background.getRgbF()[:3])))
        picture = self._pictures.get((r, c)) if self._pictures_mode else None
        a, b = self._sections[index.row()], self._sections[index.column()]
        return CellPaint(background, text, foreground, infeasible,
                         self._section_changed(index.row(), index.column()), picture,
                         infeasible, len(a) * len(b), self._mark(r, c))

    def _drop_paint(self, top_left, bottom_right, roles=()) -> None:
        if not self._paint:
            return
        rows = range(top_left.row(), bottom_right.row() + 1)
        cols = range(top_left.column(), bottom_right.column() + 1)
        if len(rows) * len(cols) >= len(self._paint):
            self._paint.clear()
            return
        for r in rows:
            for c in cols:
                self._paint.pop((r, c), None)

    def headerData(self, section, orientation, role=Qt.DisplayRole):
        if not (0 <= section < len(self._sections)):
            return None
        members = self._sections[section]
        i = members[0]
        pose = self._poses[i]
        group = self._group_of(pose.id)
        if role == Qt.DisplayRole:
            if self._compact == "bare":
                return ""  # sections too small for a number: the tooltip says it
            if len(members) > 1:
                return f"▸{len(members)}×"
            mark = "▾" if group is not None and group[0] == pose.id else ""
            return f"{mark}{self._labels[i]}"
        if role == Qt.DecorationRole:
            return None if self._compact else self._thumbs.get(pose.id)
        if role == PoseIdRole:
            return pose.id
        if role == GroupRole:
            return tuple(self._poses[k].id for k in members)
        if role == Qt.ToolTipRole:
            what = "from" if orientation == Qt.Vertical else "to"
            if len(members) > 1:
                numbers = ", ".join(str(self._labels[k]) for k in members)
                total = sum(self._poses[k].probability or 0.0 for k in members)
                return (f"{what} {len(members)} alike poses ({numbers}): COG height "
                        f"{pose.distance:.3g} {self.units}, tip angle {math.degrees(pose.tip_angle):.2f}°, "
                        f"together {100 * total:.2g} % of drops\n"
                        f"each cell shows the best of the cells between the poses it "
                        f"stands for\ndouble-click to expand")
            text = f"{what} {describe_pose(pose, self._labels[i], self.units)}"
            if group is not None:
                text += f"\none of {len(group)} alike poses: double-click to collapse"
            return text
        return None

    # -- contents -----------------------------------------------------------
    @property
    def poses(self):
        return self._poses

    @property
    def labels(self) -> list[int]:
        """Display number of each row (a group's row: its first member's)."""
        return [self._labels[m[0]] for m in self._sections]

    @property
    def mu(self) -> float | None:
        return self._mu

    @property
    def criterion(self):
        """The :class:`planner.criteria.CriterionInfo` the cells are coloured by."""
        return self._criterion

    @property
    def value_range(self) -> tuple[float, float]:
        """Low and high of the criterion's values known (the colour scale's ends)."""
        return self._range

    def by_value(self) -> bool:
        """True when cells are coloured by a criterion's value, not by friction."""
        return self._criterion.id != LEAST_FRICTION

    def set_criterion(self, criterion) -> None:
        """Colour by ``criterion`` (an object or its CriterionInfo; None: least friction).

        The values shown are the cells' own (``Cell.value``): plan with the same
        criterion so that they match; cells that arrive later repaint.
        """
        info = info_of(criterion)
        if info == self._criterion:
            return
        self._criterion = info
        self._update_range()
        self._emit_all()

    def row_of(self, pose_id: int) -> int:
        """The row showing the pose: its own, or its collapsed group's."""
        return self._section_of[self._row_of_id[pose_id]]

    def pose_at(self, row: int):
        """The pose of a row (a collapsed group's: its first member)."""
        return self._poses[self._sections[row][0]]

    def members(self, row: int) -> tuple[int, ...]:
        """Pose ids a row stands for (one, or a collapsed group's)."""
        return tuple(self._poses[k].id for k in self._sections[row])

    # -- groups, order ------------------------------------------------------
    @property
    def groups(self) -> list[tuple[int, ...]]:
        return list(self._groups)

    def set_groups(self, groups) -> None:
        """Groups of alike poses: sequences of pose ids (or ``PoseGroup``), first the
        representative; groups of one pose and unknown ids are dropped. All collapsed."""
        known = set(self._row_of_id)
        out = []
        for g in groups:
            ids = tuple(int(k) for k in getattr(g, "ids", g) if int(k) in known)
            if len(ids) > 1:
                out.append(ids)
        if out == self._groups:
            return
        self._groups = out
        self._expanded = set()
        self._rebuild(reset=True)

    def group_of(self, pose_id: int) -> tuple[int, ...] | None:
        """The group (pose ids) of ``pose_id``, None for a pose of its own."""
        return self._group_of(pose_id)

    def _group_of(self, pose_id):
        for g in self._groups:
            if pose_id in g:
                return g
        return None

    def is_expanded(self, pose_id: int) -> bool:
        g = self._group_of(pose_id)
        return g is not None and g[0] in self._expanded

    def set_expanded(self, pose_id: int, expanded: bool) -> bool:
        """Open (or close) the group of ``pose_id``; True when something changed."""
        g = self._group_of(pose_id)
        if g is None or (g[0] in self._expanded) == bool(expanded):
            return False
        (self._expanded.add if expanded else self._expanded.discard)(g[0])
        self._rebuild(reset=True)
        return True

    def set_all_expanded(self, expanded: bool) -> None:
        new = {g[0] for g in self._groups} if expanded else set()
        if new != self._expanded:
            self._expanded = new
            self._rebuild(reset=True)

    @property
    def sorted_by_probability(self) -> bool:
        return self._sort

    def set_sort(self, by_probability: bool) -> None:
        """Rows by drop probability (most likely first) or by pose number."""
        if bool(by_probability) == self._sort:
            return
        self._sort = bool(by_probability)
        self._rebuild(reset=False)

    def set_compact(self, on) -> None:
        """Headers without pictures (True: the fit-to-window overview), or without
        numbers either (``"bare"``: sections too small to read one)."""
        on = on if on == "bare" else bool(on)
        if on != self._compact:
            self._compact = on
            if self._sections:
                n = len(self._sections) - 1
                self.headerDataChanged.emit(Qt.Horizontal, 0, n)
                self.headerDataChanged.emit(Qt.Vertical, 0, n)

    def _make_sections(self) -> list[tuple[int, ...]]:
        index = self._row_of_id
        grouped = {}
        for g in self._groups:
            if g[0] not in self._expanded:
                for k in g:
                    grouped[k] = g
        sections, seen = [], set()
        for i, pose in enumerate(self._poses):
            g = grouped.get(pose.id)
            if g is None:
                sections.append((i,))
            elif g[0] not in seen:
                seen.add(g[0])
                sections.append(tuple(sorted(index[k] for k in g)))
        if self._sort:
            def chance(members):
                return -sum(self._poses[k].probability or 0.0 for k in members)
            sections.sort(key=lambda m: (chance(m), m[0]))
        return sections

    def _rebuild(self, *, reset: bool) -> None:
        sections = self._make_sections()
        if sections == self._sections:
            return
        if reset:
            self.beginResetModel()
        else:
            self.layoutAboutToBeChanged.emit()
            old = {m: r for r, m in enumerate(self._sections)}
            persistent = self.persistentIndexList()
        previous = self._sections
        self._set_sections(sections)
        if reset:
            self.endResetModel()
            return
        new = {m: r for r, m in enumerate(sections)}
        for index in persistent:
            rm, cm = previous[index.row()], previous[index.column()]
            if rm in new and cm in new:
                self.changePersistentIndex(index, self.index(new[rm], new[cm]))
            else:
                self.changePersistentIndex(index, QModelIndex())
        del old
        self.layoutChanged.emit()

    def _set_sections(self, sections) -> None:
        self._sections = sections
        self._section_of = [0] * len(self._poses)
        for r, members in enumerate(sections):
            for k in members:
                self._section_of[k] = r
        self._pairs.clear()
        self._paint.clear()

    def _pair(self, r: int, c: int) -> tuple[int, int]:
        """The pose cell (i, j) that section cell (r, c) shows."""
        a, b = self._sections[r], self._sections[c]
        if len(a) == 1 and len(b) == 1:
            return a[0], b[0]
        pair = self._pairs.get((r, c))
        if pair is None:
            pair = self._pairs[(r, c)] = self._best_pair(a, b)
        return pair

    def _best_pair(self, a, b) -> tuple[int, int]:
        """The best pose cell between members ``a`` and ``b``: the least friction
        (or the criterion's best value) among those known; ties by number."""
        ia, ib = np.asarray(a), np.asarray(b)
        shown_known, shown_mu, _cap = self._arrays()
        known = shown_known[np.ix_(ia, ib)] & (ia[:, None] != ib[None, :])
        if not known.any():
            off = np.argwhere(ia[:, None] != ib[None, :])
            k, m = off[0] if len(off) else (0, 0)
            return int(ia[k]), int(ib[m])
        if self.by_value() and self._mode == "exact":
            values = self._values[np.ix_(ia, ib)]
            good = known & np.isfinite(values)
            if good.any():
                score = -values if self._criterion.higher_is_better else values
                score = np.where(good, score, np.inf)
                k, m = np.unravel_index(int(np.argmin(score)), score.shape)
                return int(ia[k]), int(ib[m])
        mu = np.where(known, shown_mu[np.ix_(ia, ib)], np.inf)
        if not np.isfinite(mu).any():
            k, m = np.argwhere(known)[0]
        else:
            k, m = np.unravel_index(int(np.argmin(mu)), mu.shape)
        return int(ia[k]), int(ib[m])

    def _drop_pairs(self, *_args) -> None:
        self._pairs.clear()

    def _section_changed(self, r: int, c: int) -> bool:
        if not self._changed:
            return False
        a, b = self._sections[r], self._sections[c]
        if len(a) == 1 and len(b) == 1:
            return (a[0], b[0]) in self._changed
        sa, sb = set(a), set(b)
        return any(i in sa and j in sb for i, j in self._changed)

    def _section_tooltip(self, r: int, c: int) -> str:
        a, b = self._sections[r], self._sections[c]
        i, j = self._pair(r, c)
        text = self._tooltip(i, j, self._state(i, j))
        if len(a) == 1 and len(b) == 1:
            return text
        n = sum(1 for x in a for y in b if x != y)
        known = int((self._known[np.ix_(a, b)] & (np.asarray(a)[:, None]
                                                 != np.asarray(b)[None, :])).sum())
        what = ("least friction" if not self.by_value() else
                f"best {self._criterion.value_label}")
        head = (f"{len(a)} × {len(b)} alike poses: the {what} of their {n} cells "
                f"(pose {self._labels[i]} → pose {self._labels[j]})")
        if known < n:
            head += f", {known} of {n} planned so far"
        changed = sum(1 for x, y in self._changed if x in set(a) and y in set(b))
        if changed:
            head += f"\n{changed} of them changed by the last change"
        return head + "\n" + text + "\ndouble-click to expand"

    def is_complete(self) -> bool:
        m = len(self._poses)
        return bool(m) and bool(self._known[~np.eye(m, dtype=bool)].all())

    def n_known(self, *, computed: bool = False) -> int:
        """Cells known; with ``computed``, only those that took work (not parallel)."""
        if computed:
            return sum(1 for c in self._cells.values() if not c.parallel)
        m = len(self._poses)
        return int(self._known[~np.eye(m, dtype=bool)].sum()) if m else 0

    def min_mu_by_id(self) -> np.ndarray:
        """(m, m) minimum friction in planner pose-id order (for checks)."""
        m = len(self._poses)
        out = np.full((m, m), np.nan)
        rank = {pid: k for k, pid in enumerate(sorted(p.id for p in self._poses))}
        ids = [rank[p.id] for p in self._poses]  # id - 1, also where ids have gaps
        for r in range(m):
            for c in range(m):
                if r != c and self._known[r, c]:
                    out[ids[r], ids[c]] = self._min_mu[r, c]
        return out

    def set_poses(self, poses, labels: dict | None = None) -> None:
        """Start a new part: the poses are known, the cells not yet."""
        poses = tuple(poses)
        labels = labels or {p.id: p.id for p in poses}
        order = sorted(poses, key=lambda p: (labels.get(p.id, 10**6), p.id))
        m = len(order)
        # Groups survive only where every member is still the same pose.
        old = {p.id: p.normal.tobytes() for p in self._poses}
        new = {p.id: p.normal.tobytes() for p in order}
        groups = [g for g in self._groups
                  if all(k in old and old[k] == new.get(k) for k in g)]
        expanded = self._expanded & {g[0] for g in groups}
        n_sections = m - sum(len(g) - 1 for g in groups if g[0] not in expanded)
        same = m == len(self._poses) and n_sections == len(self._sections)
        if not same:
            self.beginResetModel()
        self._groups, self._expanded = groups, expanded
        self._poses = tuple(order)
        self._labels = [labels.get(p.id, p.id) for p in order]
        self._row_of_id = {p.id: r for r, p in enumerate(order)}
        self._cells = {}
        self._min_mu = np.full((m, m), np.inf)
        self._values = np.full((m, m), np.nan)
        self._range = (0.0, 0.0)
        self._known = np.zeros((m, m), bool)
        self._cap_cells = {}
        self._cap_mu = np.full((m, m), np.inf)
        self._cap_known = np.zeros((m, m), bool)
        self._cap_status, self._cap_error = "none", ""
        self._view = None
        self._thumbs = {}
        self._pictures = {}
        self._changed = {}
        self._set_sections(self._make_sections())
        if same:
            self._emit_all()
            if m:
                self.headerDataChanged.emit(Qt.Horizontal, 0, n_sections - 1)
                self.headerDataChanged.emit(Qt.Vertical, 0, n_sections - 1)
        else:
            self.endResetModel()

    def set_cells(self, cells) -> None:
        """Cells as they are computed, any rows."""
        rows = set()
        for cell in cells:
            r, c = self._row_of_id.get(cell.source), self._row_of_id.get(cell.target)
            if r is None or c is None:
                continue
            self._put(r, c, cell)
            rows.add(self._section_of[r])
        n = len(self._sections)
        if self._update_range() and self.by_value():
            self._emit_all()  # the scale moved: every colour may change
            return
        for r in sorted(rows):
            self.dataChanged.emit(self.index(r, 0), self.index(r, n - 1))

    def set_matrix(self, matrix, labels: dict | None = None) -> None:
        """All cells at once (a finished job or a matrix from the cache)."""
        labels = labels or {p.id: p.id for p in matrix.poses}
        by_id = {p.id: p for p in self._poses}
        same = len(by_id) == matrix.n_poses and all(
            p.id in by_id and by_id[p.id].normal.tobytes() == p.normal.tobytes()
            and self._labels[self._row_of_id[p.id]] == labels.get(p.id) for p in matrix.poses)
        if same and len(self._cells) == len(matrix.cells) and all(
                self._cells.get((self._row_of_id[s], self._row_of_id[t])) is cell
                for (s, t), cell in matrix.cells.items()):
            return  # streamed in already: nothing to repaint
        if not same:
            self.set_poses(matrix.poses, labels)
        for (s, t), cell in matrix.cells.items():
            self._put(self._row_of_id[s], self._row_of_id[t], cell)
        self._update_range()
        self._emit_all()

    def _put(self, r, c, cell) -> None:
        self._view = None
        self._cells[(r, c)] = cell
        mu = cell.min_mu
        self._min_mu[r, c] = np.inf if mu is None else float(mu)
        value = getattr(cell, "value", None)
        self._values[r, c] = np.nan if value is None else float(value)
        self._known[r, c] = True

    def _update_range(self) -> bool:
        """Recompute the values' low and high; True when they changed."""
        known = self._values[np.isfinite(self._values)]
        new = (float(known.min()), float(known.max())) if known.size else (0.0, 0.0)
        changed = new != self._range
        self._range = new
        return changed

    def set_mu(self, mu: float | None) -> None:
        """Friction changed: only feasibility marks change."""
        self._mu = mu
        self._emit_all()

    # -- capturing pivots -----------------------------------------------------
    @property
    def mode(self) -> str:
        return self._mode

    def set_mode(self, mode: str) -> None:
        """Show ``"exact"``, ``"capturing"`` or ``"best"`` (of both) pivots' friction."""
        if mode not in MODES:
            raise ValueError(f"unknown grid mode {mode!r}: one of {', '.join(MODES)}")
        if mode != self._mode:
            self._mode = mode
            self._view = None
            self._pairs.clear()
            self._emit_all()

    @property
    def capturing_status(self) -> str:
        """``"none"`` (not asked), ``"pending"``, ``"done"`` or ``"failed"``."""
        return self._cap_status

    def set_capturing_pending(self) -> None:
        """Capturing cells of these poses are being computed."""
        self._cap_status, self._cap_error = "pending", ""
        self._emit_if_shown()

    def set_capturing_cells(self, cells) -> None:
        """Capturing cells as they are computed (a source pose's row at a time)."""
        rows = set()
        for cell in cells:
            r, c = self._row_of_id.get(cell.source), self._row_of_id.get(cell.target)
            if r is None or c is None:
                continue
            self._cap_cells[(r, c)] = cell
            self._cap_mu[r, c] = np.inf if cell.min_mu is None else float(cell.min_mu)
            self._cap_known[r, c] = True
            rows.add(self._section_of[r])
        self._view = None
        self._pairs.clear()
        n = len(self._sections)
        for r in sorted(rows):
            self.dataChanged.emit(self.index(r, 0), self.index(r, n - 1))

    def set_capturing_matrix(self, capturing) -> None:
        """All capturing cells (a :class:`planner.capturing.CapturingMatrix`): complete."""
        self._cap_status, self._cap_error = "done", ""
        self.set_capturing_cells(capturing.cells.values())
        self._emit_all()

    def set_capturing_failed(self, message: str) -> None:
        """The capturing planner failed: capturing mode shows "?", the tooltip says why."""
        self._cap_status, self._cap_error = "failed", message
        self._view = None
        self._emit_if_shown()

    def _emit_if_shown(self) -> None:
        # In exact mode the status changes no paint (pending marks and "?" are of the
        # other modes; tooltips are asked afresh): a grid repaint costs tens of ms.
        if self._mode != "exact":
            self._emit_all()

    def capturing_only_ids(self) -> set[tuple[int, int]]:
        """(source id, target id) of the cells only a capturing pivot makes feasible now."""
        # Vectorised: an 80-tooth gear has 58,322 cells, and this runs on every mu change.
        def feasible(mu):
            ok = np.isfinite(mu)
            return ok if self._mu is None else ok & (mu <= self._mu)

        only = (self._cap_known & self._known & feasible(self._cap_mu)
                & ~feasible(self._min_mu))
        np.fill_diagonal(only, False)
        return {(self._poses[r].id, self._poses[c].id) for r, c in np.argwhere(only)}

    def _feasible(self, mu: float) -> bool:
        return math.isfinite(mu) and (self._mu is None or mu <= self._mu)

    def _capturing_only(self, r: int, c: int) -> bool:
        return (r != c and bool(self._cap_known[r, c]) and bool(self._known[r, c])
                and self._feasible(float(self._cap_mu[r, c]))
                and not self._feasible(float(self._min_mu[r, c])))

    def _mark(self, r: int, c: int) -> str:
        if r == c:
            return ""
        if self._capturing_only(r, c):
            return "capturing"
        if (self._mode == "best" and self._cap_status == "pending"
                and not self._cap_known[r, c]):
            return "pending"
        return ""

    def _arrays(self):
        """(known, mu, capturing) per pose cell for the mode: what the cells show."""
        if self._view is None:
            ek, em = self._known, self._min_mu
            ck, cm = self._cap_known, self._cap_mu
            if self._mode == "exact":
                self._view = (ek, em, np.zeros_like(ek))
            elif self._mode == "capturing":
                self._view = (ck, cm, ck)
            else:
                use = ck & (~ek | (cm < em))
                self._view = (ek | ck, np.where(use, cm, em), use)
        return self._view

    def _shown_mu(self, r: int, c: int) -> float:
        return float(self._arrays()[1][r, c])

    def _shows_capturing(self, r: int, c: int) -> bool:
        return bool(self._arrays()[2][r, c])

    def set_thumbnail(self, pose_id: int, icon: QIcon) -> None:
        self._thumbs[pose_id] = icon
        r = self._row_of_id.get(pose_id)
        if r is not None:
            r = self._section_of[r]
            self.headerDataChanged.emit(Qt.Horizontal, r, r)
            self.headerDataChanged.emit(Qt.Vertical, r, r)

    def set_pictures_mode(self, on: bool) -> None:
        self._pictures_mode = bool(on)
        self._emit_all()

    def set_cell_picture(self, source_id: int, target_id: int, icon: QIcon) -> None:
        r, c = self._row_of_id.get(source_id), self._row_of_id.get(target_id)
        if r is None or c is None:
            return
        self._pictures[(r, c)] = icon
        if self._pictures_mode:
            index = self.index(self._section_of[r], self._section_of[c])
            self.dataChanged.emit(index, index, [PictureRole])

    def mark_changed(self, cells) -> None:
        """Outline the cells the last change changed, until the next change.

        ``cells``: ``{(row, col): (before, after)}`` (minimum friction; before is
        None for a new pose, inf is no grasp), or just the ``(row, col)`` pairs.
        A collapsed group's row marks every pose cell it stands for; prefer
        :meth:`mark_changed_ids`, which says which.
        """
        if not isinstance(cells, dict):
            cells = {rc: None for rc in cells}
        out = {}
        for (r, c), change in cells.items():
            for i in self._sections[r]:
                for j in self._sections[c]:
                    if i != j:
                        out[(i, j)] = change
        self._changed = out
        self._emit_all()

    def mark_changed_ids(self, cells) -> None:
        """:meth:`mark_changed` by pose ids: ``{(source id, target id): change}``."""
        index = self._row_of_id
        self._changed = {(index[s], index[t]): change for (s, t), change in cells.items()
                         if s in index and t in index}
        self._emit_all()

    def clear_changed(self) -> None:
        if self._changed:
            self._changed = {}
            self._emit_all()

    def _emit_all(self) -> None:
        m = len(self._sections)
        if m:
            self.dataChanged.emit(self.index(0, 0), self.index(m - 1, m - 1))

    # -- helpers ------------------------------------------------------------
    def _state(self, r: int, c: int) -> str:
        if r == c:
            return "diagonal"
        known, shown, _cap = self._arrays()
        if not known[r, c]:
            if self._mode == "capturing" and self._cap_status in ("none", "failed"):
                return "unavailable"
            return "pending"
        mu = shown[r, c]
        if not math.isfinite(mu):
            return "none"
        if self._mu is not None and mu > self._mu:
            return "infeasible"
        return "ok"

    def _text(self, r, c, state) -> str:
        if state == "diagonal":
            return ""
        if state == "pending":
            return "…"
        if state == "unavailable":
            return "?"
        if state == "none":
            return "–"
        if self.by_value() and not self._shows_capturing(r, c):
            value = self._values[r, c]
            return "×" if math.isnan(value) else f"{value:.3g}"
        return f"{self._shown_mu(r, c):.2f}"

    def _background(self, r, c, state) -> QColor:
        if state == "diagonal":
            return DIAGONAL_COLOR
        if state in ("pending", "unavailable"):
            return PENDING_COLOR
        if state == "none":
            return qcolor(NO_GRASP_COLOR)
        if self._shows_capturing(r, c):
            return qcolor(friction_color(self._shown_mu(r, c)))
        if self.by_value():
            value = self._values[r, c]
            if math.isnan(value):  # accessible, but no grasp meets the criterion
                return qcolor(NO_GRASP_COLOR)
            return qcolor(value_color(float(value), *self._range))
        return qcolor(friction_color(float(self._min_mu[r, c])))

    def _tooltip(self, r, c, state) -> str:
        a, b = self._labels[r], self._labels[c]
        if state == "diagonal":
            return ""
        if state == "pending":
            what = "capturing pivots: planning…" if self._mode == "capturing" else "planning…"
            return f"{a} → {b}: {what}"
        if state == "unavailable":
            return (f"{a} → {b}: capturing pivots unavailable"
                    + (f": {self._cap_error}" if self._cap_error else ""))
        return self._kind_tooltip(r, c, state, self._exact_tooltip(r, c, state))

    def _kind_tooltip(self, r, c, state, exact: str) -> str:
        """The exact tooltip, with which kind of pivot the cell shows and what the other needs."""
        a, b = self._labels[r], self._labels[c]
        lines = []
        cap = self._cap_cells.get((r, c))
        if self._mode == "capturing" or self._shows_capturing(r, c):
            mu = self._cap_mu[r, c]
            head = (f"{a} → {b}: capturing pivot (swings into the capture region of {b}), "
                    + ("no grasp" if not math.isfinite(mu) else f"needs μ ≥ {mu:.3f}"))
            if cap is not None and cap.grasp is not None and math.isfinite(mu):
                head += f", jaw opening {_opening(cap.grasp):.3g} {self.units}"
            em = self._min_mu[r, c] if self._known[r, c] else None
            lines = [head, "exact pivot: " + ("planning…" if em is None else
                                              "no grasp" if not math.isfinite(em)
                                              else f"needs μ ≥ {em:.3f}")]
            if state == "infeasible":
                lines.append(f"NOT possible at the current μ = {self._mu:.2f}")
            text = "\n".join(lines)
        else:
            text = exact
            if self._cap_known[r, c]:
                mu = self._cap_mu[r, c]
                text += "\ncapturing pivot: " + ("no grasp" if not math.isfinite(mu)
                                                 else f"needs μ ≥ {mu:.3f}")
            elif self._cap_status == "pending" and self._mode == "best":
                text += "\ncapturing pivot: planning…"
        if self._capturing_only(r, c):
            at = "any μ" if self._mu is None else f"μ = {self._mu:.2f}"
            text += f"\nONLY a capturing pivot makes this feasible at {at}"
        return text

    def _exact_tooltip(self, r, c, state) -> str:
        a, b = self._labels[r], self._labels[c]
        if state == "none" and not (self._known[r, c] and math.isfinite(self._min_mu[r, c])):
            return f"{a} → {b}: {self._why_none(r, c)}" + self._change_text(r, c)
        cell = self._cells.get((r, c))
        if cell is None:
            return f"{a} → {b}: exact pivot: planning…"
        if cell.min_mu is None or not math.isfinite(self._min_mu[r, c]):
            return f"{a} → {b}: {self._why_none(r, c)}" + self._change_text(r, c)
        state = "infeasible" if not self._feasible(float(self._min_mu[r, c])) else "ok"
        text = f"{a} → {b}: needs μ ≥ {self._min_mu[r, c]:.3f}, {len(cell.intervals)} interval(s)"
        if cell.grasp is not None:
            text += f", jaw opening {cell.grasp.opening:.3g} {self.units}"
        if self.by_value():
            info = self._criterion
            value = self._values[r, c]
            unit = f" {self.units}" if info.unit == "length" else ""
            text += (f"\n{info.name}: no grasp meets it" if math.isnan(value)
                     else f"\n{info.name}: {info.value_label} {value:.4g}{unit}")
        if state == "infeasible":
            text += f"\nNOT possible at the current μ = {self._mu:.2f}"
        return text + self._change_text(r, c)

    def _why_none(self, r, c) -> str:
        """Why a grey cell has no grasp: the geometry, or the gripper limits (which)."""
        cell = self._cells.get((r, c))
        if cell is None:
            return "no exact pivot grasp"
        if cell.parallel:
            return "no exact pivot grasp (opposite faces: no pivot axis)"
        if cell.excluded_by:
            which = limit_names(cell.excluded_by)
            return (f"no grasp within the gripper limits: excluded by {which} "
                    f"(the part has grasps without the limits)")
        return "no exact pivot grasp"

    def _change_text(self, r, c) -> str:
        """What the last change did to the cell, for its tooltip."""
        if (r, c) not in self._changed:
            return ""
        change = self._changed[(r, c)]
        if change is None:
            return "\nchanged by the last change"
        before, after = change

        def say(mu):
            return "no grasp" if not math.isfinite(mu) else f"μ ≥ {mu:.3f}"

        if before is None:
            return "\nnew with the last change (a new pose)"
        return f"\nchanged by the last change: {say(before)} → {say(after)}"


def _opening(grasp) -> float:
    """Jaw opening of a capturing grasp: the distance between its contacts."""
    return float(np.linalg.norm(np.asarray(grasp.p1, float) - np.asarray(grasp.p2, float)))
