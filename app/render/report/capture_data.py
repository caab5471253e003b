"""What the report's "Capture regions and feeding" section shows, without the PDF.

The numbers come from the planner: :mod:`planner.capture` (regions, basins),
the optional capturing matrix (:func:`planner.capturing.capturing_cells`) and
the feeding plans (:mod:`planner.feeding`). Two adapters stand in, in this one
place, for planner pieces of issue #10 that other branches write:

- :func:`probabilities`: ``Pose.probability`` becomes the basin estimate and
  ``Pose.probability_solid_angle`` the old one; until a matrix's poses carry
  both, the basin estimate is :func:`planner.capture.basin_probabilities` and
  the solid-angle estimate the pose's ``probability``.
- :func:`feedability`: :func:`planner.feeding.feedability` when it exists,
  else a small stand-in with the same interface (fewest grasps, then least
  friction, exact and capturing pivots together; best target first).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CaptureFacts", "capture_facts", "capture_min_mu", "feedability", "number_capturing",
           "only_capturing", "probabilities"]


@dataclass(frozen=True)
class CaptureFacts:
    """Everything the section prints, in the matrix's pose order.

    ``basin`` and ``solid`` map pose id -> probability (both estimators);
    ``regions`` pose id -> :class:`planner.capture.CaptureRegion` (every stable
    pose, planned or removed); ``capturing`` the capturing matrix or None (not
    computed); ``plans`` the feeding plans at the report's friction, best
    target first (exact and capturing pivots when ``capturing`` is given).
    """

    poses: tuple
    all_poses: tuple
    basin: dict
    solid: dict
    regions: dict
    capturing: object | None
    plans: list


def capture_facts(matrix, mu, capturing=None) -> CaptureFacts:
    from planner.capture import capture_regions

    all_poses = tuple(matrix.poses) + tuple(matrix.removed_poses)
    basin, solid = probabilities(matrix)
    regions = {r.pose: r for r in capture_regions(matrix.part, all_poses)} if all_poses else {}
    plans = feedability(matrix, capturing, mu) if matrix.n_poses else []
    return CaptureFacts(tuple(matrix.poses), all_poses, basin, solid, regions, capturing, plans)


def probabilities(matrix) -> tuple[dict, dict]:
    """``(basin, solid_angle)``: {pose id: probability} of every stable pose, planned or
    removed by the tip-angle filter (they partition the drops between them)."""
    poses = tuple(matrix.poses) + tuple(matrix.removed_poses)
    if not poses:
        return {}, {}
    if all(p.probability_solid_angle is not None for p in poses):
        return ({p.id: float(p.probability) for p in poses},
                {p.id: float(p.probability_solid_angle) for p in poses})
    # The poses predate the basin estimate (issue #10, helper "basins"): compute it.
    from planner.capture import basin_probabilities

    basin = basin_probabilities(matrix.part, poses)
    return ({p.id: float(basin[p.id]) for p in poses},
            {p.id: float(p.probability or 0.0) for p in poses})


def number_capturing(capturing, labels: dict):
    """``capturing`` with ``labels`` ({planner pose id: number shown}) as its pose ids, as
    a project numbers its matrix (:func:`planner.identity.relabel_capturing`)."""
    try:
        from planner.identity import relabel_capturing
    except ImportError:  # not merged yet (issue #10, helper "feeding"): the same renumbering
        import dataclasses

        def n(i):
            return int(labels.get(i, i))
        poses = tuple(sorted((dataclasses.replace(p, id=n(p.id)) for p in capturing.poses),
                             key=lambda p: p.id))
        cells = {(n(s), n(t)): dataclasses.replace(c, source=n(s), target=n(t))
                 for (s, t), c in capturing.cells.items()}
        return dataclasses.replace(capturing, poses=poses, cells=cells)
    return relabel_capturing(capturing, labels)


def capture_min_mu(matrix, capturing) -> np.ndarray:
    """``(m, m)`` least friction of the capturing cells in ``matrix``'s pose order (as its
    ``min_mu``: inf where none, nan on the diagonal)."""
    ids = [p.id for p in matrix.poses]
    out = np.full((len(ids), len(ids)), np.inf)
    np.fill_diagonal(out, np.nan)
    for i, s in enumerate(ids):
        for j, t in enumerate(ids):
            cell = capturing.cells.get((s, t))
            if i != j and cell is not None and cell.min_mu is not None:
                out[i, j] = cell.min_mu
    return out


def only_capturing(matrix, capturing, mu) -> np.ndarray:
    """``(m, m)`` bool: cells feasible at ``mu`` with a capturing pivot but not an exact one."""
    exact = matrix.feasible(mu)
    cap = np.zeros_like(exact)
    for i, s in enumerate(matrix.poses):
        for j, t in enumerate(matrix.poses):
            if i != j:
                cell = capturing.cells.get((s.id, t.id))
                cap[i, j] = cell is not None and cell.feasible(mu)
    return cap & ~exact


def feedability(matrix, capturing, mu) -> list:
    """The feeding plan of every target pose at ``mu``, best first."""
    try:
        from planner.feeding import feedability as planned
    except ModuleNotFoundError:  # planner/feeding.py not merged yet (issue #10)
        return _feedability(matrix, capturing, mu)
    return planned(matrix, capturing, mu)


# -- stand-in for planner.feeding (same interface), until it is merged ---------
@dataclass(frozen=True)
class _FeedStep:
    source: int
    target: int
    kind: str  # "exact" | "capturing"
    mu: float


@dataclass(frozen=True)
class _FeedStart:
    pose: int
    probability: float
    steps: tuple | None

    @property
    def grasps(self):
        return None if self.steps is None else len(self.steps)


@dataclass(frozen=True)
class _FeedingPlan:
    target: int
    mu: float | None
    starts: tuple
    expected_grasps: float
    share_fed: float
    share_unfed: float
    estimator: str


def _feedability(matrix, capturing, mu) -> list:
    # As planner.feeding weighs the starts: Pose.probability (the basin estimate, once
    # the poses carry it), every pose alike where a pose has none.
    poses = tuple(matrix.poses) + tuple(matrix.removed_poses)
    basin = {p.id: (float(p.probability) if p.probability is not None else 1.0 / len(poses))
             for p in poses}
    # Until the poses carry both estimates, Pose.probability is the solid-angle one.
    estimator = ("uniform" if any(p.probability is None for p in poses) else
                 "basin" if all(p.probability_solid_angle is not None for p in poses)
                 else "solid_angle")
    ids = [p.id for p in matrix.poses]
    m = len(ids)
    # Best single grasp per ordered pair: (friction, kind); the exact one on ties.
    edge = {}
    feasible = matrix.feasible(mu)
    for i, s in enumerate(ids):
        for j, t in enumerate(ids):
            if i == j:
                continue
            best = (float(matrix.min_mu[i, j]), "exact") if feasible[i, j] else None
            cell = capturing.cells.get((s, t)) if capturing is not None else None
            if cell is not None and cell.feasible(mu) and (best is None or cell.min_mu < best[0]):
                best = (float(cell.min_mu), "capturing")
            if best is not None:
                edge[i, j] = best
    plans = []
    for g in range(m):
        # Hops to the target (BFS backwards), then the least bottleneck friction
        # over the fewest-hop successors, in order of hops (lowest index on ties).
        hops = np.full(m, -1)
        hops[g] = 0
        layer = [g]
        while layer:
            nxt = [i for i in range(m) if hops[i] < 0 and any((i, j) in edge for j in layer)]
            for i in nxt:
                hops[i] = hops[layer[0]] + 1
            layer = nxt
        bott = np.full(m, np.inf)
        bott[g] = 0.0
        succ = {}
        for i in sorted((i for i in range(m) if hops[i] > 0), key=lambda i: hops[i]):
            for j in range(m):
                if hops[j] == hops[i] - 1 and (i, j) in edge:
                    value = max(edge[i, j][0], bott[j])
                    if value < bott[i]:
                        bott[i], succ[i] = value, j
        starts, fed, grasps = [], 0.0, 0.0
        for i in range(m):
            p = basin[ids[i]]
            if hops[i] < 0:
                starts.append(_FeedStart(ids[i], p, None))
                continue
            steps, k = [], i
            while k != g:
                j = succ[k]
                steps.append(_FeedStep(ids[k], ids[j], edge[k, j][1], edge[k, j][0]))
                k = j
            starts.append(_FeedStart(ids[i], p, tuple(steps)))
            fed += p
            grasps += p * len(steps)
        plans.append(_FeedingPlan(ids[g], mu, tuple(starts),
                                  grasps / fed if fed else math.inf, fed, 1.0 - fed,
                                  estimator))
    plans.sort(key=lambda pl: (-round(pl.share_fed, 9), pl.expected_grasps, pl.target))
    return plans
