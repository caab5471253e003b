"""Capturing pivot grasps (paper, Sec. 6): the part need only swing into C(f).

A capturing grasp for s -> f is a configuration q after the swing, inside the
capture region C(f) and not parallel to s, and a height lambda > 0: the axis is
a = s x q / |s x q| through ``com - lambda q``. The axis is horizontal in pose
s, so it is written with two angles in s's table plane (e1, e2)::

    a(theta) = cos(theta) e1 + sin(theta) e2              theta in [0, 2 pi)
    q(theta, psi) = cos(psi) s + sin(psi) (a x s)          psi in (0, pi)

(s x q = sin(psi) a: the axis is a itself). For one (theta, psi) the grasp
half-plane is that of an exact pivot with q in place of f, and
:func:`planner.pivot._solve` gives every lambda interval with its face pair,
exactly, with the gripper limits applied. The friction a face pair (i, j)
needs, max(tan angle(n_i, a), tan angle(n_j, -a)), depends on theta alone.

Method
------
1. Sampling. For every source pose s, (theta, psi) on a grid of step at most
   ``resolution`` in both angles; each q is labelled with one exact descent
   (:func:`planner.capture.settle`) and its potential, and the rows with q in
   some C(f), f != s, are solved. Exact pivots (q = f) are rows too, so a
   capturing cell never needs more friction than its exact cell. A *family* is
   (s, f, face pair); its admissible set is the (theta, psi) with q in C(f)
   and the pair on the ray over a lambda interval of positive length. Any
   closed ``resolution`` x ``resolution`` square of (theta, psi) holds a grid
   point, so every family whose admissible set contains such a square is
   found (the completeness guarantee). The grid is visited coarse to fine
   (steps 8, 4, 2, 1 x the resolution, each level the points not on a coarser
   one), the families refined after each level; a target whose least friction
   is already within the part's angle tolerance of zero (``tol.angle``: face
   normals are known no better), with a family there that has a sample as deep
   as the margin, takes no further samples: nothing could beat it. So the
   guarantee holds for every cell whose ``min_mu`` is above that tolerance.
2. Refinement. Over theta the pair's friction has sublevel sets that are arcs
   (each contact's angle is unimodal in theta), so its least value theta* is
   where one normal's horizontal projection lies along the axis (Eq. 6) or
   where both contacts need the same (Eq. 7), and it decreases monotonically
   from any admissible theta toward theta* along the shorter arc. If the family
   is admissible at theta*, that is its optimum; otherwise the optimum over
   its theta-component lies on the admissible set's boundary toward theta*
   (contacts reaching an edge or a vertex, q reaching C(f)'s arcs or its
   cusps, a gripper limit: Sec. 6.2's boundary cases all are such boundaries).
   It is found by bisection in theta between the admissible sample and
   theta* to ``_THETA_TOL``, each step searching psi by a small fan of rays
   around the last admissible psi (each ray exact in lambda). Families are
   refined best lower bound (their friction at theta*) first, and a cell
   stops once no family's lower bound beats its best.
3. The recommended grasp. ``min_mu`` is refined with q merely in C(f) (the
   infimum over the open region); the grasp is the best family refined again
   with q inside C(f) by ``margin`` radians: u(q) < level - R * margin with
   R the largest distance of a hull vertex from the COG (|grad u| <= R), so
   the whole cap of that radius around q is in C(f), cusps at saddles
   included. Its lambda is the middle of its interval, as for exact pivots.
"""
from __future__ import annotations

import math
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .caching import CACHE
from .part import Part
from .types import (
    Cancelled,
    CancelToken,
    CaptureGrasp,
    CapturingCell,
    GripperOptions,
    Pose,
    readonly,
)

__all__ = ["DEFAULT_MARGIN", "DEFAULT_RESOLUTION", "CapturingMatrix", "capturing_cells"]

