"""The transition matrix of exact pivot grasps, its graph, and shortest plans."""
from __future__ import annotations

import dataclasses
import time
import types
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .caching import CACHE
from .criteria import DEFAULT_INFO, CriterionInfo, info_of, is_default, pick
from .part import Part
from .pivot import grasp_axes, pivot_cells, prepare
from .poses import marginal_poses, stable_poses
from .types import (
    Cancelled,
    CancelToken,
    Cell,
    Grasp,
    GripperOptions,
    Interval,
    Pose,
    RowCallback,
    readonly,
)

__all__ = ["Plan", "TransitionMatrix", "assemble_matrix", "planned_poses", "transition_matrix"]

_CELLS_PER_CHUNK = 512  # big enough to amortise numpy's per-call cost
_INLINE_WORK = 200_000  # triangles x rows below which threads do not pay
_FIRST_CHUNK = 3  # cells in the first chunk: a first answer after a few cells' work
_TWINS_PER_CHUNK = 2048  # copied cells (same problem, other poses) streamed together


@dataclass(frozen=True)
class Plan:
    """Shortest sequence of pivot grasps from ``start`` to ``goal``.

    ``steps`` are the cells executed in order; ``mu`` the largest friction any
    of them needs (what the plan needs). An empty plan means start == goal.
    """

    start: int
    goal: int
    steps: tuple[Cell, ...]
    mu: float

    @property
    def poses(self) -> tuple[int, ...]:
        return (self.start,) + tuple(c.target for c in self.steps)

    def as_dict(self) -> dict:
        return {"from": self.start, "to": self.goal, "poses": list(self.poses),
                "grasps": len(self.steps), "mu_required": self.mu}


@dataclass(frozen=True, eq=False)
class TransitionMatrix:
    """All cells of a part, at every friction: feasibility is decided later.

    ``min_mu[r, c]`` is the least friction of the cell ``poses[r] -> poses[c]``:
    ``inf`` where no exact pivot grasp exists, ``nan`` on the diagonal.
    ``criterion_info`` says which grasp criterion chose the cells' grasps (and
    at which friction); ``values[r, c]`` is that criterion's value of the cell's
    grasp, ``nan`` where it recommends none (and on the diagonal). ``index_of``
    maps a pose id to its row: the ids are the stable poses' own (row = id - 1
    with every pose planned), with gaps where ``options.min_tip_angle`` removed
    poses, which ``removed_poses`` lists (their tip angles are under the limit).
    """

    part: Part
    poses: tuple[Pose, ...]
    marginal: tuple[Pose, ...]
    options: GripperOptions
    cells: types.MappingProxyType  # (source id, target id) -> Cell, read-only
    min_mu: np.ndarray
    seconds: float = 0.0
    criterion_info: CriterionInfo = DEFAULT_INFO
    values: np.ndarray | None = None
    removed_poses: tuple[Pose, ...] = ()

    @property
    def index_of(self) -> dict:
        """Pose id -> its row (and column) in ``min_mu`` and ``values``."""
        cache = self.__dict__.get("_index_of")
        if cache is None:
            cache = self.__dict__["_index_of"] = {p.id: k for k, p in enumerate(self.poses)}
        return cache

    @property
    def removed_probability(self) -> float:
        """Share of dropped parts that land on a removed pose (0 when none is removed)."""
        return float(sum(p.probability or 0.0 for p in self.removed_poses))

    @property
    def criterion(self) -> str:
        """Id of the grasp criterion that chose the grasps (``"least-friction"`` by default)."""
        return self.criterion_info.id

    @property
    def n_poses(self) -> int:
        return len(self.poses)

    def cell(self, source: int, target: int) -> Cell:
        return self.cells[(source, target)]

    def feasible(self, mu: float | None) -> np.ndarray:
        """(m, m) bool: single pivot grasps possible at friction ``mu`` (None: infinite)."""
        with np.errstate(invalid="ignore"):
            if mu is None:
                return np.isfinite(self.min_mu)
            return self.min_mu <= mu

    def components(self, mu: float | None) -> np.ndarray:
        """(m,) int: strongly connected component of each pose, at friction ``mu``."""
        if not self.n_poses:
            return np.zeros(0, int)
        from scipy.sparse import csr_matrix  # here: ``import planner`` skips scipy
        from scipy.sparse.csgraph import connected_components

        _, labels = connected_components(csr_matrix(self.feasible(mu)), directed=True,
                                         connection="strong")
        return labels

    def plans(self, mu: float | None) -> dict:
        """Shortest plans between every ordered pair of poses, at friction ``mu``.

        Fewest grasps first; among those, the least friction needed along the
        way (the largest single-cell requirement); remaining ties go to the lower
        pose ids. Pairs with no plan are absent.

        Computed once per ``mu`` (the matrix is immutable; a report asks for
        them three or four times); each call returns a dict of its own.
        """
        cache = self.__dict__.setdefault("_plans_cache", {})  # frozen: no setattr
        if mu not in cache:
            cache[mu] = self._plans(mu)
        return dict(cache[mu])

    def _plans(self, mu: float | None) -> dict:
        # The search of the feeding plans (one implementation: planner.feeding).
        from .feeding import _paths

        ids = [p.id for p in self.poses]
        paths = _paths(self, None, mu)
        cells, out = self.cells, {}
        for i, start in enumerate(ids):
            order, parent = paths.tree(i)  # nearest first: a plan extends its parent's
            need = paths.mu[i].tolist()
            chain = {i: ()}
            for v in order[1:]:
                u = parent[v]
                chain[v] = chain[u] + (cells[(ids[u], ids[v])],)
            for v in sorted(chain):  # goals in pose order, as the plans always came
                out[(start, ids[v])] = Plan(start, ids[v], chain[v], need[v])
        return out

    def plan(self, start: int, goal: int, mu: float | None) -> Plan | None:
        return self.plans(mu).get((start, goal))

    def feeding(self, mu: float | None) -> list[dict]:
        """For each target pose: how well a feeder can deliver parts in it.

        Parts arrive in each pose with its (quasi-static) probability; a part
        in pose p needs the shortest plan p -> target. Parts that land on a pose
        the tip-angle filter removed (``removed_poses``) count as not fed: the
        planned poses keep their own probabilities, not renormalised, so
        ``reachable`` is a lower bound (such a part does not stay where it
        landed, but where it rolls on to is a question of dynamics the
        quasi-static model cannot answer). Returns one dict per
        target pose, best first: ``target``, ``reachable`` (probability that an
        arriving part can be brought to the target), ``expected_grasps``
        (mean plan length over the reachable ones), ``worst_mu`` (the friction
        the plans need): :meth:`planner.feeding.FeedingPlan.summary` of
        :func:`planner.feeding.feedability` with exact pivots only, weighted by
        ``Pose.probability``. Computed once per ``mu``; each call returns lists and
        dicts of its own.
        """
        cache = self.__dict__.setdefault("_feeding_cache", {})
        if mu not in cache:
            cache[mu] = self._feeding(mu)
        return [dict(d) for d in cache[mu]]

    def _feeding(self, mu: float | None) -> list[dict]:
        from .feeding import feeding_summaries

        return feeding_summaries(self, mu)


