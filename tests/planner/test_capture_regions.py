"""Capture regions and gradient-flow basins (planner.capture) against references
written here.

- Steepest descent by brute force: small subgradient steps of u(q) = max_v (v - com) . q
  on the sphere, the step shrinking, from many random orientations; where it ends is
  the nearest pose normal. The basin probabilities must match its shares to the
  binomial sampling error, and each start it settles differently lies next to a basin
  boundary.
- Closed forms: a cube's six equal basins, and a cuboid's basins as spherical
  quadrilaterals (vertex direction, two saddles, face normal) per octant.
- Capture regions against a dense spherical sample of the sublevel set {u < level},
  split into connected components on the sample's neighbour graph: the component of
  the pose's normal is the region (membership and area), and the arcs lie on the level.
- The binom3 die: basins 0.130/0.370 (solid angles 0.135/0.365) and closer to the
  measured 329 rolls than the solid angles; rotated and float32-jittered parts give
  the same numbers.
"""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

import planner
from planner import Part
from planner.capture import (
    basin_probabilities,
    capture_regions,
    fibonacci_sphere,
    potential,
    settle,
)
from planner.poses import stable_poses
from tests import generated
from tests.conftest import sample_part_path

BAND = 1.0
# The brute force's resolution: starts within a few 2e-3 rad steps of a basin
# boundary may go either way (a boundary length of ~2 pi times that, over 4 pi).
DESCENT_SLACK = 2e-3
REAL_PARTS = ["featuretype.STL", "angle_block.STL", "idler_riser.STL", "plate_holes.STL",
              "octagonal_pocket.stl", "1002_tray_bottom.STL", "round.stl", "7_8ths_cube.stl",
              "origin_inside.STL"]
DESCENT_PARTS = ["featuretype.STL", "angle_block.STL", "7_8ths_cube.stl", "plate_holes.STL",
                 "idler_riser.STL", "octagonal_pocket.stl", "1002_tray_bottom.STL",
                 "origin_inside.STL"]
# (round.stl's 38 rim poses lie between saddles so shallow that the brute force's
# budget of 4 rad does not bring most starts within 0.01 rad of a pose normal; its
# basins are checked against the lattice in test_basin_probabilities.)
GENERATED = generated.generated_parts({"star_prism": 1, "convex": 2, "l_bracket": 1,
                                       "u_shape": 1, "stepped_shaft": 1})


def _part(vertices, triangles, com=None):
    if com is None:
        com = trimesh.Trimesh(vertices, triangles, process=False).center_mass
    return Part(np.asarray(vertices, float), np.asarray(triangles), np.asarray(com, float))


def _box(a, b, c, rotation=None, offset=(0.0, 0.0, 0.0)):
    m = trimesh.creation.box(extents=(2 * a, 2 * b, 2 * c))
    v = np.asarray(m.vertices, float)
    com = np.zeros(3)
    if rotation is not None:
        v, com = v @ rotation.T, com @ rotation.T
    return Part(v + offset, np.asarray(m.faces), com + offset)


def _hull_vertices(part):
    return np.asarray(part.mesh.convex_hull.vertices, float) - part.com


def _random_unit(rng, n):
    x = rng.normal(size=(n, 3))
    return x / np.linalg.norm(x, axis=1, keepdims=True)


def _min_norm(a, b, c):
    """(n, 3): the point of the triangle abc (rows of (n, 3) arrays) nearest the origin."""
    def seg(x, y):
        d = y - x
        t = np.clip(-np.einsum("ij,ij->i", x, d) / np.einsum("ij,ij->i", d, d).clip(1e-300),
                    0.0, 1.0)
        return x + t[:, None] * d
    best = [seg(a, b), seg(b, c), seg(a, c)]
    # Interior: a + s (b - a) + t (c - a) with the gradient of its norm zero.
    e1, e2 = b - a, c - a
    m11, m12, m22 = (np.einsum("ij,ij->i", x, y) for x, y in ((e1, e1), (e1, e2), (e2, e2)))
    r1, r2 = -np.einsum("ij,ij->i", a, e1), -np.einsum("ij,ij->i", a, e2)
    det = m11 * m22 - m12 * m12
    ok = np.abs(det) > 1e-300
    s_ = np.where(ok, (r1 * m22 - r2 * m12) / np.where(ok, det, 1), -1)
    t_ = np.where(ok, (m11 * r2 - m12 * r1) / np.where(ok, det, 1), -1)
    inner = (s_ >= 0) & (t_ >= 0) & (s_ + t_ <= 1)
    best.append(np.where(inner[:, None], a + s_[:, None] * e1 + t_[:, None] * e2, np.inf))
    best = np.stack(best)
    return best[np.argmin(np.linalg.norm(best, axis=2), axis=0), np.arange(len(a))]


