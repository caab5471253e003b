"""Capture regions and quasi-static pose statistics (paper, Sec. 6).

The potential of a part resting on a table with gravity along the unit vector
``q`` (part frame, pointing down: a stable pose's outward hull normal) is the
COG's height above the table, the support function of the convex hull about
the COG::

    u(q) = max over hull vertices v of (v - com) . q

On the normal cone ("cell") of a hull vertex v, u is linear, its spherical
gradient ``v - u q``: steepest descent moves q along the great circle away from
the direction of v. Its minima are the stable faces' normals, its saddles lie
on the arcs of edges (the part balancing on an edge whose foot of the COG lies
inside it), its maxima at vertex directions.

Public API
----------
:func:`settle`
    Where steepest descent of u (quasi-static rolling, no inertia) takes each of
    many configurations: pose ids, vectorised. The flow is followed *exactly*,
    cell by cell: within a vertex cell along its great circle to the cell's
    boundary (closed form), across an edge into the next cell, or along an
    attractive edge arc (a valley the part rolls along on that edge) to a face
    normal, and from an unstable face on as the part rolls off it.
:func:`basin_probabilities`
    The areas of the gradient-flow basins / 4 pi (they partition the sphere).
    Integrated by :func:`settle` on a spherical Fibonacci lattice of
    ``n_samples`` points (equal-area, quasi-random): the error of an area
    fraction is about the basin boundary's length times the lattice spacing
    squared, well under 1e-3 at the default 2**16 points (tested against a
    closed form and brute-force descent).
:func:`capture_regions`
    For every stable pose f its capture region C(f) (Eq. 4): the component of
    {u < level} containing f, ``level`` the lowest saddle value at which that
    component meets another pose's component (a union-find over the edge
    saddles in increasing order). Its boundary is returned exactly as circular
    arcs of the circles {(v - com) . q = level}, each arc the part of such a
    circle inside v's cell that borders C(f); its area is the boundary integral
    of the arcs (Gauss-Legendre on each smooth arc: exact to ~1e-12 sr); its
    membership test is exact: ``u(q) < level`` and ``settle(q) == f`` (descent
    never climbs, so it stays in q's sublevel component, whose only minimum is
    f).
"""
from __future__ import annotations

import bisect
import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from .caching import CACHE
from .part import Part
from .types import Pose, readonly

__all__ = [
    "Arc",
    "CaptureRegion",
    "basin_probabilities",
    "capture_regions",
    "fibonacci_sphere",
    "potential",
    "saddles",
    "settle",
    "settle_path",
]

_PUSH = 1e-7  # radians: a start just off an unstable face, toward its roll-off vertex
PATH_STEP = np.pi / 90  # radians (2 degrees): settle_path's default spacing, smooth to animate


@dataclass(frozen=True)
class Arc:
    """A circular arc of C(f)'s boundary: {q : (vertex - com) . q = level}.

    ``vertex`` is the hull vertex (part frame); ``centre`` the unit direction
    of ``vertex - com`` and ``radius`` the arc's angular radius about it (so
    the circle is Eq. 4's, k = cos(radius) * centre); ``start`` and ``end`` are
    unit vectors on it, the region lying to the left going from start to end
    seen from outside the sphere (``start`` equal to ``end``: a whole circle).
    ``sweep`` is the angle the arc turns about ``centre`` (clockwise, radians).
    """

    vertex: np.ndarray
    centre: np.ndarray
    radius: float
    start: np.ndarray
    end: np.ndarray
    sweep: float

    def points(self, n: int = 32) -> np.ndarray:
        """``(n, 3)`` unit vectors along the arc, start to end."""
        return _arc_points(self, np.linspace(0.0, 1.0, n))


@dataclass(frozen=True)
class CaptureRegion:
    """C(f) for one stable pose (see the module docstring).

    ``level`` is None (and the region the whole sphere) for a part with one
    stable pose; ``saddle`` is the saddle direction (unit vector, part frame)
    at that level, ``area`` the region's area in steradians.
    """

    pose: int
    level: float | None
    saddle: np.ndarray | None
    area: float
    arcs: tuple[Arc, ...]
    _land: _Landscape = field(repr=False, compare=False, default=None)

    def contains(self, q, margin: float = 0.0) -> np.ndarray:
        """``(n,)`` bool: whether each configuration ``q`` (n, 3) lies in C(f).

        With ``margin`` (radians) > 0: inside by that margin in height, u(q) <
        level - R * margin with R the hull's radius about the COG (a tilt by
        ``margin`` changes u by at most R * margin, so such a q stays in C(f)
        under any error of up to ``margin``). A height, not an angle from the
        boundary, so that the region's cusp at its saddle keeps a neighbourhood.
        """
        q = _unit(np.atleast_2d(np.asarray(q, float)))
        if self.level is None:
            return np.ones(len(q), bool)
        below = self._land.potential(q) < self.level - self._land.radius * float(margin)
        out = np.zeros(len(q), bool)
        out[below] = self._land.settle(q[below]) == self.pose
        return out


def fibonacci_sphere(n: int) -> np.ndarray:
    """``(n, 3)`` unit vectors of the spherical Fibonacci lattice (equal-area cells)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    r = np.sqrt(1.0 - z * z)
    return np.c_[r * np.cos(phi), r * np.sin(phi), z]


def potential(part: Part, q) -> np.ndarray:
    """``(n,)`` u(q): the COG's height above the table with gravity along ``q`` (n, 3)."""
    return _landscape(part, None).potential(_unit(np.atleast_2d(np.asarray(q, float))))


def settle(part: Part, q, poses: tuple[Pose, ...] | None = None) -> np.ndarray:
    """``(n,)`` int: the pose id steepest descent of u takes each ``q`` (n, 3) to."""
    return _landscape(part, poses).settle(_unit(np.atleast_2d(np.asarray(q, float))))


