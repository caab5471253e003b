"""Flat faces survive an exporter's noise; distinct faces at small angles stay apart.

Issue 9: a printed pinion's flat side, coplanar only to 1e-5 of the part's size, was
split into pieces none of which held the COG's projection, and its stable pose was
missing. The parts here are generated (manifold3d), their flat faces subdivided and
jittered normal to the face, then rotated, moved far from the origin and rounded to
float32 as an STL stores them. The expected poses come from the clean part through the
independent qhull reference of ``tests/reference.py`` or from closed forms (a box's
solid angles, a prism's rim), never from the planner itself.
"""
from __future__ import annotations

import numpy as np
import pytest
from manifold3d import CrossSection, Manifold

from planner import make_part
from planner.hull import merge_faces
from planner.poses import marginal_poses, stable_poses
from planner.tolerances import TOL
from tests import generated
from tests.reference import reference_stable_poses


def _arrays(solid: Manifold):
    mesh = solid.to_mesh64()
    return (np.asarray(mesh.vert_properties)[:, :3].astype(float),
            np.asarray(mesh.tri_verts).astype(np.int64))


def gear_outline(teeth: int, module: float, *, tip: float = 0.35, root: float = 0.55):
    """A spur gear's outline with trapezoid teeth, counter-clockwise, (n, 2)."""
    rp = teeth * module / 2
    ra, rf = rp + module, rp - 1.25 * module
    step = 2 * np.pi / teeth
    points = []
    for k in range(teeth):
        for frac, r in ((root / 2, rf), (0.5 - tip / 2, ra), (0.5 + tip / 2, ra),
                        (1 - root / 2, rf)):
            a = (k + frac) * step
            points.append((r * np.cos(a), r * np.sin(a)))
    return np.array(points)


def involute_outline(teeth: int, module: float, *, n_flank: int = 12, n_tip: int = 3,
                     pressure: float = np.radians(20)):
    """An involute spur gear's outline; its tip lands are ``n_tip - 1`` facets."""
    rp = teeth * module / 2
    rb, ra, rf = rp * np.cos(pressure), rp + module, rp - 1.25 * module
    def inv(t):
        return t - np.arctan(t)

    ts = np.linspace(np.sqrt(max((max(rb, rf) / rb) ** 2 - 1, 0)),
                     np.sqrt((ra / rb) ** 2 - 1), n_flank)
    half = np.pi / (2 * teeth) + inv(np.tan(pressure))
    radius, angle = rb * np.sqrt(1 + ts ** 2), half - inv(ts)
    points = []
    for k in range(teeth):
        c = 2 * np.pi * k / teeth
        profile = [(rf, c - half - 0.3 * np.pi / teeth)]
        profile += [(r, c - a) for r, a in zip(radius, angle)]
        profile += [(ra, c + a) for a in np.linspace(-angle[-1], angle[-1], n_tip)[1:-1]]
        profile += [(r, c + a) for r, a in zip(radius[::-1], angle[::-1])]
        profile.append((rf, c + half + 0.3 * np.pi / teeth))
        points += [(r * np.cos(a), r * np.sin(a)) for r, a in profile]
    return np.array(points)


def pinion(refine: int = 1, cut: float = -4.0):
    """A 12-tooth pinion (module 1, 8 thick) with a flat side cut at y = ``cut``."""
    gear = Manifold.extrude(CrossSection([gear_outline(12, 1.0)]), 8.0)
    solid = gear ^ Manifold.cube([40, 40, 40]).translate([-20, cut, -10])
    return _arrays(solid.refine(refine) if refine > 1 else solid)


def spur_gear(n_tip: int = 3):
    """An 80-tooth involute gear with a hub (54 mm across), tip lands of narrow facets."""
    solid = Manifold.extrude(CrossSection([involute_outline(80, 54 / 82, n_tip=n_tip)]), 8.0)
    solid = solid + Manifold.cylinder(14, 10, 10, 128)
    solid = solid - Manifold.cylinder(40, 4, 4, 64).translate([0, 0, -10])
    return _arrays(solid)