def brute_descent(part, q):
    """Where steepest descent of u, in small steps, takes each q: the pose whose normal
    it ends nearest (pose ids), or 0 where it ends more than 0.01 rad from every pose
    normal (not converged).

    Epsilon-steepest descent: the direction is minus the shortest convex combination
    of the spherical gradients v - (v . q) q of the (up to three) hull vertices within
    a step's worth of the top, so that on a valley of u (the part rolling on an edge)
    it slides along the valley instead of chattering across it. Normalised steps of
    2e-3 rad (4 rad in all), then shrinking to 1e-5: a start nearer than a few steps to
    a basin boundary may go either way."""
    V = _hull_vertices(part)
    R = np.linalg.norm(V, axis=1).max()
    q = np.array(q, float)
    for eta in np.r_[np.full(2000, 2e-3), np.geomspace(2e-3, 1e-5, 600)]:
        h = q @ V.T
        top = np.argpartition(-h, 2, axis=1)[:, :3]
        ht = np.take_along_axis(h, top, axis=1)
        order = np.argsort(-ht, axis=1)
        top, ht = np.take_along_axis(top, order, axis=1), np.take_along_axis(ht, order, axis=1)
        active = ht >= ht[:, :1] - BAND * eta * R
        g = [V[top[:, k]] - ht[:, k, None] * q for k in range(3)]
        g[1] = np.where(active[:, 1, None], g[1], g[0])
        g[2] = np.where(active[:, 2, None], g[2], g[1])
        d = _min_norm(*g)
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        q = q - eta * np.where(norm > 1e-9 * R, d / norm.clip(1e-300), 0.0)
        q /= np.linalg.norm(q, axis=1, keepdims=True)
    poses = stable_poses(part)
    normals = np.array([p.normal for p in poses])
    near = q @ normals.T
    return np.where(near.max(axis=1) > np.cos(0.01),
                    np.array([p.id for p in poses])[np.argmax(near, axis=1)], 0)


def _check_against_descent(part, n=1500, seed=5):
    rng = np.random.default_rng(seed)
    q = _random_unit(rng, n)
    brute = brute_descent(part, q)
    assert np.mean(brute == 0) < 0.01
    q, brute = q[brute > 0], brute[brute > 0]
    n = len(q)
    exact = settle(part, q)
    probs = basin_probabilities(part)
    assert abs(sum(probs.values()) - 1) < 1e-9
    for pid, p in probs.items():
        share = np.mean(brute == pid)
        sigma = np.sqrt(max(p * (1 - p), 1 / n) / n)
        assert abs(share - p) < 4.5 * sigma + DESCENT_SLACK, (pid, share, p)
    # Each start settled differently lies at a basin boundary: a little way round
    # it, the exact flow reaches the brute force's pose too.
    odd = np.flatnonzero(brute != exact)
    assert len(odd) <= 0.03 * n, len(odd)
    for i in odd:
        near = _random_unit(rng, 300) * 0.04 + q[i]
        near /= np.linalg.norm(near, axis=1, keepdims=True)
        assert brute[i] in set(settle(part, near).tolist()), (i, brute[i], exact[i])


def _sublevel_component(part, level, pose_normal, n):
    """Sample points (n, 3) and a bool mask: the component of {u < level} holding the
    pose's normal, on the neighbour graph of a Fibonacci lattice. (Just below the
    level: at it, the component touches its neighbour at the saddle.)"""
    pts = fibonacci_sphere(n)
    below = potential(part, pts) < level
    idx = np.flatnonzero(below)
    spacing = np.sqrt(4 * np.pi / n)
    pairs = cKDTree(pts[idx]).query_pairs(1.6 * spacing, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])),
                       shape=(len(idx), len(idx)))
    _, comp = connected_components(graph, directed=False)
    mask = np.zeros(n, bool)
    seed = int(np.argmax(pts @ pose_normal))
    if below[seed]:
        mask[idx[comp == comp[np.searchsorted(idx, seed)]]] = True
    return pts, mask


