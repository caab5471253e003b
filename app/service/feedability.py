"""The feedability figure the window shows while a part is edited (issue #10).

One function, :func:`feedability_summary`, between the window and the
planner's feeding plans: :func:`planner.feeding.feedability` (exact and
capturing pivots) where that module exists, else the exact pivots' own
:meth:`planner.TransitionMatrix.feeding`. Nothing here imports Qt.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

__all__ = ["Feedability", "feedability_summary"]


@dataclass(frozen=True)
class Feedability:
    """The best feeding target at one friction.

    ``target``: its pose id; ``expected_grasps``: the mean number of grasps a
    fed part needs (inf when none is fed); ``share_fed``: the probability that a
    dropped part can be brought to the target; ``capturing``: whether capturing
    pivots were counted (else exact pivots only).
    """

    target: int
    expected_grasps: float
    share_fed: float
    capturing: bool

    def text(self, label=None) -> str:
        """``best target: pose 3 · 1.40 grasps per part · 92 % fed``."""
        number = self.target if label is None else label
        grasps = ("–" if not math.isfinite(self.expected_grasps)
                  else f"{self.expected_grasps:.2f}")
        return (f"best target: pose {number} · {grasps} grasps per part · "
                f"{100 * self.share_fed:.0f} % fed")


def feedability_summary(matrix, capturing=None, mu: float | None = None) -> Feedability | None:
    """The best target of ``matrix`` at friction ``mu`` (None: unlimited), or None (no poses).

    ``capturing``: a :class:`planner.capturing.CapturingMatrix` of the same
    poses, or None (exact pivots only).
    """
    if matrix is None or not matrix.poses:
        return None
    from planner.feeding import feedability

    plans = feedability(matrix, capturing, mu)
    if not plans:
        return None
    best = plans[0]
    return Feedability(int(best.target), float(best.expected_grasps),
                       float(best.share_fed), capturing is not None)