def settle_path(part: Part, q, poses: tuple[Pose, ...] | None = None, *,
                step: float = PATH_STEP) -> np.ndarray:
    """The quasi-static settling roll from the configuration ``q`` (3,): ``(k, 3)``.

    Unit vectors (part frame) from ``q`` to the normal of the pose :func:`settle`
    gives, along the same exact flow: great circles away from a vertex's direction
    within its cell, along an edge's arc where the part rolls on that edge, and
    over an edge or off a vertex from an unstable face. Each piece is sampled at
    most ``step`` radians apart (fine enough to animate); u never increases along
    it except on the tolerance's width off an unlisted near-minimum face.
    """
    q = _unit(np.asarray(q, float).reshape(3))
    return readonly(_landscape(part, poses).path(q, float(step)))


def basin_probabilities(part: Part, poses: tuple[Pose, ...] | None = None, *,
                        method: str = "exact", n_samples: int = 2 ** 16) -> dict[int, float]:
    """The gradient-flow basin of each pose, as a share of the sphere: ``{pose id: p}``.

    They sum to 1 (the poses given count as the only minima; a face that is
    none of them hands its share on as the flow leaves it). ``method="exact"``
    integrates the basins' areas cell by cell (to float precision; see
    :meth:`_Landscape._basins`), falling back to the lattice where the hull
    could not be rebuilt from its planes; ``"lattice"`` counts :func:`settle`
    on a Fibonacci lattice of ``n_samples`` points (error about the basin
    boundary's length times the spacing squared: ~1e-4 at 2**16).
    """
    if method not in ("exact", "lattice"):
        raise ValueError(f"method must be 'exact' or 'lattice', not {method!r}")
    land = _landscape(part, poses)
    key = ("capture-basins", part.key, land.ids, method, n_samples)

    def compute():
        if method == "exact":
            areas = land.basin_areas()
            if areas is not None:
                return {i: a / (4 * np.pi) for i, a in areas.items()}
        dest = land.settle(fibonacci_sphere(n_samples))
        return {int(i): float(np.count_nonzero(dest == i)) / n_samples for i in land.ids}

    return CACHE.get_or_compute(key, compute)


def saddles(part: Part, poses: tuple[Pose, ...] | None = None) -> list[dict]:
    """The edge saddles of u: ``{"q", "value", "edge", "poses"}`` each, lowest first.

    ``poses`` are the ids the two downhill flows from the saddle settle on.
    """
    land = _landscape(part, poses)
    return [{"q": land.saddle_q[i], "value": float(land.saddle_u[i]),
             "edge": tuple(int(x) for x in land.saddle_edge[i]),
             "poses": tuple(int(x) for x in land.saddle_poses[i])}
            for i in range(len(land.saddle_u))]


def capture_regions(part: Part, poses: tuple[Pose, ...] | None = None) -> list[CaptureRegion]:
    """C(f) for every pose (default: :func:`planner.poses.stable_poses`), in pose order."""
    land = _landscape(part, poses)
    return CACHE.get_or_compute(("capture-regions", part.key, land.ids),
                                lambda: land.regions())


# --------------------------------------------------------------------------- internals

def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True).clip(1e-300)


def _landscape(part: Part, poses) -> _Landscape:
    if poses is None:
        from .poses import stable_poses

        poses = stable_poses(part)
    poses = tuple(poses)
    ids = tuple(p.id for p in poses)
    return CACHE.get_or_compute(("capture-landscape", part.key, ids),
                                lambda: _Landscape(part, poses))


