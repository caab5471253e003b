"""Brute-force reference for exact pivot grasps, by ray casting.

Independent of the planner: it receives plain arrays (vertices, triangles, COG and,
optionally, the planner's triangle -> face labels, which define what a "face" is in
the contract) and never imports ``planner``.

For an exact pivot s -> f (a = s x f / |s x f|) and a height lambda > 0 the grasp axis
is the line {c - lambda f + t a}. A finger coming from t = +inf along -a stops at the
first surface point p1 (largest t), the other one from t = -inf at p2 (smallest t).
The friction a contact with outward normal n needs is sqrt(1 - c^2) / c with
c = n.a at p1 and c = -n.a at p2 (c <= 0: no grasp); the grasp needs the larger one.

Robustness: Embree intersects in float32 and is not watertight on edges, and on
axis-aligned parts edges lie exactly in the grasp plane. So each finger casts
three rays (the exact line and two copies shifted by +-``offset`` across the grasp
plane); every triangle one of them hits is re-intersected with the *exact* line in
float64 and kept as a candidate if that point lies on the triangle (within
``eps_in``). The finger's contact is the extreme candidate point; all candidates at
that point are the contact's possible faces, and, as the contract says for an edge
in the grasp plane, the contact uses the facing one that needs the least friction.
A sample whose candidates span several faces is *ambiguous*; it is *in plane* when
those faces meet along an edge lying in the grasp plane (a positive length of
lambda), otherwise the sample is within ``eps_in`` of an edge crossing (an interval
end, where either face may be reported).

A contact is *solid* when the shifted rays on both sides of the grasp plane stop
there too. Otherwise the line only grazes the part at its first touch (an edge
touched from outside, or a face lying in the grasp plane, as when the COG lies in
the plane of a face): such lines are cast again with more shifted copies (which also
catches rays that Embree let through a crack), and the point where the line first
enters the part's interior (the paper's open polygon A n P) is found from all hits
of the two shifted copies. The contract ("first point hit") and the paper (open
polygon) differ only there, so :func:`check_cell` accepts either reading at such
samples, and never counts them as missed grasps.

The second half of the module checks a planner :class:`Cell` (duck-typed) against
the reference: :func:`check_cell` returns human-readable problems.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import trimesh

__all__ = [
    "RefPart", "reference_cell", "reference_lambdas", "reference_intervals",
    "reference_stable_poses", "check_cell", "check_stable_poses", "friction", "exact_cast",
    "exact_intervals",
]

GOLDEN = 0.6180339887498949


def friction(c):
    """Friction coefficient a contact needs for axis cosine ``c`` (inf where c <= 0)."""
    c = np.asarray(c, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = np.sqrt(np.clip(1.0 - c * c, 0.0, None)) / c
    return np.where(c > 0, mu, np.inf)


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


class RefPart:
    """A part prepared for ray casting: mesh centred on the COG (float32 Embree
    precision is relative to the coordinates), triangle and face normals.

    ``face_ids`` maps triangles to faces (default: every triangle its own face).
    """

    def __init__(self, vertices, triangles, com, face_ids=None):
        self.com = np.asarray(com, float).copy()
        self.vertices = np.asarray(vertices, float) - self.com
        self.triangles = np.asarray(triangles, np.int64)
        self.mesh = trimesh.Trimesh(self.vertices, self.triangles, process=False,
                                    validate=False)
        self.scale = float(np.linalg.norm(np.ptp(self.vertices, axis=0)))
        self.radius = float(np.linalg.norm(self.vertices, axis=1).max())
        corners = self.vertices[self.triangles]
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        length = np.linalg.norm(cross, axis=1)
        self.tri_areas = 0.5 * length
        self.tri_normals = cross / np.where(length > 0, length, 1.0)[:, None]
        if face_ids is None:
            face_ids = np.arange(len(self.triangles))
        self.face_ids = np.asarray(face_ids, np.int64)
        self.n_faces = int(self.face_ids.max()) + 1
        normals = np.zeros((self.n_faces, 3))
        np.add.at(normals, self.face_ids, cross)  # area-weighted (x2)
        self.face_normals = normals / np.linalg.norm(normals, axis=1, keepdims=True).clip(1e-300)
        # Plane offsets from area-weighted triangle centroids.
        cen = corners.mean(axis=1)
        num = np.zeros(self.n_faces)
        np.add.at(num, self.face_ids, self.tri_areas * np.einsum(
            "ij,ij->i", cen, self.face_normals[self.face_ids]))
        area = np.zeros(self.n_faces)
        np.add.at(area, self.face_ids, self.tri_areas)
        self.face_offsets = num / area.clip(1e-300)
        self.eps_in = 1e-6 * self.scale      # "point on triangle"
        self.eps_t = 2e-5 * self.scale       # "same point along the axis"
        self.offset = 3e-6 * self.scale      # shift of the extra rays across the plane
        self.intersector = self.mesh.ray

    @classmethod
    def of(cls, mesh, com, face_ids=None):
        if isinstance(mesh, cls):
            return mesh
        cache = mesh.metadata.setdefault("_reference", {})
        key = (tuple(np.asarray(com, float)),
               None if face_ids is None else np.asarray(face_ids).tobytes())
        if key not in cache:
            cache[key] = cls(mesh.vertices, mesh.faces, com, face_ids)
        return cache[key]

    def lambda_max(self, f):
        return float((-(self.vertices @ _unit(f))).max())

    @property
    def edges(self):
        """(k, 2) unique vertex pairs of the triangles' edges."""
        if not hasattr(self, "_edges"):
            pairs = self.triangles[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
            self._edges = np.unique(np.sort(pairs, axis=1), axis=0)
        return self._edges

    def breakpoints(self, s, f):
        """Heights lambda in (0, lambda_max) where an edge or a vertex meets the grasp
        half-plane of s -> f: the contact faces can change only there, so every
        maximal interval of constant faces spans the gap between two of these."""
        s, f = _unit(s), _unit(f)
        a = _unit(np.cross(s, f))
        g = np.cross(a, f)
        side = self.vertices @ g
        lam_v = -(self.vertices @ f)
        e0, e1 = self.edges.T
        d0, d1 = side[e0], side[e1]
        crossing = (d0 * d1 < 0)
        w = d0[crossing] / (d0[crossing] - d1[crossing])
        lam_e = lam_v[e0[crossing]] + w * (lam_v[e1[crossing]] - lam_v[e0[crossing]])
        on_plane = np.abs(side) <= 1e-6 * self.scale
        points = np.concatenate([lam_e, lam_v[on_plane]])
        return np.unique(points[(points > 0) & (points < self.lambda_max(f))])

    def distance_to_face(self, points, face):
        """Distance of (n, 3) centred points to the nearest triangle of ``face``."""
        tris = self.vertices[self.triangles[self.face_ids == face]]
        points = np.atleast_2d(points)
        if not len(tris):
            return np.full(len(points), np.inf)
        rep_t = np.repeat(tris, len(points), axis=0)
        rep_p = np.tile(points, (len(tris), 1))
        closest = trimesh.triangles.closest_point(rep_t, rep_p)
        dist = np.linalg.norm(closest - rep_p, axis=1).reshape(len(tris), len(points))
        return dist.min(axis=0)


def reference_lambdas(mesh, com, f, n=160):
    """``n`` heights in (0, lambda_max), lambda_max = max_v -(v - c).f, on a grid with
    golden-ratio jitter inside each cell, so that samples never sit at rational
    fractions of the range (vertices of axis-aligned parts)."""
    ref = RefPart.of(mesh, com)
    lam_max = ref.lambda_max(f)
    i = np.arange(n)
    u = 0.1 + 0.8 * np.mod(0.5 + i * GOLDEN, 1.0)
    return lam_max * (i + u) / n


def reference_cell(mesh, com, s, f, lambdas, *, face_ids=None):
    """Cast the two fingers' rays for every lambda (vectorised: a few Embree calls).

    Parameters
    ----------
    mesh : trimesh.Trimesh or RefPart
        The part (in its file frame) or a prepared :class:`RefPart`.
    com : (3,) float
    s, f : (3,) float
        Unit start and target pose normals (not parallel).
    lambdas : (n,) float
    face_ids : (n_triangles,) int, optional
        Triangle -> face labels (with a ``RefPart`` these come from it).

    Returns
    -------
    dict of arrays, per sample: ``lam``; ``hit1/2`` (bool); ``t1/2`` (axis
    coordinate of the contact, nan without hit); ``p1/2`` (n, 3) points in the file
    frame; ``tri1/2``, ``face1/2`` (best candidate, -1 without hit); ``cos1/2``;
    ``mu1/2`` (inf where not graspable); ``mu`` (grasp, inf where no valid grasp);
    ``valid``; ``cand1/2`` (n, 12) candidate triangles at the contact (-1 padded);
    ``ambiguous1/2``, ``in_plane1/2``; ``solid1/2``: the shifted rays confirm the
    contact (false where the line only grazes the part there, with material on one
    side of the grasp plane: an edge touched from outside, a face lying in the plane);
    ``open_t1/2``, ``open_cand1/2``: where the line first enters the part's interior
    (the paper's open polygon A n P; equal to the contact where solid, nan / -1 where
    it never does). Also ``axis`` a and ``plane_normal`` g = a x f.
    """
    ref = RefPart.of(mesh, com, face_ids)
    s, f = _unit(s), _unit(f)
    a = np.cross(s, f)
    if np.linalg.norm(a) < 1e-12:
        raise ValueError("parallel pose normals have no grasp axis")
    a = a / np.linalg.norm(a)
    g = np.cross(a, f)
    g /= np.linalg.norm(g)
    lam = np.atleast_1d(np.asarray(lambdas, float))
    base = -lam[:, None] * f                                       # (n, 3)
    far = 1.05 * ref.radius + 0.01 * ref.scale
    sign = np.array([1.0, -1.0])  # side 0 comes from +inf along -a, side 1 from -inf
    d = ref.offset
    rays = _cast(ref, base, a, g, far, np.array([[0.0, 0.0], [d, 0.0], [-d, 0.0]]), f)
    width = 12                                    # candidate columns (-1 padded)
    contacts = [_first_contact(ref, {key: value[side] for key, value in rays.items()},
                               sign[side], width) for side in (0, 1)]
    # Lines that only graze the part (or that Embree let through a crack between
    # triangles) are cast again with more shifted copies.
    again = np.flatnonzero(~contacts[0]["solid"] | ~contacts[1]["solid"])
    if len(again):
        more = np.array([[0.5 * d, 0.0], [-0.5 * d, 0.0], [2 * d, 0.0], [-2 * d, 0.0],
                         [0.0, 0.3 * ref.eps_in], [0.0, -0.3 * ref.eps_in]])
        extra = _cast(ref, base[again], a, g, far, more, f)
        for side in (0, 1):
            merged = {key: np.concatenate([rays[key][side][:, again], extra[key][side]])
                      for key in rays}
            redo = _first_contact(ref, merged, sign[side], width)
            for key in redo:
                contacts[side][key][again] = redo[key]
    out = {"lam": lam, "axis": a, "plane_normal": g}
    for side, contact in enumerate(contacts):
        name = str(side + 1)
        solid, t_side, cand = contact["solid"], contact["t"], contact["cand"]
        out.update(_contact(ref, cand, sign[side] * a, g, name))
        out.update({"t" + name: t_side, "solid" + name: solid,
                    "p" + name: ref.com + base + np.nan_to_num(t_side)[:, None] * a})
        # Where the contact only grazes, also find where the line enters the interior
        # (the paper's open polygon A n P); the contract's "first point hit" is the
        # graze itself. Either reading is accepted by check_cell.
        t_open = np.where(solid, t_side, np.nan)
        cand_open = np.where(solid[:, None], cand, -1)
        grazing = np.flatnonzero(~solid & np.isfinite(t_side))
        if len(grazing):
            t_open[grazing], cand_open[grazing] = _open_contacts(
                ref, base[grazing], a, g, sign[side], far, width)
        out.update({"open_t" + name: t_open, "open_cand" + name: cand_open})
    out["mu"] = np.maximum(out["mu1"], out["mu2"])
    out["valid"] = out["hit1"] & out["hit2"] & np.isfinite(out["mu"])
    return out


def _cast(ref, base, a, g, far, shifts, f):
    """First hits of the fingers' rays along the lines ``base + t a`` shifted by
    ``shifts`` (k, 2) (across the grasp plane, along f), re-intersected with the
    exact (unshifted) line in float64.

    Returns dict of (2, k, n) arrays: ``tri`` (-1: miss), ``t`` (axis coordinate of
    the exact line on the triangle's plane), ``dist`` (of that point from the
    triangle), ``usable``, and ``across`` (k,) the shift across the plane.
    """
    n, k = len(base), len(shifts)
    sign = np.array([1.0, -1.0])
    offset = shifts[:, 0, None] * g + shifts[:, 1, None] * f                   # (k, 3)
    origins = (base[None, None] + sign[:, None, None, None] * far * a
               + offset[None, :, None, :])
    directions = np.broadcast_to(-sign[:, None, None, None] * a, origins.shape)
    tri = ref.intersector.intersects_first(origins.reshape(-1, 3),
                                           directions.reshape(-1, 3)).reshape(2, k, n)
    hit = tri >= 0
    safe = np.where(hit, tri, 0)
    normals = ref.tri_normals[safe]
    denom = normals @ a
    v0 = ref.vertices[ref.triangles[safe, 0]]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.einsum("skij,skij->ski", normals, v0 - base[None, None]) / denom
    usable = hit & (np.abs(denom) > 1e-12) & np.isfinite(t)
    t = np.where(usable, t, 0.0)
    q = base[None, None] + t[..., None] * a
    corners = ref.vertices[ref.triangles[safe]]
    closest = trimesh.triangles.closest_point(corners.reshape(-1, 3, 3), q.reshape(-1, 3))
    dist = np.linalg.norm(closest.reshape(q.shape) - q, axis=-1)
    return {"tri": tri, "t": t, "dist": dist, "usable": usable,
            "across": np.broadcast_to(shifts[:, 0][None, :, None], tri.shape)}


def _first_contact(ref, rays, sign, width):
    """One finger's contact from its rays (dict of (k, n) arrays, see :func:`_cast`):
    the first point of the exact line on a triangle some ray hit; ``solid`` where rays
    shifted to both sides of the grasp plane stop there too."""
    contained = rays["usable"] & (rays["dist"] <= ref.eps_in)
    tt = np.where(contained, sign * rays["t"], -np.inf)                # larger = first
    first = tt.max(axis=0)
    at_first = contained & (tt >= first - ref.eps_t)
    # each candidate triangle once per sample, -1 padded at the end
    raw = -np.sort(-np.where(at_first, rays["tri"], -1).T, axis=1)          # descending
    raw[:, 1:][raw[:, 1:] == raw[:, :-1]] = -1
    raw = -np.sort(-raw, axis=1)[:, :width]
    cand = np.full((tt.shape[1], width), -1, np.int64)
    cand[:, :raw.shape[1]] = raw
    # Shifted rays support the contact if they stop on a plane through it: otherwise
    # the line only touches the part there, with material on one side of the grasp
    # plane (it grazes an edge or runs along a face lying in the plane).
    supported = (rays["usable"] & (np.abs(sign * rays["t"] - first) <= ref.eps_t)
                 & (rays["dist"] <= 100 * ref.offset))
    solid = (np.isfinite(first) & (supported & (rays["across"] > 0)).any(axis=0)
             & (supported & (rays["across"] < 0)).any(axis=0))
    return {"t": np.where(np.isfinite(first), sign * first, np.nan), "cand": cand,
            "solid": solid}


def _contact(ref, cand, towards, g, name):
    """Contact faces from candidate triangles (n, w): the facing face needing least
    friction (``towards`` = +-a, the outward normal a finger can push on)."""
    has = (cand >= 0).any(axis=1)
    safe = np.where(cand >= 0, cand, 0)
    faces = np.where(cand >= 0, ref.face_ids[safe], -1)
    cos = np.where(cand >= 0, ref.face_normals[ref.face_ids[safe]] @ towards, -np.inf)
    mu = np.where(cand >= 0, friction(np.where(cand >= 0, cos, 0.0)), np.inf)
    best = np.where(np.isfinite(mu).any(axis=1), np.argmin(mu, axis=1),
                    np.argmax(cand >= 0, axis=1))
    rows = np.arange(len(cand))
    ordered = np.sort(faces, axis=1)
    ambiguous = ((ordered[:, 1:] != ordered[:, :-1]) & (ordered[:, :-1] >= 0)).any(axis=1)
    in_plane = np.zeros(len(cand), bool)
    for i in np.flatnonzero(ambiguous):
        in_plane[i] = _faces_meet_in_plane(ref, np.unique(faces[i][faces[i] >= 0]), g)
    return {"hit" + name: has, "tri" + name: np.where(has, cand[rows, best], -1),
            "face" + name: np.where(has, faces[rows, best], -1),
            "cos" + name: np.where(has, cos[rows, best], np.nan),
            "mu" + name: np.where(has, mu[rows, best], np.inf), "cand" + name: cand,
            "ambiguous" + name: ambiguous, "in_plane" + name: in_plane}


def _open_contacts(ref, base, a, g, sign, far, width):
    """Where lines that only graze the part first enter its interior.

    For each line (centred points ``base`` (m, 3) + t a) the two copies shifted by
    +-offset across the grasp plane are cast with all their hits; a hit is an entry
    where the ray runs against the triangle's normal. The line enters the interior
    where both copies are inside. Returns ``t`` (m,) (nan: never) and the entering
    triangles there (m, width), -1 padded.
    """
    m = len(base)
    direction = -sign * a
    origins = np.concatenate([base + sign * far * a + ref.offset * g,
                              base + sign * far * a - ref.offset * g])
    dirs = np.broadcast_to(direction, origins.shape)
    tris, rays, locations = ref.intersector.intersects_id(
        origins, dirs, multiple_hits=True, max_hits=64, return_locations=True)
    travel = np.einsum("ij,j->i", locations - origins[rays], direction)
    entry = ref.tri_normals[tris] @ direction < 0
    spans = [[] for _ in range(2 * m)]
    for ray in range(2 * m):
        mine = np.flatnonzero(rays == ray)
        inside_from = None
        for h in mine[np.argsort(travel[mine], kind="stable")]:
            if entry[h] and inside_from is None:
                inside_from = travel[h]
            elif not entry[h] and inside_from is not None:
                spans[ray].append((inside_from, travel[h]))
                inside_from = None
    t_out = np.full(m, np.nan)
    cand_out = np.full((m, width), -1, np.int64)
    for i in range(m):
        starts = [max(p[0], q[0]) for p in spans[i] for q in spans[m + i]
                  if max(p[0], q[0]) < min(p[1], q[1])]
        if not starts:
            continue
        d_star = min(starts)
        mine = np.flatnonzero(((rays == i) | (rays == m + i)) & entry
                              & (np.abs(travel - d_star) <= ref.eps_t))
        tri_i = tris[mine][:width]
        nrm = ref.tri_normals[tri_i]
        v0 = ref.vertices[ref.triangles[tri_i, 0]]
        t_exact = np.einsum("ij,ij->i", nrm, v0 - base[i]) / (nrm @ a)
        t_out[i] = t_exact[np.argmax(sign * t_exact)]
        keep = np.abs(t_exact - t_out[i]) <= ref.eps_t
        cand_out[i, :keep.sum()] = tri_i[keep]
    return t_out, cand_out


def _faces_meet_in_plane(ref, faces, g):
    """Whether every two of ``faces`` (all touching the contact) meet along a line
    lying in the grasp plane (normal ``g``), i.e. the contact is on an in-plane edge."""
    normals = ref.face_normals[faces]
    for i in range(len(faces)):
        for j in range(i + 1, len(faces)):
            line = np.cross(normals[i], normals[j])
            length = np.linalg.norm(line)
            if length > 1e-9 and abs(line @ g) / length > 1e-8:
                return False
    return True


def reference_intervals(ref, s, f, n=250, *, iterations=20):
    """Intervals of constant contact faces found by sampling and bisection (an
    "oracle planner" for the checker's self-test; narrow intervals between samples
    are missed). Returns a list of ``(lo, hi, mu, face1, face2)``."""
    lam_max = ref.lambda_max(f)
    lam = np.concatenate([[1e-9 * lam_max], reference_lambdas(ref, None, f, n),
                          [lam_max * (1 - 1e-9)]])

    def key(lams):
        r = reference_cell(ref, None, s, f, lams)
        return np.where(r["valid"], r["face1"], -1), np.where(r["valid"], r["face2"], -1), r

    k1, k2, r = key(lam)
    change = np.flatnonzero((k1[1:] != k1[:-1]) | (k2[1:] != k2[:-1]))
    lo_b, hi_b = lam[change].copy(), lam[change + 1].copy()
    left = (k1[change], k2[change])
    for _ in range(iterations):
        if not len(change):
            break
        mid = 0.5 * (lo_b + hi_b)
        m1, m2, _ = key(mid)
        same = (m1 == left[0]) & (m2 == left[1])
        lo_b = np.where(same, mid, lo_b)
        hi_b = np.where(same, hi_b, mid)
    bounds = np.concatenate([[0.0], 0.5 * (lo_b + hi_b), [lam_max]])
    starts = np.concatenate([[0], change + 1])
    out = []
    for j, i0 in enumerate(starts):
        if k1[i0] >= 0:
            out.append((float(bounds[j]), float(bounds[j + 1]), float(r["mu"][i0]),
                        int(k1[i0]), int(k2[i0])))
    return out


# --------------------------------------------------------------------------------------
# Stable poses, independently of the planner (scipy's qhull).


def reference_stable_poses(vertices, com, *, margin=1e-6):
    """Stable faces of the convex hull: ``(normals (m, 3), distances (m,), margins (m,))``.

    Coplanar hull triangles are grouped; a face is stable when the COG's projection
    lies inside it; ``margins`` is the signed distance of that projection from the
    face's boundary relative to the scale (negative: outside). Faces with
    ``|margin| <= margin`` are marginal (may or may not be listed)."""
    from scipy.spatial import ConvexHull

    v = np.asarray(vertices, float) - np.asarray(com, float)
    scale = float(np.linalg.norm(np.ptp(v, axis=0)))
    hull = ConvexHull(v)
    normals, offsets = hull.equations[:, :3], -hull.equations[:, 3]
    simplices = hull.simplices
    group = -np.ones(len(simplices), int)
    n_groups = 0
    for i in range(len(simplices)):
        if group[i] >= 0:
            continue
        same = ((normals @ normals[i] > 1 - 1e-10)
                & (np.abs(offsets - offsets[i]) <= 1e-9 * scale) & (group < 0))
        group[same] = n_groups
        n_groups += 1
    out_n, out_d, out_m = [], [], []
    for gid in range(n_groups):
        members = simplices[group == gid]
        nrm = _unit(normals[group == gid].mean(axis=0))
        d = float(offsets[group == gid].mean())
        proj = nrm * d  # COG (origin) projected onto the plane
        edges = np.sort(np.concatenate([members[:, [0, 1]], members[:, [1, 2]],
                                        members[:, [2, 0]]]), axis=1)
        uniq, count = np.unique(edges, axis=0, return_counts=True)
        boundary = uniq[count == 1]
        pa, pb = v[boundary[:, 0]], v[boundary[:, 1]]
        ab = pb - pa
        w = np.clip(np.einsum("ij,ij->i", proj - pa, ab) / np.einsum("ij,ij->i", ab, ab), 0, 1)
        dist = np.linalg.norm(pa + w[:, None] * ab - proj, axis=1).min()
        inside = False
        for tri in members:
            a, b, c = v[tri]
            m = np.array([b - a, c - a, nrm]).T
            u = np.linalg.solve(m, proj - a)
            if u[0] >= -1e-12 and u[1] >= -1e-12 and u[0] + u[1] <= 1 + 1e-12:
                inside = True
                break
        out_n.append(nrm)
        out_d.append(d)
        out_m.append((dist if inside else -dist) / scale)
    out_n, out_d, out_m = np.array(out_n), np.array(out_d), np.array(out_m)
    keep = out_m > -margin
    return out_n[keep], out_d[keep], out_m[keep]


def check_stable_poses(vertices, com, poses, *, margin=1e-6):
    """Problems with the planner's poses against :func:`reference_stable_poses`."""
    normals, distances, margins = reference_stable_poses(vertices, com, margin=margin)
    problems = []
    got = np.array([p.normal for p in poses]).reshape(-1, 3)
    if [p.id for p in poses] != list(range(1, len(poses) + 1)):
        problems.append(f"pose ids are not 1..m: {[p.id for p in poses]}")
    for nrm, d, m in zip(normals, distances, margins):
        match = np.flatnonzero(got @ nrm > 1 - 1e-9) if len(got) else []
        if len(match) == 0:
            if m > margin:
                problems.append(f"stable face normal {np.round(nrm, 6)} (margin {m:.2e}) missing")
            continue
        pose = poses[match[0]]
        if abs(pose.distance - d) > 1e-6 * max(1.0, abs(d)):
            problems.append(f"pose {pose.id}: distance {pose.distance} != {d}")
    for pose in poses:
        if not len(normals) or (normals @ np.asarray(pose.normal) <= 1 - 1e-9).all():
            problems.append(f"pose {pose.id} normal {np.round(pose.normal, 6)} is not a stable "
                            "hull face")
    return problems


# --------------------------------------------------------------------------------------
# Checking a planner cell.


def mu_tol(mu):
    """Slack on friction comparisons (merged-face vs triangle normals)."""
    return 1e-6 + 1e-4 * np.abs(mu)


@dataclass
class _Problems:
    label: str
    max_each: int = 4
    items: dict = field(default_factory=dict)

    def add(self, kind, message):
        self.items.setdefault(kind, []).append(message)

    def lines(self):
        out = []
        for kind, messages in self.items.items():
            more = len(messages) - self.max_each
            out.append(f"{self.label}: {kind} ({len(messages)}x): " + "; ".join(
                messages[:self.max_each]) + (f"; ... {more} more" if more > 0 else ""))
        return out


def check_cell(ref: RefPart, s, f, cell, *, n=160, label="", end_tol=1e-5, stats=None):
    """Compare a planner cell with the reference; returns a list of problems.

    ``ref`` must carry the planner's face labels; ``s``, ``f`` are the pose normals;
    ``cell`` has ``source, target, parallel, intervals (lo, hi, mu, face_p1, face_p2),
    min_mu, accessible, grasp (axis, lam, p1, p2, mu)``, coordinates in the file frame.
    ``stats``, a dict, collects how many samples each check saw.
    """
    stats = {} if stats is None else stats
    s, f = _unit(s), _unit(f)
    name = f"{label} cell {cell.source}->{cell.target}"
    bad = _Problems(name)
    intervals = tuple(cell.intervals)
    cross = np.cross(s, f)
    if np.linalg.norm(cross) < 1e-9:
        if not cell.parallel:
            bad.add("parallel", "parallel pose normals not reported parallel")
        if intervals or cell.grasp is not None or cell.min_mu is not None or cell.accessible:
            bad.add("parallel", f"parallel pair has intervals/grasp: {intervals!r}, {cell.grasp!r}")
        return bad.lines()
    if cell.parallel:
        bad.add("parallel", "non-parallel pair reported parallel")
    a = cross / np.linalg.norm(cross)
    delta = end_tol * ref.scale
    lam_max = ref.lambda_max(f)

    lo = np.array([iv.lo for iv in intervals], float)
    hi = np.array([iv.hi for iv in intervals], float)
    mus = np.array([iv.mu for iv in intervals], float)
    fp1 = np.array([iv.face_p1 for iv in intervals], int)
    fp2 = np.array([iv.face_p2 for iv in intervals], int)

    # -- structure and friction of each interval from its faces' normals
    for k, iv in enumerate(intervals):
        where = f"interval {k} [{iv.lo:.9g}, {iv.hi:.9g}]"
        if not (iv.lo < iv.hi):
            bad.add("empty interval", where)
        if iv.lo < -delta or iv.hi > lam_max + delta:
            bad.add("interval outside (0, lambda_max)", f"{where}, lambda_max {lam_max:.9g}")
        if k and iv.lo < intervals[k - 1].hi - delta:
            bad.add("overlapping/unsorted intervals", f"{where} after [{intervals[k-1].lo:.9g}, "
                    f"{intervals[k-1].hi:.9g}]")
        if not (0 <= iv.face_p1 < ref.n_faces and 0 <= iv.face_p2 < ref.n_faces):
            bad.add("bad face id", f"{where}: faces {iv.face_p1}, {iv.face_p2}")
            continue
        c1 = ref.face_normals[iv.face_p1] @ a
        c2 = -(ref.face_normals[iv.face_p2] @ a)
        if c1 <= 0 or c2 <= 0:
            bad.add("face not facing its finger", f"{where}: faces ({iv.face_p1}, {iv.face_p2}) "
                    f"cos ({c1:.6g}, {c2:.6g})")
        expected = max(friction(c1), friction(c2))
        if not (np.isfinite(iv.mu) and abs(iv.mu - expected) <= mu_tol(expected)):
            bad.add("interval mu differs from its faces' mu",
                    f"{where}: mu {iv.mu!r}, faces ({iv.face_p1}, {iv.face_p2}) need "
                    f"{expected:.9g}")
    if bool(cell.accessible) != bool(intervals):
        bad.add("accessible", f"accessible {cell.accessible} with {len(intervals)} intervals")
    if intervals and (cell.min_mu is None
                      or abs(cell.min_mu - mus.min()) > 1e-12 * (1 + mus.min())):
        bad.add("min_mu", f"min_mu {cell.min_mu} != min of interval mu {mus.min()}")
    if not intervals and cell.min_mu is not None:
        bad.add("min_mu", f"min_mu {cell.min_mu} without intervals")
    if "bad face id" in bad.items:
        return bad.lines()

    # -- samples: a jittered grid, the gaps between (and the sides of) all heights
    # where the contacts can change, interval interiors, and just outside every end
    grid = reference_lambdas(ref, None, f, n)
    breaks = np.concatenate([[0.0], ref.breakpoints(s, f), [lam_max]])
    gaps = 0.5 * (breaks[1:] + breaks[:-1])
    beside = np.concatenate([breaks - 3 * delta, breaks + 3 * delta])
    probes = [grid, gaps[np.diff(breaks) > 2 * delta],
              beside[(beside > 0) & (beside < lam_max)]]
    if intervals:
        width = hi - lo
        inner = lo[:, None] + width[:, None] * np.array([0.5, 0.1, 0.9, 0.3, 0.7])
        probes.append(inner[(width > 4 * delta)].ravel())
        probes.append(0.5 * (lo + hi)[width > 2 * delta])
        outside = np.concatenate([lo - 3 * delta, hi + 3 * delta])
        probes.append(outside[(outside > 0) & (outside < lam_max)])
    lam = np.unique(np.concatenate(probes))
    r = reference_cell(ref, None, s, f, lam)

    if intervals:
        inside = (lam[:, None] >= lo + delta) & (lam[:, None] <= hi - delta)   # (n, k)
        covered = ((lam[:, None] >= lo - delta) & (lam[:, None] <= hi + delta)).any(axis=1)
    else:
        inside = np.zeros((len(lam), 0), bool)
        covered = np.zeros(len(lam), bool)
    k_in = (np.where(inside.any(axis=1), np.argmax(inside, axis=1), -1) if intervals
            else np.full(len(lam), -1))
    near_end = covered & (k_in < 0)
    solid = r["solid1"] & r["solid2"]
    confident = r["valid"] & (r["cos1"] > 1e-6) & (r["cos2"] > 1e-6) & solid
    strict = ~((r["ambiguous1"] & ~r["in_plane1"]) | (r["ambiguous2"] & ~r["in_plane2"]))

    # 1. never miss
    for i in np.flatnonzero(confident & ~covered):
        bad.add("MISSED grasp (reference grasp not in any interval)", _where(r, i))

    # 3. no false grasps; 2. friction
    idx = np.flatnonzero(k_in >= 0)
    kk = k_in[idx]
    both = r["hit1"][idx] & r["hit2"][idx]
    for i in idx[~both]:
        bad.add("FALSE grasp: axis misses the part", _where(r, i, intervals[k_in[i]]))
    faces_ok = both.copy()
    for side, planned in (("1", fp1), ("2", fp2)):
        cand = r["cand" + side][idx]
        cand_faces = np.where(cand >= 0, ref.face_ids[cand], -1)
        on = (cand_faces == planned[kk][:, None]).any(axis=1)
        for j in np.flatnonzero(both & ~on):     # the slow geometric test, rarely needed
            on[j] = _face_at_contact(ref, r, idx[j], side, planned[kk[j]], a, f)
            _count(stats, "face found geometrically", int(on[j]))
        for i in idx[both & ~on]:
            bad.add(f"FALSE grasp: face_p{side} is not where finger {side} stops",
                    _where(r, i, intervals[k_in[i]]))
        faces_ok &= on
    sel = faces_ok & strict[idx] & confident[idx]
    for key, value in (("cells", 1), ("samples", len(lam)), ("reference valid", confident.sum()),
                       ("inside intervals", len(idx)), ("friction compared", sel.sum()),
                       ("in-plane edge samples",
                        (strict & (r["ambiguous1"] | r["ambiguous2"]))[idx].sum()),
                       ("near-crossing samples", (~strict[idx]).sum()),
                       ("grazing samples", ((r["hit1"] & ~r["solid1"])
                                            | (r["hit2"] & ~r["solid2"])).sum())):
        _count(stats, key, int(value))
    too_high = mus[kk] > r["mu"][idx] + mu_tol(r["mu"][idx])
    for i in idx[sel & too_high]:
        bad.add("friction: interval mu above the reference's", _where(r, i, intervals[k_in[i]]))
    # each finger on its least-friction face (an edge in the grasp plane: the contract)
    for side, planned, sgn in (("1", fp1, 1.0), ("2", fp2, -1.0)):
        own = friction(sgn * ref.face_normals[planned[kk]] @ a)
        best = r["mu" + side][idx]
        for i in idx[sel & ~too_high & (own > best + mu_tol(best))]:
            bad.add(f"friction: face_p{side} needs more than the other face at its contact",
                    _where(r, i, intervals[k_in[i]]))

    valid_ref = confident & strict & ~near_end
    if valid_ref.any() and intervals:
        best = r["mu"][valid_ref].min()
        if mus.min() > best + mu_tol(best):
            bad.add("min_mu above reference", f"min_mu {mus.min():.9g} > reference {best:.9g}")

    _check_grasp(ref, s, f, a, cell, intervals, bad, delta)
    return bad.lines()


def _count(stats, key, value):
    stats[key] = stats.get(key, 0) + value


def _where(r, i, iv=None):
    """A sample's description for a failure message."""
    text = (f"lambda={r['lam'][i]:.9g} (reference: faces ({r['face1'][i]}, {r['face2'][i]}), "
            f"t=({r['t1'][i]:.6g}, {r['t2'][i]:.6g}), mu {r['mu'][i]:.6g})")
    if iv is not None:
        text += (f" in planner interval [{iv.lo:.9g}, {iv.hi:.9g}] faces ({iv.face_p1}, "
                 f"{iv.face_p2}) mu {iv.mu:.6g}")
    return text


def _face_at_contact(ref, r, i, side, face, a, f):
    """Whether ``face`` holds finger ``side``'s reference contact of sample ``i`` (where
    the contact only grazes the part: the graze or the entry into the interior)."""
    keys = ("",) if r["solid" + side][i] else ("", "open_")
    for key in keys:
        cand = r[key + "cand" + side][i]
        if face in ref.face_ids[cand[cand >= 0]]:
            return True
    # A neighbour the rays did not hit (an in-plane edge seen from one side, a vertex):
    # accept the face if its plane meets the line at the contact and the point is on it.
    nrm = ref.face_normals[face]
    denom = nrm @ a
    if abs(denom) < 1e-12:
        return False
    base = -r["lam"][i] * f
    t = (ref.face_offsets[face] - nrm @ base) / denom
    if not any(abs(t - r[key + "t" + side][i]) <= ref.eps_t for key in keys):
        return False
    return ref.distance_to_face(base + t * a, face)[0] <= 10 * ref.eps_in


def _check_grasp(ref, s, f, a, cell, intervals, bad, delta):
    grasp = cell.grasp
    if not intervals:
        if grasp is not None:
            bad.add("grasp", "grasp given for an inaccessible cell")
        return
    if grasp is None:
        bad.add("grasp", "accessible cell without a grasp")
        return
    axis = np.asarray(grasp.axis, float)
    if np.linalg.norm(axis - a) > 1e-9:
        bad.add("grasp", f"axis {axis} != s x f / |s x f| = {a}")
    mus = np.array([iv.mu for iv in intervals])
    widths = np.array([iv.hi - iv.lo for iv in intervals])
    lam = float(grasp.lam)
    chosen = [k for k, iv in enumerate(intervals)
              if abs(lam - 0.5 * (iv.lo + iv.hi)) <= 1e-9 * ref.scale]
    if not chosen:
        bad.add("grasp", f"lambda {lam!r} is no interval's midpoint")
        return
    k = chosen[0]
    iv = intervals[k]
    if iv.mu > mus.min() + 1e-9 * (1 + mus.min()):
        bad.add("grasp", f"chosen interval {k} mu {iv.mu} is not the least ({mus.min()})")
    ties = np.abs(mus - iv.mu) <= 1e-12 * (1 + iv.mu)
    if widths[k] < widths[ties].max() - 1e-9 * ref.scale:
        bad.add("grasp", f"chosen interval {k} (width {widths[k]:.6g}) is not the widest of "
                f"equal mu ({widths[ties].max():.6g})")
    if abs(grasp.mu - iv.mu) > 1e-12 * (1 + iv.mu):
        bad.add("grasp", f"grasp mu {grasp.mu} != its interval's {iv.mu}")
    # ray-cast the stated grasp
    r = reference_cell(ref, None, s, f, [lam])
    p1 = np.asarray(grasp.p1, float) - ref.com
    p2 = np.asarray(grasp.p2, float) - ref.com
    if not (r["hit1"][0] and r["hit2"][0]):
        bad.add("grasp", f"rays along the grasp axis at lambda {lam} miss the part")
        return
    for side, p, face in (("1", p1, iv.face_p1), ("2", p2, iv.face_p2)):
        ref_p = r["p" + side][0] - ref.com
        off_line = np.linalg.norm(np.cross(p + lam * f, a))
        c = abs(ref.face_normals[face] @ a) if 0 <= face < ref.n_faces else 1.0
        if off_line > ref.eps_in * 10:
            bad.add("grasp", f"p{side} {p + ref.com} is {off_line:.3g} off the axis line")
        near = np.linalg.norm(p - ref_p) <= ref.eps_t / max(c, 0.05)
        if not r["solid" + side][0]:
            # The line grazes the part at the first touch: p may be where it enters.
            open_p = -lam * f + r["open_t" + side][0] * a
            near |= np.linalg.norm(p - open_p) <= ref.eps_t / max(c, 0.05)
        if not near:
            bad.add("grasp", f"p{side} {p + ref.com} but finger {side} stops at {ref_p + ref.com}")
        if 0 <= face < ref.n_faces and ref.distance_to_face(p, face)[0] > 10 * ref.eps_in:
            bad.add("grasp", f"p{side} {p + ref.com} is not on face {face}")
    if (p1 - p2) @ a <= 0:
        bad.add("grasp", "p1 is not the contact of the finger coming from +inf along the axis")


# --------------------------------------------------------------------------------------
# Exact float64 casting at every breakpoint gap: narrow intervals (fans of sliver faces).


def exact_cast(ref, s, f, lambdas, *, tol=1e-9):
    """Both fingers' contacts by float64 ray casting (no Embree), for fans of slivers.

    Every triangle the grasp plane meets is intersected with each axis line
    ``-lambda f + t a`` whose height lies within the triangle's range of lambda; a
    triangle holds the line's point when that point is within ``tol * scale`` of it
    (distances to the triangle's edge lines in its own plane: robust for slivers of
    any aspect ratio, unlike barycentric coordinates). A finger's contact is its
    extreme point; its faces are those of the triangles there (within ``tol * scale``
    along the axis), and the finger takes the facing one that needs least friction
    (the contract's rule for an edge in the grasp plane).

    Returns dict of (n,) arrays: ``face1/2`` (-1 without a hit), ``mu1/2``, ``mu``,
    ``valid``, ``t1/2``, and ``faces1/2``: lists of the tuples of all faces at the
    contact.
    """
    s, f = _unit(s), _unit(f)
    a = _unit(np.cross(s, f))
    g = _unit(np.cross(a, f))
    lam = np.atleast_1d(np.asarray(lambdas, float))
    n = len(lam)
    z = tol * ref.scale
    side = ref.vertices @ g
    ts = side[ref.triangles]
    near = np.flatnonzero((ts.min(axis=1) <= z) & (ts.max(axis=1) >= -z))
    near = near[np.abs(ref.tri_normals[near] @ a) > 1e-12]   # not parallel to the axis
    corners = ref.vertices[ref.triangles[near]]                       # (m, 3, 3)
    normal = ref.tri_normals[near]
    edge = np.roll(corners, -1, axis=1) - corners
    inward = np.cross(normal[:, None, :], edge)
    inward /= np.linalg.norm(inward, axis=2, keepdims=True).clip(1e-300)
    # (sample, triangle) pairs: the samples within each triangle's range of lambda.
    tri_lam = -(corners @ f)
    order = np.argsort(lam)
    sorted_lam = lam[order]
    first = np.searchsorted(sorted_lam, tri_lam.min(axis=1) - z, side="left")
    last = np.searchsorted(sorted_lam, tri_lam.max(axis=1) + z, side="right")
    count = last - first
    pair_tri = np.repeat(np.arange(len(near)), count)
    pair_sample = order[np.arange(count.sum()) - np.repeat(np.cumsum(count) - count, count)
                        + np.repeat(first, count)]
    base = -lam[pair_sample, None] * f
    nrm, cor = normal[pair_tri], corners[pair_tri]
    t = np.einsum("ij,ij->i", nrm, cor[:, 0] - base) / (nrm @ a)
    point = base + t[:, None] * a
    dist = np.einsum("ivj,ivj->iv", point[:, None, :] - cor, inward[pair_tri]).min(axis=1)
    hit = dist >= -z
    pair_tri, pair_sample, t = pair_tri[hit], pair_sample[hit], t[hit]
    face = ref.face_ids[near[pair_tri]]
    res = {"lam": lam}
    for name, sign in (("1", 1.0), ("2", -1.0)):
        key = sign * t
        extreme = np.full(n, -np.inf)
        np.maximum.at(extreme, pair_sample, key)
        at = key >= extreme[pair_sample] - z
        rows, faces = pair_sample[at], face[at]
        need = friction(sign * ref.face_normals[faces] @ a)
        pick = np.lexsort((faces, need, rows))
        rows, faces, need = rows[pick], faces[pick], need[pick]
        head = np.ones(len(rows), bool)
        head[1:] = rows[1:] != rows[:-1]
        best_face = np.full(n, -1)
        best_mu = np.full(n, np.inf)
        best_face[rows[head]] = faces[head]
        best_mu[rows[head]] = need[head]
        groups = np.split(faces, np.flatnonzero(head)[1:]) if len(rows) else []
        all_faces = [()] * n
        for row, members in zip(rows[head], groups):
            all_faces[row] = tuple(sorted(set(members.tolist())))
        res.update({"face" + name: best_face, "mu" + name: best_mu,
                    "t" + name: np.where(np.isfinite(extreme), sign * extreme, np.nan),
                    "faces" + name: all_faces})
    res["mu"] = np.maximum(res["mu1"], res["mu2"])
    res["valid"] = (res["face1"] >= 0) & (res["face2"] >= 0) & np.isfinite(res["mu"])
    return res


def exact_intervals(ref, s, f, *, tol=1e-9):
    """Every maximal interval of constant contact faces, however narrow, exactly.

    The contact faces can change only at the heights where an edge or a vertex of
    the part meets the grasp half-plane (:meth:`RefPart.breakpoints`, from the
    edges' exact crossings); the axis line is cast (:func:`exact_cast`) at the middle
    of every gap between consecutive breakpoints wider than ``tol * scale``, and
    consecutive gaps with the same valid pair of faces form one interval.

    Returns a list of ``(lo, hi, mu, face1, face2)``.
    """
    lam_max = ref.lambda_max(f)
    breaks = np.concatenate([[0.0], ref.breakpoints(s, f), [lam_max]])
    breaks = breaks[np.concatenate([[True], np.diff(breaks) > tol * ref.scale])]
    mid = 0.5 * (breaks[1:] + breaks[:-1])
    r = exact_cast(ref, s, f, mid, tol=tol)
    out = []
    for k in range(len(mid)):
        if not r["valid"][k]:
            continue
        pair = (int(r["face1"][k]), int(r["face2"][k]))
        if out and out[-1][3:] == pair and abs(out[-1][1] - breaks[k]) <= tol * ref.scale:
            out[-1] = (out[-1][0], float(breaks[k + 1])) + out[-1][2:]
        else:
            out.append((float(breaks[k]), float(breaks[k + 1]), float(r["mu"][k])) + pair)
    return out
