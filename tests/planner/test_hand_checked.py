"""Exact pivot grasps of simple solids, with the numbers worked out by hand.

Each part is checked twice: by the ray-casting reference alone (so the reference
itself is known to be right) and, once it exists, by the planner.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
import trimesh

from planner import GripperOptions, Part
from tests.conftest import planner_function
from tests.reference import RefPart, check_cell, reference_cell, reference_lambdas

OFFSET = np.array([5.0, -3.0, 2.0])   # file frame away from the COG


def _box(extents):
    mesh = trimesh.creation.box(extents)
    return np.asarray(mesh.vertices) + OFFSET, np.asarray(mesh.faces)


AXES = [np.array(v, float) for v in
        ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))]


def _plan(vertices, triangles, com):
    stable_poses = planner_function("stable_poses")
    pivot_cell = planner_function("pivot_cell")
    part = Part(vertices, triangles, com)
    poses = stable_poses(part)
    cells = {(p.id, q.id): pivot_cell(part, p, q, GripperOptions())
             for p, q in itertools.permutations(poses, 2)}
    return part, poses, cells


def _pose_with(poses, normal):
    match = [p for p in poses if np.allclose(p.normal, normal, atol=1e-9)]
    assert len(match) == 1, f"no single pose with normal {normal}: {[p.normal for p in poses]}"
    return match[0]


def _face_with(part, normal):
    match = np.flatnonzero(part.face_normals @ normal > 1 - 1e-9)
    assert len(match) == 1, f"no single face with normal {normal}"
    return int(match[0])


# --------------------------------------------------------------------------------------
# Boxes: the axis a = s x f is a coordinate axis, normal to two opposite faces, so both
# contacts have n.a = +-1 and need no friction. With half extents h, the line
# c - lambda f + t a crosses the box for 0 < lambda < h_f (at lambda = h_f it lies in
# the plane of the face with normal -f); the contacts are c - lambda f +- h_a a, the
# opening 2 h_a, and the recommended grasp is at the midpoint lambda = h_f / 2.

BOXES = {"cube": (2.0, 2.0, 2.0), "cuboid_1x2x3": (1.0, 2.0, 3.0)}


@pytest.mark.parametrize("name", BOXES)
def test_box_reference_alone(name):
    extents = np.array(BOXES[name])
    vertices, triangles = _box(extents)
    ref = RefPart(vertices, triangles, OFFSET)
    for s, f in itertools.permutations(AXES, 2):
        if s @ f < -0.5:
            continue
        a = np.cross(s, f)
        h_f, h_a = extents @ np.abs(f) / 2, extents @ np.abs(a) / 2
        lam = reference_lambdas(ref, None, f, 50)
        assert lam.max() < h_f and lam.min() > 0
        r = reference_cell(ref, None, s, f, lam)
        assert r["valid"].all()
        np.testing.assert_allclose(r["mu"], 0, atol=1e-12)
        np.testing.assert_allclose(r["t1"], h_a, atol=1e-12)
        np.testing.assert_allclose(r["t2"], -h_a, atol=1e-12)
        r = reference_cell(ref, None, s, f, [h_f * 1.001])
        assert not r["valid"][0]


@pytest.mark.parametrize("name", BOXES)
def test_box_planner(name):
    extents = np.array(BOXES[name])
    vertices, triangles = _box(extents)
    part, poses, cells = _plan(vertices, triangles, OFFSET)
    assert len(poses) == 6
    for axis in AXES:
        pose = _pose_with(poses, axis)
        assert pose.distance == pytest.approx(extents @ np.abs(axis) / 2)
    ref = RefPart(part.vertices, part.triangles, part.com, part.face_ids)
    for p, q in itertools.permutations(poses, 2):
        cell = cells[p.id, q.id]
        s, f = np.asarray(p.normal), np.asarray(q.normal)
        assert check_cell(ref, s, f, cell, label=name) == []
        if s @ f < -0.5:
            assert cell.parallel and not cell.intervals and cell.grasp is None
            assert cell.min_mu is None and not cell.accessible
            continue
        a = np.cross(s, f)
        h_f, h_a = extents @ np.abs(f) / 2, extents @ np.abs(a) / 2
        assert cell.min_mu == pytest.approx(0, abs=1e-9)
        assert len(cell.intervals) == 1, cell.intervals
        (iv,) = cell.intervals
        assert (iv.lo, iv.hi) == pytest.approx((0, h_f), abs=1e-9)
        assert (iv.face_p1, iv.face_p2) == (_face_with(part, a), _face_with(part, -a))
        g = cell.grasp
        np.testing.assert_allclose(g.axis, a, atol=1e-12)
        assert g.lam == pytest.approx(h_f / 2, abs=1e-9)        # midpoint of (0, h_f)
        assert g.opening == pytest.approx(2 * h_a, abs=1e-9)    # face separation along a
        np.testing.assert_allclose(g.p1, OFFSET - h_f / 2 * f + h_a * a, atol=1e-9)
        np.testing.assert_allclose(g.p2, OFFSET - h_f / 2 * f - h_a * a, atol=1e-9)
        assert g.mu == pytest.approx(0, abs=1e-9)


# --------------------------------------------------------------------------------------
# Regular tetrahedron, vertices v0..v3 = L (1,1,1), L (1,-1,-1), L (-1,1,-1), L (-1,-1,1),
# COG at the centre. Face i is opposite v_i with outward normal n_i = -v_i / (L sqrt 3)
# at distance L / sqrt 3; all four faces are stable (the COG projects to the centroid).
#
# Cell s = n_i -> f = n_j: a = n_i x n_j / |.| is normal to both faces' normals, so it
# runs along their shared edge v_k v_l (k, l the other two). Example i, j = 0, 1:
#   n_0 x n_1 = (1/3) (1,1,1) x (1,-1,-1) = (1/3) (0, 2, -2),  a = (0, 1, -1) / sqrt 2,
# parallel to v3 - v2 = L (0, -2, 2). Faces 0, 1 contain a's direction (n.a = 0); the
# others: n_3 = (1,1,-1)/sqrt3, n_3.a = 2/sqrt6; n_2 = (1,-1,1)/sqrt3, n_2.a = -2/sqrt6.
# So finger 1 (from +inf, needs n.a > 0) stops on face 3, finger 2 on face 2, both with
# c = 2/sqrt6 = sqrt(2/3): mu = sqrt(1 - 2/3) / sqrt(2/3) = 1/sqrt2 (a 35.26 deg cone).
# The line x = lambda (1,-1,-1)/sqrt3 + t a: on face 3's plane n_3.x = L/sqrt3 gives
# lambda/3 + t sqrt(2/3) = L/sqrt3, t1 = (L - lambda/sqrt3)/sqrt2, and t2 = -t1 on face
# 2. Face 0 bounds lambda: n_0.x = lambda/3 <= L/sqrt3, lambda <= sqrt3 L (the line
# reaches vertex v1 there; also lambda_max = max_v -v.f = v1.(1,-1,-1)/sqrt3 = sqrt3 L).
# One interval (0, sqrt3 L) at mu 1/sqrt2; grasp at lambda = sqrt3 L / 2 with opening
# 2 t1 = L/sqrt2. The rotation group of the tetrahedron acts simply transitively on
# ordered face pairs, so all 12 cells are congruent to this one.

TET_L = 1.5
TET_V = TET_L * np.array([(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)], float)
TET_MU = 1 / np.sqrt(2)


def _tetrahedron():
    mesh = trimesh.convex.convex_hull(TET_V)
    mesh.fix_normals()
    return np.asarray(mesh.vertices) + OFFSET, np.asarray(mesh.faces)


def _tet_cell_expectation(i, j):
    n = -TET_V / (TET_L * np.sqrt(3))
    a = np.cross(n[i], n[j])
    a /= np.linalg.norm(a)
    k, m = (x for x in range(4) if x not in (i, j))
    assert abs(abs(a @ (TET_V[m] - TET_V[k])) / np.linalg.norm(TET_V[m] - TET_V[k]) - 1) < 1e-12
    face1, face2 = (k, m) if n[k] @ a > 0 else (m, k)
    return n, a, face1, face2


def test_tetrahedron_reference_alone():
    vertices, triangles = _tetrahedron()
    ref = RefPart(vertices, triangles, OFFSET)
    for i, j in itertools.permutations(range(4), 2):
        n, a, face1, face2 = _tet_cell_expectation(i, j)
        assert n[face1] @ a == pytest.approx(np.sqrt(2 / 3))
        assert -n[face2] @ a == pytest.approx(np.sqrt(2 / 3))
        lam = reference_lambdas(ref, None, n[j], 60)
        assert lam.max() == pytest.approx(np.sqrt(3) * TET_L, rel=0.02)
        r = reference_cell(ref, None, n[i], n[j], lam)
        assert r["valid"].all()
        np.testing.assert_allclose(r["mu"], TET_MU, rtol=1e-12)
        t1 = (TET_L - lam / np.sqrt(3)) / np.sqrt(2)
        np.testing.assert_allclose(r["t1"], t1, atol=1e-9)
        np.testing.assert_allclose(r["t2"], -t1, atol=1e-9)
        np.testing.assert_allclose(ref.tri_normals[r["tri1"]], np.tile(n[face1], (60, 1)),
                                   atol=1e-12)


def test_tetrahedron_planner():
    vertices, triangles = _tetrahedron()
    part, poses, cells = _plan(vertices, triangles, OFFSET)
    assert len(poses) == 4
    n = -TET_V / (TET_L * np.sqrt(3))
    ids = [_pose_with(poses, n[i]).id for i in range(4)]
    for pose in poses:
        assert pose.distance == pytest.approx(TET_L / np.sqrt(3))
    ref = RefPart(part.vertices, part.triangles, part.com, part.face_ids)
    for i, j in itertools.permutations(range(4), 2):
        cell = cells[ids[i], ids[j]]
        assert check_cell(ref, n[i], n[j], cell, label="tetrahedron") == []
        _, a, face1, face2 = _tet_cell_expectation(i, j)
        assert not cell.parallel
        assert cell.min_mu == pytest.approx(TET_MU, rel=1e-9)
        (iv,) = cell.intervals
        assert (iv.lo, iv.hi) == pytest.approx((0, np.sqrt(3) * TET_L), abs=1e-9)
        assert (iv.face_p1, iv.face_p2) == (_face_with(part, n[face1]), _face_with(part, n[face2]))
        g = cell.grasp
        lam = np.sqrt(3) * TET_L / 2
        assert g.lam == pytest.approx(lam)
        assert g.opening == pytest.approx(TET_L / np.sqrt(2))
        t1 = (TET_L - lam / np.sqrt(3)) / np.sqrt(2)
        np.testing.assert_allclose(g.p1, OFFSET - lam * n[j] + t1 * a, atol=1e-9)
        np.testing.assert_allclose(g.p2, OFFSET - lam * n[j] - t1 * a, atol=1e-9)


# --------------------------------------------------------------------------------------
# Right-triangle wedge: cross-section (0,0), (A,0), (0,B) in the xy-plane, A=3, B=2,
# extruded along z over (0, W), W=4. COG c = (A/3, B/3, W/2) = (1, 2/3, 2). Side faces
# y=0: n=(0,-1,0); x=0: n=(-1,0,0); hypotenuse x/A + y/B = 1: n=(B,A,0)/sqrt13; caps
# n=(0,0,-+1). The centroid of a right triangle projects inside every side: 5 poses.
#
# (1) s=(0,-1,0) -> f=(0,0,1): a = (-1,0,0). The line (1 - t, 2/3, 2 - lambda) hits
#     x=0 first from +inf along a (c = 1, mu 0) and the hypotenuse from -inf at
#     x = A (1 - 1/3) = 2 (c = -n.a = B/sqrt13, mu = A/B = 1.5). lambda in (0, W/2 = 2).
# (2) s=(-1,0,0) -> f=(0,0,1): a = (0,1,0): hypotenuse at y = 4/3 (c = A/sqrt13,
#     mu = B/A = 2/3) and y=0 (mu 0): mu 2/3, opening 4/3.
# (3) s=hypotenuse -> f=(0,0,1): a = (3,-2,0)/sqrt13, parallel to the hypotenuse; the
#     line through (1, 2/3) meets y=0 at (2, 0) (c = 2/sqrt13, mu 1.5) and x=0 at (0, 4/3)
#     (c = 3/sqrt13, mu 2/3): mu 1.5, opening sqrt(4 + 16/9) = 2 sqrt13 / 3.
# (4) s=(0,-1,0) -> f=(-1,0,0): a = (0,0,-1), contacts on the caps (mu 0), but the line
#     (1 + lambda, 2/3, .) leaves the triangle at x = 2: lambda in (0, 1), although
#     lambda_max over vertices is 2. Grasp at lambda 1/2, opening W.
# (5) s=(0,0,-1) -> f=(0,-1,0): a = (-1,0,0); the line (., 2/3 + lambda, 2) for lambda in
#     (0, 4/3) meets x=0 (mu 0) and the hypotenuse at x = 3 (1 - y/2) (mu 1.5). At the
#     midpoint lambda 2/3, y = 4/3, opening 1.

WEDGE_A, WEDGE_B, WEDGE_W = 3.0, 2.0, 4.0
HYP = np.array([WEDGE_B, WEDGE_A, 0]) / np.hypot(WEDGE_A, WEDGE_B)
WEDGE_CELLS = [
    # s, f, mu, (lo, hi), opening at the midpoint
    ((0, -1, 0), (0, 0, 1), 1.5, (0, 2), 2.0),
    ((-1, 0, 0), (0, 0, 1), 2 / 3, (0, 2), 4 / 3),
    (tuple(HYP), (0, 0, 1), 1.5, (0, 2), 2 * np.sqrt(13) / 3),
    ((0, -1, 0), (-1, 0, 0), 0.0, (0, 1), WEDGE_W),
    ((0, 0, -1), (0, -1, 0), 1.5, (0, 4 / 3), 1.0),
]


def _wedge():
    from shapely.geometry import Polygon

    mesh = trimesh.creation.extrude_polygon(
        Polygon([(0, 0), (WEDGE_A, 0), (0, WEDGE_B)]), WEDGE_W)
    com = np.array([WEDGE_A / 3, WEDGE_B / 3, WEDGE_W / 2])
    return np.asarray(mesh.vertices) + OFFSET, np.asarray(mesh.faces), com + OFFSET


@pytest.mark.parametrize("case", range(len(WEDGE_CELLS)))
def test_wedge_reference_alone(case):
    s, f, mu, (lo, hi), opening = WEDGE_CELLS[case]
    vertices, triangles, com = _wedge()
    ref = RefPart(vertices, triangles, com)
    lam = np.linspace(lo, hi, 41)[1:-1]
    r = reference_cell(ref, None, np.array(s, float), np.array(f, float), lam)
    assert r["valid"].all()
    np.testing.assert_allclose(r["mu"], mu, atol=1e-12)
    mid = reference_cell(ref, None, np.array(s, float), np.array(f, float), [(lo + hi) / 2])
    assert np.linalg.norm(mid["p1"][0] - mid["p2"][0]) == pytest.approx(opening)
    beyond = reference_cell(ref, None, np.array(s, float), np.array(f, float), [hi * 1.01])
    assert not beyond["valid"][0]


def test_wedge_planner():
    vertices, triangles, com = _wedge()
    part, poses, cells = _plan(vertices, triangles, com)
    assert len(poses) == 5
    ref = RefPart(part.vertices, part.triangles, part.com, part.face_ids)
    for s, f, mu, (lo, hi), opening in WEDGE_CELLS:
        p, q = _pose_with(poses, s), _pose_with(poses, f)
        cell = cells[p.id, q.id]
        assert check_cell(ref, p.normal, q.normal, cell, label="wedge") == []
        assert cell.min_mu == pytest.approx(mu, abs=1e-9)
        best = [iv for iv in cell.intervals if iv.mu <= cell.min_mu + 1e-12]
        assert len(best) == 1 and (best[0].lo, best[0].hi) == pytest.approx((lo, hi), abs=1e-9)
        assert cell.grasp.lam == pytest.approx((lo + hi) / 2)
        assert cell.grasp.opening == pytest.approx(opening)
    caps = [_pose_with(poses, (0, 0, 1)).id, _pose_with(poses, (0, 0, -1)).id]
    for src, dst in itertools.permutations(caps):
        assert cells[src, dst].parallel and not cells[src, dst].intervals


# --------------------------------------------------------------------------------------
# Asymmetric roof with the COG given right below the ridge: the pentagon (0,0), (4,0),
# (4,1), (1,2), (0,1) in the xz-plane, extruded along y over (0, 2), COG c = (1, 1, 0.8).
# Left roof (0,1)-(1,2): n = (-1,0,1)/sqrt2; right roof (1,2)-(4,1): n = (1,0,3)/sqrt10.
# All 7 faces are stable (c projects inside each).
#
# s = (-1,0,0) -> f = (0,1,0): a = s x f = (0,0,-1), g = a x f = (1,0,0): the grasp plane
# is x = 1, which holds the ridge, an edge, over all of lambda in (0, 1) (the line is
# (1, 1 - lambda, 0.8 - t)). Finger 1 (from t=+inf, i.e. from below) stops on the
# bottom, n.a = 1, mu 0. Finger 2 comes down onto the ridge; both roofs face it
# (-n.a = n_z > 0): the left one with c = 1/sqrt2 (mu 1), the right one with c = 3/sqrt10
# (mu = (1/sqrt10)/(3/sqrt10) = 1/3). The contract puts the finger on the face needing
# less friction: mu 1/3. (With c_x = 0.99 the line would meet the left roof, mu 1; with
# 1.01 the right one.) Grasp at lambda 1/2: p1 = (1, 0.5, 0), p2 = (1, 0.5, 2).
# By symmetry the same holds for s = -x -> f = -y and s = +x -> f = +-y (a = +-z).

ROOF_COM = np.array([1.0, 1.0, 0.8])
RIGHT_ROOF = np.array([1.0, 0.0, 3.0]) / np.sqrt(10)
LEFT_ROOF = np.array([-1.0, 0.0, 1.0]) / np.sqrt(2)
ROOF_CELLS = [((-1, 0, 0), (0, 1, 0)), ((-1, 0, 0), (0, -1, 0)),
              ((1, 0, 0), (0, 1, 0)), ((1, 0, 0), (0, -1, 0))]


def _roof():
    from shapely.geometry import Polygon

    mesh = trimesh.creation.extrude_polygon(
        Polygon([(0, 0), (4, 0), (4, 1), (1, 2), (0, 1)]), 2.0)
    vertices = np.asarray(mesh.vertices)[:, [0, 2, 1]]      # (x, z, y) -> (x, y, z)
    triangles = np.asarray(mesh.faces)[:, [0, 2, 1]]        # the swap mirrors: rewind
    return vertices + OFFSET, triangles, ROOF_COM + OFFSET


def test_roof_ridge_reference_alone():
    vertices, triangles, com = _roof()
    assert trimesh.Trimesh(vertices, triangles).volume > 0
    ref = RefPart(vertices, triangles, com)
    lam = np.linspace(0, 1, 23)[1:-1]
    for s, f in ROOF_CELLS:
        s, f = np.array(s, float), np.array(f, float)
        r = reference_cell(ref, None, s, f, lam)
        ridge = "2" if np.cross(s, f)[2] < 0 else "1"
        assert r["valid"].all() and r["in_plane" + ridge].all()
        np.testing.assert_allclose(r["mu" + ridge], 1 / 3, rtol=1e-12)
        np.testing.assert_allclose(r["mu"], 1 / 3, rtol=1e-12)
        np.testing.assert_allclose(r["p" + ridge][:, 2] - OFFSET[2], 2.0, atol=1e-12)
        normals = ref.tri_normals[r["cand" + ridge][r["cand" + ridge] >= 0]]
        assert (np.abs(normals @ LEFT_ROOF - 1) < 1e-12).any()   # both roofs touch
        assert (np.abs(normals @ RIGHT_ROOF - 1) < 1e-12).any()


def test_roof_ridge_planner():
    vertices, triangles, com = _roof()
    part, poses, cells = _plan(vertices, triangles, com)
    assert len(poses) == 7
    ref = RefPart(part.vertices, part.triangles, part.com, part.face_ids)
    for s, f in ROOF_CELLS:
        p, q = _pose_with(poses, s), _pose_with(poses, f)
        cell = cells[p.id, q.id]
        assert check_cell(ref, p.normal, q.normal, cell, label="roof") == []
        a = np.cross(s, f)
        assert cell.min_mu == pytest.approx(1 / 3, rel=1e-9)
        (iv,) = cell.intervals
        assert (iv.lo, iv.hi) == pytest.approx((0, 1), abs=1e-9)
        bottom, roof = _face_with(part, np.array([0, 0, -1.0])), _face_with(part, RIGHT_ROOF)
        assert (iv.face_p1, iv.face_p2) == ((bottom, roof) if a[2] < 0 else (roof, bottom))
        g = cell.grasp
        assert g.lam == pytest.approx(0.5)
        low, high = OFFSET + (1, 1 - 0.5 * f[1], 0), OFFSET + (1, 1 - 0.5 * f[1], 2)
        np.testing.assert_allclose((g.p1, g.p2), (low, high) if a[2] < 0 else (high, low),
                                   atol=1e-9)
