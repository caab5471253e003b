"""A swing far from the COG: the highest λ feasible at the chosen friction."""
from __future__ import annotations

from planner.criteria import EDGE_INSET, feasible_intervals, inset
from planner.plugin_api import grasp_at


class LargestLambda:
    """The interval feasible at ``mu`` that reaches highest, near its top.

    A grasp axis far from the COG (large λ) swings the part more surely: in
    rigid-body simulation a very small λ left parts hanging 11–45° off. The
    grasp is not on the interval's top itself, where the contacts lie on a
    face edge, but :data:`planner.criteria.EDGE_INSET` (5%) of the interval's
    width below it. Value: λ, a length in the part's units.
    """

    id = "largest-lambda"
    name = "Largest λ"
    description = ("Among the λ intervals feasible at μ, the one reaching highest, "
                   f"grasped {EDGE_INSET:.0%} of its width below its top (a swing far "
                   "from the COG). Value: λ, a length.")
    value_label = "λ (distance of the axis from the COG)"
    unit = "length"
    higher_is_better = True
    uses_mu = True

    def choose(self, part, cell, mu):
        ok = feasible_intervals(cell, mu)
        if not ok:
            return None
        best = max(ok, key=lambda k: (cell.intervals[k].hi, cell.intervals[k].width, -k))
        iv = cell.intervals[best]
        return grasp_at(part, cell, best, inset(iv.lo, iv.hi, "hi"))

    def value(self, part, cell, grasp):
        return grasp.lam
