"""The convex hull of a part without trimesh, and the merge of flat faces.

:func:`merge_faces` groups the triangles of a mesh (the part's or its hull's)
into the flat faces of the contract: coplanar adjacent triangles, where
"coplanar" allows an exporter's noise (see :class:`planner.tolerances.Tolerances`).

The hull is the one ``trimesh.convex.convex_hull`` builds.

Importing trimesh (networkx, scipy.optimize and more) costs about as much as
planning a small part, and the stable poses need nothing of it but the hull.
:func:`convex_hull` replays trimesh's steps with scipy's qhull and numpy, op
for op so that every bit agrees, and checks that none of the repairs trimesh
runs after them would change the result; where one would, it returns None
and the caller asks trimesh (tests/planner/test_hull.py compares the two).
"""
from __future__ import annotations

import itertools

import numpy as np

__all__ = ["close_t_junctions", "convex_hull", "merge_faces"]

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


def close_t_junctions(vertices, faces, normals):
    """Split triangles whose edge has a hull vertex on it, so every edge has a twin.

    trimesh drops the zero-area triangles qhull leaves where a vertex lies on
    an edge (float32 noise on a subdivided face): the triangle across keeps
    the long edge, and a merged face's boundary would run through its middle.
    Returns ``(faces, normals)``, the split triangles keeping their normals.
    """
    faces = np.asarray(faces, np.int64)
    directed = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    n = len(vertices)
    key = directed[:, 0] * n + directed[:, 1]
    twin = np.isin(directed[:, 1] * n + directed[:, 0], key)
    if twin.all():
        return faces, normals
    # The unpaired edges run the other way round along the long edge's line.
    ahead = {}
    for u, w in directed[~twin].tolist():
        ahead.setdefault(u, []).append(w)
    out_faces, out_normals, drop = [], [], []
    for e in np.flatnonzero(~twin):
        tri, side = divmod(int(e), 3)
        a, c = faces[tri, side], faces[tri, (side + 1) % 3]
        x = faces[tri, (side + 2) % 3]
        # Walk c -> ... -> a along unpaired edges: the vertices on the edge a -> c.
        chain, at = [], c
        for _ in range(64):
            step = [w for w in ahead.get(at, ()) if w != c]
            nxt = next((w for w in step if w == a), step[0] if step else None)
            if nxt is None:
                break
            if nxt == a:
                break
            chain.append(nxt)
            at = nxt
        else:
            continue
        if nxt != a or not chain:
            continue
        # Only vertices on the segment a -> c (its own short edges have none).
        along = vertices[c] - vertices[a]
        rel = vertices[chain] - vertices[a]
        t = rel @ along / (along @ along)
        off = np.linalg.norm(rel - np.outer(t, along), axis=1)
        if not ((t > 0) & (t < 1) & (off <= 1e-6 * np.sqrt(along @ along))).all():
            continue
        points = [a] + chain[::-1] + [c]
        drop.append(tri)
        out_faces += [[p, q, x] for p, q in itertools.pairwise(points)]
        out_normals += [normals[tri]] * (len(points) - 1)
    if not drop:
        return faces, normals
    keep = np.ones(len(faces), bool)
    keep[drop] = False
    return (np.r_[faces[keep], np.array(out_faces, np.int64)],
            np.r_[np.asarray(normals)[keep], np.array(out_normals)])


