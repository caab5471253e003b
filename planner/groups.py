"""Groups of alike stable poses: the same resting, told apart only by a rotation.

A disc standing on its rim has as many stable poses as its rim has facets (62 for
``tests/data/parts/counter.unitsmm.STL``), all with the same COG height and tip
angle; a cube has six. Listed one by one they fill a grid with cells a person
cannot tell apart. :func:`pose_groups` puts such poses into one group.

Two poses ``a``, ``b`` are alike when

1. their COG heights agree within ``tol * part.scale``, and
2. a rotation ``R`` about an axis through the COG, with ``R n_a = n_b``, maps the
   part onto itself there. What "there" means is ``match``:

   ``"contact"`` (the default)
       ``R`` maps the contact face (the convex polygon of hull vertices in the
       plane the part rests on) onto the other pose's: the part stands on the
       same shape at the same place under its COG. The rest of the part may
       differ (the counter's rim is 62-fold, its underside 5-fold): the group
       then says so (``symmetric`` False), and its poses' grasps may differ.
   ``"part"``
       ``R`` maps the whole convex hull onto itself: a symmetry of everything
       the stable poses and their probabilities depend on.

The rotation fixes the COG and takes one contact face onto the other, so the
COG's projection lands at the same place in the same polygon: the stability
margins, hence the tip angles, agree too. They are not compared as numbers: a
contact face split by float noise reports a smaller margin than its twin
(``planner.poses`` measures the margin on the merged face it finds), and the
two still rest alike.

Every candidate rotation is checked on points, never on equal numbers: the
image of each vertex must lie within ``tol * part.scale`` of the other set
(first by a nearest-vertex query, :class:`scipy.spatial.cKDTree`; the vertices
a different tessellation leaves unmatched, against the other set's facet
planes). Contact polygons are checked both ways; for the whole hull one way is
enough (a rotation keeps the volume: a turned hull inside the hull is the hull). Reflections are not symmetries here: a part cannot be turned
into its mirror image.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .caching import CACHE
from .part import Part
from .types import Pose

__all__ = ["GROUP_TOL", "PoseGroup", "known_pose_groups", "pose_groups"]

GROUP_TOL = 1e-4
"""Lengths that agree within ``GROUP_TOL * part.scale`` (the bounding-box diagonal) are
equal for grouping: COG heights and points mapped by a symmetry. About 1000x the
float32 noise of an STL file, 1/100 of a millimetre on a part of 100 mm; the tip
angles of a group then agree within about ``GROUP_TOL * scale / height`` radians."""


@dataclass(frozen=True)
class PoseGroup:
    """Poses that rest alike (see the module's docstring).

    Attributes
    ----------
    ids : tuple of int
        Pose ids, in the order of the poses given; the first is the representative.
    symmetric : bool
        Every member is the representative turned by a symmetry of the whole convex
        hull (not only of the contact face).
    kind : str
        ``"single"``; ``"rim"``: three or more members whose normals all lie in one
        plane (a part standing on the rim around an axis); ``"opposite"``: two members
        with opposite normals; ``"alike"`` otherwise.
    axis : (3,) float or None
        For ``"rim"``: the axis the normals go round (unit, part frame).
    """

    ids: tuple[int, ...]
    symmetric: bool = True
    kind: str = "single"
    axis: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.ids)

    @property
    def representative(self) -> int:
        return self.ids[0]

    def label(self) -> str:
        """A short name: ``"62 × on the rim"``, ``"2 × opposite faces"``."""
        n = len(self.ids)
        if self.kind == "rim":
            return f"{n} × on the rim"
        if self.kind == "opposite":
            return f"{n} × opposite faces"
        if self.kind == "alike":
            return f"{n} × alike faces"
        return f"pose {self.ids[0]}"

    def describe(self) -> str:
        """One sentence for a tooltip: what is alike, and what may differ."""
        n = len(self.ids)
        if n == 1:
            return "a pose of its own"
        same = ("the same COG height and tip angle, and the same contact face turned by a "
                "rotation about the COG")
        rest = ("a symmetry of the whole part" if self.symmetric else
                "the rest of the part is not symmetric, so their grasps may differ")
        return f"{n} poses with {same}: {rest}"


def pose_groups(part: Part, poses: Sequence[Pose], *, match: str = "contact",
                tol: float = GROUP_TOL) -> tuple[PoseGroup, ...]:
    """Group the alike poses of ``part``.

    Parameters
    ----------
    part : Part
    poses : sequence of Pose
        Stable poses of ``part`` (``planner.stable_poses``), any subset.
    match : {"contact", "part"}
        What the rotation must map onto itself (see the module's docstring).
    tol : float
        Relative to ``part.scale``.

    Returns
    -------
    groups : tuple of PoseGroup
        Every pose in exactly one group, singletons included, ordered by their
        first member's place in ``poses``.
    """
    if match not in ("contact", "part"):
        raise ValueError(f"match must be 'contact' or 'part', got {match!r}")
    poses = tuple(poses)
    return CACHE.get_or_compute(_key(part, poses, match, tol),
                                lambda: _pose_groups(part, poses, match, tol))


def known_pose_groups(part: Part, poses: Sequence[Pose], *, match: str = "contact",
                      tol: float = GROUP_TOL) -> tuple[PoseGroup, ...] | None:
    """:func:`pose_groups` if it was computed already (cached), else None: a caller on
    a thread that must not wait (the window's) computes them elsewhere."""
    return CACHE.get(_key(part, tuple(poses), match, tol))


def _key(part, poses, match, tol):
    return ("pose_groups", part.key, match, float(tol),
            tuple((p.id, p.normal.tobytes()) for p in poses))


def _pose_groups(part, poses, match, tol) -> tuple[PoseGroup, ...]:
    if not poses:
        return ()
    hull = _HullGeometry(part)
    eps = tol * part.scale
    heights = np.array([p.distance for p in poses])
    groups: list[list[int]] = []       # indices into poses
    symmetric: list[bool] = []
    for k, pose in enumerate(poses):
        for g, members in enumerate(groups):
            r = members[0]
            if abs(heights[r] - heights[k]) > eps:
                continue
            found = hull.relate(poses[r], pose, eps, whole=match == "part")
            if found is None:
                continue
            members.append(k)
            symmetric[g] = symmetric[g] and found
            break
        else:
            groups.append([k])
            symmetric.append(True)
    out = []
    for members, sym in zip(groups, symmetric):
        normals = np.array([poses[k].normal for k in members])
        kind, axis = _kind(normals, tol)
        out.append(PoseGroup(ids=tuple(poses[k].id for k in members), symmetric=sym,
                             kind=kind, axis=axis))
    return tuple(out)


def _kind(normals, tol) -> tuple[str, np.ndarray | None]:
    n = len(normals)
    if n == 1:
        return "single", None
    if n == 2:
        return ("opposite" if normals[0] @ normals[1] < -1 + 1e-6 else "alike"), None
    # Normals in one plane through the origin: the smallest singular value is ~0.
    _, s, vt = np.linalg.svd(normals)
    if s[-1] <= max(1e-3, 10 * tol) * np.sqrt(n):
        axis = vt[-1] / np.linalg.norm(vt[-1])
        return "rim", axis
    return "alike", None


class _HullGeometry:
    """The convex hull about the COG: vertices, a KD-tree of them, facet planes."""

    def __init__(self, part: Part):
        from scipy.spatial import cKDTree

        from .poses import _hull

        vertices, faces, normals, _ = _hull(part)
        self.vertices = np.asarray(vertices, float) - part.com
        self.tree = cKDTree(self.vertices)
        offsets = np.einsum("ij,ij->i", normals, self.vertices[faces[:, 0]])
        # Coplanar hull triangles give one plane each; one is enough.
        q = np.round(np.column_stack([normals, offsets / part.scale]) * 1e7)
        _, first = np.unique(q, axis=0, return_index=True)
        self.normals = np.asarray(normals, float)[np.sort(first)]
        self.offsets = offsets[np.sort(first)]
        self._faces: dict = {}

    def face_points(self, pose: Pose, eps: float) -> np.ndarray:
        """Hull vertices in the plane the part rests on in ``pose`` (about the COG)."""
        key = (pose.id, eps)
        points = self._faces.get(key)
        if points is None:
            height = self.vertices @ pose.normal
            points = self._faces[key] = self.vertices[np.abs(height - pose.distance) <= eps]
        return points

    def _polygon(self, pose: Pose, eps: float):
        """The contact face as a 2-D convex polygon: ``(e1, e2, height, equations)``
        (``equations`` None for a face of fewer than three points in general position)."""
        from scipy.spatial import ConvexHull, QhullError

        key = ("polygon", pose.id, eps)
        polygon = self._faces.get(key)
        if polygon is None:
            points = self.face_points(pose, eps)
            e1, e2 = _plane_basis(pose.normal)
            q2 = np.column_stack([points @ e1, points @ e2])
            try:
                equations = ConvexHull(q2).equations
            except (QhullError, ValueError):  # fewer than 3 points or all in a line
                equations = None
            polygon = self._faces[key] = (e1, e2, pose.normal, float((points @ pose.normal).mean()),
                                          equations, q2)
        return polygon

    def relate(self, a: Pose, b: Pose, eps: float, *, whole: bool):
        """None when no rotation about the COG maps pose ``a`` onto ``b``; else whether
        one that maps the contact faces also maps the whole hull onto itself.

        With ``whole`` only such a whole-hull symmetry counts (True or None).
        """
        fa, fb = self.face_points(a, eps), self.face_points(b, eps)
        if not len(fa) or not len(fb):
            return None
        partial = False
        pa, pb = self._polygon(a, eps), self._polygon(b, eps)
        for R in _candidates(a.normal, b.normal, fa, fb, eps):
            if not (_within_polygon(fa @ R.T, pb, eps) and _within_polygon(fb @ R, pa, eps)):
                continue
            if self._symmetry(R, eps):
                return True
            partial = True
        return None if (whole or not partial) else False

    def _symmetry(self, R, eps) -> bool:
        """Does ``R`` map the hull onto itself (Hausdorff distance within ``eps``)?

        One way is enough: a rotation keeps the volume, so a turned hull inside the
        hull (grown by ``eps``) is the hull (within about ``eps``).
        """
        return self._inside(self.vertices @ R.T, eps)

    def _inside(self, points, eps) -> bool:
        # A symmetry maps vertices onto vertices: the KD-tree settles nearly all of
        # them; what a different tessellation leaves over must lie inside the hull
        # grown by eps (a vertex on an edge of the other's triangulation).
        distance, _ = self.tree.query(points, distance_upper_bound=eps)
        rest = points[~np.isfinite(distance)]
        for start in range(0, len(rest), 512):
            chunk = rest[start:start + 512]
            if (chunk @ self.normals.T - self.offsets).max() > eps:
                return False
        return True


def _rotation(axis, angle) -> np.ndarray:
    """Rotation matrix about the unit ``axis`` by ``angle`` (Rodrigues)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + np.sin(angle) * K + (1.0 - np.cos(angle)) * (K @ K)


def _cross(a, b) -> np.ndarray:
    # np.cross costs ~40 us on two 3-vectors (argument handling); this ~2 us.
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _align(a, b) -> np.ndarray:
    """A rotation taking unit vector ``a`` to unit vector ``b``."""
    axis = _cross(a, b)
    s, c = np.linalg.norm(axis), float(a @ b)
    if s < 1e-12:
        if c > 0:
            return np.eye(3)
        # Opposite: half a turn about any axis perpendicular to a.
        helper = np.eye(3)[np.argmin(np.abs(a))]
        axis = _cross(a, helper)
        return _rotation(axis / np.linalg.norm(axis), np.pi)
    return _rotation(axis / s, np.arctan2(s, c))


def _plane_basis(n):
    helper = np.eye(3)[np.argmin(np.abs(n))]
    e1 = _cross(n, helper)
    e1 /= np.linalg.norm(e1)
    return e1, _cross(n, e1)


def _candidates(na, nb, fa, fb, eps):
    """Rotations ``R`` with ``R na = nb`` that take the contact face point of ``a``
    farthest from the COG's foot onto a point of ``b``'s face as far from it.

    Any rotation that maps face a onto face b maps that point (a corner: the
    farthest point of a convex polygon from any point is one) to a corner of b at
    the same distance, so the list holds every rotation worth checking.
    """
    R0 = _align(na, nb)
    e1, e2 = _plane_basis(nb)
    pa = fa @ R0.T
    xa, ya = pa @ e1, pa @ e2  # the foot (along nb) projects to (0, 0)
    xb, yb = fb @ e1, fb @ e2
    ra, rb = np.hypot(xa, ya), np.hypot(xb, yb)
    k = int(np.argmax(ra))
    if ra[k] <= eps:
        yield R0
        return
    start = np.arctan2(ya[k], xa[k])
    for j in np.flatnonzero(np.abs(rb - ra[k]) <= eps):
        yield _rotation(nb, np.arctan2(yb[j], xb[j]) - start) @ R0


def _within_polygon(points, polygon, eps) -> bool:
    """All ``points`` within ``eps`` of the convex ``polygon`` (``_HullGeometry._polygon``),
    by its edge lines in 2-D."""
    e1, e2, n, height, equations, q2 = polygon
    if np.abs(points @ n - height).max() > eps:
        return False
    p2 = np.column_stack([points @ e1, points @ e2])
    if equations is None:
        span = np.ptp(q2, axis=0).max() if len(q2) else 0.0
        return bool(span <= eps and np.abs(p2 - q2.mean(0)).max() <= eps + span)
    return bool((p2 @ equations[:, :2].T + equations[:, 2]).max() <= eps)