def _check_regions(part, n=120_000):
    poses = {p.id: p for p in stable_poses(part)}
    regions = capture_regions(part)
    probs = basin_probabilities(part)
    scale = np.linalg.norm(_hull_vertices(part), axis=1).max()
    spacing = np.sqrt(4 * np.pi / n)
    for r in regions:
        if r.level is None:
            assert len(poses) == 1 and r.area == pytest.approx(4 * np.pi)
            continue
        assert potential(part, r.saddle[None])[0] == pytest.approx(r.level, abs=1e-9 * scale)
        assert r.level > poses[r.pose].distance
        assert r.contains(poses[r.pose].normal[None])[0] or r.area < 1e-6
        margin = 3 * spacing * scale
        pts, mask = _sublevel_component(part, r.level - margin, poses[r.pose].normal, n)
        inside = r.contains(pts)
        # Disagreement only within a few sample spacings of the level.
        u = potential(part, pts)
        deep = u < r.level - 2 * margin   # necks near the saddle may cut the graph above
        assert np.array_equal(inside[deep], mask[deep]), r.pose
        assert not inside[u >= r.level].any()
        # The area: the deep part of the component, plus the band to the level.
        band = r.contains(pts[~deep & (u < r.level)]).sum()
        mask &= deep
        assert r.area == pytest.approx((mask.sum() + band) / n * 4 * np.pi,
                                       abs=max(0.02 * r.area, 30 * spacing ** 2) + 1e-9)
        assert r.area <= 4 * np.pi * probs[r.pose] * (1 + 1e-9) + 1e-9   # C(f) in the basin
        for arc in r.arcs:
            a = arc.points(9)
            assert np.allclose(potential(part, a), r.level, atol=1e-9 * scale)
            assert np.allclose((a @ (arc.vertex - part.com)), r.level, atol=1e-9 * scale)
    # Regions are disjoint.
    pts = fibonacci_sphere(40_000)
    member = np.array([r.contains(pts) for r in regions])
    assert member.sum(axis=0).max() <= 1


# ------------------------------------------------------------------------- closed forms

def _quad_area(a, b, c, d):
    """Area of the spherical quadrilateral abcd (unit vectors, convex)."""
    def tri(x, y, z):
        num = abs(np.dot(x, np.cross(y, z)))
        den = 1 + x @ y + y @ z + z @ x
        return 2 * np.arctan2(num, den)
    return tri(a, b, c) + tri(a, c, d)


def _box_basins(a, b, c):
    """Closed-form basin shares of a centred box with half-sides a, b, c, by axis."""
    half = np.array([a, b, c], float)
    out = []
    for axis in range(3):
        i, j = [k for k in range(3) if k != axis]
        v = half / np.linalg.norm(half)
        f = np.eye(3)[axis]
        s1 = np.zeros(3)
        s1[[i, axis]] = half[[i, axis]]
        s2 = np.zeros(3)
        s2[[j, axis]] = half[[j, axis]]
        s1 /= np.linalg.norm(s1)
        s2 /= np.linalg.norm(s2)
        out.append(4 * _quad_area(v, s1, f, s2) / (4 * np.pi))
    return out


def test_box_closed_form_sums_to_one():
    for dims in [(1, 1, 1), (1, 2, 3), (0.2, 1, 5)]:
        assert 2 * sum(_box_basins(*dims)) == pytest.approx(1, abs=1e-12)


def test_cube_six_equal_basins_and_regions():
    part = _box(1, 1, 1)
    probs = basin_probabilities(part)
    assert len(probs) == 6
    assert all(p == pytest.approx(1 / 6, abs=1e-12) for p in probs.values())
    regions = capture_regions(part)
    assert {round(r.level, 9) for r in regions} == {round(np.sqrt(2), 9)}
    areas = [r.area for r in regions]
    assert np.ptp(areas) < 1e-9
    # The region of +z: four arcs of the corner circles through the edge midpoints.
    assert all(len(r.arcs) == 4 for r in regions)
    _check_regions(part, n=60_000)


@pytest.mark.parametrize("dims", [(1, 1.5, 2), (1, 2, 3), (0.3, 1, 1.2), (1, 1, 4), (0.5, 3, 3.2)])
def test_cuboid_basins_match_closed_form(dims):
    rng = np.random.default_rng(len(dims) + int(10 * sum(dims)))
    part = _box(*dims, rotation=generated.random_rotation(rng), offset=rng.uniform(-5, 5, 3))
    probs = basin_probabilities(part)
    expect = _box_basins(*dims)
    rot = generated.random_rotation(np.random.default_rng(len(dims) + int(10 * sum(dims))))
    for pose in stable_poses(part):
        axis = int(np.argmax(np.abs(rot.T @ pose.normal)))
        assert probs[pose.id] == pytest.approx(expect[axis], abs=1e-9), (
            pose.id, axis)