def transition_matrix(part: Part, options: GripperOptions = GripperOptions(), *,
                      criterion=None, mu: float | None = None,
                      cancel: CancelToken | None = None, on_row: RowCallback | None = None,
                      on_cells=None, workers: int = 2) -> TransitionMatrix:
    """Every cell of ``part``'s m x m matrix.

    Cells are computed in chunks on ``workers`` threads (numpy releases the GIL
    in its kernels). The first chunk is the first few cells of the first row
    that need work, so a first answer comes after a small fraction of the
    total. ``on_cells(cells)`` is called with each chunk as it completes (cells
    known without work first: cached ones, and parallel ones, which have no
    grasp); ``on_row(i, cells)`` in row order as rows complete. Callbacks run
    on the calling thread. ``cancel.is_set()`` is checked between chunks and
    raises :class:`Cancelled`. Cells already known (same part content, COG,
    poses and options) come from the cache.

    ``criterion`` (a :class:`planner.plugin_api.GraspCriterion`; None: least
    friction, the paper's choice) picks each cell's grasp, at friction ``mu``
    (None: infinite) when it uses friction; cells reach ``on_cells`` with that
    grasp and its value. The default costs nothing extra: the solver picks
    least friction while it builds the cells. Any other criterion re-picks
    from the cells' intervals; both the plain cell and the re-picked one are
    cached (the criterion's id, and ``mu`` when it uses it, in the key), so
    switching criteria does not recompute geometry.
    """
    start_time = time.perf_counter()
    fast = is_default(criterion)
    info = info_of(criterion, mu)
    choice = None if fast else (info.id, info.mu)  # in the picked cells' keys

    def picked(cell):
        return cell if fast else pick(part, cell, criterion, info.mu)

    prepare(part, workers)
    poses, removed = planned_poses(part, options)
    limits = options.limits  # what a cell depends on: the filter only picks the poses
    m = len(poses)
    row_of = {p.id: k for k, p in enumerate(poses)}
    cells: dict = {}
    free = []  # known without work
    todo = []  # (i, j) pose indices, in row order
    repick = []  # plain cells known, their criterion's grasp not yet
    normals = np.array([p.normal for p in poses], float).reshape(-1, 3)
    axes, parallel = grasp_axes(part, np.repeat(normals, m, axis=0), np.tile(normals, (m, 1)))
    axes, parallel = axes.reshape(m, m, 3), parallel.reshape(m, m)
    for i, src in enumerate(poses):
        for j, dst in enumerate(poses):
            if i == j:
                continue
            cell = CACHE.get(_cell_key(part, src, dst, limits, choice))
            if cell is None and not fast:
                plain = CACHE.get(_cell_key(part, src, dst, limits))
                if plain is not None:
                    repick.append(plain)
                    continue
            if cell is None and parallel[i, j]:
                cell = Cell(src.id, dst.id, parallel=True)
                CACHE.put(_cell_key(part, src, dst, limits), cell)
                if not fast:
                    CACHE.put(_cell_key(part, src, dst, limits, choice), cell)
            if cell is None:
                todo.append((i, j))
            else:
                cells[(cell.source, cell.target)] = cell
                free.append(cell)
    todo, followers = _shared_problems(todo, axes, limits)
    chunks = _chunks(todo, m, workers, {pair: len(group) for pair, group in followers.items()})

    def run(pairs):
        if cancel is not None and cancel.is_set():
            raise Cancelled()
        plain = pivot_cells(part, [(poses[i], poses[j]) for i, j in pairs], limits)
        return [(c, picked(c)) for c in plain]

    def store_solved(result):
        """The solved cells, then (a chunk of their own, after the first answer) the
        cells that are the same problems from other poses."""
        store(result)
        twins = []
        for plain, _ in result:
            for i, j, mirrored in followers.get((row_of[plain.source], row_of[plain.target]),
                                                ()):
                twin = _twin(plain, poses[i], poses[j], axes[i, j], mirrored)
                twins.append((twin, picked(twin)))
        # In pieces: one solved row of a gear's tip poses is the whole matrix's problems,
        # and a window takes tens of thousands of cells better a few thousand at a time.
        for k in range(0, len(twins), _TWINS_PER_CHUNK):
            store(twins[k:k + _TWINS_PER_CHUNK])

    emitted = 0

    def emit_rows():
        nonlocal emitted
        while emitted < m and all((poses[emitted].id, d.id) in cells
                                  for d in poses if d is not poses[emitted]):
            if on_row is not None:
                on_row(emitted, [cells[(poses[emitted].id, d.id)] for d in poses
                                 if d is not poses[emitted]])
            emitted += 1

    def store(result):
        for plain, c in result:
            cells[(c.source, c.target)] = c
            src, dst = poses[row_of[c.source]], poses[row_of[c.target]]
            CACHE.put(_cell_key(part, src, dst, limits), plain)
            if not fast:
                CACHE.put(_cell_key(part, src, dst, limits, choice), c)
        if on_cells is not None and result:
            on_cells([c for _, c in result])
        emit_rows()
        if cancel is not None and cancel.is_set():
            raise Cancelled()

    if on_cells is not None and free:
        on_cells(list(free))
    emit_rows()
    if cancel is not None and cancel.is_set():
        raise Cancelled()
    # Re-picking is Python per cell (the GIL): on this thread, in chunks that
    # stream and can be cancelled.
    for k in range(0, len(repick), _CELLS_PER_CHUNK):
        store([(c, picked(c)) for c in repick[k:k + _CELLS_PER_CHUNK]])
    if chunks and part.n_triangles * len(todo) < _INLINE_WORK * max(m - 1, 1):
        # Small jobs: a thread pool would cost more than it saves.
        for pairs in chunks:
            store_solved(run(pairs))
    elif chunks:
        # The small first chunk alone: beside another chunk it would share the
        # GIL and arrive later.
        store_solved(run(chunks[0]))
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            futures = [pool.submit(run, pairs) for pairs in chunks[1:]]
            try:
                for fut in futures:
                    store_solved(fut.result())
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
    if limits.active:
        # The same cells again, now saying why they are empty (an empty cell is the
        # same under every criterion: plain and picked are one).
        store([(c, c) for c in _explain_exclusions(part, poses, limits, cells)])
    return assemble_matrix(part, poses, options, cells, time.perf_counter() - start_time,
                           criterion=info, removed=removed)


