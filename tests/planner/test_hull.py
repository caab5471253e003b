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


def test_t_junctions_closed():
    """A vertex on an edge that only one side has (trimesh drops the zero-area triangle
    qhull leaves there): the other side's triangle is split, every edge paired again."""
    from planner.hull import close_t_junctions

    v = np.array([[0, 0, 0], [2, 0, 0], [1, 2, 0], [1, 1, 2], [1, 0, 0.0]])  # 4 on edge 0-1
    whole = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [2, 0, 3]])
    split = np.r_[whole[[0, 2, 3]], [[0, 4, 3], [4, 1, 3]]]  # face 0-1-3 split at 4
    normals = np.zeros((len(split), 3))

    def unpaired(f):
        d = f[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
        key = set(map(tuple, d.tolist()))
        return [e for e in map(tuple, d.tolist()) if e[::-1] not in key]

    assert len(unpaired(split)) == 3
    faces, out_normals = close_t_junctions(v, split, normals)
    assert unpaired(faces) == [] and len(faces) == len(out_normals) == len(split) + 1
    areas = np.linalg.norm(np.cross(v[faces[:, 1]] - v[faces[:, 0]],
                                    v[faces[:, 2]] - v[faces[:, 0]]), axis=1)
    assert areas.min() > 0
    # Nothing to do on a closed hull: the arrays come back as they were.
    same, _ = close_t_junctions(v, whole, np.zeros((4, 3)))
    assert np.array_equal(same, whole)
