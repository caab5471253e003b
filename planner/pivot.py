"""Exact pivot grasps (paper, Sec. 5), many cells at a time.

For a cell s -> f the axis is a = s x f / |s x f| and the grasp axes are the
lines {c - lambda f + t a}, lambda > 0, of the grasp half-plane. In plane
coordinates (t, lambda) every triangle the plane cuts leaves a segment, and the
finger coming from +inf stops on the segment with the largest t at its height
(the right envelope), the other on the smallest (left envelope).

The segments are boundary pieces of a planar cross-section of a closed
manifold, so they never cross. Between consecutive segment end heights (the
*elementary intervals*) the order of the segments alive is therefore fixed, and
the envelope is the top segment at the interval's midpoint: the paper's Fig. 4
midpoint test, done for all intervals of all cells of a batch at once. This
needs no polygon assembly and no special cases for vertices or edges lying in
the plane: two triangles meeting at an edge in the plane give the same segment
twice, and the tie goes to the face that needs less friction (contract).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numpy as np

from .caching import CACHE
from .friction import required_mu
from .part import Part
from .slicing import PlaneIndex
from .types import Cell, Grasp, GripperOptions, Interval, Pose, readonly
from .margins import allowed_by_margin

__all__ = ["pivot_cell", "pivot_cells", "contact_points", "envelope_segments", "prepare"]

_BATCH_CELLS = 1024  # cells queried together
_MAX_CANDIDATES = 1_000_000  # candidate triangles processed together
_QUERY_WORK = 40_000_000  # cells x triangles queried together
# Lambda sets narrower than this fraction of the part's size are zero-length (a
# contact on an edge or a vertex), and segment ends closer than it are one
# breakpoint. It is far below the planar tolerance on purpose: a fan of sliver
# faces crossed near its apex gives intervals of 1e-7..1e-5 of the size, each a
# face of its own, and the contract lists every one. Ends that must coincide
# (an edge's crossing seen from its two triangles, a corner on the plane) are
# computed bitwise alike, so nothing relies on this to join them.
ZERO_LENGTH = 1e-9


@dataclass(frozen=True, eq=False)
class _Geometry:
    """Per-part arrays, triangles in the plane index's (Morton) order."""

    vertices: np.ndarray  # (n_vertices, 3) relative to the COG
    triangles: np.ndarray  # (n, 3) vertex ids, original order
    face_ids: np.ndarray  # (n,) original order
    face_normals: np.ndarray
    index: PlaneIndex
    corner_columns: tuple  # [v][j] -> (n,) coordinate j of corner v, index order
    sorted_face: np.ndarray  # (n,) index order
    eps: float  # absolute length tolerance: points within it of a plane lie on it
    zero_length: float  # absolute: narrower lambda sets are zero-length
    angle: float  # directions within it (radians) are parallel (part.tol.angle)
    zero: float  # friction ties (part.tol.zero, relative)
    key: str  # the part's content key, for caches of derived data


def _plane_index(part: Part) -> PlaneIndex:
    vertices = np.asarray(part.vertices) - part.com
    return PlaneIndex(vertices[np.asarray(part.triangles)])


def geometry(part: Part, index: PlaneIndex | None = None) -> _Geometry:
    """The per-part arrays of the pivot solver, cached by content (``index`` if known)."""
    def build():
        vertices = np.asarray(part.vertices) - part.com
        triangles = np.asarray(part.triangles)
        plane_index = _plane_index(part) if index is None else index
        ids = triangles[plane_index.order]
        corners = vertices[ids]
        columns = tuple(tuple(np.ascontiguousarray(corners[:, v, j]) for j in range(3))
                        for v in range(3))
        return _Geometry(vertices, triangles, np.asarray(part.face_ids),
                         np.asarray(part.face_normals), plane_index, columns,
                         np.asarray(part.face_ids)[plane_index.order],
                         part.tol.planar * part.scale, ZERO_LENGTH * part.scale,
                         part.tol.angle, part.tol.zero, part.key)
    return CACHE.get_or_compute(("geometry", part.key), build)


