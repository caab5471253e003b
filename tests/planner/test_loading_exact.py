"""The faster forms of planner.loading's geometry give the bits of the plain ones.

Loading must not change a part's bytes; these pin the rewrites that rely on
how numpy adds (einsum's order of three products) and on the KD-tree's test.
"""
from __future__ import annotations

import numpy as np
import pytest

from planner import loading as L


def _cross(a, b):
    return np.cross(a, b)


@pytest.fixture(params=range(6))
def mesh(request):
    rng = np.random.default_rng(request.param)
    v = rng.normal(0, 10.0 ** (request.param - 2), (300, 3))
    if request.param % 2:
        v[rng.random(300) < 0.3] = 0.0
        v[rng.random(300) < 0.3] *= -0.0
    return v, rng.integers(0, 300, (int(rng.integers(1, 2000)), 3))


def test_tet_volumes_are_einsums(mesh):
    v, t = mesh
    plain = np.einsum("ij,ij->i", v[t[:, 0]], _cross(v[t[:, 1]], v[t[:, 2]])) / 6.0
    assert L._tet_volumes(v, t).tobytes() == plain.tobytes()


def test_sliver_geometry_is_einsums(mesh):
    v, t = mesh
    c = v[t]
    sides = (c[:, 1] - c[:, 0], c[:, 2] - c[:, 1], c[:, 0] - c[:, 2])
    longest = np.sqrt(np.maximum.reduce([np.einsum("ij,ij->i", s, s) for s in sides]))
    doubled = np.linalg.norm(_cross(sides[0], c[:, 2] - c[:, 0]), axis=1)
    fast = L._sliver_geometry(v, t)
    assert fast[0].tobytes() == longest.tobytes()
    assert fast[1].tobytes() == doubled.tobytes()


@pytest.mark.parametrize("seed", range(20))
def test_merge_of_new_vertices_is_a_full_merge(seed):
    rng = np.random.default_rng(seed)
    raw = rng.random((int(rng.integers(5, 400)), 3)).round(int(rng.integers(1, 4)))
    radius = 0.05
    kept, _, _, known = L._merge_vertices(raw, rng.integers(0, len(raw), (len(raw), 3)), radius)
    old = kept[rng.random(len(kept)) < 0.8]
    new = old[rng.integers(0, len(old), int(rng.integers(0, 30)))] + rng.normal(0, 0.02, (1, 3))
    v = np.concatenate([old, new])
    t = rng.integers(0, len(v), (len(v), 3))
    for r in (radius, radius / 2):
        full = L._merge_vertices(v, t, r, soup=False)
        fast = L._merge_vertices(v, t, r, soup=False, known=known)
        for a, b in zip(full[:3], fast[:3]):
            assert np.array_equal(a, b)


def test_has_repeats_is_the_rotation_sort():
    rng = np.random.default_rng(0)
    for _ in range(300):
        t = rng.integers(0, int(rng.integers(3, 12)), (int(rng.integers(1, 40)), 3))
        t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 2] != t[:, 0])]
        rotated = t[np.arange(len(t))[:, None], (np.argmin(t, axis=1)[:, None] + [0, 1, 2]) % 3]
        unique = len(np.unique(rotated, axis=0)) == len(t)
        assert L._has_repeats(t) == (not unique)
