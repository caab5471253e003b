"""Tests of the brute-force capture reference itself (tests/capture_reference.py).

The reference will judge ``planner.capture``; here it is checked against closed forms
(the cube, cuboids), published / measured numbers (the binomial die), two independent
brute-force computations of it (steepest descent vs sampled sublevel sets) and the
exact-pivot reference (tests/reference.py): a capturing cell never needs more friction
than its exact cell. Tolerances are relative to the part's size or stated in the
sampling's own terms (basin boundaries resolved to the descent step, axis directions to
pi / n_phi).
"""
from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
import trimesh

from planner import Part, load_part
from tests import capture_reference as cr
from tests import generated
from tests.reference import RefPart, exact_intervals

DATA = __import__("pathlib").Path(__file__).resolve().parents[1] / "data" / "parts"
N_PHI = 120
# Best sampled axis direction within 0.9 pi / N_PHI of any direction (golden jitter in
# [0.1, 0.9] of each step): the friction tan(theta) moves by at most (1 + mu^2) dtheta.
PHI_ERR = 0.9 * math.pi / N_PHI


def mu_tol(mu):
    return (1 + mu * mu) * PHI_ERR + 1e-9


def box_part(extents, rng=None):
    """A box with the given edge lengths; with ``rng``: randomly rotated, moved far from
    the origin and rounded to float32 (as an STL would store it). Returns the part and
    the rotation (part frame = R @ box frame)."""
    mesh = trimesh.creation.box(extents=extents)
    v, t = mesh.vertices, mesh.faces
    rot = np.eye(3)
    if rng is not None:
        v, t = generated.float32_noise(generated.rotated((v, t), rng, shift=30.0))
        # recover the rotation from the moved vertices
        rot = np.linalg.lstsq(mesh.vertices - mesh.vertices.mean(0), v - v.mean(0),
                              rcond=None)[0].T
    com = trimesh.Trimesh(v, t, process=False).center_mass
    return Part(v, t, com), rot


def _axis_of(normal, rot):
    """(axis index, sign) of a pose normal in the box frame."""
    local = rot.T @ normal
    k = int(np.argmax(np.abs(local)))
    assert abs(abs(local[k]) - 1) < 1e-5
    return k, int(np.sign(local[k]))


# --------------------------------------------------------------------------------------
# Basins (settle)


def test_cube_has_six_equal_basins():
    part, _ = box_part((1, 1, 1), np.random.default_rng(3))
    prob = cr.basin_probabilities(part, 6000)
    assert prob[-1] == 0                                          # nothing stalled
    np.testing.assert_allclose(prob[:-1], 1 / 6, atol=0.004)


def test_box_closed_form_is_right_for_cube_and_sums_to_one():
    np.testing.assert_allclose(cr.box_basin_probabilities((1, 1, 1)), 1 / 6)
    for half in ((0.5, 1, 1.5), (1, 1, 3), (0.2, 1, 1.1)):
        assert abs(2 * cr.box_basin_probabilities(half).sum() - 1) < 1e-12
    # a longer box rests on its long sides more often
    p = cr.box_basin_probabilities((0.5, 1, 1.5))
    assert p[0] > p[1] > p[2]


@pytest.mark.parametrize("extents,seed", [((1, 2, 3), 1), ((1, 1, 2), 2), ((1, 1.5, 4), 3)])
def test_cuboid_basins_match_closed_form(extents, seed):
    part, rot = box_part(extents, np.random.default_rng(seed))
    prob = cr.basin_probabilities(part, 6000)
    expect = cr.box_basin_probabilities(np.asarray(extents) / 2)
    assert prob[-1] == 0
    from planner import stable_poses
    for k, pose in enumerate(stable_poses(part)):
        axis, _ = _axis_of(pose.normal, rot)
        assert abs(prob[k] - expect[axis]) < 0.006, (k, prob[k], expect[axis])


