"""The edge margin option: contacts at least ``margin`` from their face's edges.

The paper (Sec. 6.2) suggests shrinking each face by an epsilon to allow for
errors in placing the fingers. A contact moves linearly along its face as
lambda changes, and the points within ``margin`` of an edge form a capsule, so
each boundary edge forbids one interval of lambda: the line/capsule
intersection, which is convex.
"""
from __future__ import annotations

import numpy as np

from .caching import CACHE

__all__ = ["allowed_by_margin", "face_boundaries"]


def face_boundaries(geo):
    """Boundary edges of every merged face, grouped by face (CSR layout).

    Returns
    -------
    starts : (n_faces + 1,) int
    a, b : (k, 3) float
        Edge end points relative to the COG, sorted by face.
    """
    def build():
        tri = geo.triangles
        e_from, e_to = tri.reshape(-1), np.roll(tri, -1, axis=1).reshape(-1)
        e_face = np.repeat(geo.face_ids, 3)
        key = np.stack([e_face, np.minimum(e_from, e_to), np.maximum(e_from, e_to)], axis=1)
        _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
        boundary = np.flatnonzero(counts[inverse.reshape(-1)] == 1)
        boundary = boundary[np.argsort(e_face[boundary], kind="stable")]
        n_faces = len(geo.face_normals)
        starts = np.searchsorted(e_face[boundary], np.arange(n_faces + 1))
        return starts, geo.vertices[e_from[boundary]], geo.vertices[e_to[boundary]]
    # By content, not id(geo): an evicted geometry's id can be reused by another part's.
    return CACHE.get_or_compute(("boundaries", geo.key), build)


def _quadratic_interval(qa, qb, qc):
    """Where qa x^2 + 2 qb x + qc < 0, for qa > 0: (lo, hi), empty as lo > hi."""
    disc = qb * qb - qa * qc
    root = np.sqrt(np.clip(disc, 0.0, None))
    safe = np.where(qa > 0, qa, 1.0)
    lo, hi = (-qb - root) / safe, (-qb + root) / safe
    empty = (disc <= 0) | (qa <= 0)
    return np.where(empty, np.inf, lo), np.where(empty, -np.inf, hi)


def _forbidden(p, d, a, b, margin):
    """Lambda interval where p + lambda d is within ``margin`` of segment a-b."""
    e = b - a
    length = np.linalg.norm(e, axis=1)
    u = e / length[:, None]
    intervals = []
    for end in (a, b):
        r = p - end
        intervals.append(_quadratic_interval(
            np.einsum("ij,ij->i", d, d), np.einsum("ij,ij->i", d, r),
            np.einsum("ij,ij->i", r, r) - margin * margin))
    r = p - a
    r_perp = r - np.einsum("ij,ij->i", r, u)[:, None] * u
    d_perp = d - np.einsum("ij,ij->i", d, u)[:, None] * u
    qa = np.einsum("ij,ij->i", d_perp, d_perp)
    qc = np.einsum("ij,ij->i", r_perp, r_perp) - margin * margin
    c_lo, c_hi = _quadratic_interval(qa, np.einsum("ij,ij->i", d_perp, r_perp), qc)
    parallel = qa <= 1e-300
    c_lo = np.where(parallel & (qc < 0), -np.inf, c_lo)
    c_hi = np.where(parallel & (qc < 0), np.inf, c_hi)
    # Stay between the caps: 0 <= (r + lambda d).u <= |e|.
    ru, du = np.einsum("ij,ij->i", r, u), np.einsum("ij,ij->i", d, u)
    with np.errstate(divide="ignore", invalid="ignore"):
        x0, x1 = -ru / du, (length - ru) / du
    s_lo, s_hi = np.minimum(x0, x1), np.maximum(x0, x1)
    inside = (ru >= 0) & (ru <= length)
    s_lo = np.where(du == 0, np.where(inside, -np.inf, np.inf), s_lo)
    s_hi = np.where(du == 0, np.where(inside, np.inf, -np.inf), s_hi)
    intervals.append((np.maximum(c_lo, s_lo), np.minimum(c_hi, s_hi)))
    lo = np.minimum.reduce([iv[0] for iv in intervals])
    hi = np.maximum.reduce([iv[1] for iv in intervals])
    return lo, hi


def allowed_by_margin(geo, seg, alive, s1, s2, c_iv, lo, hi, mu, a, f, margin):
    """Split and drop pieces so both contacts keep ``margin`` from their face's edges."""
    starts, e_a, e_b = face_boundaries(geo)
    n = len(alive)
    forbid_piece, forbid_lo, forbid_hi = [], [], []
    for ids in (s1, s2):
        t, lam = seg["t"][ids], seg["lam"][ids]
        slope = (t[:, 1] - t[:, 0]) / (lam[:, 1] - lam[:, 0])
        t0 = t[:, 0] - slope * lam[:, 0]
        ax, fx = a[c_iv], f[c_iv]
        p = t0[:, None] * ax                 # contact at lambda = 0 (extended line)
        d = slope[:, None] * ax - fx         # its velocity in lambda
        face = seg["face"][ids]
        counts = starts[face + 1] - starts[face]
        piece = np.repeat(np.arange(n), counts)
        edge = (np.arange(len(piece)) - np.repeat(np.cumsum(counts) - counts, counts)
                + np.repeat(starts[face], counts))
        f_lo, f_hi = _forbidden(p[piece], d[piece], e_a[edge], e_b[edge], margin)
        hit = (f_hi > lo[piece]) & (f_lo < hi[piece])
        forbid_piece.append(piece[hit])
        forbid_lo.append(f_lo[hit])
        forbid_hi.append(f_hi[hit])
    fp = np.concatenate(forbid_piece)
    fl, fh = np.concatenate(forbid_lo), np.concatenate(forbid_hi)
    order = np.lexsort((fl, fp))
    fp, fl, fh = fp[order], fl[order], fh[order]
    bounds = np.searchsorted(fp, np.arange(n + 1))
    out = []
    eps = geo.zero_length  # pieces narrower than this are zero-length
    for k in range(n):
        cursor = lo[k]
        for j in range(bounds[k], bounds[k + 1]):
            if fl[j] > cursor + eps:
                out.append((k, cursor, min(fl[j], hi[k])))
            cursor = max(cursor, fh[j])
            if cursor >= hi[k]:
                break
        if hi[k] - cursor > eps:
            out.append((k, cursor, hi[k]))
    out = [o for o in out if o[2] - o[1] > eps]
    if not out:
        empty = np.zeros(0, np.int64)
        return empty, empty, empty, empty, np.zeros(0), np.zeros(0), np.zeros(0)
    k = np.array([o[0] for o in out])
    new_lo = np.array([o[1] for o in out])
    new_hi = np.array([o[2] for o in out])
    return alive[k], s1[k], s2[k], c_iv[k], new_lo, new_hi, mu[k]