def planned_poses(part: Part, options: GripperOptions | None = None):
    """``(planned, removed)``: the stable poses, split by ``options.min_tip_angle``.

    Removed poses are those whose tip angle (degrees) is under the limit; every
    pose keeps its id (the numbers a designer has seen), so the planned ids may
    have gaps. With the filter off, ``planned`` is :func:`stable_poses` and
    ``removed`` is empty.
    """
    poses = stable_poses(part)
    if options is None or options.min_tip_angle is None:
        return poses, ()
    return (tuple(p for p in poses if not options.removes(p)),
            tuple(p for p in poses if options.removes(p)))


_AXIS_QUANTUM = 1e-12
"""Grasp axes closer than this (unit vectors, per component) are the same axis when
cells are shared: a thousandth of ``tol.zero``, the planner's own noise on unit vectors
(s x f of different poses lands the same axis a few 1e-17 apart)."""


def _shared_problems(todo, axes, limits: GripperOptions):
    """Cells that are one geometric problem: solved once, copied to the others.

    A cell s -> f depends on s only through its axis a = s x f / |s x f| and,
    under a minimum contact height, through s itself: the grasp plane, its
    cross-section, the envelopes, the friction and the other limits are fixed
    by (a, f). With the axis reversed (-a, f) the problem is the mirror image:
    the same plane and intervals, the fingers (p1 from +inf, p2 from -inf along
    the axis) swapped. Parts with many poses have many such cells: every pose of
    a disc standing on its rim, or of a gear on a tooth tip, has the disc's axis
    (either way) as its axis to every other rim pose (a gear's 58,000 cells are
    some 700 problems).

    Returns
    -------
    leaders : list of (i, j)
        The pairs to solve, in the order of ``todo``.
    followers : dict
        ``(i, j)`` of a leader -> ``[(i', j', mirrored), ...]``, the pairs that are
        the same problem (``mirrored``: with the axis reversed).
    """
    if not todo or limits.min_height is not None:
        return todo, {}
    pairs = np.asarray(todo, np.int64).reshape(-1, 2)
    quantized = np.round(axes[pairs[:, 0], pairs[:, 1]] / _AXIS_QUANTUM).astype(np.int64)
    # One sign per axis line: the first non-zero component positive.
    lead = quantized[np.arange(len(quantized)), (quantized != 0).argmax(axis=1)]
    sign = np.where(lead < 0, -1, 1)
    keys = np.column_stack([pairs[:, 1], quantized * sign[:, None]])
    _, first, inverse = np.unique(keys, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    is_leader = np.zeros(len(todo), bool)
    is_leader[first] = True
    leaders = [todo[k] for k in np.flatnonzero(is_leader)]
    followers: dict = {}
    for k in np.flatnonzero(~is_leader):
        head = first[inverse[k]]
        followers.setdefault(todo[head], []).append((*todo[k], bool(sign[k] != sign[head])))
    return leaders, followers


def _twin(cell: Cell, src: Pose, dst: Pose, axis, mirrored: bool) -> Cell:
    """``cell``'s solution for the pair ``src -> dst`` of the same problem, with its own axis.

    ``mirrored``: the pair's axis is ``cell``'s reversed, so the fingers swap roles.
    """
    # Most copies have the very same axis (a gear's tip poses: exactly the gear's axis):
    # then they share the solved cell's read-only arrays, and its grasp when not mirrored.
    same = cell.axis is not None and np.array_equal(axis, cell.axis)
    axis = cell.axis if same else readonly(axis)
    grasp, intervals = cell.grasp, cell.intervals
    if same and not mirrored:
        return Cell(src.id, dst.id, parallel=False, intervals=intervals, grasp=grasp,
                    axis=axis, value=cell.value)
    if mirrored:
        intervals = tuple(Interval(iv.lo, iv.hi, iv.mu, iv.face_p2, iv.face_p1)
                          for iv in intervals)
        if grasp is not None:
            grasp = Grasp(axis=axis, lam=grasp.lam, p1=grasp.p2, p2=grasp.p1, mu=grasp.mu)
    elif grasp is not None:
        grasp = Grasp(axis=axis, lam=grasp.lam, p1=grasp.p1, p2=grasp.p2, mu=grasp.mu)
    return Cell(src.id, dst.id, parallel=False, intervals=intervals, grasp=grasp,
                axis=axis, value=cell.value)


_LIMITS = ("max_opening", "min_height", "edge_margin")


def _explain_exclusions(part: Part, poses, options: GripperOptions, cells: dict) -> list:
    """Cells without a grasp that have one without the gripper limits, saying which limit.

    Only empty, non-parallel cells are solved again: without limits, then with
    each active limit alone (a designer asks "which limit do I relax?").
    """
    empty = [c for c in cells.values() if not c.intervals and not c.parallel
             and not c.excluded_by]
    if not empty:
        return []
    by_id = {p.id: p for p in poses}
    pairs = [(by_id[c.source], by_id[c.target]) for c in empty]
    free = pivot_cells(part, pairs, GripperOptions())
    blocked = [(c, pair) for c, pair, f in zip(empty, pairs, free) if f.intervals]
    if not blocked:
        return []
    active = [name for name in _LIMITS if getattr(options, name) is not None
              and getattr(options, name) != 0]
    alone = {name: pivot_cells(part, [pair for _, pair in blocked],
                               GripperOptions(**{name: getattr(options, name)}))
             for name in active}
    out = []
    for k, (cell, _) in enumerate(blocked):
        names = tuple(n for n in active if not alone[n][k].intervals) or tuple(active)
        out.append(dataclasses.replace(cell, excluded_by=names))
    return out


def assemble_matrix(part: Part, poses, options: GripperOptions, cells: dict,
                    seconds: float = 0.0, marginal=None, *, criterion=None,
                    mu: float | None = None, removed=None) -> TransitionMatrix:
    """The matrix of ``cells`` (keyed by ``(source id, target id)``), all m(m-1) of them.

    For results computed elsewhere (another process): the same object
    :func:`transition_matrix` returns. ``marginal`` defaults to
    :func:`marginal_poses` of the part, ``removed`` to the poses
    ``options.min_tip_angle`` removes (:func:`planned_poses`). ``criterion`` is
    the criterion object (or its :class:`planner.criteria.CriterionInfo`) that
    chose the cells' grasps, ``mu`` the friction it chose at; None: least friction.
    """
    poses = tuple(poses)
    m = len(poses)
    if len(cells) != m * (m - 1):
        raise ValueError(f"{len(cells)} cells for {m} poses; expected {m * (m - 1)}")
    row_of = {p.id: k for k, p in enumerate(poses)}
    min_mu = np.full((m, m), np.inf)
    np.fill_diagonal(min_mu, np.nan)
    values = np.full((m, m), np.nan)
    for (i, j), c in cells.items():
        if c.min_mu is not None:
            min_mu[row_of[i], row_of[j]] = c.min_mu
        if c.value is not None:
            values[row_of[i], row_of[j]] = c.value
    marginal = marginal_poses(part) if marginal is None else tuple(marginal)
    if removed is None:  # the GUI passes what the worker sent: no hull on its thread
        removed = () if options.min_tip_angle is None else planned_poses(part, options)[1]
    removed = tuple(removed)
    return TransitionMatrix(part, poses, marginal, options,
                            types.MappingProxyType(dict(cells)), readonly(min_mu), seconds,
                            info_of(criterion, mu), readonly(values), removed)


def _chunks(todo, m, workers, shares=None):
    """Pairs split into chunks: a small first one, then about equal ones.

    The first chunk is a few cells of the first row, so the designer sees a
    first answer early; then the rest of that row, then chunks sized to keep
    every worker busy and the temporaries bounded. ``shares`` (pair -> how
    many other cells its solution is copied to, :func:`_shared_problems`):
    after the first chunk, the pairs that fill the most cells go first (a
    gear's tip-to-tip problems fill 98% of its grid in a tenth of the work),
    instead of the rest of the first row.
    """
    if not todo:
        return []
    first = todo[:_FIRST_CHUNK]
    rest = todo[len(first):]
    if shares:
        rest = sorted(rest, key=lambda p: -shares.get(p, 0))  # stable: row order in ties
        head_row = []
    else:
        head_row = [p for p in rest if p[0] == first[0][0]]
        rest = rest[len(head_row):]
    rows = -(-len(rest) // max(m - 1, 1))
    n_chunks = max(min(rows, 2 * max(1, workers)), -(-len(rest) // _CELLS_PER_CHUNK))
    tail = [[tuple(p) for p in c.tolist()] for c in
            np.array_split(np.array(rest, int).reshape(-1, 2), n_chunks)] if rest else []
    return [c for c in [first, head_row, *tail] if c]


def _cell_key(part: Part, src: Pose, dst: Pose, options: GripperOptions, choice=None):
    """``choice``: None for the plain (least-friction) cell, else ``(criterion id, mu or None)``.

    ``options``: the gripper limits (:attr:`GripperOptions.limits`), not the tip-angle
    filter, which changes which cells are planned, not what any cell is."""
    return ("cell", part.key, src.id, dst.id, src.normal.tobytes(), dst.normal.tobytes(),
            src.distance, options, choice)
