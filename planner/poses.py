"""Stable resting poses: the faces of the convex hull the COG projects into."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from .caching import CACHE
from .hull import close_t_junctions, convex_hull, merge_faces
from .part import Part
from .types import Pose, readonly

__all__ = ["hull_faces", "marginal_poses", "stable_poses"]


def hull_faces(part: Part) -> dict:
    """Merged faces of the convex hull, each with its stability margin.

    Returns
    -------
    dict with
      rolls_to : (k,) the stable face the solid-angle estimate's roll from each
        face ends on (-1: none)
      normals : (k, 3) outward unit normals (area weighted over the merged triangles)
      distance : (k,) COG height above the table when resting on the face
      margin : (k,) signed distance of the COG's projection from the face's
        boundary (positive inside)
      area : (k,)
    """
    return CACHE.get_or_compute(("hull", part.key), lambda: _hull_faces(part))


def _hull(part: Part):
    """``(vertices, faces, face_normals, face_areas)`` of the part's convex hull.

    trimesh's hull, computed without importing trimesh where
    :func:`planner.hull.convex_hull` can vouch for the same result.
    """
    hull = convex_hull(part.vertices)
    if hull is not None:
        return hull
    mesh = part.mesh.convex_hull
    vertices = np.asarray(mesh.vertices)
    faces, normals = close_t_junctions(vertices, mesh.faces, np.asarray(mesh.face_normals))
    corners = vertices[faces]
    areas = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                           axis=1) / 2.0
    return vertices, faces, normals, areas


def _hull_faces(part: Part) -> dict:
    hull_vertices, faces, normals_t, area_t = _hull(part)
    tol = part.tol
    planar = tol.planar * part.scale
    # The faces of the hull merged as the part's faces are (a CAD face flat to
    # tol.flat is one face, whatever the exporter's noise split it into).
    labels = merge_faces(hull_vertices, faces, scale=part.scale, tol=tol)
    k = labels.max() + 1
    normals = np.zeros((k, 3))
    np.add.at(normals, labels, normals_t * area_t[:, None])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    area = np.bincount(labels, weights=area_t, minlength=k)
    vertices = hull_vertices - part.com
    # The plane sits at the face's mean vertex height (float noise averages out).
    corner_height = np.einsum("tij,tj->ti", vertices[faces], normals[labels])
    distance = (np.bincount(labels, weights=corner_height.sum(1), minlength=k)
                / (3 * np.bincount(labels, minlength=k)))
    # Boundary edges of each merged face: directed edges whose reverse is not
    # in the same face. Interior is to the left seen from outside: n x (q - p).
    e_from = faces.reshape(-1)
    e_to = np.roll(faces, -1, axis=1).reshape(-1)
    e_face = np.repeat(labels, 3)
    key = np.stack([e_face, np.minimum(e_from, e_to), np.maximum(e_from, e_to)], axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = counts[inverse.reshape(-1)] == 1
    p, q, g = vertices[e_from[boundary]], vertices[e_to[boundary]], e_face[boundary]
    inward = np.cross(normals[g], q - p)
    inward /= np.linalg.norm(inward, axis=1, keepdims=True).clip(1e-300)
    foot = normals[g] * distance[g, None]  # projection of the COG onto the face plane
    edge_margin = np.einsum("ij,ij->i", foot - p, inward)
    margin = np.full(k, np.inf)
    np.minimum.at(margin, g, edge_margin)
    _outline_margins(margin, vertices, faces, labels, normals, planar)
    stable = (margin > planar) & (distance > planar)
    # The solid-angle estimate of the quasi-static pose statistics
    # (Goldberg, Mirtich et al. 1999; Pose.probability_solid_angle): a part
    # dropped with a random orientation first lands on the hull face its
    # gravity ray from the COG meets (probability: the face's solid angle / 4
    # pi), then rolls, without inertia, over the edge the COG's projection is
    # nearest to beyond, until it rests on a stable face.
    solid = _solid_angles(vertices[faces])
    omega = np.bincount(labels, weights=solid, minlength=k)
    rev_face = _across(e_from[boundary], e_to[boundary], e_from, e_to, e_face)
    seg = q - p
    u = np.clip(np.einsum("ij,ij->i", foot - p, seg)
                / np.einsum("ij,ij->i", seg, seg).clip(1e-300), 0.0, 1.0)
    gap = np.linalg.norm(foot - (p + u[:, None] * seg), axis=1)
    gap = np.where(edge_margin <= planar, gap, np.inf)
    order = np.lexsort((gap, g))
    first = np.ones(len(order), bool)
    first[1:] = g[order[1:]] != g[order[:-1]]
    roll = np.arange(k)
    unstable_edges = order[first]
    roll[g[unstable_edges]] = np.where(stable[g[unstable_edges]], g[unstable_edges],
                                       rev_face[unstable_edges])
    roll[stable] = np.flatnonzero(stable)
    dest = roll.copy()
    for _ in range(int(np.ceil(np.log2(k + 1))) + 1):  # pointer jumping
        dest = dest[dest]
    # float: with no stable face (a COG outside the hull) bincount of nothing is int.
    probability = np.bincount(dest[stable[dest]], weights=omega[stable[dest]],
                              minlength=k).astype(float) / (4 * np.pi)
    rolls_to = np.where(stable[dest], dest, -1)
    # The same with the marginal faces as minima too: the share that reaches each
    # marginal face (what a marginal pose is given; the stable shares sum to 1).
    sink = stable | (np.abs(margin) <= planar)
    roll[g[unstable_edges]] = np.where(sink[g[unstable_edges]], g[unstable_edges],
                                       rev_face[unstable_edges])
    roll[sink] = np.flatnonzero(sink)
    dest = roll.copy()
    for _ in range(int(np.ceil(np.log2(k + 1))) + 1):
        dest = dest[dest]
    reach = np.bincount(dest[sink[dest]], weights=omega[sink[dest]],
                        minlength=k).astype(float) / (4 * np.pi)
    return {"normals": readonly(normals), "distance": readonly(distance),
            "margin": readonly(margin), "area": readonly(area), "planar": planar,
            "probability": readonly(probability), "reach": readonly(reach),
            "rolls_to": readonly(rolls_to)}


def _outline_margins(margin, vertices, faces, labels, normals, planar):
    """Margins of merged faces against the convex outline of their corners, in place.

    A merged face of the hull is convex, its outline the convex hull of its
    corners. Its boundary edges say the same unless the hull's triangles do not
    pair up there (a vertex on an edge, a sliver of float32 noise given to a
    neighbour): an edge inside the face then cuts it. Such an edge can only
    lower a margin, so only merged faces that came out unstable are measured
    again (``vertices`` relative to the COG: its foot is the origin of each
    face's plane).
    """
    from scipy.spatial import ConvexHull, QhullError

    counts = np.bincount(labels, minlength=len(margin))
    redo = np.flatnonzero((counts > 2) & (margin <= planar))
    if not len(redo):
        return
    order = np.argsort(labels, kind="stable")
    first = np.cumsum(counts) - counts
    for j in redo:
        corners = vertices[faces[order[first[j]:first[j] + counts[j]]]].reshape(-1, 3)
        n = normals[j]
        u = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
        u /= np.linalg.norm(u)
        flat = np.c_[corners @ u, corners @ np.cross(n, u)]
        try:
            outline = ConvexHull(flat)
        except QhullError:
            continue
        # equations: a . x + b <= 0 inside, |a| = 1; at the origin, -b is the margin.
        margin[j] = max(margin[j], float(-outline.equations[:, 2].max()))


def _solid_angles(triangles):
    """Solid angle of each triangle (n, 3, 3) seen from the origin (Van Oosterom-Strackee)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    den = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", a, c) * lb
           + np.einsum("ij,ij->i", b, c) * la)
    return 2.0 * np.arctan2(num, den)


