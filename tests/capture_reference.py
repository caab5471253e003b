"""Brute-force reference for capture regions, basins and capturing pivot grasps.

Independent of the planner's capture code (``planner.capture`` is never imported): it
uses the planner only for the part (vertices, triangles, COG, merged-face labels) and
its stable poses, and :mod:`tests.reference` for ray casting. Everything here is
sampling with stated resolution; nothing is solved in closed form except the exact
saddle values of u (edges of the hull), which the sampled merge levels are snapped to,
and the maximum of u along an arc.

Conventions (NOTES, contract): the part frame is centred on the COG; a configuration
q is the gravity direction in the part frame; u(q) = max over hull vertices v of v.q.

- :func:`settle`: steepest descent of u on the sphere with steps of ``step`` radians
  along minus the min-norm element of the convex hull of the (nearly) active vertices'
  projected gradients (so the descent slides along creases: rolling over edges), until
  q is in a certified trap around a stable pose's normal (a cap whose boundary lies
  above a value that q is below). Vectorised over many q.
- :class:`CaptureRegions`: C(f), the component containing f of {u < level(f)}, with
  level(f) the lowest saddle value at which f's component meets another stable pose's.
  The sphere is sampled (Fibonacci points plus the pose normals, triangulated by their
  convex hull); each graph edge's weight is the exact maximum of u along its arc
  (:func:`arc_max`, per vertex a sinusoid), so a Kruskal sweep gives a rigorous upper
  bound U_f of level(f) (within about |grad u| h / 2 of it); level(f) is then the
  largest exact edge saddle value of the hull <= U_f at which the graph of arcs below
  it still keeps f apart from every other pose (the true level passes that test
  rigorously, so the result is >= the true level, and equal to it unless another saddle
  value lies within the sampling error above it with an unresolved neck).
  Membership is *certified*: q is a member iff a chain of arcs that stay strictly below
  the level (q to one of its nearest samples, or via a ring of points around it, then
  graph edges) joins it to f. This is conservative: points within about 1e-3 rad of the
  boundary, or in the cusps at a saddle, may be rejected, never wrongly accepted
  (given the level).
- :func:`capturing_cells`: for every ordered pair (s, f) of stable poses, the least
  friction over a dense sample of capturing grasps: directions phi of the (horizontal)
  axis in s's table plane, and axis points p on a grid in the plane perpendicular to
  it (disc of radius R around the COG); lambda = |p|, q = -p / |p|; the fingers' rays
  come from both sides along the axis (first hits), the friction is the larger of the
  two contacts' tan(angle(normal, axis)); a contact near a face boundary (shifted rays
  land on another face or elsewhere along the axis) is excluded, as the contract
  excludes contacts on edges; the grasp counts iff q is certified inside C(f) (the
  capture region, not the gradient-flow basin: only C(f) guarantees settling on f under
  any dissipative motion).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, minimum_spanning_tree
from scipy.spatial import ConvexHull, cKDTree

from tests.reference import GOLDEN, RefPart, friction

__all__ = [
    "CaptureRegions",
    "basin_probabilities",
    "box_basin_probabilities",
    "capture_region_member",
    "capturing_cells",
    "fibonacci_sphere",
    "settle",
]


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def fibonacci_sphere(n):
    """``n`` nearly uniform unit vectors (golden-angle spiral)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    t = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.column_stack([r * np.cos(t), r * np.sin(t), z])


def _hull(part):
    """Hull vertices relative to the COG, and the hull's (simplex) edges with their two
    facet normals."""
    pts = np.asarray(part.vertices, float) - np.asarray(part.com, float)
    hull = ConvexHull(pts)
    return pts[np.unique(hull.simplices)], hull


def _poses(part):
    from planner import stable_poses
    return stable_poses(part)