DEFAULT_RESOLUTION = math.pi / 120  # radians: see capturing_cells
DEFAULT_MARGIN = 1e-3  # radians: the recommended grasp's q lies this far inside C(f)

PARALLEL = 1e-9  # |s x q| below this: q is parallel to s (contract)
_THETA_TOL = 1e-9  # radians: refinement bisects theta to this
_FAN = 3  # psi rays on either side of the last admissible psi, per bisection step
_WAVE = 4  # families refined per cell together
_BATCH_ROWS = 1024
_LEVELS = 4  # grids of steps 8, 4, 2, 1 x the resolution


@dataclass(frozen=True, eq=False)
class CapturingMatrix:
    """Capturing cells of every ordered pair of distinct ``poses`` (anti-parallel too).

    ``cells[(source_id, target_id)]``; ``resolution`` and ``margin`` (radians)
    are the planner's (the report's ``tolerances.capture_angular_resolution``
    and ``tolerances.capture_margin``).
    """

    poses: tuple[Pose, ...]
    cells: dict
    resolution: float
    margin: float

    def cell(self, source: int, target: int) -> CapturingCell:
        return self.cells[(source, target)]

    def min_mu(self, poses=None) -> np.ndarray:
        """``(m, m)`` least friction per cell in the order of ``poses`` (default: its
        own), as the exact matrix's ``min_mu``: ``inf`` where no capturing grasp
        exists (or the pair is not among the cells), ``nan`` on the diagonal."""
        ids = [p.id for p in (self.poses if poses is None else poses)]
        out = np.full((len(ids), len(ids)), np.inf)
        np.fill_diagonal(out, np.nan)
        for i, s in enumerate(ids):
            for j, t in enumerate(ids):
                c = self.cells.get((s, t))
                if i != j and c is not None and c.min_mu is not None:
                    out[i, j] = c.min_mu
        return out


def capturing_cells(part: Part, options: GripperOptions | None = None, *,
                    poses: tuple[Pose, ...] | None = None,
                    resolution: float = DEFAULT_RESOLUTION, margin: float = DEFAULT_MARGIN,
                    cancel: CancelToken | None = None, on_row=None,
                    workers: int = 2) -> CapturingMatrix:
    """Capturing cells between ``poses`` (default: the planned poses for ``options``).

    Capture regions are those of all stable poses of the part. ``on_row(source_id,
    cells)`` is called as each source pose's row is done (the window streams them),
    on the calling thread, in pose order; ``cancel.is_set()`` is polled between
    batches (raises :class:`planner.types.Cancelled`). Rows are solved on
    ``workers`` threads.

    Complete up to ``resolution`` (radians): every family (source, target, face
    pair) whose admissible set of axis angle theta and swing angle psi contains a
    ``resolution`` x ``resolution`` square is found, then refined to the face
    pair's optimum (module docstring). ``margin`` (radians): the recommended
    grasp's q lies that far inside C(f); it may need more friction than
    ``min_mu`` (its own ``mu``).
    """
    from .pivot import prepare
    from .transitions import planned_poses

    if not (math.isfinite(resolution) and 0 < resolution <= math.pi / 4):
        raise ValueError(f"resolution must be in (0, pi/4] radians, got {resolution!r}")
    if not (math.isfinite(margin) and margin >= 0):
        raise ValueError(f"margin must be a non-negative number of radians, got {margin!r}")
    options = GripperOptions() if options is None else options
    limits = options.limits
    if poses is None:
        poses = planned_poses(part, options)[0]
    poses = tuple(poses)
    key = ("capturing", part.key, tuple((p.id, p.normal.tobytes(), p.distance) for p in poses),
           limits, float(resolution), float(margin))
    known = CACHE.get(key)
    if known is not None:
        if on_row is not None:
            for src in poses:
                on_row(src.id, [known.cells[(src.id, d.id)] for d in poses if d is not src])
        return known
    prepare(part, workers)
    ctx = _Context(part, poses, limits, resolution, margin, cancel)
    cells: dict = {}

    def row(src):
        ctx.check()
        return src, _row(ctx, src)

    def done(src, row_cells):
        for c in row_cells:
            cells[(c.source, c.target)] = c
        if on_row is not None:
            on_row(src.id, row_cells)
        ctx.check()

    if workers <= 1 or len(poses) < 2:
        for src in poses:
            done(*row(src))
    else:
        with ThreadPoolExecutor(max_workers=workers) as pool:
            futures = [pool.submit(row, src) for src in poses]
            try:
                for fut in futures:
                    done(*fut.result())
            except BaseException:
                ctx.stop.set()
                for fut in futures:
                    fut.cancel()
                raise
    matrix = CapturingMatrix(poses, cells, float(resolution), float(margin))
    CACHE.put(key, matrix)
    return matrix