def test_dice_basins_differ_from_solid_angles():
    """binom3: the issue's 0.130/0.370 (basins) vs 0.135/0.365 (solid angles); both
    estimators recomputed here independently. The descent step 2e-3 rad resolves the
    basins to ~0.002; the difference between the estimators is larger."""
    part = load_part(DATA / "dice" / "binom3.obj")
    from planner import stable_poses
    poses = stable_poses(part)
    small = np.array([abs(p.normal[0]) > 0.8 for p in poses])
    basin = cr.basin_probabilities(part, 8000)
    assert basin[-1] == 0
    solid = cr.solid_angle_probabilities(part)
    assert abs(solid.sum() - 1) < 1e-9
    np.testing.assert_allclose(solid[small], 0.135, atol=0.0015)
    np.testing.assert_allclose(solid[~small], 0.365, atol=0.0015)
    np.testing.assert_allclose(basin[:-1][small], 0.130, atol=0.003)
    np.testing.assert_allclose(basin[:-1][~small], 0.370, atol=0.003)
    assert (basin[:-1][small] < solid[small] - 0.002).all()
    # the measured rolls: 74 of 329 on the small pair, closer to the basins
    measured = 74 / 329
    assert abs(basin[:-1][small].sum() - measured) < abs(solid[small].sum() - measured)


# --------------------------------------------------------------------------------------
# Capture regions


def test_cube_capture_regions_closed_form():
    """Cube of half-size 1/2: every saddle is at an edge's midpoint direction, u = sqrt(2)/2,
    so every level is sqrt(2)/2 and C(f) is {u < sqrt(2)/2} around f: the points whose
    largest coordinate (by size) is f's."""
    part, rot = box_part((1, 1, 1), np.random.default_rng(5))
    reg = cr.regions(part)
    np.testing.assert_allclose(reg.levels, math.sqrt(2) / 2, rtol=1e-6)
    q = cr.fibonacci_sphere(3000) @ np.diag([1, 1, 1]).T
    qp = q @ rot.T                                               # in the part frame
    u = 0.5 * np.abs(q).sum(axis=1)
    from planner import stable_poses
    for k, pose in enumerate(stable_poses(part)):
        axis, sign = _axis_of(pose.normal, rot)
        mine = (np.argmax(np.abs(q), axis=1) == axis) & (np.sign(q[:, axis]) == sign)
        got = cr.capture_region_member(part, k, qp)
        assert not (got & ~(mine & (u < math.sqrt(2) / 2))).any()    # never outside
        deep = mine & (u < math.sqrt(2) / 2 - 0.02)
        assert got[deep].all()                        # all but a thin boundary layer
    # the great circle through a face and an edge's saddle: inside for |t| < 45 deg
    t = np.radians([0.0, 20.0, 40.0, 46.0, 60.0])
    circle = np.column_stack([np.cos(t), np.sin(t), 0 * t]) @ rot.T
    k = next(i for i, p in enumerate(stable_poses(part)) if _axis_of(p.normal, rot) == (0, 1))
    assert cr.capture_region_member(part, k, circle).tolist() == [True, True, True,
                                                                  False, False]
    # Towards a corner, q(t) = cos t x + sin t (y + z) / sqrt 2 leaves C(x) where
    # cos t + sqrt 2 sin t = sqrt 2: resolved to 1e-3 rad (the contract's grasps lie
    # inside by a margin).
    # sqrt 3 cos(t - atan sqrt 2) = sqrt 2
    t0 = math.atan(math.sqrt(2)) - math.acos(math.sqrt(2 / 3))
    t = np.array([t0 - 1e-3, t0 + 1e-3])
    edge = np.column_stack([np.cos(t), np.sin(t) / math.sqrt(2), np.sin(t) / math.sqrt(2)])
    assert cr.capture_region_member(part, k, edge @ rot.T).tolist() == [True, False]


@pytest.mark.parametrize("extents", [(1, 2, 3), (1, 1, 2)])
def test_cuboid_levels_closed_form(extents):
    """Box half-extents h: the saddle between faces i and j is at sqrt(h_i^2 + h_j^2), so
    level(f_i) = sqrt(h_i^2 + min_{j != i} h_j^2)."""
    part, rot = box_part(extents, np.random.default_rng(7))
    reg = cr.regions(part)
    h = np.asarray(extents) / 2
    from planner import stable_poses
    for k, pose in enumerate(stable_poses(part)):
        i, _ = _axis_of(pose.normal, rot)
        others = [h[j] for j in range(3) if j != i]
        assert abs(reg.levels[k] - math.hypot(h[i], min(others))) < 1e-6 * part.scale