def jitter_plane(vertices, normal, offset, amount, rng):
    """Vertices on the plane ``normal . x = offset`` moved along it by up to ``amount``."""
    on = np.abs(vertices @ normal - offset) < 1e-9
    out = vertices.copy()
    out[on] += np.outer(rng.uniform(-amount, amount, on.sum()), normal)
    return out


def as_exported(vertices, rng, *, far: float = 40.0):
    """Rotated, moved ``far`` part sizes from the origin, rounded to float32 (an STL)."""
    rotation = generated.random_rotation(rng)
    size = np.linalg.norm(np.ptp(vertices, axis=0))
    shift = rng.normal(size=3)
    shift *= far * size / np.linalg.norm(shift)
    moved = (vertices @ rotation.T + shift).astype(np.float32).astype(float)
    return moved, rotation, shift


def _match(poses, normals, rotation=None):
    """For each expected normal (part frame) the index of the pose facing it, or -1."""
    got = np.array([p.normal for p in poses]) @ (np.eye(3) if rotation is None else rotation)  # back into the part frame
    best = np.argmax(normals @ got.T, axis=1)
    return np.where((normals * got[best]).sum(axis=1) > np.cos(2e-3), best, -1)


def _reference(vertices, triangles):
    """Stable poses of the clean part by the qhull reference: normals, tip angles."""
    part = make_part(vertices, triangles)
    normals, distances, margins = reference_stable_poses(part.vertices, part.com)
    # Robustly stable only: a pose within noise of its face's edge may go either way.
    keep = margins > 1e-3
    tips = np.arctan2(margins * part.scale, distances)
    return part, normals[keep], tips[keep], int((margins > 1e-6).sum())


@pytest.mark.parametrize("refine", [1, 4, 8])
@pytest.mark.parametrize("noise", [1e-6, 1e-5, 2e-5])
def test_pinion_flat_side_survives_noise(refine, noise):
    vertices, triangles = pinion(refine)
    clean, normals, tips, n_stable = _reference(vertices, triangles)
    flat_side = np.flatnonzero(normals @ [0, -1, 0] > 1 - 1e-9)
    assert len(flat_side) == 1 and np.degrees(tips[flat_side[0]]) > 30  # the pose at stake
    planned = stable_poses(clean)
    assert len(planned) == n_stable
    # The cut through the teeth: flat faces of the part at y = -4, the widest the hull's.
    cut_area = _areas_by_face(clean)[clean.face_normals @ [0, -1, 0] > 1 - 1e-9].max()
    rng = np.random.default_rng(refine * 100 + int(noise * 1e7))
    for _ in range(3):
        noisy = jitter_plane(vertices, np.array([0.0, -1.0, 0.0]), 4.0, noise * clean.scale, rng)
        moved, rotation, _ = as_exported(noisy, rng)
        part = make_part(moved, triangles)
        poses = stable_poses(part)
        where = _match(poses, normals, rotation)
        assert (where >= 0).all(), f"missing poses {normals[where < 0].round(4)}"
        assert len(poses) == n_stable
        got_tips = np.array([poses[i].tip_angle for i in where])
        np.testing.assert_allclose(got_tips, tips, atol=2e-3)
        # The drops are those of the clean part: the same faces, the same solid angles.
        clean_match = _match(planned, normals)
        np.testing.assert_allclose([poses[i].probability for i in where],
                                   [planned[i].probability for i in clean_match], atol=2e-3)
        # The part's own face there is one too (the cuts through single teeth, 7e-3
        # of the part wide, are too narrow to tell their noise from facets).
        side = part.face_normals @ (rotation @ [0, -1, 0]) > 1 - 1e-4
        assert _areas_by_face(part)[side].max() == pytest.approx(cut_area, rel=1e-4)


def _areas_by_face(part):
    return np.bincount(part.face_ids, weights=part.triangle_areas, minlength=part.n_faces)