def _min_norm3(g):
    """Min-norm point of the convex hull of three vectors g (n, 3, 3) (rows: points)."""
    best = g[:, 0].copy()
    best_n = np.einsum("ij,ij->i", best, best)
    cands = [g[:, 1], g[:, 2]]
    for i, j in ((0, 1), (1, 2), (0, 2)):
        a, b = g[:, i], g[:, j]
        d = b - a
        dd = np.einsum("ij,ij->i", d, d)
        t = np.clip(-np.einsum("ij,ij->i", a, d) / np.where(dd > 0, dd, 1.0), 0.0, 1.0)
        cands.append(a + t[:, None] * d)
    for c in cands:
        cn = np.einsum("ij,ij->i", c, c)
        take = cn < best_n
        best[take], best_n[take] = c[take], cn[take]
    # Interior: the origin's projection onto the triangle's plane inside the triangle.
    e1, e2 = g[:, 1] - g[:, 0], g[:, 2] - g[:, 0]
    m = np.stack([e1, e2], axis=2)                          # (n, 3, 2)
    gram = np.einsum("nki,nkj->nij", m, m)
    det = gram[:, 0, 0] * gram[:, 1, 1] - gram[:, 0, 1] ** 2
    rhs = -np.einsum("nki,nk->ni", m, g[:, 0])
    ok = det > 1e-24 * (np.einsum("nij->n", np.abs(gram)) ** 2 + 1e-300)
    safe = np.where(ok, det, 1.0)
    x = (gram[:, 1, 1] * rhs[:, 0] - gram[:, 0, 1] * rhs[:, 1]) / safe
    y = (gram[:, 0, 0] * rhs[:, 1] - gram[:, 0, 1] * rhs[:, 0]) / safe
    inside = ok & (x >= 0) & (y >= 0) & (x + y <= 1)
    p = g[:, 0] + x[:, None] * e1 + y[:, None] * e2
    pn = np.einsum("ij,ij->i", p, p)
    take = inside & (pn < best_n)
    best[take] = p[take]
    return best


def settle(part, q, *, step=2e-3, max_steps=None, chunk=20000):
    """Where the part released quasi-statically with gravity ``q`` (part frame) comes to
    rest: index into ``stable_poses(part)`` (0-based), -1 where the descent did not
    reach a stable pose within ``max_steps`` (it stalled on a critical point). The
    descent stops once q is in a pose's trap (:func:`_traps`), from which every descent
    ends on that pose.

    Parameters
    ----------
    part : planner.Part
    q : (n, 3) or (3,) float, any length
    step : float
        Descent step in radians; the basin boundaries are resolved to about this.
    """
    verts, _ = _hull(part)
    normals = np.array([p.normal for p in _poses(part)], float)
    R = float(np.linalg.norm(verts, axis=1).max())
    q = np.atleast_2d(_unit(q))
    if max_steps is None:
        max_steps = int(4 * math.pi / step)
    out = np.full(len(q), -1)
    rho, cap = _traps(verts, normals, R)
    near = np.cos(rho)
    eps = 2.0 * step * R
    k = min(3, len(verts))
    for lo in range(0, len(q), chunk):
        x = q[lo:lo + chunk].copy()
        idx = np.arange(lo, lo + len(x))
        for _ in range(max_steps):
            close = x @ normals.T
            vals = x @ verts.T
            u = vals.max(axis=1)
            trapped = (close >= near) & (u[:, None] < cap)
            hit = trapped.any(axis=1)
            if hit.any():
                out[idx[hit]] = trapped[hit].argmax(axis=1)
                x, idx, vals = x[~hit], idx[~hit], vals[~hit]
            if not len(x):
                break
            top = np.argpartition(-vals, k - 1, axis=1)[:, :k]
            tv = np.take_along_axis(vals, top, axis=1)
            u = tv.max(axis=1)
            first = top[np.arange(len(x)), tv.argmax(axis=1)]
            active = tv >= (u - eps)[:, None]
            chosen = np.where(active, top, first[:, None])
            v = verts[chosen]                                          # (n, k, 3)
            grad = v - np.einsum("nkj,nj->nk", v, x)[:, :, None] * x[:, None, :]
            if k < 3:
                grad = np.concatenate([grad, grad[:, :1].repeat(3 - k, axis=1)], axis=1)
            d = _min_norm3(grad)
            dn = np.linalg.norm(d, axis=1)
            move = dn > 1e-12 * R
            x[move] -= step * d[move] / dn[move, None]
            x /= np.linalg.norm(x, axis=1, keepdims=True)
    return out


