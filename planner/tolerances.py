"""Numerical tolerances of the planner, in one place.

Lengths are relative to the part's scale (the diagonal of its bounding box), so
that a part in metres and the same part in millimetres plan identically.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["Tolerances", "TOL"]


@dataclass(frozen=True)
class Tolerances:
    """Tolerances used throughout the planner.

    Attributes
    ----------
    zero : float
        Below this a denominator or a cross product counts as zero (absolute,
        on unit vectors). Parallel pose normals: ``|s x f| < zero``.
    merge : float
        Vertices closer than ``merge * scale`` are the same vertex (float32
        output of manifold3d, STL soups).
    planar : float
        Points within ``planar * scale`` of a plane lie on it: coplanar faces,
        vertices on a grasp plane, breakpoints of lambda that coincide, COG
        projections on a face boundary (marginal poses).
    angle : float
        Normals within this many radians are parallel when faces are merged.
        STL's float32 vertices tilt small facets by up to ~1e-4 rad, while the
        facets of a finely tessellated hole differ by ~1e-2 rad.
    """

    zero: float = 1e-9
    merge: float = 1e-7
    planar: float = 1e-6
    angle: float = 1e-3

    def as_dict(self) -> dict:
        return {"zero": self.zero, "merge": self.merge, "planar": self.planar,
                "angle": self.angle, "relative_to": "bounding box diagonal"}


TOL = Tolerances()
