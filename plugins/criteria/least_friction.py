"""The paper's criterion: the interval needing least friction, at its midpoint."""
from __future__ import annotations

from planner.plugin_api import grasp_at


class LeastFriction:
    """Least friction: the interval needing least friction (ties: the widest), at its midpoint.

    The default. The planner computes this choice itself, vectorised, while it
    builds the cells (it recognises the id); ``choose`` gives the same grasp
    from a cell's intervals for anyone who asks. It does not use ``mu``: the
    grasp shown for a cell infeasible at ``mu`` is still the one needing least
    friction, and the friction colour tells it is infeasible.
    """

    id = "least-friction"
    name = "Least friction"
    description = ("The paper's choice: the λ interval needing the least friction "
                   "(ties: the widest), grasped at its midpoint.")
    value_label = "friction μ"
    unit = ""
    higher_is_better = False
    uses_mu = False

    def choose(self, part, cell, mu):
        if not cell.intervals:
            return None
        # The solver's order: friction judged at 1e-9 (rounding noise must not
        # beat width), then the widest, then the lowest interval.
        best = min(range(len(cell.intervals)),
                   key=lambda k: (round(cell.intervals[k].mu, 9), -cell.intervals[k].width, k))
        iv = cell.intervals[best]
        return grasp_at(part, cell, best, 0.5 * (iv.lo + iv.hi))

    def value(self, part, cell, grasp):
        return grasp.mu
