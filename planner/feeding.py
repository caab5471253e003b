"""Feeding plans: bring every dropped part to one target pose, exact and capturing pivots.

A part dropped on the table lands in stable pose p with its probability
(:attr:`planner.types.Pose.probability`, the quasi-static basin estimate, or
:attr:`~planner.types.Pose.probability_solid_angle`); a feeder then re-orients it
with the shortest plan p -> target. With capturing pivots (paper, Sec. 6) a step
may also swing the part into the target's capture region and let it settle; at
finger friction ``mu`` a step is possible when its cell's least friction is at
most ``mu`` (an exact cell's ``min_mu``, or a capturing cell's).

Shortest means, in this order: the fewest grasps; then the least friction the
plan needs (its largest single step); then the fewest capturing steps (an exact
pivot lands the part where planned, a capturing one relies on the settling
roll); remaining ties go to the lower pose numbers (the lowest-numbered previous
pose at each step, as :meth:`planner.transitions.TransitionMatrix.plans`). One
search (:func:`shortest_paths`) makes both these plans and the matrix's.

The search is a breadth-first layering with, per pose and layer, the least
bottleneck friction reachable with at most c capturing steps, for every c: one
label per pose would not do, since a prefix with less friction but more
capturing steps can lose to one with more friction once a later step needs more
than both. Exact: the labels of a layer are minima over all paths of that many
grasps, and a pose first reached at layer k has all its shortest plans there.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .types import Pose, UserError

__all__ = ["ESTIMATORS", "FeedStart", "FeedStep", "FeedingPlan", "Paths", "feedability",
           "feeding_plan", "feeding_summaries", "shortest_paths"]

ESTIMATORS = ("basin", "solid_angle")
"""Pose probability estimators: ``basin`` is :attr:`Pose.probability` (gradient-flow
basins), ``solid_angle`` is :attr:`Pose.probability_solid_angle`. Where the chosen one
is missing for a pose, every pose counts alike (the plan's estimator says ``uniform``)."""

_TIE = 9  # decimals: shares and means that agree this far are ties (summation order noise)


@dataclass(frozen=True)
class FeedStep:
    """One grasp of a feeding plan: pose ``source`` -> pose ``target`` (ids).

    ``kind`` is ``"exact"`` (the part swings to the target pose itself) or
    ``"capturing"`` (into its capture region, then settles); ``mu`` the least
    friction the cell needs for that kind.
    """

    source: int
    target: int
    kind: str
    mu: float

    def as_dict(self) -> dict:
        return {"from": self.source, "to": self.target, "kind": self.kind,
                "mu_required": float(self.mu)}


@dataclass(frozen=True)
class FeedStart:
    """How a part that lands in ``pose`` reaches the target.

    ``steps`` None: it cannot be fed at the plan's friction; ``()``: it landed
    on the target. ``probability``: the share of dropped parts that land here
    (the plan's estimator).
    """

    pose: Pose
    probability: float
    steps: tuple[FeedStep, ...] | None

    @property
    def grasps(self) -> int | None:
        return None if self.steps is None else len(self.steps)

    @property
    def fed(self) -> bool:
        return self.steps is not None

    @property
    def mu(self) -> float | None:
        """The friction its plan needs (its largest step's); None when it cannot be fed."""
        if self.steps is None:
            return None
        return max((s.mu for s in self.steps), default=0.0)

    def as_dict(self) -> dict:
        p = self.pose
        return {"pose": p.id, "normal": np.asarray(p.normal, float).tolist(),
                **({"name": p.name} if p.name else {}),
                "probability": float(self.probability), "grasps": self.grasps,
                "mu_required": self.mu,
                "steps": None if self.steps is None else [s.as_dict() for s in self.steps]}


@dataclass(frozen=True)
class FeedingPlan:
    """The shortest plans from every planned pose to ``target``, at friction ``mu``.

    Attributes
    ----------
    target : int
        Pose id.
    mu : float or None
        Finger friction (None: infinite).
    starts : tuple of FeedStart
        One per planned pose, in the matrix's pose order.
    expected_grasps : float
        Mean number of grasps per dropped part, over the parts that can be fed,
        weighted by the estimator's probabilities; ``inf`` when none can.
    share_fed, share_unfed : float
        Shares of dropped parts that can / cannot be brought to ``target``; the
        parts landing on poses the tip-angle filter removed count as not fed
        (not renormalised away, as :meth:`TransitionMatrix.feeding`).
    estimator : str
        Whose probabilities weight the starts: ``basin``, ``solid_angle`` (see
        :data:`ESTIMATORS`) or ``uniform`` (the chosen one was missing).
    capturing : bool
        Whether capturing pivots were allowed (else exact pivots only).
    """

    target: int
    mu: float | None
    starts: tuple[FeedStart, ...]
    expected_grasps: float
    share_fed: float
    share_unfed: float
    estimator: str
    capturing: bool = False

    @property
    def worst_mu(self) -> float:
        """The friction the plans need, all of them (0 when no start needs a grasp)."""
        return max((s.mu for s in self.starts if s.fed), default=0.0)

    @property
    def n_capturing(self) -> int:
        """Capturing steps over all starts' plans."""
        return sum(st.kind == "capturing" for s in self.starts if s.fed for st in s.steps)

    def start(self, pose_id: int) -> FeedStart:
        for s in self.starts:
            if s.pose.id == pose_id:
                return s
        raise KeyError(pose_id)

    def summary(self) -> dict:
        """The per-target entry of :meth:`TransitionMatrix.feeding` (and the plan report)."""
        return {"target": self.target, "reachable": self.share_fed,
                "expected_grasps": self.expected_grasps, "worst_mu": self.worst_mu}

    def as_dict(self) -> dict:
        """JSON-ready (``expected_grasps`` null when no part can be fed)."""
        eg = self.expected_grasps
        return {"target": self.target, "mu": self.mu, "capturing": self.capturing,
                "estimator": self.estimator,
                "expected_grasps": eg if math.isfinite(eg) else None,
                "share_fed": self.share_fed, "share_unfed": self.share_unfed,
                "mu_required": self.worst_mu, "capturing_steps": self.n_capturing,
                "starts": [s.as_dict() for s in self.starts]}


# --------------------------------------------------------------------------- the search

class Paths:
    """Shortest plans between all ordered pairs of pose indices (:func:`shortest_paths`).

    Attributes
    ----------
    length : (m, m) int
        Grasps of the plan i -> j; -1 where there is none (0 on the diagonal).
    mu : (m, m) float
        The friction it needs (its largest step's); inf where there is none.
    n_capturing : (m, m) int
        Its capturing steps.
    """

    def __init__(self, length, mu, n_capturing, parents, exact, capturing):
        self.length, self.mu, self.n_capturing = length, mu, n_capturing
        self.exact, self.capturing = exact, capturing  # the step costs searched
        self._parents = parents  # per root: (node, row, captured) lists of rows of lists
        self._all = None

    def all_steps(self) -> list[dict]:
        """Per root i, :meth:`steps_from` (computed once)."""
        if self._all is None:
            self._all = [self.steps_from(i) for i in range(len(self.length))]
        return self._all

    def steps(self, i: int, j: int):
        """The plan i -> j: a tuple of ``(u, v, captured)``; None where there is none."""
        if self.length[i, j] < 0:
            return None
        node, row, cap = self._parents[i]
        out, r, v = [], int(self.n_capturing[i, j]), int(j)
        while v != i:
            u = node[r][v]
            out.append((u, v, cap[r][v]))
            r, v = row[r][v], u
        return tuple(reversed(out))

    def tree(self, i: int):
        """``(order, parent)`` of the plans from ``i`` with exact steps only (``capturing``
        None): the poses reached, nearest first, and each one's previous pose (lists)."""
        if self.capturing is not None:
            raise ValueError("a search with capturing steps has no single tree per root")
        lengths = self.length[i]
        reached = np.flatnonzero(lengths >= 0)
        order = reached[np.argsort(lengths[reached], kind="stable")].tolist()
        return order, self._parents[i][0][0]

    def steps_from(self, i: int) -> dict:
        """``{j: steps}`` of every plan from ``i`` (shared prefixes built once)."""
        if self.capturing is None:  # one label per pose: a tree, nearest poses first
            order, parent = self.tree(i)
            out = {i: ()}
            for v in order[1:]:
                u = parent[v]
                out[v] = out[u] + ((u, v, False),)
            return out
        node, row, cap = self._parents[i]
        memo = {}

        def walk(r, v):
            if v == i:
                return ()
            known = memo.get((r, v))
            if known is None:
                u = node[r][v]
                known = memo[(r, v)] = walk(row[r][v], u) + ((u, v, cap[r][v]),)
            return known

        counts = self.n_capturing[i].tolist()
        return {j: walk(counts[j], j) for j in np.flatnonzero(self.length[i] >= 0).tolist()}


def shortest_paths(exact: np.ndarray, capturing: np.ndarray | None = None) -> Paths:
    """Shortest plans between all ordered pairs of a graph of pose indices.

    Parameters
    ----------
    exact, capturing : (m, m) float
        The friction each single step needs, as an exact / a capturing pivot:
        ``inf`` (or nan) where the step is not possible (at the friction
        asked); the diagonal is ignored. ``capturing`` None: exact steps only.

    Returns
    -------
    Paths
        Ordered as the module docstring says.
    """
    exact = _costs(exact)
    m = len(exact)
    cap = None if capturing is None else _costs(capturing)
    if cap is not None and cap.shape != exact.shape:
        raise ValueError(f"capturing costs {cap.shape} for {exact.shape} exact ones")
    if cap is not None and not np.isfinite(cap).any():
        cap = None  # nothing to capture: the exact search alone (one label per pose)
    length = np.full((m, m), -1)
    mu = np.full((m, m), np.inf)
    n_capturing = np.zeros((m, m), int)
    parents = []
    cols = np.arange(m)
    for root in range(m):
        # best[c, v]: least bottleneck of a plan root -> v (of v's layer) with at most
        # c capturing steps; rows grow with the layers. parent: (node, row, captured).
        rows = 1 if cap is None else m
        best = np.full((rows, m), np.inf)
        p_node = np.full((rows, m), -1)
        p_row = np.zeros((rows, m), int)
        p_cap = np.zeros((rows, m), bool)
        best[:, root] = 0.0
        layer = np.full(m, -1)
        layer[root] = 0
        frontier = np.array([root])
        k = 0
        while len(frontier):
            k += 1
            n = 1 if cap is None else min(k + 1, rows)
            # Exact steps keep the row (capped at the previous layer's: the same
            # plans), capturing steps come from the row below.
            src_rows = np.minimum(np.arange(n), k - 1)
            lab = best[src_rows][:, frontier]  # (n, f)
            via = np.maximum(lab[:, :, None], exact[frontier][None, :, :])  # (n, f, m)
            choice = np.argmin(via, axis=1)  # the lowest frontier pose among ties
            value = np.take_along_axis(via, choice[:, None, :], axis=1)[:, 0, :]
            node, row = frontier[choice], np.broadcast_to(src_rows[:, None], (n, m)).copy()
            captured = np.zeros((n, m), bool)
            if cap is not None:
                lab_c = best[:n - 1][:, frontier]  # row c - 1, for rows 1..n-1
                via_c = np.maximum(lab_c[:, :, None], cap[frontier][None, :, :])
                ch_c = np.argmin(via_c, axis=1)
                val_c = np.take_along_axis(via_c, ch_c[:, None, :], axis=1)[:, 0, :]
                better = val_c < value[1:]  # exact wins ties
                value[1:] = np.where(better, val_c, value[1:])
                node[1:] = np.where(better, frontier[ch_c], node[1:])
                row[1:] = np.where(better, np.arange(n - 1)[:, None], row[1:])
                captured[1:] = better
            new = np.isfinite(value[-1]) & (layer < 0)
            if not new.any():
                break
            best[:n, new], p_node[:n, new] = value[:, new], node[:, new]
            p_row[:n, new], p_cap[:n, new] = row[:, new], captured[:, new]
            best[n:, new] = value[-1:, new]  # "at most c" for every c above: the same
            layer[new] = k
            frontier = cols[new]
        used = min(rows, k)  # layers 0..k-1: rows beyond the deepest one are copies
        reached = layer >= 0
        length[root] = layer
        mu[root, reached] = best[-1, reached]
        # The fewest capturing steps that reach the least friction.
        n_capturing[root] = np.where(reached, np.argmax(best == mu[root][None, :], axis=0), 0)
        parents.append((p_node[:used].tolist(), p_row[:used].tolist(), p_cap[:used].tolist()))
    return Paths(length, mu, n_capturing, parents, exact, cap)


def _costs(a) -> np.ndarray:
    a = np.array(a, float, copy=True).reshape(len(a), -1)
    if a.shape[0] != a.shape[1]:
        raise ValueError(f"a cost matrix must be square, got {a.shape}")
    a[~(a >= 0)] = np.inf  # nan (the diagonal), negatives: no step
    np.fill_diagonal(a, np.inf)
    return a


def _exact_costs(matrix, mu) -> np.ndarray:
    with np.errstate(invalid="ignore"):
        return np.where(matrix.feasible(mu), matrix.min_mu, np.inf)


def _capturing_costs(matrix, capturing, mu) -> np.ndarray:
    """The capturing cells' least friction in ``matrix``'s pose order, inf where not at ``mu``."""
    by_id = {p.id: p for p in capturing.poses}
    for p in matrix.poses:
        q = by_id.get(p.id)
        if q is None or not np.allclose(q.normal, p.normal, atol=1e-9):
            raise ValueError(f"the capturing cells are of other poses than the matrix "
                             f"(pose {p.id}); relabel both alike (planner.identity)")
    ids = [p.id for p in matrix.poses]
    out = np.full((len(ids), len(ids)), np.inf)
    for i, s in enumerate(ids):
        for j, t in enumerate(ids):
            c = capturing.cells.get((s, t)) if i != j else None
            if c is not None and c.feasible(mu):
                out[i, j] = c.min_mu
    return out


# --------------------------------------------------------------------------- plans

def _weights(matrix, estimator: str):
    """``(planned, removed, name)``: the starts' and the removed poses' probabilities."""
    if estimator not in ESTIMATORS:
        raise UserError(f"unknown probability estimator {estimator!r}.",
                        f"Choose one of {', '.join(ESTIMATORS)}.")
    attr = "probability" if estimator == "basin" else "probability_solid_angle"
    poses = tuple(matrix.poses) + tuple(matrix.removed_poses)
    values = [getattr(p, attr) for p in poses]
    if any(v is None for v in values):
        values, estimator = [1.0 / len(poses)] * len(poses) if poses else [], "uniform"
    m = len(matrix.poses)
    return [float(v) for v in values[:m]], [float(v) for v in values[m:]], estimator


def _paths(matrix, capturing, mu):
    """:func:`shortest_paths` of ``matrix`` (and ``capturing``) at ``mu``; the exact
    search is cached on the matrix (its plans and its feeding share it)."""
    if capturing is None:
        cache = matrix.__dict__.setdefault("_paths_cache", {})  # frozen: no setattr
        if mu not in cache:
            cache[mu] = shortest_paths(_exact_costs(matrix, mu))
        return cache[mu]
    return shortest_paths(_exact_costs(matrix, mu), _capturing_costs(matrix, capturing, mu))


def _check_mu(mu) -> float | None:
    """``mu`` as the plans take it: a float, or None for infinite friction."""
    if mu is None:
        return None
    if isinstance(mu, bool) or not isinstance(mu, (int, float, np.floating)) or not mu >= 0:
        raise UserError(f"the friction must be a number of zero or more, or infinite, got {mu!r}.",
                        "Pass a finger pad's coefficient, e.g. 0.5, or None for infinite.")
    return None if math.isinf(mu) else float(mu)


def _figures(paths: Paths, weights, removed):
    """Per target index: ``(share_fed, share_unfed, expected_grasps, worst_mu)`` arrays."""
    w = np.asarray(weights, float).reshape(-1)
    fed = paths.length >= 0
    share = w @ fed
    grasps = w @ np.where(fed, paths.length, 0)
    with np.errstate(invalid="ignore", divide="ignore"):
        expected = np.where(share > 0, grasps / share, np.inf)
    unfed = w @ ~fed + float(sum(removed))
    worst = np.where(fed, paths.mu, 0.0).max(axis=0, initial=0.0)
    return share, unfed, expected, worst


def _order(ids, share, expected) -> list[int]:
    """Target indices best first: most fed, fewest grasps, lowest id (9-decimal ties)."""
    return sorted(range(len(ids)), key=lambda j: (
        -round(float(share[j]), _TIE),
        round(float(expected[j]), _TIE) if math.isfinite(expected[j]) else math.inf, ids[j]))


def _plan_to(matrix, mu, paths, figures, weights, estimator, j, capturing) -> FeedingPlan:
    ids = [p.id for p in matrix.poses]
    share, unfed, expected, _ = figures
    starts = []
    for i, pose in enumerate(matrix.poses):
        found = paths.all_steps()[i].get(j)
        steps = None if found is None else tuple(
            FeedStep(ids[u], ids[v], "capturing", float(paths.capturing[u, v])) if captured
            else FeedStep(ids[u], ids[v], "exact", float(paths.exact[u, v]))
            for u, v, captured in found)
        starts.append(FeedStart(pose, weights[i], steps))
    return FeedingPlan(ids[j], mu, tuple(starts), float(expected[j]), float(share[j]),
                       float(unfed[j]), estimator, capturing is not None)


def feeding_summaries(matrix, mu: float | None) -> list[dict]:
    """:meth:`FeedingPlan.summary` of every target, exact pivots only, best first, without
    building the plans (what :meth:`TransitionMatrix.feeding` returns)."""
    mu = _check_mu(mu)
    weights, removed, _ = _weights(matrix, "basin")
    paths = _paths(matrix, None, mu)
    share, _, expected, worst = _figures(paths, weights, removed)
    ids = [p.id for p in matrix.poses]
    return [{"target": ids[j], "reachable": float(share[j]),
             "expected_grasps": float(expected[j]), "worst_mu": float(worst[j])}
            for j in _order(ids, share, expected)]


def feedability(matrix, capturing=None, mu: float | None = None, *,
                estimator: str = "basin") -> list[FeedingPlan]:
    """The feeding plan to every planned pose, best first.

    Best: the most parts fed, then the fewest expected grasps, then the lowest
    pose id (shares and means equal to 9 decimals are ties).

    Parameters
    ----------
    matrix : TransitionMatrix
    capturing : CapturingMatrix or None
        Capturing cells of the same poses (ids and normals); None: exact pivots only.
    mu : float or None
        Finger friction; None: infinite.
    estimator : {"basin", "solid_angle"}
        Which pose probabilities weight the starts.
    """
    mu = _check_mu(mu)
    weights, removed, name = _weights(matrix, estimator)
    paths = _paths(matrix, capturing, mu)
    figures = _figures(paths, weights, removed)
    ids = [p.id for p in matrix.poses]
    return [_plan_to(matrix, mu, paths, figures, weights, name, j, capturing)
            for j in _order(ids, figures[0], figures[2])]


def feeding_plan(matrix, capturing=None, mu: float | None = None, *, target="auto",
                 estimator: str = "basin") -> FeedingPlan:
    """The feeding plan to ``target`` (a pose id, or ``"auto"``: the best one).

    See :func:`feedability` for the parameters. Raises :class:`UserError` for a
    target that is no planned pose (saying so when the tip-angle filter removed it).
    """
    if isinstance(target, str) and target == "auto":
        if not matrix.n_poses:
            raise UserError("the part has no stable pose to feed to.",
                            "Check the part and its centre of gravity.")
        return feedability(matrix, capturing, mu, estimator=estimator)[0]
    mu = _check_mu(mu)
    ids = [p.id for p in matrix.poses]
    if isinstance(target, bool) or not isinstance(target, (int, np.integer)) \
            or int(target) not in ids:
        removed = {p.id for p in matrix.removed_poses}
        if target in removed:
            raise UserError(f"pose {target} was left out of planning by the tip-angle filter "
                            f"(tip angle under {matrix.options.min_tip_angle:g}°).",
                            "Choose a planned pose, or lower --min-tip-angle.")
        raise UserError(f"there is no planned pose {target!r}.",
                        f"Choose one of the poses {_ranges(ids)}, or auto.")
    weights, removed, name = _weights(matrix, estimator)
    paths = _paths(matrix, capturing, mu)
    return _plan_to(matrix, mu, paths, _figures(paths, weights, removed), weights, name,
                    ids.index(int(target)), capturing)


def _ranges(ids) -> str:
    from .report import id_ranges  # the report's own spelling of pose lists

    return id_ranges(ids)