def _nonconvex_parts():
    out = []
    for kind, gen, seed in (("u_shape", generated.u_shape, 1),
                            ("star_prism", generated.star_prism, 2)):
        v, t = gen(np.random.default_rng(seed))
        v, t = generated.float32_noise(generated.rotated((v, t),
                                                         np.random.default_rng(seed + 10)))
        out.append((kind, Part(v, t, trimesh.Trimesh(v, t, process=False).center_mass)))
    return out


@pytest.mark.parametrize("name", ["dice", "u_shape", "star_prism"])
def test_capture_region_lies_in_its_basin(name):
    """Two independent computations: every certified member of C(f) settles on f by
    steepest descent (the capture region is inside the basin), and the regions are
    disjoint."""
    if name == "dice":
        part = load_part(DATA / "dice" / "binom3.obj")
    else:
        part = dict(_nonconvex_parts())[name]
    reg = cr.regions(part)
    rng = np.random.default_rng(0)
    members = reg.inside[:, :-len(reg.poses)]
    assert (members.sum(axis=0) <= 1).all()
    # a pose whose level is barely above its own height (tip angle of a few degrees)
    # has a region smaller than the sample spacing
    assert (members.sum(axis=1) > 0).sum() >= min(4, len(reg.poses))
    for k in range(len(reg.poses)):
        idx = np.flatnonzero(members[k])
        if not len(idx):
            assert reg.levels[k] - reg.potential(reg.normals[k])[0] < 0.01 * part.scale
            continue
        pick = rng.choice(idx, min(300, len(idx)), replace=False)
        assert (cr.settle(part, reg.points[pick]) == k).all()


def test_capture_region_is_not_the_basin():
    """Cube: q = (0.8, 0.45, 0.4) / |.| lies above the level (sqrt 2 / 2) of every region
    (so in none, the regions do not cover the sphere), yet steepest descent takes it to
    +x: an admissible capturing grasp needs C(f), not the basin."""
    part, rot = box_part((1, 1, 1), np.random.default_rng(23))
    from planner import stable_poses
    q = (rot @ cr._unit(np.array([0.8, 0.45, 0.4])))[None]
    k = next(i for i, p in enumerate(stable_poses(part)) if _axis_of(p.normal, rot) == (0, 1))
    assert cr.settle(part, q)[0] == k
    assert not any(cr.capture_region_member(part, j, q)[0] for j in range(6))


# --------------------------------------------------------------------------------------
# Capturing grasps


def _cells(part):
    return cr.capturing_cells(part, n_phi=N_PHI)


def test_cube_capturing_cells_need_no_friction():
    """Cube: for every ordered pair, adjacent or opposite, an axis along the normal of a
    face perpendicular to the table works: its contacts are the two faces it pierces
    (mu = 0), and swinging about it reaches every direction of the great circle it is
    normal to, which passes through f and meets C(f) in an open arc. So every cell needs
    mu = 0 (up to the axis-direction sampling), inversions included, where exact pivots
    have no axis at all."""
    part, _ = box_part((1, 1, 1), np.random.default_rng(11))
    cells = _cells(part)
    from planner import stable_poses
    poses = stable_poses(part)
    assert len(cells) == 30
    for (i, j), cell in cells.items():
        assert cell["accessible"] and cell["mu"] <= mu_tol(0), (i, j, cell["mu"])
        grasp = dict(cell, mu=cell["mu"])
        assert not cr.check_capturing_grasp(part, i, j, grasp)
        # the contacts are the two faces the axis (nearly) pierces
        n1 = part.face_normals[cell["faces"][0]]
        n2 = part.face_normals[cell["faces"][1]]
        assert n1 @ cell["axis"] > 0.99 and n2 @ cell["axis"] < -0.99
        if poses[i].normal @ poses[j].normal < -0.5:
            # an inversion: the axis passes the table side of the COG, the part swings
            # over and hangs with gravity near -s
            assert cell["q"] @ poses[j].normal > 0.7


