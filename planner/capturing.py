"""Capturing pivot grasps (paper, Sec. 6): the part need only swing into C(f).

The interface below is shared by the CLI, the report, the feeding plans and the
window; its body is being written (issue #10).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .part import Part
from .types import CancelToken, CapturingCell, GripperOptions, Pose

__all__ = ["DEFAULT_MARGIN", "DEFAULT_RESOLUTION", "CapturingMatrix", "capturing_cells"]

DEFAULT_RESOLUTION = math.pi / 120  # radians: see capturing_cells
DEFAULT_MARGIN = 1e-3  # radians: the recommended grasp's q lies this far inside C(f)


@dataclass(frozen=True, eq=False)
class CapturingMatrix:
    """Capturing cells of every ordered pair of distinct ``poses`` (anti-parallel too).

    ``cells[(source_id, target_id)]``; ``resolution`` and ``margin`` (radians)
    are the planner's (the report's ``tolerances.capture_angular_resolution``
    and ``tolerances.capture_margin``).
    """

    poses: tuple[Pose, ...]
    cells: dict
    resolution: float
    margin: float

    def cell(self, source: int, target: int) -> CapturingCell:
        return self.cells[(source, target)]

    def min_mu(self) -> np.ndarray:
        """``(m, m)`` least friction per cell in pose order, as the exact matrix's
        ``min_mu``: ``inf`` where no capturing grasp exists, ``nan`` on the diagonal."""
        ids = [p.id for p in self.poses]
        out = np.full((len(ids), len(ids)), np.inf)
        np.fill_diagonal(out, np.nan)
        for i, s in enumerate(ids):
            for j, t in enumerate(ids):
                c = self.cells.get((s, t))
                if c is not None and c.min_mu is not None:
                    out[i, j] = c.min_mu
        return out


def capturing_cells(part: Part, options: GripperOptions | None = None, *,
                    poses: tuple[Pose, ...] | None = None,
                    resolution: float = DEFAULT_RESOLUTION, margin: float = DEFAULT_MARGIN,
                    cancel: CancelToken | None = None, on_row=None) -> CapturingMatrix:
    """Capturing cells between ``poses`` (default: the planned poses for ``options``).

    Capture regions are those of all stable poses of the part. ``on_row(source_id,
    cells)`` is called as each source pose's row is done (the window streams them);
    ``cancel.is_set()`` is polled between batches (raises :class:`planner.types.Cancelled`).
    """
    raise NotImplementedError("capturing pivot grasps: issue #10, in progress")
