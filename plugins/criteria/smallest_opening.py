"""The least jaw opening feasible at the chosen friction."""
from __future__ import annotations

import numpy as np

from planner.criteria import feasible_intervals, inset
from planner.pivot import contact_points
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
        ok = feasible_intervals(cell, mu)
        if not ok:
            return None
        # Both inset ends of every feasible interval, in one call per finger.
        ivs = [cell.intervals[k] for k in ok]
        lams = np.array([inset(iv.lo, iv.hi, end) for iv in ivs for end in ("lo", "hi")])
        p1 = contact_points(part, cell, lams, np.repeat([iv.face_p1 for iv in ivs], 2))
        p2 = contact_points(part, cell, lams, np.repeat([iv.face_p2 for iv in ivs], 2))
        opening = np.linalg.norm(p1 - p2, axis=1)
        # Ties (an opening constant in lambda) go to the first: the lower end.
        best = int(np.flatnonzero(opening <= opening.min() * (1 + 1e-12))[0])
        return grasp_at(part, cell, ok[best // 2], float(lams[best]))

    def value(self, part, cell, grasp):
        return grasp.opening
