"""Pose probabilities: the exact gradient-flow basins (``Pose.probability``) and the
solid-angle estimate (``Pose.probability_solid_angle``) against references written
elsewhere than the planner.

- Closed forms: a cuboid's basins are four spherical quadrilaterals per face
  (tests/capture_reference.box_basin_probabilities); the exact areas must match them
  to float precision on clean boxes and to float32 noise on rotated, jittered ones far
  from the origin.
- The planner's own flow counted on a dense lattice, an independent integration of
  the same flow (the exact scheme shares only the cells with it), to the lattice's
  spacing. (Against brute-force epsilon-steepest descent from random orientations,
  on every test part: tests/planner/test_capture_regions.py.)
- The solid-angle estimate against facets' solid angles given to the pose that brute
  descent from each facet's normal reaches (tests/capture_reference).
- Marginal poses get both numbers: the share that reaches them when they count as
  minima beside the stable poses.
- CaptureRegion.contains with a margin is a level margin: every configuration within
  the margin of a configuration inside by the margin is inside.
- Tiny capture regions (a face whose COG projection is a hair inside it) get arcs and
  an area, checked against a dense sample of a small cap around their normal.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import trimesh

import planner
from planner import Part
from planner.capture import basin_probabilities, capture_regions, fibonacci_sphere
from planner.poses import marginal_poses, stable_poses
from tests import capture_reference as cr
from tests import generated
from tests.conftest import sample_part_path

PARTS = ["featuretype.STL", "angle_block.STL", "idler_riser.STL", "plate_holes.STL",
         "octagonal_pocket.stl", "1002_tray_bottom.STL", "round.stl", "7_8ths_cube.stl",
         "origin_inside.STL", "counter.unitsmm.STL", "dice/binom3.obj", "box.STL"]
GENERATED = generated.generated_parts({"star_prism": 1, "convex": 2, "l_bracket": 1,
                                       "u_shape": 1, "stepped_shaft": 1})


def _load(name):
    from pathlib import Path

    path = Path(__file__).parents[1] / "data" / "parts" / name
    return planner.load_part(path if path.exists() else sample_part_path(name))


def _part(vertices, triangles, com=None):
    if com is None:
        com = trimesh.Trimesh(vertices, triangles, process=False).center_mass
    return Part(np.asarray(vertices, float), np.asarray(triangles), np.asarray(com, float))


def _box(half, rng=None):
    m = trimesh.creation.box(extents=2 * np.asarray(half, float))
    v, t, rot = np.asarray(m.vertices, float), np.asarray(m.faces), np.eye(3)
    com = np.zeros(3)
    if rng is not None:
        rot = generated.random_rotation(rng)
        offset = rng.uniform(-40, 40, 3)
        v, com = v @ rot.T + offset, offset
        v = v.astype(np.float32).astype(float)
    return Part(v, t, com), rot


# ------------------------------------------------------------------------ closed forms

def test_cube_has_six_equal_basins():
    part, _ = _box((1, 1, 1))
    poses = stable_poses(part)
    assert len(poses) == 6
    for p in poses:
        assert p.probability == pytest.approx(1 / 6, abs=1e-12)
        assert p.probability_solid_angle == pytest.approx(1 / 6, abs=1e-12)


@pytest.mark.parametrize("half", [(1, 2, 3), (1, 1.5, 2), (0.3, 1, 1.2), (1, 1, 4),
                                  (0.5, 3, 3.2), (0.05, 1, 1.01), (1, 10, 11)])
def test_cuboid_basins_are_the_closed_form(half):
    expect = cr.box_basin_probabilities(half)
    for rng, tol in [(None, 1e-12), (np.random.default_rng(int(10 * sum(half))), 2e-6)]:
        part, rot = _box(half, rng)
        poses = stable_poses(part)
        assert len(poses) == 6
        for p in poses:
            axis = int(np.argmax(np.abs(rot.T @ p.normal)))
            assert p.probability == pytest.approx(expect[axis], abs=tol), (half, axis)
        assert sum(p.probability for p in poses) == pytest.approx(1, abs=1e-12)


# ------------------------------------------------------------------------ brute force

def _check_lattice(part, n=2 ** 17):
    """The exact areas against the planner's flow counted on a Fibonacci lattice of n
    points. The count of a share is off by a fraction of the points along its
    boundary: at most (boundary length / spacing) / n; on these parts the boundaries
    are a few radians, so 2 rad / spacing / n (1.6e-3 at 2**17; observed <= 1e-4)."""
    exact = basin_probabilities(part)
    lattice = basin_probabilities(part, method="lattice", n_samples=n)
    spacing = np.sqrt(4 * np.pi / n)
    assert sum(exact.values()) == pytest.approx(1, abs=1e-9)
    for i, p in exact.items():
        assert p == pytest.approx(lattice[i], abs=2.0 / spacing / n), i


@pytest.mark.parametrize("name", PARTS)
def test_real_part_basins_against_lattice(name):
    _check_lattice(_load(name))


@pytest.mark.parametrize("name,vertices,triangles", GENERATED, ids=[g[0] for g in GENERATED])
def test_generated_part_basins_against_lattice(name, vertices, triangles):
    # (Against epsilon-steepest descent: test_capture_regions, whose brute force
    # does not stall on these parts' near-marginal faces as the reference's may.)
    _check_lattice(_part(vertices, triangles))


def test_rotated_jittered_far_part_gives_the_same_probabilities():
    base = _load("featuretype.STL")
    rng = np.random.default_rng(11)
    v, t, com = generated.float32_noise(
        generated.rotated((base.vertices, base.triangles, base.com), rng, shift=200.0))
    moved = Part(v, t, com)
    rot = np.linalg.lstsq(base.vertices - base.com, v - com, rcond=None)[0].T
    pa, pb = stable_poses(base), stable_poses(moved)
    assert len(pa) == len(pb)
    for p in pa:
        q = max(pb, key=lambda o: o.normal @ (rot @ p.normal))
        assert q.probability == pytest.approx(p.probability, abs=1e-5)
        assert q.probability_solid_angle == pytest.approx(p.probability_solid_angle, abs=1e-5)


# ------------------------------------------------------------------------ solid angles

@pytest.mark.parametrize("name", ["featuretype.STL", "angle_block.STL", "dice/binom3.obj",
                                  "7_8ths_cube.stl"])
def test_solid_angle_estimate_against_reference(name):
    part = _load(name)
    poses = stable_poses(part)
    ref = cr.solid_angle_probabilities(part)
    assert sum(p.probability_solid_angle for p in poses) == pytest.approx(1, abs=1e-9)
    for k, p in enumerate(poses):
        assert p.probability_solid_angle == pytest.approx(ref[k], abs=1e-3), p.id


def test_every_pose_has_both_numbers():
    for name in PARTS:
        part = _load(name)
        for p in stable_poses(part) + marginal_poses(part):
            assert isinstance(p.probability, float) and 0 <= p.probability <= 1
            assert isinstance(p.probability_solid_angle, float)
            assert 0 <= p.probability_solid_angle <= 1


# ------------------------------------------------------------------------ marginal poses

def _chamfered_box():
    """A 2 x 2 x 2 box with the edge x = z = 1 chamfered (plane x + z = 1.5), its COG
    put at (0.5, 0, 0): the top face's COG projection (0.5, 0, 1) lies on its edge
    with the chamfer, and the chamfer's, (1, 0, 0.5), on its edge with +x: two
    marginal poses."""
    box = trimesh.creation.box(extents=(2, 2, 2))
    cut = trimesh.intersections.slice_mesh_plane(box, -np.array([1, 0, 1]) / np.sqrt(2),
                                                 np.array([0.75, 0, 0.75]), cap=True)
    return Part(np.asarray(cut.vertices, float), np.asarray(cut.faces), np.array([0.5, 0, 0]))


def test_marginal_poses_get_the_share_that_reaches_them():
    part = _chamfered_box()
    stable, marginal = stable_poses(part), marginal_poses(part)
    normals = sorted(tuple(np.round(p.normal, 6)) for p in marginal)
    s = round(1 / np.sqrt(2), 6)
    assert normals == [(0.0, 0.0, 1.0), (s, 0.0, s)]
    assert sum(p.probability for p in stable) == pytest.approx(1, abs=1e-12)
    assert sum(p.probability_solid_angle for p in stable) == pytest.approx(1, abs=1e-12)
    # With the marginal faces minima too: the sphere partitioned among all of them
    # (counted on the lattice, independently of the exact areas).
    minima = stable + tuple(replace(m, id=100 + m.id) for m in marginal)
    lattice = basin_probabilities(part, minima, method="lattice", n_samples=2 ** 18)
    assert sum(lattice.values()) == pytest.approx(1, abs=1e-9)
    spacing = np.sqrt(4 * np.pi / 2 ** 18)
    for m in marginal:
        assert m.probability == pytest.approx(lattice[100 + m.id], abs=spacing / 2)
        assert m.probability > 0.01 and m.probability_solid_angle > 0.01
    # Solid angles: at least the top face's own (x from -1 to 0.5, y from -1 to 1,
    # 1 above the COG at x = 0.5): all of it stays there, more may roll onto it.
    top = next(m for m in marginal if m.normal[2] > 0.99)

    def rect(x0, x1, y0, y1, d):       # solid angle of [x0, x1] x [y0, y1] at height d
        f = lambda x, y: np.arctan2(x * y, d * np.sqrt(x * x + y * y + d * d))
        return f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0)

    own = rect(-1.5, 0.0, -1.0, 1.0, 1.0) / (4 * np.pi)
    assert top.probability_solid_angle >= own - 1e-9


# ------------------------------------------------------------------------ regions

def test_contains_with_margin_is_a_level_margin():
    part = _load("featuretype.STL")
    R = np.linalg.norm(np.asarray(part.mesh.convex_hull.vertices) - part.com, axis=1).max()
    rng = np.random.default_rng(2)
    q = fibonacci_sphere(20000)
    u = (q @ (np.asarray(part.mesh.convex_hull.vertices) - part.com).T).max(axis=1)
    for region in capture_regions(part):
        if region.level is None:
            continue
        m = 0.02
        strict = region.contains(q, margin=m)
        assert np.array_equal(region.contains(q, margin=0.0), region.contains(q))
        assert not np.any(strict & (u >= region.level - R * m))
        assert np.array_equal(strict, region.contains(q) & (u < region.level - R * m))
        # Any tilt of up to m keeps such a configuration in the region.
        for x in q[strict][:40]:
            d = rng.normal(size=(50, 3))
            d -= (d @ x)[:, None] * x
            d /= np.linalg.norm(d, axis=1, keepdims=True)
            ang = rng.uniform(0, m, 50)[:, None]
            tilted = np.cos(ang) * x + np.sin(ang) * d
            assert region.contains(tilted).all()


def _check_small_regions(part):
    poses = {p.id: p for p in stable_poses(part)}
    hull = np.asarray(part.mesh.convex_hull.vertices, float) - part.com
    rng = np.random.default_rng(4)
    for r in capture_regions(part):
        if r.level is None or r.area > 1e-3:
            continue
        assert r.arcs, r.pose
        n = poses[r.pose].normal
        far = max(np.arccos(np.clip(a.points(16) @ n, -1, 1)).max() for a in r.arcs)
        # Uniform samples of the cap of radius 1.3 * far about the normal.
        rho = 1.3 * far
        k = 200_000
        z = 1 - rng.uniform(0, 1 - np.cos(rho), k)
        phi = rng.uniform(0, 2 * np.pi, k)
        e1 = np.cross(n, [1, 0, 0] if abs(n[0]) < 0.9 else [0, 1, 0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(n, e1)
        s = np.sqrt(1 - z * z)[:, None]
        pts = z[:, None] * n + s * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
        inside = (pts @ hull.T).max(axis=1) < r.level
        cap = 2 * np.pi * (1 - np.cos(rho))
        share = inside.mean()
        sigma = np.sqrt(share * (1 - share) / k)
        assert r.area == pytest.approx(share * cap, abs=5 * sigma * cap + 1e-3 * r.area), r.pose
        assert r.area > 0


def test_tiny_regions_get_arcs_and_areas():
    _check_small_regions(_load("plate_holes.STL"))
    _check_small_regions(_load("featuretype.STL"))
    v, t = generated.plate_with_holes(2000)
    _check_small_regions(_part(v, t))