def _traps(verts, normals, R, rho=0.05, n=720):
    """Per stable pose a trap: the cap of angular radius rho_f around its normal and a
    value cap_f such that the component of {u < cap_f} containing the normal lies inside
    the cap (u on the cap's boundary circle exceeds cap_f, checked on ``n`` points with
    the Lipschitz slack), so a descent that enters {angle < rho_f, u < cap_f} ends there."""
    rhos, caps = [], []
    for nrm in normals:
        e1 = _unit(np.cross(nrm, [1.0, 0, 0] if abs(nrm[0]) < 0.9 else [0, 1.0, 0]))
        e2 = np.cross(nrm, e1)
        t = np.linspace(0, 2 * math.pi, n, endpoint=False)
        u0 = (verts @ nrm).max()
        r = rho
        for _ in range(30):
            circle = (math.cos(r) * nrm + math.sin(r) * (np.cos(t)[:, None] * e1
                                                         + np.sin(t)[:, None] * e2))
            low = (circle @ verts.T).max(axis=1).min() - R * math.sin(r) * math.pi / n
            if low > u0 + 1e-9 * R:
                break
            r *= 0.5
        rhos.append(r)
        caps.append(max(low, u0))
    return np.array(rhos), np.array(caps)


def basin_probabilities(part, n=20000, *, step=2e-3):
    """Areas of the gradient-flow basins / 4 pi, by settling ``n`` Fibonacci points;
    the last entry is the share that stalled (should be 0)."""
    lab = settle(part, fibonacci_sphere(n), step=step)
    m = len(_poses(part))
    counts = np.bincount(lab + 1, minlength=m + 1)
    return np.concatenate([counts[1:], counts[:1]]) / n


def _tri_area(a, b, c):
    """Area of the spherical triangle of unit vectors (Van Oosterom-Strackee)."""
    num = abs(np.dot(a, np.cross(b, c)))
    den = 1 + a @ b + b @ c + c @ a
    return 2 * math.atan2(num, den)


def box_basin_probabilities(half):
    """Closed form of a box's basin probabilities for faces +-x, +-y, +-z (each pair
    equal), COG at its centre, half-extents ``half`` = (A, B, C).

    In the octant of vertex h = (A, B, C), u(q) = h.q, whose gradient flow runs along
    great circles away from h; it reaches a crease (edge arc) and slides along it to a
    face, on the side of the crease's saddle (the direction (A, B, 0) etc.). So the
    basin of +x in the octant is the spherical quadrilateral x, (A,B,0), h, (A,0,C);
    a face's basin is four of them."""
    h = np.asarray(half, float)
    out = []
    for i in range(3):
        j, k = [a for a in range(3) if a != i]
        e = np.eye(3)[i]
        sj = h * (np.arange(3) != k)     # saddle towards j (k-th component 0)
        sk = h * (np.arange(3) != j)
        hh = _unit(h)
        area = _tri_area(e, _unit(sj), hh) + _tri_area(e, hh, _unit(sk))
        out.append(4 * area / (4 * math.pi))
    return np.array(out)


def _exact_saddles(verts, hull):
    """Exact saddle values of u: for every hull edge between facets with different
    normals, the distance from the COG to the edge line, where its foot lies strictly
    inside the edge and its direction strictly between the two facets' normals."""
    pts = hull.points
    eq = hull.equations[:, :3]
    vals = []
    for f, nbrs in enumerate(hull.neighbors):
        for slot, g in enumerate(nbrs):
            if g < f or np.linalg.norm(eq[f] - eq[g]) < 1e-6:   # coplanar (noise)
                continue
            e = [hull.simplices[f][m] for m in range(3) if m != slot]
            v1, v2 = pts[e[0]], pts[e[1]]
            d = v2 - v1
            t = -(v1 @ d) / (d @ d)
            if not 1e-9 < t < 1 - 1e-9:
                continue
            w = v1 + t * d
            # w = alpha n_f + beta n_g with alpha, beta > 0
            gram = np.array([[eq[f] @ eq[f], eq[f] @ eq[g]], [eq[f] @ eq[g], eq[g] @ eq[g]]])
            ab = np.linalg.lstsq(gram, [w @ eq[f], w @ eq[g]], rcond=None)[0]
            if (ab > 1e-9 * np.linalg.norm(w)).all():
                vals.append(float(np.linalg.norm(w)))
    return np.array(sorted(vals))


