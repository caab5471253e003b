"""A capturing matrix built from exact pivots only, for tests of its consumers.

An exact pivot grasp (q = f) is a capturing grasp, so the exact cells give a
valid, if not the best, capturing matrix: its cells' ``min_mu`` is an upper
bound of the true capturing minimum, never below it. Consumers (feeding plans,
reports, the window) can be tested against it without the capturing planner's
cost; tests of the planner itself use :mod:`tests.capture_reference`.
"""
from __future__ import annotations

import numpy as np

from planner.capturing import CapturingMatrix
from planner.types import Cancelled, CaptureGrasp, CapturingCell


def from_exact(matrix, *, resolution: float = np.pi / 120, margin: float = 1e-3,
               lower: dict | None = None) -> CapturingMatrix:
    """The capturing matrix of ``matrix``'s exact grasps (q = the target's normal).

    ``lower`` ({(source id, target id): mu}) overrides cells' friction, to make
    cells that only capturing makes feasible (tests of feeding and display).
    """
    normal = {p.id: np.asarray(p.normal, float) for p in matrix.poses}
    cells = {}
    for (s, t), cell in matrix.cells.items():
        g = cell.grasp
        grasp = None
        if g is not None:
            faces = next(((iv.face_p1, iv.face_p2) for iv in cell.intervals
                          if iv.lo <= g.lam <= iv.hi and iv.mu <= g.mu), (-1, -1))
            grasp = CaptureGrasp(q=normal[t], axis=g.axis, lam=g.lam, p1=g.p1, p2=g.p2,
                                 faces=faces, mu=g.mu)
        mu = cell.min_mu
        if lower and (s, t) in lower:
            mu = lower[(s, t)]
        cells[(s, t)] = CapturingCell(s, t, mu, grasp)
    return CapturingMatrix(tuple(matrix.poses), cells, resolution, margin)


def fake_capturing_cells(lower: dict | None = None):
    """A stand-in for :func:`planner.capturing.capturing_cells` (same interface):
    :func:`from_exact` of the part's exact matrix, rows streamed to ``on_row``."""
    def capturing_cells(part, options=None, *, poses=None, resolution=np.pi / 120,
                        margin=1e-3, cancel=None, on_row=None, workers=2):
        from planner.transitions import transition_matrix

        args = () if options is None else (options,)
        matrix = from_exact(transition_matrix(part, *args), lower=lower,
                            resolution=resolution, margin=margin)
        for s in matrix.poses:
            if cancel is not None and cancel.is_set():
                raise Cancelled()
            if on_row is not None:
                on_row(s.id, [c for (a, _b), c in sorted(matrix.cells.items()) if a == s.id])
        return matrix
    return capturing_cells
