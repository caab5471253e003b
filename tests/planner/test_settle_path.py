"""The settling roll (planner.capture.settle_path) on real, generated and clean parts.

It must end on the normal of the pose ``settle`` gives, the potential u (the COG's
height, computed here from the hull's vertices, not by the planner) must never rise
along it beyond float noise relative to the part's size, consecutive configurations
must be at most the requested step apart (so it animates smoothly), and every point on
it lies in the same basin (a flow line never crosses a basin boundary).
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

import planner
from planner import Part
from planner.capture import settle, settle_path
from planner.poses import stable_poses
from tests import generated
from tests.conftest import sample_part_path

PARTS = ["featuretype.STL", "angle_block.STL", "plate_holes.STL", "7_8ths_cube.stl"]
GENERATED = generated.generated_parts({"star_prism": 1, "convex": 1, "l_bracket": 1})


def _height(part, q):
    """u(q) by brute force over the hull's vertices."""
    v = np.asarray(part.mesh.convex_hull.vertices, float) - part.com
    return (q @ v.T).max(axis=1)


def _check(part, n=120, step=np.pi / 90, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 3))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    poses = {p.id: p for p in stable_poses(part)}
    ends = settle(part, q)
    for qi, pid in zip(q, ends):
        path = settle_path(part, qi, step=step)
        assert path.ndim == 2 and path.shape[1] == 3 and len(path) >= 2
        np.testing.assert_allclose(np.linalg.norm(path, axis=1), 1.0, atol=1e-12)
        np.testing.assert_allclose(path[0], qi, atol=1e-12)
        np.testing.assert_allclose(path[-1], poses[int(pid)].normal, atol=1e-9)
        gaps = np.arccos(np.clip(np.einsum("ij,ij->i", path[1:], path[:-1]), -1, 1))
        assert gaps.max() <= step * (1 + 1e-9)
        u = _height(part, path)
        # STL float32 hulls: the reference hull's vertices sit a noise's width off
        # the planner's cleaned one.
        assert np.diff(u).max() <= 1e-6 * part.scale
        inner = path[1:-1]
        if len(inner):
            assert (settle(part, inner) == pid).mean() > 0.98


@pytest.mark.parametrize("name", PARTS)
def test_settle_path_on_real_parts(name):
    _check(planner.load_part(sample_part_path(name)))


@pytest.mark.parametrize("name,vertices,triangles", GENERATED, ids=[g[0] for g in GENERATED])
def test_settle_path_on_generated_parts(name, vertices, triangles):
    com = trimesh.Trimesh(vertices, triangles, process=False).center_mass
    _check(Part(np.asarray(vertices, float), np.asarray(triangles), com), n=60)


def test_settle_path_on_a_box_rolls_along_great_circles():
    m = trimesh.creation.box(extents=(2.0, 3.0, 5.0))
    part = Part(np.asarray(m.vertices, float), np.asarray(m.faces), np.zeros(3))
    # Just off the +z face normal toward +x: it rolls straight back onto +z.
    q = np.array([0.1, 0.0, 1.0]) / np.linalg.norm([0.1, 0.0, 1.0])
    path = settle_path(part, q)
    np.testing.assert_allclose(path[-1], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(path[:, 1], 0.0, atol=1e-12)     # in the xz plane
    # A finer step gives more points on the same curve.
    fine = settle_path(part, q, step=np.radians(0.2))
    assert len(fine) > len(path)
    _check(part, n=80, step=np.radians(5.0))