def arc_max(verts, q1, q2, chunk=4096):
    """Exact maximum of u(q) = max_v v.q along the short great-circle arcs from q1 to q2
    (n, 3): per vertex, v.q(theta) = A cos(theta) + B sin(theta) has its maximum
    sqrt(A^2 + B^2) at atan2(B, A) when that lies on the arc, else at an end."""
    q1, q2 = np.atleast_2d(q1), np.atleast_2d(q2)
    out = np.empty(len(q1))
    for lo in range(0, len(q1), chunk):
        a, b = q1[lo:lo + chunk], q2[lo:lo + chunk]
        c = np.clip(np.einsum("ij,ij->i", a, b), -1.0, 1.0)
        d = np.arccos(c)
        w = b - c[:, None] * a
        wn = np.linalg.norm(w, axis=1)
        w = w / np.where(wn > 0, wn, 1.0)[:, None]
        A, B = a @ verts.T, w @ verts.T
        theta = np.arctan2(B, A)
        on = (theta >= 0) & (theta <= d[:, None])
        ends = np.maximum(A, b @ verts.T)
        out[lo:lo + chunk] = np.where(on, np.hypot(A, B), ends).max(axis=1)
    return out


class CaptureRegions:
    """Sampled capture regions of a part's stable poses (see the module docstring).

    Attributes: ``points`` (N, 3) samples (the pose normals last), ``u`` their values,
    ``levels`` (m,) level(f) (snapped to an exact saddle value; inf for a single pose),
    ``sampled_levels`` (before snapping), ``h`` the longest graph edge (radians),
    ``inside`` (m, N) the certified members among the samples, ``R``.
    """

    def __init__(self, part, n=40000):
        self.verts, hull = _hull(part)
        self.poses = _poses(part)
        self.normals = np.array([p.normal for p in self.poses], float)
        self.R = float(np.linalg.norm(self.verts, axis=1).max())
        pts = np.vstack([fibonacci_sphere(n), self.normals])
        self.points = pts
        self.u = self.potential(pts)
        tri = ConvexHull(pts).simplices
        e = np.unique(np.sort(tri[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1), axis=0)
        self.edges = e
        self.edge_len = np.arccos(np.clip(np.einsum("ij,ij->i", pts[e[:, 0]], pts[e[:, 1]]),
                                          -1, 1))
        self.h = float(self.edge_len.max())
        m = len(self.poses)
        pose_pts = np.arange(n, n + m)
        # Edge weight: the exact maximum of u along the edge's arc, so a merge at w is a
        # real path below w: the sweep's merge value U_f >= level(f) (and within about
        # |grad u| h / 2 of it: the best arc crosses the ridge near the saddle).
        w_cert = arc_max(self.verts, pts[e[:, 0]], pts[e[:, 1]])
        self.w = w_cert
        self.sampled_levels = self._merge_levels(pose_pts, w_cert)
        self.saddles = saddles = _exact_saddles(self.verts, hull)
        # level(f) is an exact saddle value in (.., U_f]; take the largest one at which
        # the certified graph still keeps f apart from every other pose (the true level
        # does, rigorously: arcs strictly below it cannot join two of its components).
        levels = self.sampled_levels.copy()
        self.snapped = np.zeros(m, bool)
        for i, top in enumerate(self.sampled_levels):
            if not np.isfinite(top):
                continue
            for c in saddles[saddles <= top + 1e-12 * self.R][::-1]:
                lab = self._labels(c)
                if not np.isin(lab[np.delete(pose_pts, i)], lab[pose_pts[i]]).any():
                    levels[i], self.snapped[i] = c, True
                    break
            else:
                raise AssertionError(f"pose {i}: no exact saddle value below the sampled "
                                     f"merge level {top}")
        self.levels = levels
        self.inside = np.zeros((m, len(pts)), bool)
        for i in range(m):
            if not np.isfinite(levels[i]):
                self.inside[i] = True
                continue
            lab = self._labels(levels[i])
            self.inside[i] = (lab == lab[pose_pts[i]]) & (self.u < levels[i])
        self.tree = cKDTree(pts)

    def potential(self, q):
        return (np.atleast_2d(q) @ self.verts.T).max(axis=1)

    def _labels(self, level):
        """Components of the certified graph (arcs with max u < level)."""
        e = self.edges
        keep = self.w < level
        graph = coo_matrix((np.ones(keep.sum()), (e[keep, 0], e[keep, 1])),
                           shape=(len(self.points),) * 2)
        return connected_components(graph, directed=False)[1]

    def _merge_levels(self, pose_pts, w):
        """Kruskal sweep over the sample graph with edge weights ``w``: the value at
        which each pose's component first meets another pose's."""
        e = self.edges
        shift = w - w.min() + 1.0                      # positive weights for the MST
        n = len(self.points)
        mst = minimum_spanning_tree(coo_matrix((shift, (e[:, 0], e[:, 1])), shape=(n, n)))
        mst = mst.tocoo()
        order = np.argsort(mst.data)
        parent = np.arange(n)

        def find(x):
            while parent[x] != x:
                parent[x] = parent[parent[x]]
                x = parent[x]
            return x

        holds = {int(p): {k} for k, p in enumerate(pose_pts)}
        levels = np.full(len(pose_pts), np.inf)
        base = w.min() - 1.0
        for i in order:
            a, b = find(mst.row[i]), find(mst.col[i])
            if a == b:
                continue
            ha, hb = holds.pop(a, set()), holds.pop(b, set())
            if ha and hb:
                for k in ha | hb:
                    if not np.isfinite(levels[k]):
                        levels[k] = mst.data[i] + base
            parent[b] = a
            if ha | hb:
                holds[a] = ha | hb
        return levels

    def member(self, f, q, *, neighbours=8, refine=True):
        """Certified q in C(f): (n,) bool for (n, 3) q (f: 0-based pose index).

        With ``refine``, a q that no arc to its nearest samples certifies (close to the
        boundary, in a corner of the region) gets a second chance through 96 points
        around it within 1.5 sample spacings that are certified themselves."""
        out = self._member(f, q, neighbours)
        if refine and not out.all():
            q = np.atleast_2d(_unit(q))
            miss = np.flatnonzero(~out)
            out[miss] = self._member_by_descent(f, q[miss], neighbours)
            rng = np.random.default_rng(0)
            for i in np.flatnonzero(~out):
                if self.potential(q[i])[0] >= self.levels[f]:
                    continue
                t = _unit(np.cross(q[i], rng.normal(size=(96, 3))))
                r = rng.uniform(0.05, 1.5, 96) * self.h
                ring = _unit(q[i] * np.cos(r)[:, None] + t * np.sin(r)[:, None])
                ok = self._member(f, ring, neighbours)
                if ok.any():
                    arcs = arc_max(self.verts, np.repeat(q[i][None], ok.sum(), 0), ring[ok])
                    out[i] = bool((arcs < self.levels[f]).any())
        return out

    def _member_by_descent(self, f, q, neighbours, steps=60):
        """q joined to a certified point by a chain of descent steps whose arcs stay
        strictly below the level (exact :func:`arc_max` per step): a point just inside
        the boundary (near a saddle's cusp too) walks inward until it certifies."""
        level = self.levels[f]
        x = np.atleast_2d(q).copy()
        alive = self.potential(x) < level
        ok = np.zeros(len(x), bool)
        shrink = np.ones(len(x))                             # halved after a failed step
        for _ in range(steps):
            idx = np.flatnonzero(alive & ~ok)
            if not len(idx):
                break
            ok[idx] = self._member(f, x[idx], neighbours)
            idx = idx[~ok[idx]]
            if not len(idx):
                break
            xs = x[idx]
            vals = xs @ self.verts.T
            u = vals.max(axis=1)
            k = min(3, len(self.verts))
            top = np.argsort(-vals, axis=1)[:, :k]
            tv = np.take_along_axis(vals, top, axis=1)
            slack = level - u
            active = tv >= (u - 0.5 * slack)[:, None]
            chosen = np.where(active, top, top[:, :1])
            v = self.verts[chosen]
            grad = v - np.einsum("nkj,nj->nk", v, xs)[:, :, None] * xs[:, None, :]
            if k < 3:
                grad = np.concatenate([grad, grad[:, :1].repeat(3 - k, axis=1)], axis=1)
            d = _min_norm3(grad)
            dn = np.linalg.norm(d, axis=1)
            moving = dn > 1e-12 * self.R
            h = np.clip(4 * slack / self.R, 1e-7, 0.02) * shrink[idx]
            y = _unit(xs - (h / np.where(moving, dn, 1.0))[:, None] * d)
            below = moving & (arc_max(self.verts, xs, y) < level)
            x[idx[below]] = y[below]
            shrink[idx[below]] = 1.0
            shrink[idx[~below]] *= 0.25
            alive[idx[~moving | (shrink[idx] < 1e-4)]] = False   # stuck: not certified
        return ok

    def _member(self, f, q, neighbours):
        q = np.atleast_2d(_unit(q))
        level = self.levels[f]
        if not np.isfinite(level):
            return np.ones(len(q), bool)
        uq = self.potential(q)
        out = np.zeros(len(q), bool)
        todo = np.flatnonzero(uq < level)
        if not len(todo):
            return out
        _, nb = self.tree.query(q[todo], k=neighbours)
        for col in range(neighbours):
            rest = todo[~out[todo]]
            if not len(rest):
                break
            x = self.points[nb[~out[todo], col]]
            ok = self.inside[f, nb[~out[todo], col]]
            qq = q[rest]
            near = np.einsum("ij,ij->i", qq, x) > 0
            good = ok & near & (arc_max(self.verts, qq, x) < level)
            out[rest[good]] = True
        return out

    def cap_radius(self, f):
        """Angular radius of the largest cap about pose f's normal whose samples are all
        certified members of C(f)."""
        out = ~self.inside[f]
        if not out.any():
            return math.pi
        return float(np.arccos(np.clip(self.points[out] @ self.normals[f], -1, 1)).min())

    def approx_member(self, f, q):
        """Fast prefilter: u(q) < level and the nearest sample is a certified member."""
        q = np.atleast_2d(q)
        _, nb = self.tree.query(q, k=1)
        return (self.potential(q) < self.levels[f]) & self.inside[f, nb]


_CACHE: dict = {}


def regions(part, n=40000) -> CaptureRegions:
    key = (part.key, n)
    if key not in _CACHE:
        _CACHE.clear()
        _CACHE[key] = CaptureRegions(part, n)
    return _CACHE[key]


def capture_region_member(part, f, q, *, n=40000, refine=True):
    """Certified membership of configurations q (n, 3) in C(f), f a 0-based index into
    ``stable_poses(part)``; resolution: ``n`` sphere samples (edge <= ~4.6/sqrt(n) rad;
    with ``refine``, points 1e-3 rad inside the boundary away from saddles certify)."""
    return regions(part, n).member(f, q, refine=refine)


# --------------------------------------------------------------------------------------
# Capturing grasps


def _cast_first(ref, origins, a_dirs):
    """First hit along each ray: triangle (-1 miss) and the ray parameter (float64
    re-intersection with the triangle's plane)."""
    tri = ref.intersector.intersects_first(origins, a_dirs)
    hit = tri >= 0
    safe = np.where(hit, tri, 0)
    n = ref.tri_normals[safe]
    den = np.einsum("ij,ij->i", n, a_dirs)
    v0 = ref.vertices[ref.triangles[safe, 0]]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.einsum("ij,ij->i", n, v0 - origins) / den
    ok = hit & (np.abs(den) > 1e-12) & np.isfinite(t)
    return np.where(ok, tri, -1), np.where(ok, t, np.nan)


def _start_samples(ref, s, n_phi, n_grid):
    """Cast the fingers' rays for all (phi, p) of start pose s (part frame centred on
    the COG). Returns dict of flat arrays."""
    s = _unit(s)
    e1 = _unit(np.cross(s, [1.0, 0.0, 0.0] if abs(s[0]) < 0.9 else [0.0, 1.0, 0.0]))
    e2 = np.cross(s, e1)
    R = ref.radius
    far = 1.05 * R + 0.01 * ref.scale
    i = np.arange(n_phi)
    phi = math.pi * (i + 0.1 + 0.8 * np.mod(0.5 + i * GOLDEN, 1.0)) / n_phi
    a = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2           # (P, 3)
    b = np.cross(a, s)                                                   # (P, 3) unit
    delta = 2 * R / n_grid
    g = -R + delta * (np.arange(n_grid) + 0.5)
    x, y = np.meshgrid(g, g, indexing="ij")
    x, y = x.ravel(), y.ravel()
    # per-phi golden jitter of the grid, so that axis-aligned features are not hit on
    # rational positions
    jx = delta * (np.mod(i * GOLDEN * 7.0, 1.0) - 0.5) * 0.8
    jy = delta * (np.mod(i * GOLDEN * 13.0, 1.0) - 0.5) * 0.8
    X = x[None] + jx[:, None]
    Y = y[None] + jy[:, None]
    keep = X * X + Y * Y < R * R
    pi = np.nonzero(keep)[0]
    X, Y = X[keep], Y[keep]
    p = X[:, None] * s + Y[:, None] * b[pi]
    A = a[pi]
    tri1, t1 = _cast_first(ref, p + far * A, -A)       # finger from +inf along a
    tri2, t2 = _cast_first(ref, p - far * A, A)        # finger from -inf
    valid = (tri1 >= 0) & (tri2 >= 0)
    f1 = np.where(tri1 >= 0, ref.face_ids[np.where(tri1 >= 0, tri1, 0)], -1)
    f2 = np.where(tri2 >= 0, ref.face_ids[np.where(tri2 >= 0, tri2, 0)], -1)
    c1 = np.where(valid, np.einsum("ij,ij->i", ref.face_normals[np.maximum(f1, 0)], A), 0)
    c2 = np.where(valid, -np.einsum("ij,ij->i", ref.face_normals[np.maximum(f2, 0)], A), 0)
    mu = np.where(valid, np.maximum(friction(c1), friction(c2)), np.inf)
    lam = np.linalg.norm(p, axis=1)
    q = -p / lam[:, None]
    par = np.linalg.norm(np.cross(s, q), axis=1) < 1e-9
    mu[par] = np.inf
    return {"p": p, "a": A, "phi": phi[pi], "q": q, "lam": lam, "mu": mu,
            "face1": f1, "face2": f2, "t1": far - t1, "t2": t2 - far, "b": b[pi],
            "s": s, "delta": delta}


def _solid(ref, smp, rows, rel=1e-4):
    """Both contacts of the samples ``rows`` are away from face boundaries: rays shifted
    by +-rel * scale across the axis (along s and along b) land on the same faces at
    nearly the same axis position (the contract's edge rule: no contacts on edges)."""
    d = rel * ref.scale
    far = 1.05 * ref.radius + 0.01 * ref.scale
    ok = np.ones(len(rows), bool)
    p, A, s, b = smp["p"][rows], smp["a"][rows], smp["s"], smp["b"][rows]
    for off in (d * s[None, :] + 0 * b, -d * s[None, :] + 0 * b, d * b, -d * b):
        pp = p + off
        for sign, face, t0 in ((1.0, smp["face1"][rows], smp["t1"][rows]),
                               (-1.0, smp["face2"][rows], smp["t2"][rows])):
            tri, t = _cast_first(ref, pp + sign * far * A, -sign * A)
            f = np.where(tri >= 0, ref.face_ids[np.maximum(tri, 0)], -1)
            tt = sign * (far - t)
            ok &= (f == face) & (np.abs(tt - t0) < 1e-2 * ref.scale)
    return ok


def capturing_cells(part, *, n_phi=120, n_grid=40, n_sphere=40000, pairs=None):
    """Least friction of sampled capturing grasps for every ordered pair of stable
    poses (0-based indices), anti-parallel pairs included.

    Resolution: axis directions every pi / n_phi (golden-jittered), axis points on a
    grid of spacing 2 R / n_grid (R: the hull's radius about the COG), capture regions
    at ``n_sphere`` samples. Returns {(si, fi): dict} with ``mu`` (inf: none found),
    ``accessible`` (some valid capturing grasp found), and for the best grasp ``q``,
    ``axis`` (a = s x q / |s x q|), ``lam``, ``p1``, ``p2`` (file frame: p1 the contact
    of the finger from +inf along ``axis``), ``faces``, ``phi``.
    """
    ref = RefPart(part.vertices, part.triangles, part.com, part.face_ids)
    reg = regions(part, n_sphere)
    m = len(reg.poses)
    out = {}
    wanted = pairs if pairs is not None else [(i, j) for i in range(m) for j in range(m)
                                              if i != j]
    for si in sorted({i for i, _ in wanted}):
        smp = _start_samples(ref, reg.normals[si], n_phi, n_grid)
        finite = np.flatnonzero(np.isfinite(smp["mu"]))
        u_fin = reg.potential(smp["q"][finite])
        _, nb_fin = reg.tree.query(smp["q"][finite], k=1)
        for fi in [j for i, j in wanted if i == si]:
            # prefilter (as approx_member), certified below
            cand = finite[(u_fin < reg.levels[fi]) & reg.inside[fi, nb_fin]]
            cand = cand[np.argsort(smp["mu"][cand], kind="stable")]
            best = None
            for lo in range(0, len(cand), 256):
                rows = cand[lo:lo + 256]
                good = reg.member(fi, smp["q"][rows]) & _solid(ref, smp, rows)
                if good.any():
                    best = rows[np.argmax(good)]
                    break
            if best is None:
                out[(si, fi)] = {"mu": math.inf, "accessible": False}
                continue
            s, q = reg.normals[si], smp["q"][best]
            axis = _unit(np.cross(s, q))
            sign = 1.0 if axis @ smp["a"][best] > 0 else -1.0
            p = smp["p"][best]
            A = smp["a"][best]
            c1 = p + smp["t1"][best] * A
            c2 = p + smp["t2"][best] * A
            p1, p2 = (c1, c2) if sign > 0 else (c2, c1)
            faces = ((int(smp["face1"][best]), int(smp["face2"][best])) if sign > 0
                     else (int(smp["face2"][best]), int(smp["face1"][best])))
            out[(si, fi)] = {"mu": float(smp["mu"][best]), "accessible": True, "q": q,
                             "axis": axis, "lam": float(smp["lam"][best]),
                             "p1": p1 + ref.com, "p2": p2 + ref.com, "faces": faces,
                             "phi": float(smp["phi"][best])}
    return out


def solid_angle_probabilities(part, *, step=2e-3):
    """The solid-angle estimate (contract's ``probability_solid_angle``): each hull
    facet's solid angle seen from the COG / 4 pi, given to the pose that steepest descent
    from the facet's normal reaches (a stable facet's normal is its own pose)."""
    _, hull = _hull(part)
    pts = hull.points
    omega = np.array([_tri_area(*_unit(pts[s])) for s in hull.simplices])
    lab = settle(part, hull.equations[:, :3], step=step)
    m = len(_poses(part))
    return np.bincount(np.where(lab >= 0, lab, m), weights=omega, minlength=m + 1)[:m] / (
        4 * math.pi)


def check_capturing_grasp(part, si, fi, grasp, *, n_sphere=40000, mu_slack=1e-6):
    """Problems (list of str) of a capturing grasp for s -> f (0-based pose indices):
    ``grasp`` has ``q``, ``axis``, ``lam``, ``p1``, ``p2`` (file frame) and ``mu``
    (the friction it claims to need). Checks: q certified strictly inside C(f) and not
    parallel to s; axis = s x q / |s x q|; p1 / p2 the first hits of rays from +inf /
    -inf along the axis line com - lam q + t axis; friction of the faces hit no more than
    claimed (up to ``mu_slack``)."""
    ref = RefPart(part.vertices, part.triangles, part.com, part.face_ids)
    reg = regions(part, n_sphere)
    bad = []
    s = reg.normals[si]
    q = np.asarray(grasp["q"], float)
    axis = np.asarray(grasp["axis"], float)
    if abs(np.linalg.norm(q) - 1) > 1e-9:
        bad.append("q is not a unit vector")
    q = _unit(q)
    if np.linalg.norm(np.cross(s, q)) < 1e-9:
        return bad + ["q is parallel to s"]
    if np.linalg.norm(_unit(np.cross(s, q)) - axis) > 1e-9:
        bad.append(f"axis {axis} is not s x q / |s x q|")
    if not reg.member(fi, q[None])[0]:
        bad.append(f"q {q} is not (certifiably) inside C(f) (u {reg.potential(q)[0]:.6g}, "
                   f"level {reg.levels[fi]:.6g})")
    lam = float(grasp["lam"])
    if not lam > 0:
        bad.append("lambda <= 0")
    base = -lam * q
    far = 1.05 * ref.radius + 0.01 * ref.scale
    tri1, t1 = _cast_first(ref, (base + far * axis)[None], -axis[None])
    tri2, t2 = _cast_first(ref, (base - far * axis)[None], axis[None])
    if tri1[0] < 0 or tri2[0] < 0:
        return bad + ["the axis line misses the part"]
    hit1 = base + (far - t1[0]) * axis + ref.com
    hit2 = base + (t2[0] - far) * axis + ref.com
    tol = 1e-6 * ref.scale
    for name, p, hit in (("p1", grasp["p1"], hit1), ("p2", grasp["p2"], hit2)):
        if np.linalg.norm(np.asarray(p, float) - hit) > tol:
            bad.append(f"{name} {p} is not the first hit {hit}")
    n1 = ref.face_normals[ref.face_ids[tri1[0]]]
    n2 = ref.face_normals[ref.face_ids[tri2[0]]]
    need = max(float(friction(n1 @ axis)), float(friction(-(n2 @ axis))))
    if need > float(grasp["mu"]) + mu_slack * (1 + need):
        bad.append(f"the contacts need mu {need:.6g}, more than the stated {grasp['mu']}")
    return bad