def test_cuboid_inversions():
    """1x2x3 box resting on any face: inverting it by one grasp needs an axis along a
    side face's normal (mu = 0), through a point on the table side of the COG whose
    direction, seen from the COG, lies in C(-s). Such points exist for every face: on the
    circle q(t) = cos t (-s) + sin t e (e the other side direction) u rises from h_s at
    t = 0 to the saddle between -s and e; the level of -s is at most that saddle, and u
    at t = 0 is below it."""
    part, rot = box_part((1, 2, 3), np.random.default_rng(13))
    from planner import stable_poses
    poses = stable_poses(part)
    inversions = [(i, j) for i, j in itertools.permutations(range(len(poses)), 2)
                  if poses[i].normal @ poses[j].normal < -0.99]
    assert len(inversions) == 6
    cells = cr.capturing_cells(part, n_phi=N_PHI, pairs=inversions)
    for (i, j) in inversions:
        cell = cells[(i, j)]
        assert cell["accessible"] and cell["mu"] <= mu_tol(0), (i, j, cell)
        assert not cr.check_capturing_grasp(part, i, j, cell)
        s = poses[i].normal
        axis_point = -cell["lam"] * cell["q"]
        assert axis_point @ s > 0                     # below the COG, towards the table
        assert cr.settle(part, cell["q"][None])[0] == j
        # the axis is (nearly) a side face's normal
        assert np.abs(rot.T @ cell["axis"]).max() > 0.99


@pytest.mark.parametrize("name", ["cube", "cuboid", "dice", "u_shape", "star_prism",
                                  "7_8ths_cube"])
def test_capturing_never_needs_more_than_exact(name):
    """Wherever the exact-pivot reference (q = f) finds a grasp, the capturing sampler
    finds one needing at most as much friction, up to the axis-direction sampling; and
    every sampled best grasp verifies."""
    if name == "cube":
        part, _ = box_part((1, 1, 1), np.random.default_rng(17))
    elif name == "cuboid":
        part, _ = box_part((1, 2, 3), np.random.default_rng(19))
    elif name == "dice":
        part = load_part(DATA / "dice" / "binom3.obj")
    elif name == "7_8ths_cube":
        part = load_part(DATA / "7_8ths_cube.stl")
    else:
        part = dict(_nonconvex_parts())[name]
    from planner import stable_poses
    poses = stable_poses(part)
    cells = _cells(part)
    ref = RefPart(part.vertices, part.triangles, part.com, part.face_ids)
    reg = cr.regions(part)
    step = 2 * ref.radius / 40                            # the sampler's grid spacing
    compared = 0
    for (i, j), cell in cells.items():
        if cell["accessible"]:
            assert not cr.check_capturing_grasp(part, i, j, cell), (name, i, j)
        s, f = poses[i].normal, poses[j].normal
        if np.linalg.norm(np.cross(s, f)) < 1e-9:
            continue
        # At the sampler's resolution: exact intervals wider than 3 grid steps, targets
        # whose region holds a cap of 0.15 rad (the sampled q lie within about a grid
        # step / lambda of f; tiny regions of barely stable poses are out of reach).
        exact = [iv for iv in exact_intervals(ref, s, f) if iv[1] - iv[0] > 3 * step]
        if not exact or reg.cap_radius(j) < 0.15:
            continue
        best = min(iv[2] for iv in exact)
        compared += 1
        assert cell["mu"] <= best + mu_tol(best), (name, i, j, cell["mu"], best)
    assert compared >= 4


def test_check_capturing_grasp_rejects_broken_grasps():
    part, _ = box_part((1, 2, 3))
    cells = cr.capturing_cells(part, n_phi=24, pairs=[(0, 1)])
    good = cells[(0, 1)]
    assert not cr.check_capturing_grasp(part, 0, 1, good)
    swapped = dict(good, p1=good["p2"], p2=good["p1"])
    assert cr.check_capturing_grasp(part, 0, 1, swapped)
    cheap = dict(good, mu=good["mu"] - 0.01 - good["mu"] * 0.5) if good["mu"] > 0.01 else None
    if cheap is not None:
        assert cr.check_capturing_grasp(part, 0, 1, cheap)
    from planner import stable_poses
    s = stable_poses(part)[0].normal
    # q outside C(f): the part would settle elsewhere
    other = next(k for k in range(len(stable_poses(part))) if k not in (0, 1))
    q_other = stable_poses(part)[other].normal
    wrong = dict(good, q=q_other, axis=np.cross(s, q_other) / np.linalg.norm(np.cross(s, q_other)))
    assert any("C(f)" in p for p in cr.check_capturing_grasp(part, 0, 1, wrong))