def _box_solid_angle(a, b, d):
    """Solid angle of an a x b rectangle seen from distance d above its centre."""
    return 4 * np.arcsin(a * b / np.sqrt((a * a + 4 * d * d) * (b * b + 4 * d * d)))


@pytest.mark.parametrize("seed", range(4))
def test_box_with_noisy_subdivided_faces(seed):
    rng = np.random.default_rng(seed)
    size = rng.uniform(1.0, 3.0, 3) * 10 ** rng.uniform(-1, 2)
    vertices, triangles = _arrays(Manifold.cube(size, center=True).refine(int(rng.integers(3, 9))))
    scale = float(np.linalg.norm(size))
    noisy = vertices.copy()
    for axis in range(3):  # each face's vertices off its plane, normal to it
        for sign in (-1, 1):
            on = np.abs(vertices[:, axis] - sign * size[axis] / 2) < 1e-12 * scale
            noisy[on, axis] += rng.uniform(-1e-5, 1e-5, on.sum()) * scale
    moved, rotation, _ = as_exported(noisy, rng)
    part = make_part(moved, triangles)
    assert part.n_faces == 6
    poses = stable_poses(part)
    assert len(poses) == 6 and not marginal_poses(part)
    normals = np.vstack([np.eye(3), -np.eye(3)])
    where = _match(poses, normals, rotation)
    assert (where >= 0).all()
    for normal, i in zip(normals, where):
        axis = int(np.flatnonzero(normal)[0])
        a, b = np.delete(size, axis)
        d = size[axis] / 2
        assert poses[i].probability == pytest.approx(_box_solid_angle(a, b, d) / (4 * np.pi),
                                                     abs=1e-4)
        assert poses[i].tip_angle == pytest.approx(np.arctan2(min(a, b) / 2, d), abs=1e-4)
        assert poses[i].distance == pytest.approx(d, abs=2e-5 * scale)


@pytest.mark.parametrize("n", [64, 125])
def test_disc_rim_facets_stay_apart(n):
    """A disc of ``n`` rim facets (the counter's are 2.9 degrees apart) rests on each."""
    rng = np.random.default_rng(n)
    vertices, triangles = _arrays(Manifold.cylinder(8.0, 50.0, 50.0, n))
    moved, rotation, _ = as_exported(vertices, rng)
    poses = stable_poses(make_part(moved, triangles))
    assert len(poses) == n + 2
    rim = [p for p in poses if abs((p.normal @ rotation)[2]) < 1e-4]
    assert len(rim) == n
    # A face's outline is known to within tol.flat (float32 slivers on its edges).
    np.testing.assert_allclose([p.tip_angle for p in rim], np.pi / n,
                               atol=2 * TOL.flat * np.hypot(100, 8) / 50)


def test_gear_tip_lands_stay_apart():
    """Two facets 0.56 degrees apart on each tooth's tip, as flat as a noisy face: apart."""
    vertices, triangles = spur_gear(n_tip=3)
    part, normals, _, n_stable = _reference(vertices, triangles)
    assert n_stable > 240  # most of them on the tips
    poses = stable_poses(part)
    assert len(poses) == n_stable
    assert (_match(poses, normals) >= 0).all()
    # Their faces too: the merge is the same for the part.
    from planner.part import merge_coplanar

    exact = merge_coplanar(part.vertices, part.triangles, angle=TOL.angle,
                           planar=TOL.planar * part.scale)
    assert part.n_faces == exact.max() + 1


