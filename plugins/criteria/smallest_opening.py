"""The least jaw opening feasible at the chosen friction."""
from __future__ import annotations

from planner.criteria import feasible_intervals, inset
from planner.plugin_api import grasp_at


class SmallestOpening:
    """The λ that needs the smallest jaw opening |p1 − p2| among intervals feasible at ``mu``.

    On one interval the contacts move on straight lines (the paper's Eq. 3), so
    the opening is linear in λ (both contacts lie on the one axis line) and its
    least value is at an end of the interval. The grasp is taken
    :data:`planner.criteria.EDGE_INSET` (5%) of the width inside that end,
    where the contacts are off the face edges. Value: the opening, a length.
    """

    id = "smallest-opening"
    name = "Smallest jaw opening"
    description = ("Among the λ intervals feasible at μ, the λ needing the smallest jaw "
                   "opening, just inside an interval's end. Value: the opening, a length.")
    value_label = "jaw opening"
    unit = "length"
    higher_is_better = False
    uses_mu = True

    def choose(self, part, cell, mu):
        best = None
        for k in feasible_intervals(cell, mu):
            iv = cell.intervals[k]
            for end in ("lo", "hi"):
                grasp = grasp_at(part, cell, k, inset(iv.lo, iv.hi, end))
                # Ties (an opening constant in lambda) keep the first: the lower end.
                if best is None or grasp.opening < best.opening - 1e-12 * best.opening:
                    best = grasp
        return best

    def value(self, part, cell, grasp):
        return grasp.opening
