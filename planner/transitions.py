"""The transition matrix of exact pivot grasps, its graph, and shortest plans."""
from __future__ import annotations

import math
import time
import types
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph

from .caching import CACHE
from .part import Part
from .pivot import pivot_cells
from .poses import marginal_poses, stable_poses
from .types import Cancelled, CancelToken, Cell, GripperOptions, Pose, RowCallback, readonly

__all__ = ["TransitionMatrix", "Plan", "transition_matrix"]

_CELLS_PER_CHUNK = 512  # big enough to amortise numpy's per-call cost
_INLINE_WORK = 200_000  # triangles x rows below which threads do not pay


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

    ``min_mu[i-1, j-1]`` is the least friction of cell (i, j): ``inf`` where no
    exact pivot grasp exists, ``nan`` on the diagonal.
    """

    part: Part
    poses: tuple[Pose, ...]
    marginal: tuple[Pose, ...]
    options: GripperOptions
    cells: types.MappingProxyType  # (source id, target id) -> Cell, read-only
    min_mu: np.ndarray
    seconds: float = 0.0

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
        graph = scipy.sparse.csr_matrix(self.feasible(mu))
        _, labels = scipy.sparse.csgraph.connected_components(
            graph, directed=True, connection="strong")
        return labels

    def plans(self, mu: float | None) -> dict:
        """Shortest plans between every ordered pair of poses, at friction ``mu``.

        Fewest grasps first; among those, the least friction needed along the
        way (the largest single-cell requirement); remaining ties go to the lower
        pose ids. Pairs with no plan are absent.
        """
        m = self.n_poses
        ok = self.feasible(mu)
        cost = np.where(ok, self.min_mu, np.inf)
        out = {}
        for start in range(m):
            best = np.full(m, np.inf)  # bottleneck friction at the current depth
            parent = np.full(m, -1)
            best[start] = 0.0
            frontier = np.zeros(m, bool)
            frontier[start] = True
            reached = frontier.copy()
            while frontier.any():
                # Candidate bottleneck via each frontier node, then the best one.
                via = np.where(frontier[:, None], np.maximum(best[:, None], cost), np.inf)
                via[:, reached] = np.inf
                choice = np.argmin(via, axis=0)
                value = via[choice, np.arange(m)]
                new = np.isfinite(value)
                best[new], parent[new] = value[new], choice[new]
                reached |= new
                frontier = new
            for goal in np.flatnonzero(reached):
                steps, node = [], goal
                while node != start:
                    steps.append(self.cells[(self.poses[parent[node]].id, self.poses[node].id)])
                    node = parent[node]
                out[(self.poses[start].id, self.poses[goal].id)] = Plan(
                    self.poses[start].id, self.poses[goal].id, tuple(reversed(steps)),
                    float(best[goal]))
        return out

    def plan(self, start: int, goal: int, mu: float | None) -> Plan | None:
        return self.plans(mu).get((start, goal))

    def feeding(self, mu: float | None) -> list[dict]:
        """For each target pose: how well a feeder can deliver parts in it.

        Parts arrive in each pose with its (quasi-static) probability; a part
        in pose p needs the shortest plan p -> target. Returns one dict per
        target pose, best first: ``target``, ``reachable`` (probability that an
        arriving part can be brought to the target), ``expected_grasps``
        (mean plan length over the reachable ones), ``worst_mu`` (the friction
        the plans need).
        """
        plans = self.plans(mu)
        out = []
        for goal in self.poses:
            reach, grasps, worst = 0.0, 0.0, 0.0
            for start in self.poses:
                plan = plans.get((start.id, goal.id))
                weight = start.probability if start.probability is not None else 1 / self.n_poses
                if plan is not None:
                    reach += weight
                    grasps += weight * len(plan.steps)
                    worst = max(worst, plan.mu)
            out.append({"target": goal.id, "reachable": reach,
                        "expected_grasps": grasps / reach if reach else math.inf,
                        "worst_mu": worst})
        out.sort(key=lambda d: (-round(d["reachable"], 9), d["expected_grasps"], d["target"]))
        return out


def transition_matrix(part: Part, options: GripperOptions = GripperOptions(), *,
                      cancel: CancelToken | None = None, on_row: RowCallback | None = None,
                      workers: int = 2) -> TransitionMatrix:
    """Every cell of ``part``'s m x m matrix.

    Rows are computed in chunks on ``workers`` threads (numpy releases the GIL
    in its kernels). ``on_row(i, cells)`` is called in row order as rows
    complete; ``cancel.is_set()`` is checked between chunks and raises
    :class:`Cancelled`. Cells already known (same part content, COG, poses and
    options) come from the cache.
    """
    start_time = time.perf_counter()
    poses = stable_poses(part)
    m = len(poses)
    cells: dict = {}
    todo_rows = []
    for i, src in enumerate(poses):
        row = [CACHE.get(_cell_key(part, src, dst, options)) for dst in poses if dst is not src]
        if all(c is not None for c in row):
            for c in row:
                cells[(c.source, c.target)] = c
        else:
            todo_rows.append(i)
    # Enough chunks to keep every worker busy, none so big that its
    # temporaries grow past a few hundred MB.
    n_chunks = max(min(len(todo_rows), 2 * max(1, workers)),
                   -(-len(todo_rows) * (m - 1) // _CELLS_PER_CHUNK))
    chunks = ([list(c) for c in np.array_split(np.array(todo_rows, int), n_chunks) if len(c)]
              if todo_rows else [])
    if len(chunks) > 1 and len(chunks[0]) > 1:
        # The first row on its own: rows are reported in order, so this is
        # what puts a first answer on the designer's screen soonest.
        head = chunks[0]
        chunks = [[head[0]], head[1:]] + chunks[1:]

    def run(rows):
        if cancel is not None and cancel.is_set():
            raise Cancelled()
        pairs = [(poses[i], dst) for i in rows for dst in poses if dst is not poses[i]]
        return pivot_cells(part, pairs, options)

    emitted = 0

    def emit_ready():
        nonlocal emitted
        while emitted < m and all((poses[emitted].id, d.id) in cells
                                  for d in poses if d is not poses[emitted]):
            if on_row is not None:
                on_row(emitted, [cells[(poses[emitted].id, d.id)] for d in poses
                                 if d is not poses[emitted]])
            emitted += 1

    def store(result):
        for c in result:
            cells[(c.source, c.target)] = c
            CACHE.put(_cell_key(part, poses[c.source - 1], poses[c.target - 1], options), c)
        emit_ready()
        if cancel is not None and cancel.is_set():
            raise Cancelled()

    emit_ready()
    if chunks and part.n_triangles * len(todo_rows) < _INLINE_WORK:
        # Small jobs: a thread pool would cost more than it saves.
        for rows in chunks:
            store(run(rows))
    elif chunks:
        with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
            futures = [pool.submit(run, rows) for rows in chunks]
            try:
                for fut in futures:
                    store(fut.result())
            except BaseException:
                for fut in futures:
                    fut.cancel()
                raise
    min_mu = np.full((m, m), np.inf)
    np.fill_diagonal(min_mu, np.nan)
    for (i, j), c in cells.items():
        if c.min_mu is not None:
            min_mu[i - 1, j - 1] = c.min_mu
    return TransitionMatrix(part, poses, marginal_poses(part), options,
                            types.MappingProxyType(cells), readonly(min_mu),
                            time.perf_counter() - start_time)


def _cell_key(part: Part, src: Pose, dst: Pose, options: GripperOptions):
    return ("cell", part.key, src.id, dst.id, src.normal.tobytes(), dst.normal.tobytes(),
            src.distance, options)
