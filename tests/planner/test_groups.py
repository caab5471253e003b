"""Groups of alike poses (planner.groups) against closed forms and independent checks."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from planner import load_part, make_part, stable_poses
from planner.groups import GROUP_TOL, pose_groups

COUNTER = Path(__file__).parents[1] / "data" / "parts" / "counter.unitsmm.STL"


def box_part(extents, *, subdivide=0, com=None, rng=None, jitter=False, far=False):
    mesh = trimesh.creation.box(extents=extents)
    for _ in range(subdivide):
        mesh = mesh.subdivide()
    v, t = np.asarray(mesh.vertices, float), np.asarray(mesh.faces)
    com = None if com is None else np.asarray(com, float)
    if rng is not None:
        rot = Rotation.random(random_state=rng).as_matrix()
        shift = rng.uniform(-50, 50, 3) if far else rng.uniform(-1, 1, 3)
        v = v @ rot.T + shift
        com = None if com is None else com @ rot.T + shift
    if jitter:
        v = v.astype(np.float32).astype(float)
    return make_part(v, t, com)


def normal_sets(part, groups):
    """Each group as a frozenset of rounded unit normals (comparable across relabelling)."""
    by_id = {p.id: p for p in stable_poses(part)}
    return {frozenset(tuple(np.round(by_id[i].normal, 4)) for i in g.ids) for g in groups}


def expected_box_groups(extents):
    """Closed form: a box's faces +-e_k; two faces are alike iff their rectangles agree
    (the same pair of the other two extents), the COG being at the centre."""
    groups = {}
    for k in range(3):
        others = tuple(sorted(extents[j] for j in range(3) if j != k))
        for s in (1.0, -1.0):
            n = np.zeros(3)
            n[k] = s
            groups.setdefault(others, set()).add(tuple(n))
    return {frozenset(g) for g in groups.values()}


@pytest.mark.parametrize("extents", [(1.0, 1.0, 1.0), (1.0, 2.0, 3.0), (2.0, 2.0, 0.5)])
@pytest.mark.parametrize("match", ["contact", "part"])
def test_boxes_group_as_their_faces_agree(extents, match):
    part = box_part(extents, subdivide=1)
    groups = pose_groups(part, stable_poses(part), match=match)
    assert normal_sets(part, groups) == expected_box_groups(extents)
    assert all(g.symmetric for g in groups)
    assert sum(len(g) for g in groups) == 6


def test_cube_is_one_group_and_cuboid_three_pairs():
    cube = box_part((1.0, 1.0, 1.0))
    (group,) = pose_groups(cube, stable_poses(cube))
    assert len(group) == 6 and group.kind == "alike" and group.symmetric
    cuboid = box_part((1.0, 2.0, 3.0))
    groups = pose_groups(cuboid, stable_poses(cuboid))
    assert sorted(len(g) for g in groups) == [2, 2, 2]
    assert {g.kind for g in groups} == {"opposite"}
    assert all(g.label() == "2 × opposite faces" for g in groups)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rotated_jittered_far_parts_give_the_same_groups(seed):
    rng = np.random.default_rng(seed)
    for extents in ((1.0, 1.0, 1.0), (1.0, 2.0, 3.0)):
        rot_rng = np.random.default_rng(seed + 10)
        part = box_part(extents, subdivide=2, rng=rot_rng, jitter=True, far=True)
        groups = pose_groups(part, stable_poses(part))
        # Rotate the normals back into the box's frame and compare with the closed form.
        rot = Rotation.random(random_state=np.random.default_rng(seed + 10)).as_matrix()
        by_id = {p.id: p for p in stable_poses(part)}
        back = {frozenset(tuple(np.round(rot.T @ by_id[i].normal, 4) + 0.0) for i in g.ids)
                for g in groups}
        assert back == {frozenset(tuple(np.array(n) + 0.0) for n in g)
                        for g in expected_box_groups(extents)}
    del rng


def test_coincident_heights_and_tip_angles_are_not_grouped():
    # A 3 x 2 x 1.6 box with the COG placed off centre at (1, 1, 0.4) from a corner:
    # resting on -x and on -y the COG is 1 high and 0.4 from the nearest edge (the
    # same tip angle), but one face is a 2 x 1.6 rectangle, the other 3 x 1.6.
    v = np.asarray(trimesh.creation.box(extents=(3.0, 2.0, 1.6)).vertices) + (1.5, 1.0, 0.8)
    t = np.asarray(trimesh.creation.box().faces)
    part = make_part(v, t, com=(1.0, 1.0, 0.4))
    poses = stable_poses(part)
    minus_x = next(p for p in poses if p.normal[0] < -0.99)
    minus_y = next(p for p in poses if p.normal[1] < -0.99)
    assert minus_x.distance == pytest.approx(minus_y.distance, abs=1e-9)
    assert minus_x.tip_angle == pytest.approx(minus_y.tip_angle, abs=1e-9)
    for match in ("contact", "part"):
        groups = pose_groups(part, poses, match=match)
        assert all(len(g) == 1 for g in groups), match


def apex_box(rng=None):
    """A 2 x 2 x 4 box with a pyramid on top whose apex is off the axis, the COG set at
    the box's centre: the four sides rest alike (2 x 4 rectangles, COG at their centre,
    1 high) but no rotation maps the whole hull onto itself."""
    corners = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-2, 2)], float)
    points = np.vstack([corners, [[0.5, 0.0, 3.0]]])
    com = np.zeros(3)
    if rng is not None:
        rot = Rotation.random(random_state=rng).as_matrix()
        shift = rng.uniform(-20, 20, 3)
        points, com = points @ rot.T + shift, com @ rot.T + shift
    hull = trimesh.convex.convex_hull(points)
    return make_part(np.asarray(hull.vertices), np.asarray(hull.faces), com=com)


@pytest.mark.parametrize("seed", [None, 3])
def test_alike_contact_is_not_a_symmetry_of_the_part(seed):
    part = apex_box(None if seed is None else np.random.default_rng(seed))
    poses = stable_poses(part)
    sides = [p for p in poses if abs(p.distance - 1.0) < 1e-6]
    assert len(sides) == 4
    contact = pose_groups(part, poses, match="contact")
    (group,) = [g for g in contact if len(g) > 1]
    assert set(group.ids) == {p.id for p in sides}
    assert not group.symmetric and group.kind == "rim"
    assert "grasps may differ" in group.describe()
    assert all(len(g) == 1 for g in pose_groups(part, poses, match="part"))


def test_a_subset_of_poses_and_the_representative():
    part = box_part((1.0, 1.0, 1.0))
    poses = stable_poses(part)[2:]
    (group,) = pose_groups(part, poses)
    assert group.ids == tuple(p.id for p in poses)
    assert group.representative == poses[0].id
    assert pose_groups(part, ()) == ()
    with pytest.raises(ValueError, match="match"):
        pose_groups(part, poses, match="mesh")


def rotation_is_hull_symmetry(points, center, axis, angle, tol):
    """Independent check: scipy's hull of ``points`` and of the points turned about
    ``axis`` through ``center`` contain each other within ``tol``."""
    rot = Rotation.from_rotvec(np.asarray(axis) * angle).as_matrix()
    turned = (points - center) @ rot.T + center
    eq = ConvexHull(points).equations
    return bool((turned @ eq[:, :3].T + eq[:, 3]).max() <= tol)


@pytest.fixture(scope="module")
def counter():
    return load_part(COUNTER)


def test_counter_rim_is_one_group_not_a_symmetry(counter):
    poses = stable_poses(counter)
    # The disc's axis is z; the rim poses are those with a horizontal normal.
    rim = {p.id for p in poses if abs(p.normal[2]) < 1e-3}
    assert len(rim) == 62 and len(poses) == 64
    groups = pose_groups(counter, poses)
    by_size = sorted(groups, key=len)
    assert [len(g) for g in by_size] == [1, 1, 62]
    big = by_size[-1]
    assert set(big.ids) == rim
    assert big.kind == "rim" and abs(abs(big.axis[2]) - 1) < 1e-6
    assert big.label() == "62 × on the rim"
    # The rim is 62-fold, the underside is not (its feet are 5-fold): the rim's own
    # turn is no symmetry of the hull, so the group is not symmetric and the part-level
    # match leaves every pose alone.
    tol = GROUP_TOL * counter.scale
    assert not rotation_is_hull_symmetry(counter.vertices, counter.com, (0, 0, 1),
                                         2 * np.pi / 62, tol)
    assert not big.symmetric
    assert all(len(g) == 1 for g in pose_groups(counter, poses, match="part"))


def test_counter_rotated_and_jittered(counter):
    rng = np.random.default_rng(5)
    rot = Rotation.random(random_state=rng).as_matrix()
    shift = rng.uniform(-500, 500, 3)
    v = (np.asarray(counter.vertices) @ rot.T + shift).astype(np.float32).astype(float)
    moved = make_part(v, counter.triangles)
    groups = pose_groups(moved, stable_poses(moved))
    assert sorted(len(g) for g in groups) == [1, 1, 62]
    big = max(groups, key=len)
    assert abs(abs(big.axis @ rot[:, 2]) - 1) < 1e-5
