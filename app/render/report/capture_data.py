"""What the report's "Capture regions and feeding" section shows, without the PDF.

The numbers come from the planner: :mod:`planner.capture` (regions, basins),
the optional capturing matrix (:func:`planner.capturing.capturing_cells`) and
the feeding plans (:mod:`planner.feeding`). ``Pose.probability`` is the basin
estimate, ``Pose.probability_solid_angle`` the solid-angle one.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["CaptureFacts", "capture_facts", "capture_min_mu", "feedability",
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
    return ({p.id: float(p.probability) for p in poses},
            {p.id: float(p.probability_solid_angle) for p in poses})


def capture_min_mu(matrix, capturing) -> np.ndarray:
    """``(m, m)`` least friction of the capturing cells in ``matrix``'s pose order (as its
    ``min_mu``: inf where none, nan on the diagonal)."""
    return capturing.min_mu(matrix.poses)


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
    from planner.feeding import feedability as planned

    return planned(matrix, capturing, mu)
