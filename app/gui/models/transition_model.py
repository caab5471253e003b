"""``TransitionModel``: the m x m transition matrix as a Qt table model.

Rows are source poses, columns target poses, both in the order of their
display numbers (which survive edits where the pose's normal does). Cells
stream in row by row while the planner works; changing the friction only
re-evaluates feasibility (``dataChanged``), it never replans.

The grasp criterion (``set_criterion``) says what the cells are coloured by:
least friction (the default) keeps the friction scale; any other criterion
colours each cell by its value (``Cell.value``) on a sequential scale over the
values known, and shows the value as the cell's number.
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from PySide6.QtCore import QAbstractTableModel, QModelIndex, Qt
from PySide6.QtGui import QBrush, QColor, QFont, QIcon

from planner.criteria import DEFAULT_INFO, LEAST_FRICTION, info_of
from app.render.scene import NO_GRASP_COLOR, VIRIDIS, friction_color, text_color

__all__ = ["TransitionModel", "CellRole", "MuRole", "InfeasibleRole", "ChangedRole",
           "StateRole", "PoseIdRole", "PictureRole", "PaintRole", "ValueRole", "CellPaint",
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
        self.dataChanged.connect(self._drop_paint)
        self.modelReset.connect(self._paint.clear)
        self.layoutChanged.connect(self._paint.clear)

    # -- Qt interface -------------------------------------------------------
    def rowCount(self, parent=QModelIndex()):
        return 0 if parent.isValid() else len(self._poses)

    def columnCount(self, parent=QModelIndex()):
        return 0 if parent.isValid() else len(self._poses)

    def flags(self, index):
        if not index.isValid():
            return Qt.NoItemFlags
        if index.row() == index.column():
            return Qt.ItemIsEnabled
        return Qt.ItemIsEnabled | Qt.ItemIsSelectable

    def data(self, index, role=Qt.DisplayRole):
        if not index.isValid():
            return None
        r, c = index.row(), index.column()
        if role == PaintRole:
            paint = self._paint.get((r, c))
            if paint is None:
                paint = self._paint[(r, c)] = self._cell_paint(index)
            return paint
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
            return None if state in ("diagonal", "pending") else float(self._min_mu[r, c])
        if role == PictureRole:
            return self._pictures.get((r, c)) if self._pictures_mode else None
        if role == CellRole:
            return self._cells.get((r, c))
        if role == InfeasibleRole:
            return state == "infeasible"
        if role == ChangedRole:
            return (r, c) in self._changed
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
        if role == Qt.ToolTipRole:
            return self._tooltip(r, c, state)
        return None

    def _cell_paint(self, index) -> CellPaint:
        # Straight from the arrays: eight data() round trips cost ~0.3 ms a cell.
        r, c = index.row(), index.column()
        state = self._state(r, c)
        background = self._background(r, c, state)
        text = self._text(r, c, state)
        infeasible = state == "infeasible"
        foreground = (QColor(200, 0, 0) if infeasible
                      else qcolor(text_color(background.getRgbF()[:3])))
        picture = self._pictures.get((r, c)) if self._pictures_mode else None
        return CellPaint(background, text, foreground, infeasible, (r, c) in self._changed,
                         picture, infeasible)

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
        if not (0 <= section < len(self._poses)):
            return None
        pose = self._poses[section]
        if role == Qt.DisplayRole:
            return str(self._labels[section])
        if role == Qt.DecorationRole:
            return self._thumbs.get(pose.id)
        if role == PoseIdRole:
            return pose.id
        if role == Qt.ToolTipRole:
            n = pose.normal
            what = "from" if orientation == Qt.Vertical else "to"
            name = f" {pose.name}" if getattr(pose, "name", "") else ""
            return (f"{what} pose {self._labels[section]}{name}: resting on normal "
                    f"({n[0]:+.2f}, {n[1]:+.2f}, {n[2]:+.2f}), COG height {pose.distance:.3g} "
                    f"{self.units}")
        return None

    # -- contents -----------------------------------------------------------
    @property
    def poses(self):
        return self._poses

    @property
    def labels(self) -> list[int]:
        return list(self._labels)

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
        return self._row_of_id[pose_id]

    def pose_at(self, row: int):
        return self._poses[row]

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
        ids = [p.id - 1 for p in self._poses]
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
        same = m == len(self._poses)
        if not same:
            self.beginResetModel()
        self._poses = tuple(order)
        self._labels = [labels.get(p.id, p.id) for p in order]
        self._row_of_id = {p.id: r for r, p in enumerate(order)}
        self._cells = {}
        self._min_mu = np.full((m, m), np.inf)
        self._values = np.full((m, m), np.nan)
        self._range = (0.0, 0.0)
        self._known = np.zeros((m, m), bool)
        self._thumbs = {}
        self._pictures = {}
        if same:
            self._emit_all()
            if m:
                self.headerDataChanged.emit(Qt.Horizontal, 0, m - 1)
                self.headerDataChanged.emit(Qt.Vertical, 0, m - 1)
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
            rows.add(r)
        m = len(self._poses)
        if self._update_range() and self.by_value():
            self._emit_all()  # the scale moved: every colour may change
            return
        for r in sorted(rows):
            self.dataChanged.emit(self.index(r, 0), self.index(r, m - 1))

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

    def set_thumbnail(self, pose_id: int, icon: QIcon) -> None:
        self._thumbs[pose_id] = icon
        r = self._row_of_id.get(pose_id)
        if r is not None:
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
            index = self.index(r, c)
            self.dataChanged.emit(index, index, [PictureRole])

    def mark_changed(self, cells) -> None:
        """Outline the cells the last change changed, until the next change.

        ``cells``: ``{(row, col): (before, after)}`` (minimum friction; before is
        None for a new pose, inf is no grasp), or just the ``(row, col)`` pairs.
        """
        if not isinstance(cells, dict):
            cells = {rc: None for rc in cells}
        self._changed = dict(cells)
        self._emit_all()

    def clear_changed(self) -> None:
        if self._changed:
            self._changed = {}
            self._emit_all()

    def _emit_all(self) -> None:
        m = len(self._poses)
        if m:
            self.dataChanged.emit(self.index(0, 0), self.index(m - 1, m - 1))

    # -- helpers ------------------------------------------------------------
    def _state(self, r: int, c: int) -> str:
        if r == c:
            return "diagonal"
        if not self._known[r, c]:
            return "pending"
        mu = self._min_mu[r, c]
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
        if state == "none":
            return "–"
        if self.by_value():
            value = self._values[r, c]
            return "×" if math.isnan(value) else f"{value:.3g}"
        return f"{self._min_mu[r, c]:.2f}"

    def _background(self, r, c, state) -> QColor:
        if state == "diagonal":
            return DIAGONAL_COLOR
        if state == "pending":
            return PENDING_COLOR
        if state == "none":
            return qcolor(NO_GRASP_COLOR)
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
            return f"{a} → {b}: planning…"
        if state == "none":
            return f"{a} → {b}: {self._why_none(r, c)}" + self._change_text(r, c)
        cell = self._cells[(r, c)]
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

    _LIMIT_NAMES = {"max_opening": "the max jaw opening", "min_height": "the min contact height",
                    "edge_margin": "the edge margin"}

    def _why_none(self, r, c) -> str:
        """Why a grey cell has no grasp: the geometry, or the gripper limits (which)."""
        cell = self._cells.get((r, c))
        if cell is None:
            return "no exact pivot grasp"
        if cell.parallel:
            return "no exact pivot grasp (opposite faces: no pivot axis)"
        if cell.excluded_by:
            names = [self._LIMIT_NAMES.get(n, n) for n in cell.excluded_by]
            which = names[0] if len(names) == 1 else ", ".join(names[:-1]) + " and " + names[-1]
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
