"""Numbers of the grasp report, computed from a transition matrix (no PDF, no Qt).

Kept apart from :mod:`app.render.report` so the GUI (or a test) can show the same
summary without building a PDF.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Summary", "summarize", "chosen_interval", "MARGIN", "FRAGILE_TIP_DEG",
           "friction_for_all"]

MARGIN = 1.25
"""Recommended finger friction = MARGIN x the planned minimum.

NOTES.md (rigid-body simulation, 14 parts): at 1.25x the planned minimum 97%
of cells ended on the planned pose; at 0.6x all slipped.
"""

FRAGILE_TIP_DEG = 0.2
"""Poses whose tip angle is below this roll off at set-down in simulation (NOTES.md)."""


@dataclass(frozen=True)
class Summary:
    """What a manager reads: counts at the chosen friction and weak spots.

    Attributes
    ----------
    m : int
        Number of stable poses.
    pairs : int
        Ordered pose pairs, m (m - 1).
    single : int
        Pairs possible with one grasp at ``mu``.
    accessible : int
        Pairs with an exact pivot grasp at any friction (infinite mu).
    multi : int
        Pairs that need several grasps at ``mu``.
    impossible : int
        Pairs with no plan at all at ``mu``.
    out_degree, in_degree : tuple of int
        Per pose (in pose order), feasible single grasps out of / into it.
    hard_to_leave, hard_to_reach : tuple of int
        Pose ids with few ways out / in (fewer than a quarter of the others, or
        none).
    components : tuple of tuple of int
        Strongly connected components (pose ids) at ``mu``.
    fragile : tuple of int
        Pose ids with a tip angle under :data:`FRAGILE_TIP_DEG`.
    mu_all : float or None
        Least friction at which every pose can reach every other (possibly in
        several grasps); None when no friction does.
    """

    m: int
    pairs: int
    single: int
    accessible: int
    multi: int
    impossible: int
    out_degree: tuple
    in_degree: tuple
    hard_to_leave: tuple
    hard_to_reach: tuple
    components: tuple
    fragile: tuple
    mu_all: float | None


def friction_for_all(matrix) -> float | None:
    """Least friction making the pose graph one strongly connected component.

    Feasibility only grows with friction, so a bisection over the distinct
    cell minimums finds it with O(log cells) component computations.
    """
    m = matrix.n_poses
    if m <= 1:
        return 0.0 if m == 1 else None
    if len(np.unique(matrix.components(None))) != 1:
        return None
    values = np.unique(matrix.min_mu[np.isfinite(matrix.min_mu)])
    lo, hi = 0, len(values) - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if len(np.unique(matrix.components(float(values[mid])))) == 1:
            hi = mid
        else:
            lo = mid + 1
    return float(values[lo])


def summarize(matrix, mu: float | None) -> Summary:
    """The :class:`Summary` of ``matrix`` at finger friction ``mu`` (None: infinite)."""
    m = matrix.n_poses
    ids = [p.id for p in matrix.poses]
    feasible = matrix.feasible(mu).copy() if m else np.zeros((0, 0), bool)
    np.fill_diagonal(feasible, False)
    accessible = np.isfinite(matrix.min_mu).copy() if m else np.zeros((0, 0), bool)
    np.fill_diagonal(accessible, False)
    plans = matrix.plans(mu) if m else {}
    reachable = sum(1 for (s, g) in plans if s != g)
    multi = sum(1 for p in plans.values() if len(p.steps) > 1)
    out_deg = feasible.sum(axis=1).astype(int)
    in_deg = feasible.sum(axis=0).astype(int)
    few = max(1, math.ceil(0.25 * (m - 1))) if m > 1 else 0
    labels = matrix.components(mu)
    comps = tuple(sorted((tuple(ids[i] for i in np.flatnonzero(labels == k))
                          for k in np.unique(labels)), key=lambda c: (-len(c), c)))
    return Summary(
        m=m, pairs=m * (m - 1), single=int(feasible.sum()), accessible=int(accessible.sum()),
        multi=multi, impossible=m * (m - 1) - reachable,
        out_degree=tuple(int(x) for x in out_deg), in_degree=tuple(int(x) for x in in_deg),
        hard_to_leave=tuple(ids[i] for i in range(m) if out_deg[i] < few),
        hard_to_reach=tuple(ids[i] for i in range(m) if in_deg[i] < few),
        components=comps,
        fragile=tuple(p.id for p in matrix.poses
                      if math.degrees(p.tip_angle) < FRAGILE_TIP_DEG),
        mu_all=friction_for_all(matrix),
    )


def chosen_interval(cell):
    """The lambda interval the recommended grasp lies in (its friction and faces).

    Several intervals may share the least friction; the one containing
    ``grasp.lam`` is the grasp's.
    """
    g = cell.grasp
    if g is None or not cell.intervals:
        return None
    best = None
    for iv in cell.intervals:
        inside = iv.lo - 1e-12 <= g.lam <= iv.hi + 1e-12
        key = (not inside, abs(iv.mu - g.mu))
        if best is None or key < best[0]:
            best = (key, iv)
    return best[1]
