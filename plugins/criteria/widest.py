"""Room for height error: the widest λ interval feasible at the chosen friction."""
from __future__ import annotations

from planner.criteria import feasible_intervals
from planner.plugin_api import grasp_at


class WidestInterval:
    """The widest λ interval feasible at ``mu``, at its midpoint.

    A wide interval leaves room for error in the grasp height: the contacts
    stay on the same two faces for ``width / 2`` either way. The value is that
    width, a length in the part's units.
    """

    id = "widest-interval"
    name = "Widest λ interval"
    description = ("Among the λ intervals feasible at μ, the widest (room for height "
                   "error), grasped at its midpoint. Value: the width, a length.")
    value_label = "λ interval width"
    unit = "length"
    higher_is_better = True
    uses_mu = True

    def choose(self, part, cell, mu):
        ok = feasible_intervals(cell, mu)
        if not ok:
            return None
        best = max(ok, key=lambda k: (cell.intervals[k].width, -k))
        iv = cell.intervals[best]
        return grasp_at(part, cell, best, 0.5 * (iv.lo + iv.hi))

    def value(self, part, cell, grasp):
        widths = [iv.width for iv in cell.intervals if iv.lo <= grasp.lam <= iv.hi]
        return max(widths) if widths else float("nan")