# ------------------------------------------------------------------------- dice

def _dice():
    from pathlib import Path

    return planner.load_part(Path(__file__).parents[1] / "data/parts/dice/binom3.obj")


def test_binom3_basins_solid_angles_and_rolls():
    part = _dice()
    poses = stable_poses(part)
    probs = basin_probabilities(part)
    small = [p for p in poses if p.normal[0] > 0.8]
    large = [p for p in poses if p.normal[0] < 0]
    assert len(small) == 2 and len(large) == 2
    for p in poses:
        assert p.probability == probs[p.id]
    for p in small:
        assert p.probability == pytest.approx(0.130, abs=1e-3)
        assert p.probability_solid_angle == pytest.approx(0.135, abs=1e-3)
    for p in large:
        assert p.probability == pytest.approx(0.370, abs=1e-3)
        assert p.probability_solid_angle == pytest.approx(0.365, abs=1e-3)
    # 329 measured rolls: 74 on the small pair, 255 on the large one. The pair's
    # share has a sampling error sigma = sqrt(p (1 - p) / 329) = 0.023: the basins'
    # 0.261 lies within 2 sigma of the measured 0.225 and closer than the solid
    # angles' 0.270 (which cannot be told apart from it by 329 rolls at 2 sigma:
    # that the basins are closer is what the data say, not a significant test).
    measured = 74 / 329
    sigma = np.sqrt(measured * (1 - measured) / 329)
    basin_pair = sum(p.probability for p in small)
    solid_pair = sum(p.probability_solid_angle for p in small)
    assert abs(basin_pair - measured) < 2 * sigma
    assert abs(basin_pair - measured) < abs(solid_pair - measured)
    rolls = np.array([74, 255])

    def chi2(p_small):
        expect = 329 * np.array([2 * p_small, 1 - 2 * p_small])
        return float(np.sum((rolls - expect) ** 2 / expect))

    assert chi2(small[0].probability) < chi2(small[0].probability_solid_angle)
    _check_against_descent(part)
    _check_regions(part)


def test_rotated_and_jittered_parts_give_the_same_values():
    base = planner.load_part(sample_part_path("featuretype.STL"))
    rng = np.random.default_rng(3)
    v, t, com = generated.float32_noise(
        generated.rotated((base.vertices, base.triangles, base.com), rng, shift=50.0))
    moved = Part(v, t, com)
    rot = np.linalg.lstsq(base.vertices - base.com, v - com, rcond=None)[0].T
    pa, pb = stable_poses(base), stable_poses(moved)
    assert len(pa) == len(pb)
    match = {}
    for p in pa:
        n = rot @ p.normal
        match[p.id] = max(pb, key=lambda o: o.normal @ n).id
    prob_a, prob_b = basin_probabilities(base), basin_probabilities(moved)
    reg_a = {r.pose: r for r in capture_regions(base)}
    reg_b = {r.pose: r for r in capture_regions(moved)}
    scale = base.scale
    for i, j in match.items():
        assert prob_a[i] == pytest.approx(prob_b[j], abs=1e-5)   # float32 noise
        assert reg_a[i].level == pytest.approx(reg_b[j].level, abs=1e-5 * scale)
        assert reg_a[i].area == pytest.approx(reg_b[j].area, abs=1e-4 + 1e-3 * reg_a[i].area)
    q = _random_unit(rng, 500)
    same = np.array([match[int(i)] for i in settle(base, q)]) == settle(moved, q @ rot.T)
    assert same.mean() > 0.99


# ------------------------------------------------------------------------- every test part

@pytest.mark.parametrize("name", REAL_PARTS)
def test_real_part_against_sublevel_sample(name):
    part = planner.load_part(sample_part_path(name))
    _check_regions(part, n=30_000)


@pytest.mark.parametrize("name", DESCENT_PARTS)
def test_real_part_against_descent(name):
    _check_against_descent(planner.load_part(sample_part_path(name)), n=600)


@pytest.mark.parametrize("name,vertices,triangles", GENERATED, ids=[g[0] for g in GENERATED])
def test_generated_part_against_descent_and_sublevel_sample(name, vertices, triangles):
    part = _part(vertices, triangles)
    _check_against_descent(part, n=600)
    _check_regions(part, n=40_000)


def test_settle_of_a_pose_normal_is_that_pose():
    for part in [_dice(), planner.load_part(sample_part_path("featuretype.STL"))]:
        for p in stable_poses(part):
            assert settle(part, p.normal[None])[0] == p.id