@pytest.mark.parametrize("ratio, merged", [(0.5, True), (0.9, True), (1.2, False), (3.0, False)])
def test_roof_merges_below_the_angle(ratio, merged):
    """A prism whose top is two facets at ``ratio * tol.angle``: one face below 1, two above.

    Resting on its top, merged, the part stands on a face 2 wide, 2.5 above the COG
    (tip angle atan(1 / 2.5)); on two facets, it rests on either, tipped by half the
    angle between them.
    """
    angle = ratio * TOL.angle
    width, height, length = 2.0, 5.0, 8.0
    ridge = height + width / 2 * np.tan(angle / 2)
    outline = [(0, 0), (width, 0), (width, height), (width / 2, ridge), (0, height)]
    vertices, triangles = _arrays(Manifold.extrude(CrossSection([outline]), length))
    rng = np.random.default_rng(int(ratio * 10))
    moved, rotation, _ = as_exported(vertices, rng, far=5.0)
    part = make_part(moved, triangles)
    up = rotation @ [0, 1, 0]
    top = [p for p in stable_poses(part) if p.normal @ up > np.cos(10 * TOL.angle)]
    assert part.n_faces == (6 if merged else 7)
    if merged:
        assert len(top) == 1
        assert top[0].normal @ up > np.cos(1e-5)
        assert top[0].tip_angle == pytest.approx(np.arctan2(1.0, top[0].distance), abs=1e-5)
    else:
        assert len(top) == 2
        np.testing.assert_allclose([p.tip_angle for p in top], angle / 2, rtol=0.05)


def test_merge_faces_on_a_shattered_plane():
    """A square plane of jittered triangles (with slivers) is one face; a crease is two."""
    rng = np.random.default_rng(3)
    n = 12
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    grid = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    grid[:, :2] += rng.uniform(-0.3, 0.3, (n * n, 2)) / n * (grid[:, :2] % 1 != 0)
    from scipy.spatial import Delaunay

    flat_triangles = _up(grid, Delaunay(grid[:, :2]).simplices)
    # Close it into a thin slab, so it is a solid, and jitter the top.
    vertices = np.r_[grid, grid - [0, 0, 0.2]]
    edges = _boundary_edges(flat_triangles)
    sides = np.r_[np.c_[edges[:, 1], edges[:, 0], edges[:, 0] + n * n],
                  np.c_[edges[:, 1], edges[:, 0] + n * n, edges[:, 1] + n * n]]
    triangles = np.r_[flat_triangles, flat_triangles[:, ::-1] + n * n, sides]
    vertices[: n * n, 2] += rng.uniform(-1e-5, 1e-5, n * n) * np.sqrt(2.04)
    scale = float(np.linalg.norm(np.ptp(vertices, axis=0)))
    labels = merge_faces(vertices, triangles, scale=scale, tol=TOL)
    top = labels[: len(flat_triangles)]
    assert len(np.unique(top)) == 1
    # A crease of 5 tol.angle through the middle of the top: two faces.
    creased = vertices.copy()
    creased[: n * n, 2] = np.abs(grid[:, 0] - 0.5) * np.tan(5 * TOL.angle)
    labels = merge_faces(creased, triangles, scale=scale, tol=TOL)
    assert len(np.unique(labels[: len(flat_triangles)])) >= 2


def _up(points, triangles):
    """Triangles wound counter-clockwise seen from +z."""
    a, b, c = (points[triangles[:, i], :2] for i in range(3))
    cross = (b - a)[:, 0] * (c - a)[:, 1] - (b - a)[:, 1] * (c - a)[:, 0]
    return np.where((cross > 0)[:, None], triangles, triangles[:, ::-1])


def _boundary_edges(triangles):
    """Directed boundary edges of a flat triangulation wound as :func:`_up` winds it."""
    edges = np.concatenate([triangles[:, [0, 1]], triangles[:, [1, 2]], triangles[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inverse, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    return edges[counts[inverse.reshape(-1)] == 1]


def test_counter_keeps_its_rim_poses():
    """The 64-pose counter: 62 rim poses of 1.44 degrees, as the reference finds them."""
    from planner import load_part
    from tests.conftest import sample_part_path

    part = load_part(sample_part_path("counter.unitsmm.STL"))
    normals, _, margins = reference_stable_poses(part.vertices, part.com)
    poses = stable_poses(part)
    assert len(poses) == 64 == int((margins > 1e-6).sum())
    assert (_match(poses, normals) >= 0).all()