def _across(src, dst, e_from, e_to, e_face):
    """Face owning the reverse of each directed edge src -> dst."""
    n = int(max(e_from.max(), e_to.max())) + 1
    keys = e_from.astype(np.int64) * n + e_to
    order = np.argsort(keys)
    want = dst.astype(np.int64) * n + src
    pos = np.clip(np.searchsorted(keys[order], want), 0, len(order) - 1)
    found = keys[order][pos] == want
    return np.where(found, e_face[order][pos], -1)


def _poses(part: Part, marginal: bool) -> tuple[Pose, ...]:
    faces = hull_faces(part)
    planar = faces["planar"]
    margin, distance, normals = faces["margin"], faces["distance"], faces["normals"]
    if marginal:
        chosen = np.flatnonzero(np.abs(margin) <= planar)
    else:
        chosen = np.flatnonzero((margin > planar) & (distance > planar))
    # Lowest COG first (usually the most stable), ties by normal, all rounded
    # at the tolerance so that float noise cannot reorder them.
    q = lambda x: np.round(x / planar).astype(np.int64)
    qn = np.round(normals[chosen] / 1e-9).astype(np.int64)
    order = np.lexsort((-qn[:, 0], -qn[:, 1], -qn[:, 2], q(distance[chosen])))
    chosen = chosen[order]
    solid = faces["reach"] if marginal else faces["probability"]
    poses = tuple(
        Pose(id=i + 1, normal=readonly(normals[j]), distance=float(distance[j]),
             tip_angle=float(np.arctan2(max(margin[j], 0.0), distance[j])),
             area=float(faces["area"][j]), marginal=marginal,
             probability_solid_angle=float(solid[j]))
        for i, j in enumerate(chosen))
    return _with_basins(part, poses, marginal)


def _with_basins(part: Part, poses: tuple[Pose, ...], marginal: bool) -> tuple[Pose, ...]:
    """``poses`` with ``probability`` set: their gradient-flow basins' shares
    (:func:`planner.capture.basin_probabilities`). A marginal pose gets the share
    that reaches it with the marginal faces as minima beside the stable ones
    (the stable poses' own shares, without them, sum to 1)."""
    from .capture import basin_probabilities

    if not poses:
        return poses
    if marginal:
        stable = stable_poses(part)
        offset = len(stable) + 1
        minima = stable + tuple(replace(p, id=offset + p.id) for p in poses)
    else:
        offset, minima = 0, poses
    try:
        share = basin_probabilities(part, minima)
    except ValueError:
        # No closed hull to flow on (degenerate input): the solid angles' estimate.
        return tuple(replace(p, probability=p.probability_solid_angle) for p in poses)
    return tuple(replace(p, probability=float(share[offset + p.id])) for p in poses)


def stable_poses(part: Part) -> tuple[Pose, ...]:
    """The stable poses of ``part``, numbered 1..m.

    A hull face is stable when the COG's projection along its normal falls
    inside the merged face by more than ``tol.planar * scale``. Boxes, whose
    projection falls exactly on the diagonal between two hull triangles, are
    stable because coplanar hull triangles are merged first. Each is named
    (:func:`planner.naming.name_poses`).
    """
    from .naming import name_poses

    return CACHE.get_or_compute(("poses", part.key), lambda: name_poses(_poses(part, False)))


def marginal_poses(part: Part) -> tuple[Pose, ...]:
    """Hull faces whose COG projection lies on their boundary (within tolerance).

    They are not planned: a part set down on one rolls off under any error.
    """
    return CACHE.get_or_compute(("marginal", part.key), lambda: _poses(part, True))