# --------------------------------------------------------------------------- internals

class _Context:
    """What every row needs: geometry, regions, limits, and the cancel token."""

    def __init__(self, part, poses, limits, resolution, margin, cancel):
        from .capture import _landscape, capture_regions
        from .pivot import geometry
        from .poses import stable_poses

        self.part = part
        self.geo = geometry(part)
        self.poses = poses
        self.limits = limits
        self.margin = margin
        self.cancel = cancel
        self.stop = threading.Event()
        self.land = _landscape(part, None)  # regions of all stable poses
        regions = capture_regions(part)
        self.level = {r.pose: (math.inf if r.level is None else float(r.level)) for r in regions}
        self.level_of = np.full(max(self.level) + 1, -math.inf)
        for pose, level in self.level.items():
            self.level_of[pose] = level
        self.normal = {p.id: p.normal for p in stable_poses(part)}
        self._caps(regions)
        rel = np.asarray(part.vertices) - part.com
        self.R = float(np.linalg.norm(rel, axis=1).max())
        # The margin as a slack of u (|grad u| <= R); a region shallower than twice
        # that (level - u(f) < 2 R margin: no q lies that deep) asks for half its depth.
        normal = {p.id: np.asarray(p.normal, float) for p in stable_poses(part)}
        self.need = {pose: min(self.R * margin,
                               0.5 * (level - float(self.land.potential(normal[pose][None])[0])))
                     for pose, level in self.level.items()}
        # Coarse to fine over _LEVELS grids, the finest of step <= resolution.
        self.levels = _LEVELS
        unit = 2 ** (_LEVELS - 1)
        self.n_theta = unit * math.ceil(2 * math.pi / resolution / unit)
        self.n_psi = unit * math.ceil(math.pi / resolution / unit)
        self.batch = int(np.clip(40_000_000 // max(part.n_triangles, 1), 16, _BATCH_ROWS))

    def check(self):
        if self.stop.is_set() or (self.cancel is not None and self.cancel.is_set()):
            self.stop.set()
            raise Cancelled()

    def label(self, q, targets=None):
        """Per q: the pose whose C(f) holds it (-1: none), and its slack ``level - u``.

        With ``targets`` (pose ids) only those regions are looked for: a q outside
        each one's bounding cap (:meth:`_caps`) or above its level takes no descent."""
        u = self.land.potential(q)
        dest = np.full(len(q), -1)
        todo = np.arange(len(q))
        if targets is not None:
            t = np.asarray(list(targets), int)
            near = (q @ self.cap_normal[t].T > self.cap_cos[t]) & (u[:, None] < self.level_of[t])
            todo = np.flatnonzero(near.any(axis=1))
        if len(todo):
            dest[todo] = self.land.settle(q[todo])
        slack = self.level_of[np.clip(dest, 0, len(self.level_of) - 1)] - u
        slack[dest < 0] = -math.inf
        return np.where(slack > 0, dest, -1), slack

    def _caps(self, regions):
        """Per stable pose f a cap {q : q . f > cos rho} holding C(f): rho the largest
        angle from f of C(f)'s exact boundary arcs (sampled, plus half a sample step).
        Outside that cap lies no boundary point, so the rest of the sphere, connected,
        is all in C(f) or all out; it is out when -f is not in C(f)."""
        n = len(self.level_of)
        self.cap_normal = np.zeros((n, 3))
        self.cap_cos = np.full(n, -2.0)  # no cap
        for r in regions:
            f = np.asarray(self.normal[r.pose], float)
            self.cap_normal[r.pose] = f
            if r.level is None or not r.arcs or r.contains(-f[None])[0]:
                continue
            k = 65
            pts = np.concatenate([arc.points(k) for arc in r.arcs])
            step = max(abs(arc.sweep) * math.sin(arc.radius) for arc in r.arcs) / (k - 1)
            rho = float(np.arccos(np.clip(pts @ f, -1.0, 1.0)).max()) + step + 1e-9
            if rho < math.pi:
                self.cap_cos[r.pose] = math.cos(rho)

    def inside(self, q, target, need, anchor):
        """Per q (n, 3): in C(target) with slack ``level - u > need``. ``anchor``
        (n, 3) are known members of C(target): where u stays below the level along
        the arc from the anchor (its exact maximum, :func:`_arc_max`), q is in the
        same component of the sublevel set; only the others take a descent."""
        level = self.level_of[target]
        ok = level - self.land.potential(q) > need
        joined = ok & (_arc_max(self.land.V, anchor, q) < level)
        rest = np.flatnonzero(ok & ~joined)
        if len(rest):
            joined[rest] = self.land.settle(q[rest]) == target[rest]
        return joined

    def solve(self, s, q, a, height):
        """_solve in batches; ``cancel`` polled between them."""
        from .pivot import _solve

        out = []
        for k in range(0, len(q), self.batch):
            self.check()
            sl = slice(k, k + self.batch)
            n = len(q[sl])
            out += _solve(self.geo, np.broadcast_to(s, (n, 3)).copy(), q[sl], a[sl],
                          np.full(n, height), self.limits)
        return out


def _arc_max(vertices, q1, q2):
    """(n,) exact maximum of u(q) = max_v v . q on the shorter great-circle arcs from
    q1 to q2 (n, 3): per vertex v . q(t) = A cos t + B sin t peaks at atan2(B, A)
    when that lies on the arc, else at an end. Antipodal ends (no shorter arc): inf."""
    c = np.clip(np.einsum("ij,ij->i", q1, q2), -1.0, 1.0)
    w = q2 - c[:, None] * q1
    wn = np.linalg.norm(w, axis=1)
    w = w / np.where(wn > 0, wn, 1.0)[:, None]
    A, B = q1 @ vertices.T, w @ vertices.T
    t = np.arctan2(B, A)
    on = (t >= 0) & (t <= np.arccos(c)[:, None])
    out = np.where(on, np.hypot(A, B), np.maximum(A, q2 @ vertices.T)).max(axis=1)
    return np.where(c > -1 + 1e-12, out, np.inf)


def _frame(s):
    e1 = np.cross(s, [1.0, 0.0, 0.0] if abs(s[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(s, e1)


def _rays(s, e1, e2, theta, psi):
    """(n, 3) axes a and configurations q for angles theta, psi (n,)."""
    a = np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2
    b = np.cross(a, s)
    q = np.cos(psi)[:, None] * s + np.sin(psi)[:, None] * b
    return a, q


def _friction(n1, n2, a):
    """Friction a face pair needs with axis a: (n,) for (n, 3) normals and axes."""
    from .friction import required_mu

    c1 = np.einsum("ij,ij->i", n1, a)
    c2 = -np.einsum("ij,ij->i", n2, a)
    s1 = np.linalg.norm(np.cross(n1, a), axis=1)
    s2 = np.linalg.norm(np.cross(n2, a), axis=1)
    return np.maximum(required_mu(c1, s1), required_mu(c2, s2))


def _optimum(n1, n2, s, e1, e2):
    """Per face pair the axis angle theta* of least friction over the whole table
    plane (Eqs. 6-7) and that friction, the family's lower bound: (n,), (n,)."""
    def angle(v):
        return np.arctan2(v @ e2, v @ e1)

    cands = [angle(n1), angle(-n2)]            # Eq. 6: a along a projected normal
    w = np.cross(s, n1 + n2)                   # Eq. 7: both contacts alike
    cands += [angle(w), angle(-w)]
    cands = np.stack(cands, 1)                 # (n, 4)
    best_t = np.zeros(len(n1))
    best_mu = np.full(len(n1), np.inf)
    for k in range(cands.shape[1]):
        t = cands[:, k]
        a = np.cos(t)[:, None] * e1 + np.sin(t)[:, None] * e2
        mu = _friction(n1, n2, a)
        take = mu < best_mu
        best_t[take], best_mu[take] = t[take], mu[take]
    return best_t, best_mu


class _Family:
    """(source, target, face pair): its best sample (with and without the margin),
    its lower bound ``lb`` at ``theta_star``, and its refined friction ``value``."""

    __slots__ = ("deepest", "f1", "f2", "lb", "mu", "mu_m", "psi", "psi_m", "refined",
                 "target", "theta", "theta_m", "theta_star", "value")

    def __init__(self, target, f1, f2):
        self.target, self.f1, self.f2 = target, f1, f2
        self.mu = self.mu_m = self.value = math.inf
        self.theta = self.psi = self.theta_m = self.psi_m = None
        self.refined = False
        self.deepest = (-math.inf, None, None)  # (slack, theta, psi): its deepest sample

    @property
    def best(self) -> float:
        return min(self.mu, self.value)


def _grid_levels(n_theta, n_psi, levels):
    """Index pairs (i, l) of the (theta, psi) grid, coarse to fine: level k holds the
    points on the grid of step 2**k not on any coarser one; all levels together are
    the whole grid (theta i * 2 pi / n_theta, psi l * pi / n_psi, 0 < l < n_psi)."""
    i, l = np.meshgrid(np.arange(n_theta), np.arange(1, n_psi), indexing="ij")
    i, l = i.ravel(), l.ravel()
    coarsest = np.zeros(len(i), int)
    for k in range(1, levels):
        on = (i % 2 ** k == 0) & (l % 2 ** k == 0)
        coarsest[on] = k
    return [(i[coarsest == k], l[coarsest == k]) for k in range(levels - 1, -1, -1)]


def _row(ctx: _Context, src: Pose) -> list:
    """The capturing cells of one source pose."""
    from .pivot import grasp_axes

    part = ctx.part
    s = np.asarray(src.normal, float)
    e1, e2 = _frame(s)
    targets = {p.id: p for p in ctx.poses if p.id != src.id}
    target_ids = np.array(list(targets), int)
    normals = np.asarray(part.face_normals, float)
    families: dict = {}
    best = {t: math.inf for t in targets}  # per target: least friction known
    done = {t: False for t in targets}

    def add(T, P, a, q, dest, slack):
        """Solve rows, merge their runs into the families; return the new families."""
        results = ctx.solve(s, q, a, src.distance)
        fresh = []
        for k, (intervals, _) in enumerate(results):
            t = int(dest[k])
            deep = slack[k] > ctx.need[t]
            for iv in intervals:
                fam = families.get((t, iv.face_p1, iv.face_p2))
                if fam is None:
                    fam = families[(t, iv.face_p1, iv.face_p2)] = _Family(
                        t, iv.face_p1, iv.face_p2)
                    fresh.append(fam)
                if iv.mu < fam.mu:
                    fam.mu, fam.theta, fam.psi = iv.mu, T[k], P[k]
                    fam.refined = False  # a better start: refine again
                if deep and iv.mu < fam.mu_m:
                    fam.mu_m, fam.theta_m, fam.psi_m = iv.mu, T[k], P[k]
                if slack[k] > fam.deepest[0]:
                    fam.deepest = (slack[k], T[k], P[k])
        if fresh:
            ts, lbs = _optimum(normals[[f.f1 for f in fresh]], normals[[f.f2 for f in fresh]],
                               s, e1, e2)
            for fam, t_star, lb in zip(fresh, ts, lbs):
                fam.theta_star, fam.lb = float(t_star), float(lb)

    def refine_all():
        """Families refined with margin 0 (min_mu), best lower bound first per target,
        until no unrefined family's lower bound beats its target's best."""
        for fam in families.values():
            best[fam.target] = min(best[fam.target], fam.best)
        queue: dict = {}
        for fam in sorted((f for f in families.values() if not f.refined), key=lambda f: f.lb):
            queue.setdefault(fam.target, []).append(fam)
        while True:
            wave = []
            for t, fs in queue.items():
                take = []
                while fs and len(take) < _WAVE:
                    fam = fs.pop(0)
                    if fam.lb < best[t] - _mu_tie(best[t]):
                        take.append(fam)
                    else:
                        fs.clear()
                wave += take
            if not wave:
                return
            out = _refine(ctx, s, e1, e2, src.distance, wave, margin=False)
            for fam, (mu, _, _) in zip(wave, out):
                fam.refined, fam.value = True, min(fam.value, mu)
                best[fam.target] = min(best[fam.target], fam.value)

    # Exact pivots as seeds: q = f, the exact planner's own axis.
    f = np.array([p.normal for p in targets.values()], float).reshape(-1, 3)
    fa, par = grasp_axes(part, np.repeat(s[None], len(f), 0), f)
    ok = ~par & (np.linalg.norm(np.cross(s, f), axis=1) >= PARALLEL)
    if ok.any():
        f, fa, ids = f[ok], fa[ok], target_ids[ok]
        f_slack = ctx.level_of[ids] - ctx.land.potential(f)
        add(np.arctan2(fa @ e2, fa @ e1) % (2 * math.pi), np.arccos(np.clip(f @ s, -1, 1)),
            fa, f, ids, f_slack)
        refine_all()
    floor = part.tol.angle

    def finished(t):
        # zero friction, and a family that gets there has a sample as deep as the
        # margin (for the recommended grasp)
        return best[t] <= floor and any(f.best <= floor and f.theta_m is not None
                                        for f in families.values() if f.target == t)

    for t in targets:
        done[t] = finished(t)
    # The grid, coarse to fine; a target whose friction is already zero within the
    # planner's angle tolerance needs no more samples (nothing can beat it).
    for i, l in _grid_levels(ctx.n_theta, ctx.n_psi, ctx.levels):
        ctx.check()
        open_ids = [t for t in targets if not done[t]]
        if not open_ids:
            break
        T = 2 * math.pi * i / ctx.n_theta
        P = math.pi * l / ctx.n_psi
        a, q = _rays(s, e1, e2, T, P)
        dest, slack = ctx.label(q, open_ids)
        keep = np.isin(dest, open_ids) & (np.sin(P) >= PARALLEL)
        if keep.any():
            add(T[keep], P[keep], a[keep], q[keep], dest[keep], slack[keep])
            refine_all()
        for t in targets:
            done[t] = finished(t)
    by_target: dict = {}
    for fam in families.values():
        by_target.setdefault(fam.target, []).append(fam)
    # The recommended grasp: per target the best family with a sample as deep as the
    # margin, refined with the margin (all targets together), then its run's middle.
    choice, grasps = {}, {}
    for t, fs in by_target.items():
        deep = sorted((f for f in fs if f.theta_m is not None), key=lambda f: (f.best, f.mu_m))
        choice[t] = deep[:3]
    for rank in range(3):
        wave = [(t, fams[rank]) for t, fams in choice.items()
                if t not in grasps and len(fams) > rank]
        if not wave:
            break
        out = _refine(ctx, s, e1, e2, src.distance, [f for _, f in wave], margin=True)
        found = _grasps(ctx, src, s, e1, e2, [(f, th, ps) for (_, f), (_, th, ps)
                                              in zip(wave, out)])
        for (t, _), g in zip(wave, found):
            if g is not None:
                grasps[t] = g
    # No sample as deep as the margin (a region thinner than it): the deepest
    # sample, inside C(f) but by less.
    thin = [(t, max(fs, key=lambda f: f.deepest[0])) for t, fs in by_target.items()
            if t not in grasps]
    for (t, _), g in zip(thin, _grasps(ctx, src, s, e1, e2,
                                       [(f, *f.deepest[1:]) for _, f in thin])):
        if g is not None:
            grasps[t] = g
    cells = []
    for t in targets:
        fs = by_target.get(t)
        if not fs:
            cells.append(CapturingCell(src.id, t))
            continue
        grasp = grasps.get(t)
        min_mu = best[t] if grasp is None else min(best[t], grasp.mu)
        cells.append(CapturingCell(src.id, t, float(min_mu), grasp))
    return cells


def _mu_tie(mu):
    return 1e-12 * max(1.0, abs(mu))


def _refine(ctx, s, e1, e2, height, fams, *, margin):
    """Bisect each family's theta from its best sample toward theta* (module docstring).

    Returns per family ``(mu, theta, psi)`` of the best admissible ray found (the
    sample's when nothing better is)."""
    need = np.array([ctx.need[f.target] if margin else 0.0 for f in fams])
    # lambda: the run's middle at least this far from its ends
    wide = ctx.R * ctx.margin if margin else 0.0
    lo_t = np.array([f.theta_m if margin else f.theta for f in fams], float)
    lo_p = np.array([f.psi_m if margin else f.psi for f in fams], float)
    star = np.array([f.theta_star for f in fams], float)
    d = (star - lo_t + math.pi) % (2 * math.pi) - math.pi  # shorter arc toward theta*
    hi_t = lo_t + d
    normals = np.asarray(ctx.part.face_normals, float)
    n1 = normals[[f.f1 for f in fams]]
    n2 = normals[[f.f2 for f in fams]]
    target = np.array([f.target for f in fams])
    pairs = [(f.f1, f.f2) for f in fams]
    active = np.abs(d) > _THETA_TOL
    first = True
    offsets = np.arange(-_FAN, _FAN + 1) / _FAN
    while active.any():
        idx = np.flatnonzero(active)
        # First try theta* itself, then halve.
        test = hi_t[idx] if first else 0.5 * (lo_t[idx] + hi_t[idx])
        width = 2.0 * np.abs(test - lo_t[idx]) + 1e-12
        fan_t = np.repeat(test, len(offsets))
        fan_p = (lo_p[idx][:, None] + width[:, None] * offsets[None]).ravel()
        fan_p = np.clip(fan_p, 1e-7, math.pi - 1e-7)
        owner = np.repeat(np.arange(len(idx)), len(offsets))
        a, q = _rays(s, e1, e2, fan_t, fan_p)
        _, anchor = _rays(s, e1, e2, lo_t[idx], lo_p[idx])
        inside = ctx.inside(q, target[idx][owner], need[idx][owner], anchor[owner])
        ok = np.zeros(len(owner), bool)
        rows = np.flatnonzero(inside)
        if len(rows):
            res = ctx.solve(s, q[rows], a[rows], height)
            for r, (intervals, _) in zip(rows, res):
                want = pairs[idx[owner[r]]]
                ok[r] = any((iv.face_p1, iv.face_p2) == want and iv.hi - iv.lo > wide
                            for iv in intervals)
        ok = ok.reshape(len(idx), len(offsets))
        good = ok.any(axis=1)
        # the admissible psi closest to the last one
        dist = np.where(ok, np.abs(offsets)[None], np.inf)
        pick = dist.argmin(axis=1)
        new_p = fan_p.reshape(len(idx), len(offsets))[np.arange(len(idx)), pick]
        g, b = idx[good], idx[~good]
        lo_t[g], lo_p[g] = test[good], new_p[good]
        if first:
            active[g] = False  # admissible at the optimum itself
        else:
            hi_t[b] = test[~good]
        first = False
        active &= np.abs(hi_t - lo_t) > _THETA_TOL
    a = np.cos(lo_t)[:, None] * e1 + np.sin(lo_t)[:, None] * e2
    mu = _friction(n1, n2, a)
    base = np.array([f.mu_m if margin else f.mu for f in fams])
    mu = np.minimum(mu, base)
    return [(float(m), float(t), float(p)) for m, t, p in zip(mu, lo_t % (2 * math.pi), lo_p)]


def _grasps(ctx, src, s, e1, e2, items):
    """The recommended grasps on rays ``items`` [(family, theta, psi)], solved
    together: the middle of the family's widest run on each ray (None where the
    family is not on it)."""
    if not items:
        return []
    theta = np.array([t for _, t, _ in items], float)
    psi = np.array([p for _, _, p in items], float)
    a, q = _rays(s, e1, e2, theta, psi)
    solved = ctx.solve(s, q, a, src.distance)
    runs, rows = [], []
    for k, ((fam, _, _), (intervals, _)) in enumerate(zip(items, solved)):
        mine = [iv for iv in intervals if (iv.face_p1, iv.face_p2) == (fam.f1, fam.f2)]
        if mine:
            runs.append(max(mine, key=lambda iv: iv.hi - iv.lo))
            rows.append(k)
    out = [None] * len(items)
    if not rows:
        return out
    rows = np.array(rows)
    lam = np.array([0.5 * (run.lo + run.hi) for run in runs])
    p1, p2 = _contacts(ctx.geo, q[rows], a[rows], lam)
    com = ctx.part.com
    for k, run, lk, c1, c2 in zip(rows, runs, lam, p1, p2):
        out[k] = CaptureGrasp(q=readonly(q[k]), axis=readonly(a[k]), lam=float(lk),
                              p1=readonly(c1 + com), p2=readonly(c2 + com),
                              faces=(int(run.face_p1), int(run.face_p2)), mu=float(run.mu))
    return out


def _contacts(geo, q, a, lam):
    """The fingers' first hits on the axis lines ``-lam q + t a`` (COG frame; rows of
    q, a (n, 3), lam (n,)): the cross-section's segments at height ``lam``, the
    largest and the smallest t. Returns two (n, 3) arrays."""
    from .pivot import _segments

    b = np.cross(a, q)
    rows, tri = geo.index.query(b, q, 2 * geo.eps)
    seg = _segments(geo, rows, tri, a, q, b)
    cell, t, lo_hi = seg["cell"], seg["t"], seg["lam"]
    at_lam = lam[cell]
    live = (lo_hi[:, 0] <= at_lam) & (lo_hi[:, 1] >= at_lam) & (lo_hi[:, 1] > lo_hi[:, 0])
    cell, t, lo_hi, at_lam = cell[live], t[live], lo_hi[live], at_lam[live]
    r = (at_lam - lo_hi[:, 0]) / (lo_hi[:, 1] - lo_hi[:, 0])
    at = t[:, 0] + r * (t[:, 1] - t[:, 0])
    top = np.full(len(q), -np.inf)
    bottom = np.full(len(q), np.inf)
    np.maximum.at(top, cell, at)
    np.minimum.at(bottom, cell, at)
    return (top[:, None] * a - lam[:, None] * q, bottom[:, None] * a - lam[:, None] * q)