class _Landscape:
    """The hull's cells, edges and faces, and the flow of u over them."""

    def __init__(self, part: Part, poses):
        from .hull import merge_faces
        from .poses import _across, _hull

        hull_vertices, tri, tri_n, tri_area = _hull(part)
        self._basin_cache = None    # (areas, cell_poses), on first use
        self._cell_low = None       # per cell, the lowest u on it (its lowest corner)
        self.ids = tuple(p.id for p in poses)
        self.pose_normal = {p.id: _unit(np.asarray(p.normal, float)) for p in poses}
        self.com = np.asarray(part.com, float)
        tri = np.asarray(tri, np.int64)
        tri_n = _unit(np.asarray(tri_n, float))
        labels = merge_faces(hull_vertices, tri, scale=part.scale, tol=part.tol)
        k = int(labels.max()) + 1
        normals = np.zeros((k, 3))
        np.add.at(normals, labels, tri_n * np.asarray(tri_area, float)[:, None])
        normals = _unit(normals)
        self.face_normals = normals
        V = np.asarray(hull_vertices, float) - self.com
        corner = np.einsum("tij,tj->ti", V[tri], normals[labels])
        offsets = (np.bincount(labels, weights=corner.sum(1), minlength=k)
                   / (3 * np.bincount(labels, minlength=k)).clip(1))
        cleaned = _clean_polytope(normals, offsets, 10 * part.tol.planar * part.scale)
        self.cleaned = cleaned is not None
        if cleaned is not None:
            V, tri, labels = cleaned
        self.V = V
        nv = len(V)
        self.Vn = np.linalg.norm(V, axis=1)
        self.Vhat = V / self.Vn[:, None].clip(1e-300)
        self.radius = float(self.Vn.max())
        # Which merged face is which pose: the same normal (poses are built from these).
        pose_of = np.full(k, -1, np.int64)
        for p in poses:
            j = int(np.argmax(normals @ np.asarray(p.normal, float)))
            pose_of[j] = p.id
        self.pose_of = pose_of

        # Directed edges v -> w of the hull triangles, each with its triangle.
        e_from = tri.reshape(-1)
        e_to = np.roll(tri, -1, axis=1).reshape(-1)
        e_tri = np.repeat(np.arange(len(tri)), 3)
        key = e_from * nv + e_to
        order = np.argsort(key)
        rkey = e_to * nv + e_from
        pos = np.clip(np.searchsorted(key[order], rkey), 0, len(order) - 1)
        rev_tri = np.where(key[order][pos] == rkey, e_tri[order][pos], -1)
        if np.any(rev_tri < 0):
            raise ValueError("convex hull is not closed")
        # Per vertex, padded neighbour slots: (nv, D).
        deg = np.bincount(e_from, minlength=nv)
        D = int(deg.max())
        o = np.argsort(e_from, kind="stable")
        slot = np.arange(len(o)) - (np.cumsum(deg) - deg)[e_from[o]]
        nbr = np.full((nv, D), -1, np.int64)
        nbr[e_from[o], slot] = e_to[o]
        # The two faces at the arc's ends: the triangle left of v -> w (n1) and
        # the one on the right (n2).
        t1 = np.full((nv, D), -1, np.int64)
        t2 = np.full((nv, D), -1, np.int64)
        t1[e_from[o], slot] = e_tri[o]
        t2[e_from[o], slot] = rev_tri[o]
        self.nbr, self.valid = nbr, nbr >= 0
        w = np.where(self.valid, nbr, 0)
        d = V[:, None, :] - V[w]                                   # v - w
        self.d = d
        vm = np.einsum("ij,ikj->ik", V, d)                        # v . (v - w)
        wm = -np.einsum("ikj,ikj->ik", V[w], d)                    # w . (w - v)
        l1 = labels[np.where(self.valid, t1, 0)]
        l2 = labels[np.where(self.valid, t2, 0)]
        # An edge inside a merged face (float noise split it) has no arc: the
        # flow that reaches it is at that face's normal. It "slides" there.
        self.attractive = self.valid & (((vm > 0) & (wm > 0)) | (l1 == l2))
        # The arc of edge (v, w): from n1 (angle 0) to n2 (angle S) in the plane
        # perpendicular to v - w; the COG's foot p on the edge's line at angle sp.
        # The arcs run between the merged faces' normals (a sliver triangle's
        # own normal is noise).
        n1, n2 = normals[l1], normals[l2]
        m = _unit(d)
        n1p = _unit(n1 - np.einsum("ikj,ikj->ik", n1, m)[..., None] * m)
        e2 = np.cross(m, n1p)
        if np.any(self.valid):
            flip = np.einsum("ikj,ikj->ik", e2, n2) < 0
            e2[flip] *= -1
        self.e1, self.e2 = n1p, e2
        self.S = np.arctan2(np.einsum("ikj,ikj->ik", n2, e2), np.einsum("ikj,ikj->ik", n2, n1p))
        den = np.einsum("ikj,ikj->ik", d, d).clip(1e-300)
        s = vm / den                                               # foot = v - s (v - w)
        self.foot = V[:, None, :] - s[..., None] * d
        self.sp = np.arctan2(np.einsum("ikj,ikj->ik", self.foot, e2),
                             np.einsum("ikj,ikj->ik", self.foot, n1p))
        self.end_label = np.stack([l1, l2], axis=-1)
        self.labels = labels
        self.vm, self.wm = vm, wm

        # Where each merged face sends the part: itself for a pose; otherwise
        # over the boundary edge or vertex nearest the COG's foot on its plane.
        distance = np.full(k, -np.inf)
        np.maximum.at(distance, labels, np.einsum("tij,tj->ti", V[tri], normals[labels]).max(1))
        self.face_distance = distance
        bnd_rev = _across(e_from, e_to, e_from, e_to, np.repeat(labels, 3))
        boundary = bnd_rev != np.repeat(labels, 3)
        nxt = np.arange(k)
        g = np.repeat(labels, 3)[boundary]
        P, Q = V[e_from[boundary]], V[e_to[boundary]]
        foot = normals[g] * distance[g, None]
        seg = Q - P
        tt = np.einsum("ij,ij->i", foot - P, seg) / np.einsum("ij,ij->i", seg, seg).clip(1e-300)
        tc = tt.clip(0.0, 1.0)
        near = P + tc[:, None] * seg
        gap = np.linalg.norm(foot - near, axis=1)
        inward = np.cross(normals[g], seg)
        inside = np.einsum("ij,ij->i", foot - P, inward) > 0
        push_q, push_face = [], []
        for f in range(k):
            if pose_of[f] >= 0:
                continue
            sel = np.flatnonzero(g == f)
            if not len(sel):
                continue
            if np.all(inside[sel]):  # a minimum that is not a listed pose: off its nearest edge
                j = sel[np.argmin(gap[sel])]
                nxt[f] = bnd_rev[boundary][j]
                continue
            j = sel[np.argmin(np.where(inside[sel], np.inf, gap[sel]))]
            if 1e-9 < tt[j] < 1 - 1e-9:
                nxt[f] = bnd_rev[boundary][j]   # rolls over that edge onto its neighbour
            else:
                direction = _unit(foot[j] - near[j])
                push_q.append(_unit(normals[f] + _PUSH * direction))
                push_face.append(f)
        self.face_next = nxt
        self.push_from = dict(zip(push_face, push_q))
        self.face_dest = None
        if push_q:
            reached = self._flow(np.array(push_q))
            nxt[np.array(push_face)] = reached
        dest = nxt.copy()
        for _ in range(int(np.ceil(np.log2(k + 1))) + 2):
            dest = dest[dest]
        self.face_dest = dest
        face_pose = np.where(pose_of[dest] >= 0, pose_of[dest], -1)
        # Where the flow stalls on a face that is no listed pose (on a broken
        # mesh a roll-off that comes back: float noise between the pose test's
        # margins and this hull), the solid-angle estimate's roll decides, so
        # that the listed poses' basins still partition the sphere.
        from .poses import hull_faces

        rolls = np.asarray(hull_faces(part)["rolls_to"])
        if len(rolls) == k:
            stuck = face_pose[dest] < 0
            fallback = np.where(rolls >= 0, pose_of[np.maximum(rolls, 0)], -1)
            face_pose[dest[stuck]] = fallback[stuck]
        self.face_pose = face_pose

        # Edge saddles: attractive edges whose foot direction lies inside the arc.
        sv, sk = np.nonzero(self.attractive & (np.arange(nv)[:, None] < w)
                            & (self.sp > 1e-12) & (self.sp < self.S - 1e-12))
        sq = _unit(self.foot[sv, sk])
        su = np.linalg.norm(self.foot[sv, sk], axis=1)
        # A foot hidden behind another part of the hull is no critical point.
        real = self.potential(sq) <= su * (1 + 1e-9) + 1e-12
        sv, sk, sq, su = sv[real], sk[real], sq[real], su[real]
        ends = self.face_pose[self.end_label[sv, sk]]
        order = np.argsort(su, kind="stable")
        self.saddle_q = readonly(sq[order])
        self.saddle_u = readonly(su[order])
        self.saddle_edge = np.stack([sv, nbr[sv, sk]], axis=1)[order]
        self.saddle_poses = ends[order]

    # ----------------------------------------------------------------- the flow

    def potential(self, q):
        return (q @ self.V.T).max(axis=1)

    def settle(self, q):
        return self.face_pose[self.face_dest[self._flow(q)]]

    def _step(self, c, x):
        """One piece of the flow in the cells ``c`` (m,) from ``x`` (m, 3): along the
        great circle ``cos(s) a + sin(s) b`` away from the vertex direction ``a``, from
        ``s = t0`` to ``t`` where it leaves the cell over the edge to neighbour slot ``j``.
        Returns ``(a, b, t0, t, j)``."""
        a = self.Vhat[c]
        b = x - np.einsum("ij,ij->i", x, a)[:, None] * a
        bn = np.linalg.norm(b, axis=1)
        at_top = bn < 1e-12   # at the vertex's direction: any way down
        if np.any(at_top):
            alt = np.cross(a[at_top], [0.5773502691896258, 0.5773502691896258,
                                       0.5773502691896258])
            alt[np.linalg.norm(alt, axis=1) < 1e-6] = np.cross(
                a[at_top][np.linalg.norm(alt, axis=1) < 1e-6], [1.0, 0.0, 0.0])
            b[at_top] = alt
            bn = np.linalg.norm(b, axis=1)
        b /= bn[:, None]
        t0 = np.arctan2(np.einsum("ij,ij->i", x, b), np.einsum("ij,ij->i", x, a))
        d = self.d[c]                                          # (m, D, 3)
        A = np.einsum("ikj,ij->ik", d, a)
        B = np.einsum("ikj,ij->ik", d, b)
        phi = np.arctan2(B, A)
        dt = np.mod(phi + np.pi / 2 - t0[:, None], 2 * np.pi)
        dt = np.where(dt > 1.5 * np.pi, 0.0, np.where(dt > np.pi, np.inf, dt))
        dt = np.where(self.valid[c] & (np.hypot(A, B) > 1e-15 * self.Vn[c, None]), dt, np.inf)
        j = np.argmin(dt, axis=1)
        t = t0 + dt[np.arange(len(c)), j]
        return a, b, t0, t, j

    def _slide_end(self, c, j, x):
        """Which end (0: n1, 1: n2) of the attractive arcs ``(c, j)`` the flow from
        ``x`` on them runs to, and the angle of ``x`` along them."""
        ang = np.arctan2(np.einsum("ij,ij->i", x, self.e2[c, j]),
                         np.einsum("ij,ij->i", x, self.e1[c, j]))
        return (ang >= self.sp[c, j]).astype(np.int64), ang

    def _flow(self, q):
        """Merged face label each q's descent first reaches (exactly, cell by cell)."""
        q = np.array(q, float)
        n = len(q)
        out = np.full(n, -1, np.int64)
        cell = np.argmax(q @ self.V.T, axis=1)
        active = np.arange(n)
        for _ in range(4 * len(self.V) + 8):
            if not len(active):
                break
            c, x = cell[active], q[active]
            a, b, _, t, j = self._step(c, x)
            x = np.cos(t)[:, None] * a + np.sin(t)[:, None] * b
            slide = self.attractive[c, j]
            # Attractive: along the arc, away from the foot's direction, to a face.
            if np.any(slide):
                cs, js = c[slide], j[slide]
                side, _ = self._slide_end(cs, js, x[slide])
                out[active[slide]] = self.end_label[cs, js, side]
            # Otherwise over the edge into the neighbour's cell.
            go = ~slide
            q[active[go]] = x[go]
            cell[active[go]] = self.nbr[c[go], j[go]]
            active = active[go]
        if len(active):  # cannot happen (u falls at every step); the face below, to be safe
            out[active] = np.argmax(q[active] @ self.face_normals.T, axis=1)
        return out

    def path(self, q, step):
        """``(k, 3)``: the configurations the flow from the unit vector ``q`` passes,
        great-circle pieces sampled at most ``step`` apart, ending at its pose's normal
        (or the face it stops on where that is no listed pose)."""
        q = np.asarray(q, float)
        pts = [q[None]]

        def great(a, b, s0, s1):
            k = max(1, int(np.ceil(abs(s1 - s0) / step)))
            s = np.linspace(s0, s1, k + 1)[1:]
            pts.append(np.cos(s)[:, None] * a + np.sin(s)[:, None] * b)

        def towards(x, y):
            """x to y along the shorter great circle."""
            w = y - (x @ y) * x
            wn = np.linalg.norm(w)
            if wn < 1e-15:
                pts.append(y[None])
                return
            great(x, w / wn, 0.0, float(np.arctan2(wn, x @ y)))
            pts[-1][-1] = y

        x = q
        c = int(np.argmax(self.V @ x))
        label = -1
        for _ in range(4 * len(self.V) + 8):
            a, b, t0, t, j = self._step(np.array([c]), x[None])
            a, b, t0, t, j = a[0], b[0], float(t0[0]), float(t[0]), int(j[0])
            great(a, b, t0, t)
            x = pts[-1][-1]
            if self.attractive[c, j]:
                side, ang = self._slide_end(np.array([c]), np.array([j]), x[None])
                side, ang = int(side[0]), float(ang[0])
                e1, e2 = self.e1[c, j], self.e2[c, j]
                great(e1, e2, ang, 0.0 if side == 0 else float(self.S[c, j]))
                label = int(self.end_label[c, j, side])
                towards(pts[-1][-1], self.face_normals[label])
                break
            c = int(self.nbr[c, j])
        else:
            label = int(np.argmax(self.face_normals @ x))
            towards(x, self.face_normals[label])
        # From a face that is no pose: over its edge onto the next face, or off its
        # vertex (the same rules as the flow's ``face_next``).
        for _ in range(len(self.face_normals) + 1):
            if self.pose_of[label] >= 0:
                break
            if label in self.push_from:
                pts.append(self.path(self.push_from[label], step))   # goes on to the end
                break
            nxt = int(self.face_next[label])
            if nxt == label:
                break
            towards(pts[-1][-1], self.face_normals[nxt])
            label = nxt
        return np.concatenate(pts)

    # ----------------------------------------------------------------- basins

    def basin_areas(self) -> dict[int, float] | None:
        """The exact area (sr) of every pose's basin (see :meth:`_basins`), or None."""
        return self._basins()[0]

    def cell_poses(self) -> list[set] | None:
        """Per hull vertex, the poses whose basins meet its cell (None: unknown)."""
        return self._basins()[1]

    def _basins(self):
        """``(areas, cell_poses)``: the exact area (sr) of every pose's gradient-flow basin, or None where the
        cells do not tile the sphere (then the caller falls back to the lattice).

        Within the cell of vertex v the flow runs along great circles away from
        v's direction a, so where a point goes depends only on its ray from a (the
        angle psi about a) and the cell splits into sectors. The cell's edges are
        *far* (the flow leaves over them: v . (v - w) > 0) or *near* (it enters);
        along a far edge the destination is piecewise constant: an attractive
        edge (the part rolls on it) sends each side of its saddle to one end's
        face, a crossing edge v -> w hands on the labels of w's near edge there.
        A crossing goes from the longer vertex to the shorter (|w|^2 <= v . w <
        |v|^2), so the cells are labelled in order of |v|. Each cell's area per
        label is then a sum of spherical triangles (a, x, y): plus those on its
        far edge pieces, minus those on its near edge pieces (a lies outside the
        cell then; the sectors are the differences of the two).
        """
        if self._basin_cache is None:
            self._basin_cache = self._compute_basins()
        return self._basin_cache

    def _compute_basins(self):
        if not self.cleaned:
            return None, None
        # Plain Python floats in the loop: it handles a few numbers per edge, where
        # numpy's per-call overhead would be most of the time.
        nv = len(self.V)
        pose_of_label = self.face_pose[self.face_dest]
        N = [tuple(x) for x in self.face_normals.tolist()]
        A = [tuple(x) for x in self.Vhat.tolist()]
        use = self.valid & (self.end_label[..., 0] != self.end_label[..., 1])
        kind = np.where(self.vm <= 0, 0, np.where(self.wm > 0, 1, 2))   # near, valley, crossing
        qs = (np.cos(self.sp)[..., None] * self.e1 + np.sin(self.sp)[..., None] * self.e2)
        vs, ks = np.nonzero(use)
        edges = [[] for _ in range(nv)]
        sp, S = self.sp[vs, ks], self.S[vs, ks]
        for v, w, i1, i2, c, s0, s1, sp_, S_, x in zip(
                vs.tolist(), self.nbr[vs, ks].tolist(), self.end_label[vs, ks, 0].tolist(),
                self.end_label[vs, ks, 1].tolist(), kind[vs, ks].tolist(),
                pose_of_label[self.end_label[vs, ks, 0]].tolist(),
                pose_of_label[self.end_label[vs, ks, 1]].tolist(),
                sp.tolist(), S.tolist(), qs[vs, ks].tolist()):
            if c == 0:
                edges[v].append((0, w, N[i1], N[i2]))
            elif c == 1:   # attractive: each side of the saddle to its end's pose
                if 0 < sp_ < S_:
                    x = tuple(x)
                    edges[v].append((1, ((N[i1], x, s0), (x, N[i2], s1))))
                else:          # the saddle off the arc: all of it to one end
                    edges[v].append((1, ((N[i1], N[i2], s1 if sp_ <= 0 else s0),)))
            else:
                edges[v].append((2, w))

        def dot(x, y):
            return x[0] * y[0] + x[1] * y[1] + x[2] * y[2]

        def cross(x, y):
            return (x[1] * y[2] - x[2] * y[1], x[2] * y[0] - x[0] * y[2],
                    x[0] * y[1] - x[1] * y[0])

        def unit(x):
            n = math.sqrt(dot(x, x))
            return (x[0] / n, x[1] / n, x[2] / n)

        ta, tb, tc, signs, labels = [], [], [], [], []
        cell_poses = [set() for _ in range(nv)]
        near_store: dict[tuple[int, int], list] = {}
        for v in np.argsort(self.Vn, kind="stable").tolist():
            a = A[v]
            far, near = [], []
            for e in edges[v]:
                if e[0] == 0:
                    near.append(e[1:])
                elif e[0] == 1:
                    far += e[1]
                else:
                    got = near_store.pop((e[1], v), None)
                    if got is None:
                        return None, None
                    far += got
            for x, y, lab in far:
                ta.append(a)
                tb.append(x)
                tc.append(y)
                signs.append(1.0)
                labels.append(lab)
                cell_poses[v].add(lab)
            if not near:
                continue
            # psi about a, from the direction of the cell's middle (a lies
            # outside the cell: the cell spans less than pi in psi).
            src = [(x, y) for x, y, _ in far] or [(x, y) for _, x, y in near]
            mid = (sum(x[0] + y[0] for x, y in src), sum(x[1] + y[1] for x, y in src),
                   sum(x[2] + y[2] for x, y in src))
            h = dot(mid, a)
            ex = unit((mid[0] - h * a[0], mid[1] - h * a[1], mid[2] - h * a[2]))
            ey = cross(a, ex)
            lo = sorted((min(math.atan2(dot(x, ey), dot(x, ex)),
                             math.atan2(dot(y, ey), dot(y, ex))), lab) for x, y, lab in far)
            starts = [p for p, _ in lo]
            labs = [lab for _, lab in lo]
            cuts = starts[1:]
            for w, n1, n2 in near:
                p1 = math.atan2(dot(n1, ey), dot(n1, ex))
                p2 = math.atan2(dot(n2, ey), dot(n2, ex))
                if p1 > p2:
                    p1, p2, n1, n2 = p2, p1, n2, n1
                inner = cuts[bisect.bisect_right(cuts, p1):bisect.bisect_left(cuts, p2)]
                pts = [n1]
                if inner:
                    plane = cross(n1, n2)
                    for c in inner:
                        d = (math.cos(c) * ex[0] + math.sin(c) * ey[0],
                             math.cos(c) * ex[1] + math.sin(c) * ey[1],
                             math.cos(c) * ex[2] + math.sin(c) * ey[2])
                        x = unit(cross(plane, cross(a, d)))
                        pts.append(x if dot(x, d) > 0 else (-x[0], -x[1], -x[2]))
                pts.append(n2)
                bounds = [p1, *inner, p2]
                pieces = []
                for j in range(len(pts) - 1):
                    m = 0.5 * (bounds[j] + bounds[j + 1])
                    lab = labs[max(0, bisect.bisect_right(starts, m) - 1)]
                    ta.append(a)
                    tb.append(pts[j])
                    tc.append(pts[j + 1])
                    signs.append(-1.0)
                    labels.append(lab)
                    pieces.append((pts[j], pts[j + 1], lab))
                near_store[(v, w)] = pieces
        if not ta:
            return None, None
        x, y, z = np.array(ta), np.array(tb), np.array(tc)
        num = np.abs(np.einsum("ij,ij->i", x, np.cross(y, z)))
        den = 1.0 + np.einsum("ij,ij->i", x, y) + np.einsum("ij,ij->i", y, z) \
            + np.einsum("ij,ij->i", z, x)
        signed = 2.0 * np.arctan2(num, den) * np.asarray(signs)
        # The cells tile the sphere: to float precision on a clean hull; a few
        # 1e-6 sr off where the rebuilt hull merged noise-close corners (its
        # tiny cells' corners are planes' normals, not quite their triangles').
        total = float(signed.sum())
        if abs(total - 4 * np.pi) > 1e-5 * 4 * np.pi:
            return None, None
        labels = np.asarray(labels)
        areas = {i: max(0.0, float(signed[labels == i].sum())) * 4 * np.pi / total
                 for i in self.ids}
        return areas, cell_poses

    # ----------------------------------------------------------------- regions

    def regions(self) -> list[CaptureRegion]:
        ids = list(self.ids)
        level = {i: None for i in ids}
        saddle = {i: None for i in ids}
        parent = {i: i for i in ids}

        def root(i):
            while parent[i] != i:
                parent[i] = parent[parent[i]]
                i = parent[i]
            return i

        members = {i: [i] for i in ids}
        for q, u, (a, b) in zip(self.saddle_q, self.saddle_u, self.saddle_poses):
            if a < 0 or b < 0:
                continue
            ra, rb = root(int(a)), root(int(b))
            if ra == rb:
                continue
            for i in members[ra] + members[rb]:
                if level[i] is None:
                    level[i], saddle[i] = float(u), readonly(q)
            parent[rb] = ra
            members[ra] += members.pop(rb)
        # Every region's candidate boundary pieces first, then one flow for all
        # their midpoints: a piece borders C(f) where the flow from it (it runs
        # straight down, away from the vertex's direction, below the level at
        # once) reaches f. No probe off the arc: a region of any width is found.
        # Only cells the pose's basin meets can hold C(f)'s boundary (C(f) lies
        # in the basin).
        cell_poses = self.cell_poses()
        todo = []
        for i in ids:
            if level[i] is not None:
                cells = None if cell_poses is None else np.array(
                    [i in labs for labs in cell_poses])
                todo += [(i, piece) for piece in self._circle_pieces(level[i], cells)]
        mids = np.array([piece[-1] for _, piece in todo]).reshape(-1, 3)
        dest = self.settle(mids) if len(mids) else np.zeros(0, np.int64)
        arcs = {i: [] for i in ids}
        for (i, piece), d in zip(todo, dest):
            if d == i:
                arcs[i].append(piece[0])
        out = []
        for i in ids:
            if level[i] is None:
                out.append(CaptureRegion(i, None, None, 4 * np.pi, (), self))
                continue
            region = CaptureRegion(i, level[i], saddle[i], 0.0, (), self)
            area = self._area(arcs[i], region)
            out.append(CaptureRegion(i, level[i], saddle[i], area, tuple(arcs[i]), self))
        return out

    def _circle_pieces(self, L, cells=None):
        """``[(Arc, midpoint)]``: the pieces of the circles {v . q = L} inside v's cell,
        split where the level set crosses itself (at saddles of this level)."""
        out = []
        # The circle meets v's cell only where the cell dips below L: at a corner
        # (u over a cell is lowest at one of its corners, the faces' normals).
        if self._cell_low is None:
            self._cell_low = np.where(
                self.valid, np.einsum("ij,ikj->ik", self.V,
                                      self.face_normals[self.end_label[..., 0]]),
                np.inf).min(axis=1)
        candidates = (self.Vn > L * (1 + 1e-12)) & (self._cell_low < L * (1 + 1e-9))
        if cells is not None:
            candidates &= cells
        at = np.abs(self.saddle_u - L) <= 1e-9 * L
        vs = np.flatnonzero(candidates)
        cs = self.Vhat[vs]
        cosrs = L / self.Vn[vs]
        rs = np.sqrt(np.clip(1 - cosrs * cosrs, 0.0, None))
        ref = np.where((np.abs(cs[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
        iis = _unit(np.cross(cs, ref))
        jjs = np.cross(cs, iis)
        d = self.d[vs]                                               # (m, D, 3)
        Cs = np.einsum("ikj,ij->ik", d, cosrs[:, None] * cs)
        Rcs = rs[:, None] * np.einsum("ikj,ij->ik", d, iis)
        Rss = rs[:, None] * np.einsum("ikj,ij->ik", d, jjs)
        Rs_ = np.hypot(Rcs, Rss)
        valid = self.valid[vs]
        # A constraint the whole circle breaks: it misses the cell.
        keep = ~np.any(valid & (Cs <= -Rs_), axis=1)
        for n in np.flatnonzero(keep):
            v, c, cosr, r, i, j = vs[n], cs[n], cosrs[n], rs[n], iis[n], jjs[n]
            k = cosr * c
            cut = valid[n] & (Cs[n] < Rs_[n])
            C, R, Rc, Rs = Cs[n, cut], Rs_[n, cut], Rcs[n, cut], Rss[n, cut]
            parts = [(0.0, 2 * np.pi)]
            for psi, alpha in zip(np.arctan2(Rs, Rc), np.arccos(np.clip(-C / R, -1.0, 1.0))):
                parts = _intersect(parts, psi - alpha, 2 * alpha)
                if not parts:
                    break
            parts = _join(parts)
            full = parts == [(0.0, 2 * np.pi)]
            # The boundary changes sides only where the level set crosses
            # itself: at saddles of exactly this level on the circle.
            on = at & (np.abs(self.saddle_q @ c - cosr) <= 1e-9)
            cuts = np.sort(np.mod(np.arctan2(self.saddle_q[on] @ j, self.saddle_q[on] @ i),
                                  2 * np.pi))
            parts = _split(parts, cuts)
            if len(cuts):
                full = False
            for lo, length in parts:
                if length < 1e-12:
                    continue
                mid = lo + length / 2
                qm = k + r * (np.cos(mid) * i + np.sin(mid) * j)
                # Region outside the cap: left of the arc when theta decreases.
                start = k + r * (np.cos(lo + length) * i + np.sin(lo + length) * j)
                end = start.copy() if full else k + r * (np.cos(lo) * i + np.sin(lo) * j)
                out.append((Arc(readonly(self.V[v] + self.com), readonly(c),
                                float(np.arccos(cosr)), readonly(start), readonly(end),
                                float(length)), qm))
        return out

    def _area(self, arcs, region):
        """Area to the left of the closed arcs: the boundary integral of (1 - cos theta) dphi
        about a pole outside the region (the highest vertex direction)."""
        if not arcs:
            return 0.0
        nodes, weights = np.polynomial.legendre.leggauss(24)
        # All arcs at once: each in pieces of at most 0.25 rad, 24 nodes a piece.
        sweep = np.array([arc.sweep for arc in arcs])
        n_pieces = np.maximum(1, np.ceil(sweep / 0.25).astype(np.int64))
        arc_of = np.repeat(np.arange(len(arcs)), n_pieces)
        piece = np.arange(len(arc_of)) - np.repeat(np.cumsum(n_pieces) - n_pieces, n_pieces)
        frac = ((nodes[None, :] + 1) / 2 + piece[:, None]) / n_pieces[arc_of, None]
        ws = (weights[None, :] / 2 / n_pieces[arc_of, None]).reshape(-1)
        c = np.array([arc.centre for arc in arcs])[arc_of]
        radius = np.array([arc.radius for arc in arcs])[arc_of]
        k = np.cos(radius)[:, None] * c
        i = _unit(np.array([arc.start for arc in arcs])[arc_of] - k)
        j = np.cross(c, i)
        th = -sweep[arc_of, None] * frac                              # (p, 24)
        r = np.sin(radius)[:, None, None]
        cos, sin = np.cos(th)[..., None], np.sin(th)[..., None]
        pts = (k[:, None] + r * (cos * i[:, None] + sin * j[:, None])).reshape(-1, 3)
        ders = (-sweep[arc_of, None, None] * r
                * (-sin * i[:, None] + cos * j[:, None])).reshape(-1, 3)
        # About the pose's normal where its antipode is far from the boundary: it
        # lies inside, and a tiny region's area comes without cancellation.
        pole = self.pose_normal[region.pose]
        if (pts @ -pole).max() > 1 - 0.05 or region.contains(-pole[None])[0]:
            for v in np.argsort(-self.Vn)[:8]:
                pole = self.Vhat[v]
                if (pts @ -pole).max() < 1 - 0.05:
                    break
        ex = _unit(np.cross(pole, [1.0, 0.0, 0.0] if abs(pole[0]) < 0.9 else [0.0, 1.0, 0.0]))
        ey = np.cross(pole, ex)
        x, y, z = pts @ ex, pts @ ey, pts @ pole
        dx, dy = ders @ ex, ders @ ey
        area = float(np.sum(ws * (x * dy - y * dx) / (1 + z)))
        if area < 0 and region.contains(pole[None])[0]:   # the pole inside after all
            area += 4 * np.pi
        return min(max(area, 0.0), 4 * np.pi)


def _cross(a, b):
    """a x b of two 3-vectors (np.cross costs 40 us a call)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                     a[0] * b[1] - a[1] * b[0]])


def _arc_points(arc: Arc, s, derivative=False):
    """Points of ``arc`` at fractions ``s`` from start to end (and d/ds)."""
    c = arc.centre
    k = np.cos(arc.radius) * c
    i = arc.start - k
    i = i / np.linalg.norm(i)
    j = np.cross(c, i)
    th = -arc.sweep * np.asarray(s, float)   # clockwise about c: region on the left
    r = np.sin(arc.radius)
    x = k + r * (np.cos(th)[:, None] * i + np.sin(th)[:, None] * j)
    if not derivative:
        return x
    dx = -arc.sweep * r * (-np.sin(th)[:, None] * i + np.cos(th)[:, None] * j)
    return x, dx


def _split(pieces, cuts):
    """Split angular intervals ``[(lo, length)]`` at the angles ``cuts`` (in [0, 2 pi))."""
    if len(cuts) and pieces == [(0.0, 2 * np.pi)]:
        pieces = [(float(cuts[0]), 2 * np.pi)]   # a whole circle: start at a cut
    out = []
    for lo, length in pieces:
        inner = [t for t in list(cuts) + [x + 2 * np.pi for x in cuts]
                 if lo + 1e-12 < t < lo + length - 1e-12]
        edges = [lo] + sorted(inner) + [lo + length]
        out += [(a, b - a) for a, b in itertools.pairwise(edges)]
    return out


def _intersect(pieces, lo, length):
    """Intersect angular intervals ``[(lo, length)]`` (lo in [0, 2 pi)) with one more."""
    two = 2 * np.pi
    lo = lo % two
    new = [(lo, min(length, two - lo))]
    if lo + length > two:
        new.append((0.0, lo + length - two))
    out = []
    for a, la in pieces:
        for b, lb in new:
            s, e = max(a, b), min(a + la, b + lb)
            if e > s:
                out.append((s, e - s))
    return sorted(out)


def _join(pieces, gap=1e-9):
    """Intervals in [0, 2 pi), those less than ``gap`` apart (a tangent constraint's
    float noise, or across 0 = 2 pi) made one."""
    two = 2 * np.pi
    out = []
    for lo, length in sorted(pieces):
        if out and lo - (out[-1][0] + out[-1][1]) < gap:
            out[-1] = (out[-1][0], max(out[-1][1], lo + length - out[-1][0]))
        else:
            out.append((lo, length))
    if len(out) > 1 and out[0][0] + two - (out[-1][0] + out[-1][1]) < gap:
        s, _ = out.pop()
        first = out.pop(0)
        out.append((s, first[0] + two - s + first[1]))
    if len(out) == 1 and out[0][1] > two - gap:
        out = [(0.0, two)]
    return out


def _clean_polytope(normals, offsets, eps):
    """The hull rebuilt from its merged faces' planes: ``(vertices, triangles, labels)``.

    The hull of an STL's float32 vertices has vertices a noise's width off the
    planes of its faces and sliver triangles whose own normals are noise, whose
    vertex cones would steer the flow. The polytope of the merged faces' planes
    (about the COG, at the origin), its corners closer than ``eps`` made one, is
    the part's hull to the tolerance without them. None where qhull refuses.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import ConvexHull, HalfspaceIntersection, QhullError, cKDTree

    if not len(offsets) or offsets.min() <= eps:
        return None
    try:
        pts = HalfspaceIntersection(np.c_[normals, -offsets], np.zeros(3)).intersections
        pairs = cKDTree(pts).query_pairs(eps, output_type="ndarray")
        n = len(pts)
        graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
        m, comp = connected_components(graph, directed=False)
        pts = np.stack([np.bincount(comp, weights=pts[:, i], minlength=m) for i in range(3)],
                       axis=1) / np.bincount(comp, minlength=m)[:, None]
        hull = ConvexHull(pts)
    except (QhullError, ValueError):
        return None
    used = np.unique(hull.simplices)
    remap = np.full(len(pts), -1, np.int64)
    remap[used] = np.arange(len(used))
    vertices = pts[used]
    tri = remap[hull.simplices]
    c = vertices[tri]
    out = np.einsum("ij,ij->i", np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]),
                    hull.equations[:, :3]) < 0
    tri[out] = tri[out][:, ::-1]
    # Each triangle lies on one of the planes, the one of the nearest normals its
    # corners fit best (a few candidates: all k planes cost t * k).
    near = cKDTree(normals).query(hull.equations[:, :3], k=min(8, len(normals)))[1]
    near = near.reshape(len(tri), -1)
    residual = np.abs(np.einsum("tij,tkj->tik", vertices[tri], normals[near])
                      - offsets[near][:, None, :]).max(axis=1)
    labels = near[np.arange(len(tri)), np.argmin(residual, axis=1)]
    return vertices, tri, labels