def prepare(part: Part, workers: int = 2) -> None:
    """Per-part work before any cell: stable poses, faces and the plane index.

    With ``workers`` > 1 the poses and the plane index are built on a second
    thread beside the faces (numpy releases the GIL): about 40% less wall time
    than one after the other.
    """
    from .poses import stable_poses

    if CACHE.get(("geometry", part.key)) is not None:
        stable_poses(part)
        return
    if workers <= 1:
        stable_poses(part)
        geometry(part)
        return
    with ThreadPoolExecutor(max_workers=1) as pool:
        side = pool.submit(lambda: (stable_poses(part), _plane_index(part))[1])
        part.face_normals  # noqa: B018 (face ids and normals, cached on the part)
        index = side.result()
    geometry(part, index)


def pivot_cell(part: Part, source: Pose, target: Pose,
               options: GripperOptions = GripperOptions()) -> Cell:
    """All exact pivot grasps from ``source`` to ``target``."""
    return pivot_cells(part, [(source, target)], options)[0]


def pivot_cells(part: Part, pairs, options: GripperOptions = GripperOptions()) -> list[Cell]:
    """Cells for a list of ``(source, target)`` pose pairs, computed together."""
    geo = geometry(part)
    cells: list[Cell | None] = [None] * len(pairs)
    if not pairs:
        return []
    s = np.array([src.normal for src, _ in pairs], dtype=float).reshape(-1, 3)
    f = np.array([dst.normal for _, dst in pairs], dtype=float).reshape(-1, 3)
    a, parallel = grasp_axes(part, s, f)
    todo = np.flatnonzero(~parallel)
    for k in np.flatnonzero(parallel):
        cells[k] = Cell(pairs[k][0].id, pairs[k][1].id, parallel=True)
    height = np.array([pairs[k][0].distance for k in todo])
    # A plane cuts ~sqrt(n) to n triangles: fewer cells per query on big meshes.
    batch = int(np.clip(_QUERY_WORK // max(len(geo.triangles), 1), 16, _BATCH_CELLS))
    for chunk in range(0, len(todo), batch):
        ks = todo[chunk:chunk + batch]
        hs = height[chunk:chunk + batch]
        results = _solve(geo, s[ks], f[ks], a[ks], hs, options)
        for k, (intervals, grasp) in zip(ks, results):
            axis = readonly(a[k])
            if grasp is not None:
                grasp = Grasp(axis=axis, lam=grasp[0], p1=readonly(grasp[1] + part.com),
                              p2=readonly(grasp[2] + part.com), mu=grasp[3])
            cells[k] = Cell(pairs[k][0].id, pairs[k][1].id, parallel=False,
                            intervals=tuple(intervals), grasp=grasp, axis=axis,
                            value=None if grasp is None else grasp.mu)
    return cells


def grasp_axes(part: Part, s, f):
    """Unit grasp axes s x f of pose pairs, and which pairs have none (parallel normals).

    A parallel pair (opposite faces) has no pivot axis, so no pivot grasp.
    """
    s = np.asarray(s, dtype=float).reshape(-1, 3)
    f = np.asarray(f, dtype=float).reshape(-1, 3)
    a = np.cross(s, f)
    norm = np.linalg.norm(a, axis=1)
    parallel = norm < part.tol.zero
    a[~parallel] /= norm[~parallel, None]
    return a, parallel


def _solve(geo: _Geometry, s, f, a, height, options):
    """Intervals and recommended grasp of each cell (rows of s, f, a)."""
    b = np.cross(a, f)  # unit normal of the grasp plane
    q, tri = geo.index.query(b, f, 2 * geo.eps)  # q comes out sorted
    # Bound the temporaries (~200 bytes a candidate): consecutive groups of
    # cells with at most _MAX_CANDIDATES candidates between them.
    ends = np.searchsorted(q, np.arange(1, len(s) + 1))
    results, start, first = [], 0, 0
    while first < len(s):
        last = max(first + 1, int(np.searchsorted(ends, start + _MAX_CANDIDATES, side="right")))
        last = min(last, len(s))
        stop = int(ends[last - 1])
        group = slice(first, last)
        seg = _segments(geo, q[start:stop] - first, tri[start:stop], a[group], f[group], b[group])
        results += _envelopes(geo, seg, s[group], f[group], a[group], height[group], options)
        first, start = last, stop
    return results


def _segments(geo, q, tri, a, f, b):
    """Cross-section segments in plane coordinates (t, lambda), lambda >= 0.

    Works on 1-D arrays (structure of arrays): on millions of candidates,
    column gathers and plain ufuncs are several times faster than einsum over
    (k, 3, 3) blocks.
    """
    eps = geo.eps
    X = geo.corner_columns  # X[v][j]: coordinate j of corner v, index order
    bj = [b[:, j][q] for j in range(3)]
    w = [X[v][0][tri] * bj[0] + X[v][1][tri] * bj[1] + X[v][2][tri] * bj[2] for v in range(3)]
    for wv in w:
        wv[np.abs(wv) <= eps] = 0.0
    pos = (w[0] > 0).astype(np.int8) + (w[1] > 0) + (w[2] > 0)
    neg = (w[0] < 0).astype(np.int8) + (w[1] < 0) + (w[2] < 0)
    cut = np.flatnonzero(((pos > 0) & (neg > 0)) | (pos + neg == 1))  # crossing, or an edge in the plane
    q, tri = q[cut], tri[cut]
    w = [wv[cut] for wv in w]
    aj = [a[:, j][q] for j in range(3)]
    fj = [f[:, j][q] for j in range(3)]
    t_c, l_c = [], []
    for v in range(3):
        x = [X[v][j][tri] for j in range(3)]
        t_c.append(x[0] * aj[0] + x[1] * aj[1] + x[2] * aj[2])
        l_c.append(-(x[0] * fj[0] + x[1] * fj[1] + x[2] * fj[2]))
    # Candidate end points: corners on the plane, then crossing edges. An edge's
    # crossing is (w_i x_j - w_j x_i) / (w_i - w_j), which gives the same bits
    # with i and j swapped (rounding to nearest is odd: fl(-x) = -fl(x)), so the
    # edge's two triangles, which list it in opposite orders, agree exactly: a
    # fan's breakpoints may lie closer than any tolerance, and must not be fused
    # to join the two copies of one. (Opposite signs of w: no cancellation.)
    cand_t, cand_l, valid = list(t_c), list(l_c), [wv == 0 for wv in w]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        crossing = w[i] * w[j] < 0
        den = np.where(crossing, w[i] - w[j], 1.0)
        cand_t.append((w[i] * t_c[j] - w[j] * t_c[i]) / den)
        cand_l.append((w[i] * l_c[j] - w[j] * l_c[i]) / den)
        valid.append(crossing)
    cand_t, cand_l, valid = np.stack(cand_t, 1), np.stack(cand_l, 1), np.stack(valid, 1)
    rows = np.arange(len(q))
    first = valid.argmax(axis=1)  # exactly two candidates are valid per triangle
    valid[rows, first] = False
    second = valid.argmax(axis=1)
    t = np.stack([cand_t[rows, first], cand_t[rows, second]], 1)
    lam = np.stack([cand_l[rows, first], cand_l[rows, second]], 1)
    # Orient by lambda and clip to the half-plane lambda >= 0.
    flip = lam[:, 0] > lam[:, 1]
    t[flip] = t[flip, ::-1]
    lam[flip] = lam[flip, ::-1]
    # Heights within the planar tolerance of 0 are the COG's own (the COG on a
    # face's plane): segments that end there are dropped, as a shift of the COG
    # by less than the tolerance must not add or remove an interval.
    keep = lam[:, 1] > eps
    t, lam, q, tri = t[keep], lam[keep], q[keep], tri[keep]
    below = lam[:, 0] < 0
    if below.any():
        r = -lam[below, 0] / (lam[below, 1] - lam[below, 0])
        t[below, 0] += r * (t[below, 1] - t[below, 0])
        lam[below, 0] = 0.0
    return {"cell": q, "tri": geo.index.order[tri], "t": t, "lam": lam,
            "face": geo.sorted_face[tri]}


def _breakpoints(cell, lam, eps, flat=None, face=None, t=None):
    """Fuse the end heights of the segments into sorted breakpoints per cell.

    Ends closer than ``eps`` (the zero length) are one breakpoint; a chain of such
    steps is one too, which is harmless at that size. So are all the ends within
    the lambda range of a ``flat`` segment (one parallel to the axis within the
    tolerances): a finger slides along such a piece and touches only its end, an
    edge; fusing its range, rather than dropping the segment, keeps the polygon's
    chain closed (dropped, the finger would reach the far side over that range).

    With ``face`` and ``t``, a breakpoint where nothing happens but one segment
    handing over to the next of the same face at the same point (a planar face
    cut across its triangulation, a fan's apex among them) is dropped: the two
    pieces lie on one line up to the face's flatness, so each is evaluated as
    if it went on. That keeps the pieces evaluated per segment at about what
    fusing within the planar tolerance left, with no breakpoint that separates
    faces fused.

    Returns
    -------
    beta, beta_cell : (n_iv,) breakpoint heights and their cells, sorted by
        (cell, lambda); elementary interval i spans beta[i]..beta[i+1].
    k0, k1 : (n_segments,) breakpoint index of each segment's ends.
    handover : (n_segments,) int, optional
        Where a breakpoint was dropped at a segment's higher end, the segment of
        the same face that goes on from there; -1 elsewhere. Only with ``face``.
    """
    end_cell = np.repeat(cell, 2)
    end_lam = lam.reshape(-1)
    # One float sort instead of a lexsort: cell + lambda / (just over its max);
    # float64 leaves ~1e-15 relative resolution, below eps (1e-9 of the size).
    end_scale = end_lam.max() * (1 + 1e-9) + 1e-300
    order = np.argsort(end_cell + end_lam / end_scale, kind="stable")
    sc, sl = end_cell[order], end_lam[order]
    new = np.ones(len(sl), bool)
    new[1:] = (sc[1:] != sc[:-1]) | (sl[1:] - sl[:-1] > eps)
    if flat is not None and flat.any():
        rank = np.empty(len(order), np.int64)
        rank[order] = np.arange(len(order))
        p, q = rank[0::2][flat], rank[1::2][flat]
        p, q = np.minimum(p, q), np.maximum(p, q)
        cover = np.zeros(len(sl) + 1, np.int64)
        np.add.at(cover, p + 1, 1)
        np.add.at(cover, q + 1, -1)
        new &= np.cumsum(cover[:-1]) <= 0
    cluster = np.cumsum(new) - 1               # per sorted end
    keep = np.ones(int(cluster[-1]) + 1 if len(cluster) else 0, bool)
    handover = np.full(len(cell), -1, np.int64)
    if face is not None and len(sl) > 1:
        size = np.bincount(cluster)
        upper = (order % 2).astype(bool)       # the higher end of its segment
        ef, et = face[order // 2], t.reshape(-1)[order]
        pair = np.flatnonzero(new[:-1] & (size[cluster[:-1]] == 2))   # first of the two
        through = ((upper[pair] != upper[pair + 1]) & (ef[pair] == ef[pair + 1])
                   & (order[pair] // 2 != order[pair + 1] // 2)
                   & (np.abs(et[pair] - et[pair + 1]) <= eps))
        keep[cluster[pair[through]]] = False
        i, j = pair[through], pair[through] + 1
        ending = np.where(upper[i], order[i], order[j]) // 2
        handover[ending] = np.where(upper[i], order[j], order[i]) // 2
    kept = np.cumsum(keep) - 1                 # per cluster: itself or the last kept below
    sorted_cluster = np.where(keep[cluster], kept[cluster],
                              kept[cluster] + (order % 2))  # dropped: start down, end up
    end_cluster = np.empty(len(order), np.int64)
    end_cluster[order] = sorted_cluster
    heads = np.flatnonzero(new)[keep]
    if face is None:
        return sl[heads], sc[heads], end_cluster[0::2], end_cluster[1::2]
    return sl[heads], sc[heads], end_cluster[0::2], end_cluster[1::2], handover


def _tops(k0, k1, beta, line, mu_p1, mu_p2, eps):
    """Per elementary interval, the segments each finger meets first.

    Evaluates every segment at the midpoint of every elementary interval it
    spans: between breakpoints the live segments do not cross. Returns two
    (len(beta),) arrays of segment ids, -1 where none is live.
    """
    span = k1 - k0
    ids = np.flatnonzero(span > 0)
    k0, counts = k0[ids], span[ids]
    rep = np.repeat(np.arange(len(ids)), counts)
    offset = np.arange(len(rep)) - np.repeat(np.cumsum(counts) - counts, counts)
    iv = k0[rep] + offset
    mid = 0.5 * (beta[iv] + beta[iv + 1])
    seg = ids[rep]
    base, slope = line
    tm = base[seg] + slope[seg] * mid
    n_iv = len(beta)
    return (_pick(iv, tm, mu_p1, seg, n_iv, eps, largest=True),
            _pick(iv, tm, mu_p2, seg, n_iv, eps, largest=False))


def _envelopes(geo, seg, s, f, a, height, options):
    n_cells = len(s)
    eps = geo.zero_length
    cell, t, lam = seg["cell"], seg["t"], seg["lam"]
    results = [([], None) for _ in range(n_cells)]
    if not len(cell):
        return results
    d_lam = lam[:, 1] - lam[:, 0]
    slope = (t[:, 1] - t[:, 0]) / np.where(d_lam > 0, d_lam, 1.0)
    line = (t[:, 0] - slope * lam[:, 0], slope)  # t = base + slope * lambda
    # Friction each segment's face needs, for either finger.
    normals, axes = geo.face_normals[seg["face"]], a[cell]
    cos = np.einsum("ij,ij->i", normals, axes)
    sin = np.linalg.norm(np.cross(normals, axes), axis=1)
    mu_p1, mu_p2 = required_mu(cos, sin), required_mu(-cos, sin)
    # Parallel to the axis within the tolerances: a lambda extent within the planar
    # tolerance and a direction within the angle tolerance (float noise on a face
    # along the axis; a fan's tiny chords are steep, and stay).
    flat = (d_lam <= geo.eps) & (d_lam <= geo.angle * np.abs(t[:, 1] - t[:, 0]))
    beta, beta_cell, k0, k1, handover = _breakpoints(cell, lam, eps, flat, seg["face"], t)
    top1, top2 = _tops(k0, k1, beta, line, mu_p1, mu_p2, eps)
    alive = np.flatnonzero(top1 >= 0)
    s1, s2 = top1[alive], top2[alive]
    c_iv = beta_cell[alive]
    lo, hi = beta[alive], beta[alive + 1]
    mu = np.maximum(mu_p1[s1], mu_p2[s2])
    ok = np.isfinite(mu)
    alive, s1, s2, c_iv, lo, hi, mu = (x[ok] for x in (alive, s1, s2, c_iv, lo, hi, mu))
    if options.active:
        alive, s1, s2, c_iv, lo, hi, mu = _apply_options(
            geo, seg, alive, s1, s2, c_iv, lo, hi, mu, s, f, a, height, options)
    if not len(alive):
        return results
    face1, face2 = seg["face"][s1], seg["face"][s2]
    # Maximal intervals: runs of touching pieces with the same pair of faces.
    start = np.ones(len(alive), bool)
    start[1:] = ((c_iv[1:] != c_iv[:-1]) | (face1[1:] != face1[:-1]) | (face2[1:] != face2[:-1])
                 | (lo[1:] - hi[:-1] > eps))
    first = np.flatnonzero(start)
    last = np.append(first[1:], len(alive)) - 1
    r_lo, r_hi, r_mu, r_cell = lo[first], hi[last], mu[first], c_iv[first]
    r_f1, r_f2 = face1[first], face2[first]
    best = best_runs(r_cell, r_mu, r_lo, r_hi, n_cells, tie=geo.zero)
    lam_star = 0.5 * (r_lo[best] + r_hi[best])
    # The piece of the best run that holds its midpoint, and the contacts there.
    piece = first[best] + np.array([
        np.searchsorted(lo[first[r]:last[r] + 1], ls, side="right") - 1
        for r, ls in zip(best, lam_star)], dtype=np.int64)
    cb = r_cell[best]
    p1 = _point(seg, _holding(seg, handover, s1[piece], lam_star), lam_star, a[cb], f[cb])
    p2 = _point(seg, _holding(seg, handover, s2[piece], lam_star), lam_star, a[cb], f[cb])
    grasp_of = {int(c): (float(lam_star[k]), p1[k], p2[k], float(r_mu[best[k]]))
                for k, c in enumerate(cb)}
    bounds = np.searchsorted(r_cell, np.arange(n_cells + 1)).tolist()
    every = list(map(Interval._make, zip(r_lo.tolist(), r_hi.tolist(), r_mu.tolist(),
                                         r_f1.tolist(), r_f2.tolist())))
    for c in range(n_cells):
        results[c] = (every[bounds[c]:bounds[c + 1]], grasp_of.get(c))
    return results


def best_runs(cell, mu, lo, hi, n_cells, *, tie):
    """Index of the recommended run of each cell that has runs: least friction, then widest.

    Parameters
    ----------
    cell : (r,) int, sorted
        Cell of each run.
    mu, lo, hi : (r,) float
        Friction each run needs and its lambda interval.
    n_cells : int
    tie : float
        Frictions within ``tie`` (relative, absolute below 1) of the cell's least
        are ties, and the widest of them wins: a friction 3e-10 above the least is
        rounding noise, and must not let a far narrower interval win (a rounding
        to fixed bins would split such a pair whenever a bin boundary falls between).

    Returns
    -------
    best : (k,) int
        One run per cell with runs, in cell order.
    """
    least = np.full(n_cells, np.inf)
    np.minimum.at(least, cell, mu)
    floor = least[cell]
    tied = mu <= floor + tie * np.maximum(1.0, np.abs(floor))
    # Ties first, then the widest, then the least friction, then the lower run.
    rank = np.lexsort((np.arange(len(cell)), mu, -(hi - lo), ~tied, cell))
    first = np.ones(len(rank), bool)
    first[1:] = cell[rank[1:]] != cell[rank[:-1]]
    return rank[first]


def _pick(iv, tm, mu, seg, n_iv, eps, *, largest):
    """Per elementary interval, the segment a finger from one side meets first.

    Ties (an edge lying in the grasp plane shows up as the same segment from
    both of its triangles, with the same bits: its corners are on the plane) go
    to the one needing less friction, then to the lower segment index so results
    do not depend on numpy's scatter order. ``eps`` is the zero length, not the
    planar tolerance: in a narrow elementary interval two distinct segments that
    share an end differ by less than the planar tolerance at its middle, and the
    one in front must win there.
    """
    key = tm if largest else -tm
    extreme = np.full(n_iv, -np.inf)
    np.maximum.at(extreme, iv, key)
    first = np.flatnonzero(key >= extreme[iv] - eps)  # ~one per interval
    iv, mu, seg = iv[first], mu[seg[first]], seg[first]
    best_mu = np.full(n_iv, np.inf)
    np.minimum.at(best_mu, iv, mu)
    chosen = mu <= best_mu[iv]
    out = np.full(n_iv, np.iinfo(np.int64).max)
    np.minimum.at(out, iv[chosen], seg[chosen])
    out[out == np.iinfo(np.int64).max] = -1
    return out


def _holding(seg, handover, ids, lam_star):
    """The segments, along the chains of ``handover``, whose own lambda range holds
    ``lam_star``: a segment evaluated past a dropped breakpoint (same face, one
    line up to the face's flatness) gives way to the triangle that is really
    there, so that a contact lies on the part's surface."""
    ids = ids.copy()
    lam = seg["lam"]
    back = np.full(len(handover), -1, np.int64)
    back[handover[handover >= 0]] = np.flatnonzero(handover >= 0)
    for _ in range(len(handover)):
        up = (lam_star > lam[ids, 1]) & (handover[ids] >= 0)
        down = (lam_star < lam[ids, 0]) & (back[ids] >= 0)
        if not (up.any() or down.any()):
            break
        ids = np.where(up, handover[ids], np.where(down, back[ids], ids))
    return ids


def _point(seg, ids, lam_star, a, f):
    """3D contact (relative to the COG) on segments ``ids`` at heights ``lam_star``."""
    t, lam = seg["t"][ids], seg["lam"][ids]
    r = (lam_star - lam[:, 0]) / (lam[:, 1] - lam[:, 0])
    tt = t[:, 0] + r * (t[:, 1] - t[:, 0])
    return tt[:, None] * a - lam_star[:, None] * f


def _line(seg, ids):
    """t = t0 + slope * lambda for segments ``ids``."""
    t, lam = seg["t"][ids], seg["lam"][ids]
    slope = (t[:, 1] - t[:, 0]) / (lam[:, 1] - lam[:, 0])
    return t[:, 0] - slope * lam[:, 0], slope


def _apply_options(geo, seg, alive, s1, s2, c_iv, lo, hi, mu, s, f, a, height, options):
    """Clip each elementary piece to what the gripper's limits allow."""
    lo, hi = lo.copy(), hi.copy()
    if options.min_height is not None:
        # Contact height above the table in pose s: d_s + lambda (s.f), the
        # same for both contacts since the axis is horizontal.
        sf = np.einsum("ij,ij->i", s, f)[c_iv]
        d = height[c_iv]
        need = options.min_height - d
        with np.errstate(divide="ignore", invalid="ignore"):
            bound = need / sf
        up = sf > 0
        down = sf < 0
        lo = np.where(up, np.maximum(lo, bound), lo)
        hi = np.where(down, np.minimum(hi, bound), hi)
        flat = sf == 0
        hi = np.where(flat & (need > 0), -np.inf, hi)
    if options.max_opening is not None:
        # Opening t1 - t2 is linear in lambda on a piece.
        b1, m1 = _line(seg, s1)
        b2, m2 = _line(seg, s2)
        w0, wm = b1 - b2, m1 - m2
        limit = options.max_opening
        with np.errstate(divide="ignore", invalid="ignore"):
            cross = (limit - w0) / wm
        lo = np.where(wm < 0, np.maximum(lo, cross), lo)
        hi = np.where(wm > 0, np.minimum(hi, cross), hi)
        const = wm == 0
        hi = np.where(const & (w0 > limit), -np.inf, hi)
    keep = hi - lo > geo.zero_length
    alive, s1, s2, c_iv, lo, hi, mu = (x[keep] for x in (alive, s1, s2, c_iv, lo, hi, mu))
    if options.edge_margin:
        alive, s1, s2, c_iv, lo, hi, mu = allowed_by_margin(
            geo, seg, alive, s1, s2, c_iv, lo, hi, mu, a, f, options.edge_margin)
    return alive, s1, s2, c_iv, lo, hi, mu


def contact_points(part: Part, cell: Cell, lambdas, faces) -> np.ndarray:
    """Where the grasp axis at height ``lambdas`` meets the planes of ``faces``.

    The paper's Eq. (3), in the file's frame: on a planar face the contact moves
    along a straight line as lambda changes.

    Returns
    -------
    points : (n, 3) float
    """
    lambdas = np.asarray(lambdas, float)
    faces = np.asarray(faces, int)
    if cell.axis is None:
        return np.zeros((0, 3))
    poses = {p.id: p for p in _poses_of(part)}
    f = poses[cell.target].normal
    a = cell.axis
    n = part.face_normals[faces]
    d = part.face_offsets[faces] - n @ part.com
    t = (d + lambdas * (n @ f)) / (n @ a)
    return part.com + t[:, None] * a - lambdas[:, None] * f


def envelope_segments(part: Part, cell: Cell) -> np.ndarray:
    """The accessible envelopes of a cell as straight pieces on the part.

    Returns
    -------
    segments : (n_intervals, 2, 2, 3) float
        For each interval, the path of the p1 contact then of the p2 contact,
        each from lambda = lo to lambda = hi, in the file's frame (the thick
        lines of the paper's Figs. 6-9).
    """
    if not cell.intervals:
        return np.zeros((0, 2, 2, 3))
    lo = np.array([iv.lo for iv in cell.intervals])
    hi = np.array([iv.hi for iv in cell.intervals])
    out = np.empty((len(lo), 2, 2, 3))
    for finger, attr in enumerate(("face_p1", "face_p2")):
        faces = np.array([getattr(iv, attr) for iv in cell.intervals])
        out[:, finger, 0] = contact_points(part, cell, lo, faces)
        out[:, finger, 1] = contact_points(part, cell, hi, faces)
    return out


def _poses_of(part: Part):
    from .poses import stable_poses
    return stable_poses(part)
