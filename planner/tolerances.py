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
        facets of a finely tessellated hole differ by ~1e-2 rad. A face merged
        with ``flat`` is at most ``angle`` times its width thick, so its plane
        is known to within ``angle`` radians.
    flat : float
        Flatness of a merged face (:func:`planner.hull.merge_faces`): adjacent
        faces whose corners all lie in a slab ``flat * scale`` thick are one
        face. CAD exporters leave a flat face's corners off its plane: by 1e-5
        of the part's size on a printer design's pinion (a slab of 2e-5), by
        float32 rounding (6e-8 of the coordinates) on parts far from the
        origin. Five times that still keeps apart what is not flat: adjacent
        rim facets of a tessellated disc (9e-4 of the part on the 64-pose
        counter), and the narrow tip lands of a gear, flat to 3e-5 but over a
        width of only 7e-3 of the part, are held apart by ``angle``.
    debris : float
        Pieces of a mesh that enclose no volume (thinner than ``planar *
        scale``) with less area than a square ``debris * scale`` on a side
        (1e-4 of the part's bounding box's diagonal squared) are CAD export debris
        (a flattened tetrahedron glued onto an edge, a two-triangle sheet):
        :func:`planner.load_part` drops them with a note, where it would
        otherwise refuse the part or count them as bodies.
    """

    zero: float = 1e-9
    merge: float = 1e-7
    planar: float = 1e-6
    angle: float = 1e-3
    flat: float = 1e-4
    debris: float = 1e-2

    def as_dict(self) -> dict:
        return {"zero": self.zero, "merge": self.merge, "planar": self.planar,
                "angle": self.angle, "flat": self.flat, "debris": self.debris,
                "relative_to": "bounding box diagonal"}


TOL = Tolerances()
