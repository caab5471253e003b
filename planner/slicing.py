"""Finding the triangles a plane through the COG cuts, without touching the rest.

A cell's grasp plane crosses only a thin band of a large mesh (the counter
sample: ~175 of 87k triangles on average), so a pass over every triangle per
cell is what would make the matrix slow. Triangles are sorted along a Morton
curve and grouped into a shallow tree of axis-aligned boxes; all the planes of a
batch descend it together, level by level, in vectorised numpy.
"""
from __future__ import annotations

import numpy as np

__all__ = ["PlaneIndex"]

_LEAF = 8
_FANOUT = 4
_TOP = 64


def _spread_bits(x):
    """Spread the low 10 bits of ``x`` so that two zero bits follow each one."""
    x = x.astype(np.uint64) & np.uint64(0x3FF)
    x = (x | (x << np.uint64(16))) & np.uint64(0x030000FF)
    x = (x | (x << np.uint64(8))) & np.uint64(0x0300F00F)
    x = (x | (x << np.uint64(4))) & np.uint64(0x030C30C3)
    x = (x | (x << np.uint64(2))) & np.uint64(0x09249249)
    return x


def morton_order(points):
    """Permutation sorting ``points`` (n, 3) along a Z-order curve."""
    lo = points.min(axis=0)
    span = np.ptp(points, axis=0).max()
    cells = np.floor((points - lo) / (span if span > 0 else 1.0) * 1023.0).astype(np.int64)
    code = (_spread_bits(cells[:, 0]) | (_spread_bits(cells[:, 1]) << np.uint64(1))
            | (_spread_bits(cells[:, 2]) << np.uint64(2)))
    return np.argsort(code, kind="stable")


def _columns(lo, hi):
    """Box centres and half sizes as per-axis contiguous columns."""
    center, half = (lo + hi) / 2, (hi - lo) / 2
    return ([np.ascontiguousarray(center[:, j]) for j in range(3)],
            [np.ascontiguousarray(half[:, j]) for j in range(3)])


class PlaneIndex:
    """Box tree over the triangles of a mesh, for plane/half-plane queries.

    Parameters
    ----------
    corners : (n, 3, 3) float
        Triangle corners, in the frame whose origin the query planes pass through.
    """

    def __init__(self, corners):
        n = len(corners)
        lo, hi = corners.min(axis=1), corners.max(axis=1)
        self.order = morton_order(0.5 * (lo + hi)) if n else np.zeros(0, np.int64)
        self.n = n
        lo, hi = lo[self.order], hi[self.order]
        levels = []
        if n:
            starts = np.arange(0, n, _LEAF)
            lo, hi = np.minimum.reduceat(lo, starts), np.maximum.reduceat(hi, starts)
            levels.append(_columns(lo, hi))
            while len(lo) > _TOP:
                starts = np.arange(0, len(lo), _FANOUT)
                lo, hi = np.minimum.reduceat(lo, starts), np.maximum.reduceat(hi, starts)
                levels.append(_columns(lo, hi))
        self.levels = levels[::-1]  # root level first

    def query(self, normals, downs, margin=0.0):
        """Triangles that may meet each half-plane.

        The half-plane of query ``i`` is ``{x : normals[i].x = 0, downs[i].x < 0}``
        (a grasp plane through the COG, on the side ``-f`` of it), thickened by
        ``margin``: the exact test snaps points within it onto the plane, so a
        box lying just off the plane must not be culled.

        Returns
        -------
        query, position : (k,) int
            Candidate pairs (a superset of the triangles the half-plane meets);
            triangles are given by their position in :attr:`order`.
        """
        n_q = len(normals)
        if not self.n or not n_q:
            return np.zeros(0, np.int64), np.zeros(0, np.int64)
        # Structure of arrays: column gathers beat einsum on (k, 3) blocks.
        nj = [np.ascontiguousarray(normals[:, j]) for j in range(3)]
        dj = [np.ascontiguousarray(downs[:, j]) for j in range(3)]
        anj, adj = [np.abs(x) for x in nj], [np.abs(x) for x in dj]
        n_top = len(self.levels[0][0][0])
        q = np.repeat(np.arange(n_q), n_top)
        node = np.tile(np.arange(n_top), n_q)
        for depth, (center, half) in enumerate(self.levels):
            if depth:
                q = np.repeat(q, _FANOUT)
                node = (node[:, None] * _FANOUT + np.arange(_FANOUT)).reshape(-1)
                keep = node < len(center[0])
                q, node = q[keep], node[keep]
            c = [center[j][node] for j in range(3)]
            h = [half[j][node] for j in range(3)]
            n_q_ = [x[q] for x in nj]
            d_q = [x[q] for x in dj]
            dist = c[0] * n_q_[0] + c[1] * n_q_[1] + c[2] * n_q_[2]
            reach = h[0] * anj[0][q] + h[1] * anj[1][q] + h[2] * anj[2][q]
            down = c[0] * d_q[0] + c[1] * d_q[1] + c[2] * d_q[2]
            reach_d = h[0] * adj[0][q] + h[1] * adj[1][q] + h[2] * adj[2][q]
            hit = (np.abs(dist) <= reach + margin) & (down < reach_d + margin)
            q, node = q[hit], node[hit]
        tri = (node[:, None] * _LEAF + np.arange(_LEAF)).reshape(-1)
        q = np.repeat(q, _LEAF)
        keep = tri < self.n
        return q[keep], tri[keep]
