"""planner.hull gives trimesh's convex hull bit for bit, or leaves it to trimesh."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner import load_part
from planner.hull import convex_hull

PARTS = Path(__file__).resolve().parents[2] / "resources" / "parts"


def _trimesh_hull(points):
    hull = trimesh.convex.convex_hull(points)
    return hull.vertices, hull.faces, hull.face_normals, hull.area_faces


def _points():
    rng = np.random.default_rng(7)
    yield "cloud", rng.normal(size=(500, 3)) * 30.0
    yield "grid", np.stack(np.meshgrid(*[np.arange(4.0)] * 3), -1).reshape(-1, 3)  # coplanar
    for path in sorted(PARTS.glob("*.[sS][tT][lL]")):
        yield path.name, load_part(path).vertices


@pytest.mark.parametrize("name, points", list(_points()), ids=lambda x: x if isinstance(x, str) else "")
def test_same_hull_as_trimesh(name, points):
    mine = convex_hull(points)
    assert mine is not None, f"{name}: expected the fast path"
    for ours, theirs in zip(mine, _trimesh_hull(points)):
        assert np.array_equal(ours, np.asarray(theirs)), name


def test_left_to_trimesh_where_its_repairs_would_act():
    from planner.hull import _crosses, _unitize, _unrepaired

    flat = np.c_[np.random.default_rng(1).random((50, 2)), np.zeros(50)]
    assert convex_hull(flat) is None  # qhull fails: trimesh joggles
    box = trimesh.creation.box()
    v, f = np.asarray(box.vertices), np.asarray(box.faces)
    normals = _unitize(_crosses(v[f]))[0]
    assert _unrepaired(v, f, normals)
    assert not _unrepaired(v, f[:, ::-1], -normals)  # inside out: trimesh inverts it
    assert not _unrepaired(np.r_[v, v[:1] + 1e-10], f, normals)  # equal to 8 digits: merged
    assert not _unrepaired(v, f[1:], normals[1:])  # open: trimesh would try to mend it
