"""The convex hull of a part as ``trimesh.convex.convex_hull`` builds it, without trimesh.

Importing trimesh (networkx, scipy.optimize and more) costs about as much as
planning a small part, and the stable poses need nothing of it but the hull.
:func:`convex_hull` replays trimesh's steps with scipy's qhull and numpy, op
for op so that every bit agrees, and checks that none of the repairs trimesh
runs after them would change the result; where one would, it returns None
and the caller asks trimesh (tests/planner/test_hull.py compares the two).
"""
from __future__ import annotations

import numpy as np

__all__ = ["convex_hull"]

_QHULL_OPTIONS = "Qt QbB Pp"  # trimesh.convex.QHULL_DEFAULT
_ZERO = float(np.finfo(np.float64).resolution * 100)  # trimesh.util.TOL_ZERO
_MERGE_DIGITS = 8  # trimesh.tol.merge = 1e-8: vertices equal to 8 digits are merged


def convex_hull(points):
    """``(vertices, faces, face_normals, face_areas)`` of the hull, or None.

    Parameters
    ----------
    points : (n, 3) float

    Returns
    -------
    tuple or None
        The arrays ``trimesh.convex.convex_hull(points)`` has as ``vertices``,
        ``faces``, ``face_normals`` and ``area_faces``; None where qhull
        fails or one of trimesh's repairs would change them (a zero-area
        face, vertices equal to 8 digits, inconsistent winding, the hull
        inside out).
    """
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = ConvexHull(np.asarray(points, dtype=np.float64), qhull_options=_QHULL_OPTIONS)
    except QhullError:  # trimesh retries with joggled input
        return None
    used = np.sort(hull.vertices)
    index = np.zeros(len(hull.points), dtype=np.int64)
    index[used] = np.arange(len(used))
    faces = index[hull.simplices].copy()
    vertices = hull.points[used].copy()
    crosses = _crosses(vertices[faces])
    normals, valid = _unitize(crosses)
    if not valid.all():
        return None
    areas = np.sqrt((crosses**2).sum(axis=1)) / 2.0
    centers = vertices[faces].mean(axis=1)
    if not areas.sum() > 0:
        return None
    centroid = np.average(centers, weights=areas, axis=0)
    # Faces whose normal points at the centre are turned round.
    backwards = np.dot(normals * (centers - centroid), [1.0] * 3) < 0.0
    faces[backwards] = np.fliplr(faces[backwards])
    normals[backwards] *= -1.0
    if not _unrepaired(vertices, faces, normals):
        return None
    # trimesh keeps the normals but recomputes the areas from the turned faces.
    return vertices, faces, normals, np.sqrt((_crosses(vertices[faces])**2).sum(axis=1)) / 2.0


def _crosses(triangles):
    """trimesh.triangles.cross: the cross product of the two edges from corner 0."""
    vectors = triangles[:, 1:, :] - triangles[:, :2, :]
    return np.cross(vectors[:, 0], vectors[:, 1])


def _unitize(vectors):
    """trimesh.util.unitize with ``check_valid``: unit rows, and which were not zero."""
    norm = np.sqrt(np.dot(vectors * vectors, [1.0] * vectors.shape[1]))
    valid = norm > _ZERO
    norm[valid] **= -1
    return (vectors * norm.reshape((-1, 1)))[valid], valid


def _unrepaired(vertices, faces, normals) -> bool:
    """Whether trimesh's processing of the hull would leave it as it is.

    It merges vertices equal to 8 digits, keeps the normals only where the
    first faces' agree with them, turns faces of inconsistent winding and
    inverts a mesh of negative volume.
    """
    rounded = (vertices * 10**_MERGE_DIGITS).round().astype(np.int64)
    if len(np.unique(rounded, axis=0)) != len(rounded):
        return False
    check, valid = _unitize(_crosses(vertices[faces[:20]]))
    compare = np.zeros((len(valid), 3))
    compare[valid] = check
    if not np.allclose(compare, normals[:20]):
        return False
    # Closed and consistently wound: each edge once each way.
    forward = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    n = len(vertices)
    ahead = np.sort(forward[:, 0] * n + forward[:, 1])
    behind = np.sort(forward[:, 1] * n + forward[:, 0])
    if (np.diff(ahead) == 0).any() or not np.array_equal(ahead, behind):
        return False
    corners = vertices[faces]
    volume = np.einsum("ij,ij->", corners[:, 0], np.cross(corners[:, 1], corners[:, 2]))
    return bool(volume > 0)