def merge_faces(vertices, triangles, *, scale: float, tol, adjacency=None, frame=None):
    """Group adjacent triangles into flat faces, allowing an exporter's noise.

    Two levels. First :func:`planner.part.merge_coplanar` at ``tol.planar``
    (exactly coplanar within float noise: the faces of a clean mesh). Then
    those faces are joined into larger ones where the union is flat: a CAD
    face exported with its corners off its plane by up to ``tol.flat`` (a
    printer design's flat side, coplanar only to 1e-5 of the part's size)
    is one face whatever the noise shattered it into. A union is flat when

    - its corners lie in a slab no thicker than ``tol.flat * scale``
      (flatness in the sense of GD&T, about its area-weighted normal), and
    - that thickness is at most ``tol.angle / 4`` times the union's width
      (its smallest extent in its plane): two facets at an angle ``a``, each
      ``w`` wide, make a slab ``w a / 2`` thick over a width ``2 w``, so they
      are fused only where ``a <= tol.angle``, as exactly coplanar faces are
      in :func:`~planner.part.merge_coplanar`, however narrow they are.

    The second test is what separates noise from facets: the tip lands of a
    finely tessellated gear (two facets 0.56 degrees apart, 0.3 mm wide on a
    77 mm gear) are flat to 3e-5 of the part, as flat as a noisy face, but
    only 7e-3 of it wide; a noisy flat face is flat to 2e-5 of the part
    over a tenth of it or more. Candidates are adjacent first-level faces
    whose smaller one's corners all lie within ``tol.flat * scale`` of the
    larger one's plane; a connected set of candidates that fails the tests
    keeps its first-level faces (a noisy face that runs tangentially into a
    finely tessellated fillet stays split: the fillet makes the set thick).

    Parameters
    ----------
    vertices : (n_vertices, 3) float
    triangles : (n, 3) int
        Closed, consistently wound.
    scale : float
        The part's size (its bounding-box diagonal).
    tol : Tolerances
    adjacency, frame : tuple, optional
        As for :func:`planner.part.merge_coplanar`.

    Returns
    -------
    labels : (n,) int
        Face id of each triangle, numbered in order of first triangle.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from .part import _triangle_frame, edge_adjacency, merge_coplanar

    vertices = np.asarray(vertices, float)
    triangles = np.asarray(triangles, np.int64)
    frame = _triangle_frame(vertices, triangles) if frame is None else frame
    adjacency = (edge_adjacency(triangles, len(vertices)) if adjacency is None
                 else adjacency[:2])
    strict = merge_coplanar(vertices, triangles, angle=tol.angle, planar=tol.planar * scale,
                            adjacency=adjacency, frame=frame)
    pairs = np.asarray(adjacency[0], np.int64)
    flat = tol.flat * scale
    if not len(pairs) or not flat > 0:
        return strict
    normals, double_area, longest = frame
    k = int(strict.max()) + 1
    fa, fb = strict[pairs[:, 0]], strict[pairs[:, 1]]
    between = fa != fb
    fa, fb = fa[between], fb[between]
    if not len(fa):
        return strict
    # The first-level faces' planes: area-weighted normal, mean height.
    weighted = normals * double_area[:, None]
    face_normal = np.stack([np.bincount(strict, weights=weighted[:, j], minlength=k)
                            for j in range(3)], axis=1)
    face_normal /= np.linalg.norm(face_normal, axis=1, keepdims=True).clip(1e-300)
    area = np.bincount(strict, weights=double_area, minlength=k)
    # A face at an angle to its neighbour rises from its plane by the sine
    # times its extent, at least its largest triangle's smallest altitude;
    # above 2 * flat no corner test is needed (most pairs, at a fraction of
    # the cost).
    reach = np.zeros(k)
    np.maximum.at(reach, strict, double_area / np.asarray(longest).clip(1e-300))
    cos = np.einsum("ij,ij->i", face_normal[fa], face_normal[fb])
    a_small = area[fa] <= area[fb]
    small = np.where(a_small, fa, fb)
    sine = np.sqrt(np.maximum(1.0 - cos * cos, 0.0))
    maybe = (cos > 0.0) & (sine * reach[small] <= 2.0 * (flat + tol.planar * scale))
    if not maybe.any():
        return strict
    a_small, small = a_small[maybe], small[maybe]
    big = np.where(a_small, fb[maybe], fa[maybe])
    centre_height = np.einsum("ij,ij->i", vertices[triangles].mean(axis=1), face_normal[strict])
    offset = (np.bincount(strict, weights=double_area * centre_height, minlength=k)
              / np.where(area > 0, area, 1.0))
    # Every corner of the smaller face against the larger one's plane: the
    # smaller's own plane may be a sliver's, tilted by the noise, and a sliver
    # along the edge between two faces lies near both (so triangles' far
    # corners say nothing). Most small faces are one triangle: the pair's own.
    n_tris = np.bincount(strict, minlength=k)
    own = np.where(a_small, pairs[between, 0][maybe], pairs[between, 1][maybe])
    off = np.abs(np.einsum("mcj,mj->mc", vertices[triangles[own]], face_normal[big])
                 - offset[big, None]).max(axis=1)
    one = n_tris[small] == 1
    joined = [np.c_[small, big][one & (off <= flat)]]
    deviations = [off[one & (off <= flat)]]
    # The rest: where the pair's own triangle is near, all the small face's corners.
    many = ~one & (off <= flat)
    if many.any():
        key = np.unique(small[many] * np.int64(k) + big[many])
        many_small, many_big = key // k, key % k
        by_face = np.argsort(strict, kind="stable")
        first = np.cumsum(n_tris) - n_tris
        reps = n_tris[many_small]
        which = np.repeat(np.arange(len(key)), reps)
        within = np.arange(int(reps.sum())) - np.repeat(np.cumsum(reps) - reps, reps)
        tris = by_face[first[many_small][which] + within]
        off = np.abs(np.einsum("mcj,mj->mc", vertices[triangles[tris]],
                               face_normal[many_big][which])
                     - offset[many_big][which, None]).max(axis=1)
        # ``which`` runs 0, 0, ..., 1, 1, ...: each pair's corners in one run.
        deviation = np.maximum.reduceat(off, np.cumsum(reps) - reps)
        joined.append(np.c_[many_small, many_big][deviation <= flat])
        deviations.append(deviation[deviation <= flat])
    joined, deviations = np.concatenate(joined), np.concatenate(deviations)
    if not len(joined):
        return strict
    # A sliver (no wider than 2 flat) lies within flat of any plane through its
    # edge: it joins one neighbour, the nearest, and never bridges two faces.
    sliver = reach <= 2.0 * flat
    bridge = sliver[joined[:, 0]] | sliver[joined[:, 1]]
    solid = joined[~bridge]
    n_groups, loose_face = connected_components(
        coo_matrix((np.ones(len(solid)), (solid[:, 0], solid[:, 1])), shape=(k, k)),
        directed=False)
    thin = joined[bridge]
    onto = ~sliver[thin[:, 1]] | ~sliver[thin[:, 0]]
    # Each sliver's link to a face that is no sliver, nearest first.
    ends = np.where(sliver[thin[:, 0]], thin[:, 0], thin[:, 1])[onto]
    others = np.where(sliver[thin[:, 0]], thin[:, 1], thin[:, 0])[onto]
    order = np.lexsort((deviations[bridge][onto], ends))
    ends, others = ends[order], others[order]
    nearest = np.r_[True, ends[1:] != ends[:-1]][:len(ends)]
    loose_face[ends[nearest]] = loose_face[others[nearest]]
    if len(np.unique(loose_face)) == k:
        return strict
    loose = loose_face[strict]
    # Only groups of more than one first-level face need the tests, each
    # group's triangles in one run.
    todo = np.flatnonzero(np.bincount(loose_face, minlength=n_groups)[loose] > 1)
    todo = todo[np.argsort(loose[todo], kind="stable")]
    ok = np.zeros(n_groups, bool)
    groups, starts = np.unique(loose[todo], return_index=True)
    ok[groups] = _flat_runs(vertices, triangles[todo], weighted[todo], starts, flat, tol.angle)
    use_loose = ok[loose]
    if not use_loose.any():
        return strict
    # One id space: loose groups after the first-level faces.
    key = np.where(use_loose, loose + int(strict.max()) + 1, strict)
    # Numbered in order of first triangle, as merge_coplanar numbers.
    _, first, inverse = np.unique(key, return_index=True, return_inverse=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[inverse.reshape(-1)]


def _flat_runs(vertices, triangles, weighted, starts, flat, angle):
    """Which runs of triangles are flat faces (the tests of :func:`merge_faces`).

    ``triangles[starts[i]:starts[i + 1]]`` is run ``i``; ``weighted``: their
    normals times their doubled areas. Returns (n_runs,) bool.
    """
    n_tris = np.diff(np.r_[starts, len(triangles)])
    normal = np.add.reduceat(weighted, starts, axis=0)
    length = np.linalg.norm(normal, axis=1)
    normal /= np.where(length > 0, length, 1.0)[:, None]
    corners = vertices[triangles]  # (m, 3, 3)
    # About each run's first corner: less cancellation far from the origin.
    rel = corners - np.repeat(corners[starts, 0], n_tris, axis=0)[:, None, :]
    corner_starts = 3 * starts
    height = np.einsum("mcj,mj->mc", rel, np.repeat(normal, n_tris, axis=0)).reshape(-1)
    thickness = (np.maximum.reduceat(height, corner_starts)
                 - np.minimum.reduceat(height, corner_starts))
    ok = (length > 0) & (thickness <= flat)
    if not ok.any():
        return ok
    # The width (smallest extent in the plane) only where the thickness passed.
    keep = np.repeat(ok, n_tris)
    sub_tris = n_tris[ok]
    sub_starts = 3 * (np.cumsum(sub_tris) - sub_tris)
    n = normal[ok]
    helper = np.where((np.abs(n[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    u = np.cross(n, helper)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    w = np.cross(n, u)
    points = rel[keep].reshape(-1, 3)
    repeat = 3 * sub_tris
    x = np.einsum("ij,ij->i", points, np.repeat(u, repeat, axis=0))
    y = np.einsum("ij,ij->i", points, np.repeat(w, repeat, axis=0))

    def mean(values):
        return np.add.reduceat(values, sub_starts) / repeat

    dx = x - np.repeat(mean(x), repeat)
    dy = y - np.repeat(mean(y), repeat)
    sxx, syy, sxy = mean(dx * dx), mean(dy * dy), mean(dx * dy)
    # The in-plane direction of least spread, and the extent along it.
    phi = 0.5 * np.arctan2(2.0 * sxy, sxx - syy) + 0.5 * np.pi
    along = dx * np.repeat(np.cos(phi), repeat) + dy * np.repeat(np.sin(phi), repeat)
    width = np.maximum.reduceat(along, sub_starts) - np.minimum.reduceat(along, sub_starts)
    # Two facets at an angle a, each w wide, make a slab w a / 2 thick over a
    # width 2 w: they pass where a <= angle, as in merge_coplanar.
    ok[ok] = thickness[ok] <= 0.25 * angle * width
    return ok
