"""capture_view: the sphere of orientations as plain data, checked against its definitions.

The basin labels against the brute-force steepest descent of
:mod:`tests.capture_reference` (never the planner's flow), the arcs against the
circles and the level they lie on (u computed here from the hull's vertices),
the colours against :func:`pose_color`.
"""
from __future__ import annotations

import pickle

import numpy as np
import pytest

import planner
from planner.capture_view import POSE_COLORS, capture_view, pose_color
from app.resources import sample_part
from planner import capture
from tests import capture_reference as reference
from tests.generated import float32_noise, l_bracket, rotated


def _sample():
    return planner.load_part(sample_part())


def _bracket():
    """A generated non-convex part, turned, moved far from the origin, float32-rounded."""
    rng = np.random.default_rng(31)
    return planner.make_part(*float32_noise(rotated(l_bracket(rng), rng, shift=200.0)),
                             source="l_bracket")


PARTS = {"sample": _sample, "bracket": _bracket}


@pytest.fixture(scope="module", params=sorted(PARTS))
def case(request):
    part = PARTS[request.param]()
    poses = planner.stable_poses(part)
    return part, poses, capture_view(part, poses)


def _unit(x):
    return x / np.linalg.norm(x, axis=-1, keepdims=True)


def test_vertex_labels_are_the_flow_at_the_vertices(case):
    part, poses, view = case
    assert np.array_equal(view.vertex_labels, capture.settle(part, view.vertices, poses))
    assert set(np.unique(view.face_labels)) <= {p.id for p in poses}


def test_labels_agree_with_brute_force_descent_away_from_boundaries(case):
    part, poses, view = case
    rng = np.random.default_rng(5)
    q = _unit(rng.normal(size=(240, 3)))
    # Points more than two mesh edges from any basin boundary: the descent from a
    # ring of 8 neighbours there reaches one pose (the planner's flow picks the points,
    # the brute-force descent says where they go).
    edge = float(np.max(np.linalg.norm(view.vertices[view.faces[:, 0]]
                                       - view.vertices[view.faces[:, 1]], axis=1)))
    u = _unit(np.cross(q, [0.3, 0.5, 0.8]))
    w = np.cross(q, u)
    th = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    ring = _unit(q[:, None] + 2.5 * edge * (np.cos(th)[None, :, None] * u[:, None]
                                             + np.sin(th)[None, :, None] * w[:, None]))
    near = capture.settle(part, ring.reshape(-1, 3), poses).reshape(len(q), -1)
    interior = np.all(near == near[:, :1], axis=1)
    assert interior.mean() > 0.7   # the check is not vacuous
    index = reference.settle(part, q[interior])          # 0-based, into stable_poses
    assert np.all(index >= 0)
    ids = np.array([p.id for p in poses])[index]
    shown = view.label_at(q[interior])
    assert np.array_equal(shown, ids), np.flatnonzero(shown != ids)


def test_basin_shares_match_the_faces_areas(case):
    """The coloured areas are the basins: each pose's share of the sphere's faces (by
    area) is its basin probability to the mesh's resolution."""
    part, poses, view = case
    tri = view.vertices[view.faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    basins = capture.basin_probabilities(part, poses)
    for p in poses:
        share = area[view.face_labels == p.id].sum() / area.sum()
        assert abs(share - basins[p.id]) < 0.01, (p.id, share, basins[p.id])


def test_arcs_lie_on_their_circles_at_the_regions_level(case):
    part, poses, view = case
    regions = capture.capture_regions(part, poses)
    hull = np.asarray(part.vertices, float) - np.asarray(part.com, float)
    by_pose = {r.pose: r for r in regions}
    assert len(view.arc_points) == sum(len(r.arcs) for r in regions) > 0
    k = 0
    for r in regions:
        for arc in r.arcs:
            pts = view.arc_points[k]
            assert view.arc_poses[k] == r.pose
            k += 1
            assert len(pts) >= 2
            assert np.allclose(np.linalg.norm(pts, axis=1), 1.0, atol=1e-12)
            assert np.allclose(pts @ arc.centre, np.cos(arc.radius), atol=1e-9)
            assert np.allclose(pts[0], arc.start, atol=1e-9)
            # On the boundary of {u < level}: u there is the level (u from the part's own
            # vertices here; the planner's hull is rebuilt from the merged faces' planes,
            # within 10 * tol.planar of the part's size of these).
            u = (pts @ hull.T).max(axis=1)
            assert np.allclose(u, by_pose[r.pose].level, rtol=0,
                               atol=10 * part.tol.planar * part.scale)
    points, lines = view.polylines()
    assert len(points) == sum(len(a) for a in view.arc_points)
    assert lines[0] == len(view.arc_points[0])


def test_poses_saddles_and_levels(case):
    part, poses, view = case
    assert list(view.pose_ids) == [p.id for p in poses]
    assert np.allclose(view.pose_normals, [p.normal for p in poses])
    assert np.allclose(view.pose_probabilities, [p.probability for p in poses])
    hull = np.asarray(part.vertices, float) - np.asarray(part.com, float)
    for q, (a, b) in zip(view.saddle_points, view.saddle_poses):
        # A saddle sends its two downhill flows to poses of this part.
        assert {int(a), int(b)} <= {p.id for p in poses} | {-1}
        assert abs(np.linalg.norm(q) - 1) < 1e-12
    levels = {r.pose: r.level for r in capture.capture_regions(part, poses)}
    for i, level in zip(view.pose_ids, view.region_levels):
        if levels[int(i)] is None:
            assert np.isnan(level)
        else:
            # Above the pose's own potential (its height), below the highest vertex.
            pose = next(p for p in poses if p.id == i)
            assert pose.distance < level <= np.linalg.norm(hull, axis=1).max()


def test_colours_are_the_poses(case):
    _, _, view = case
    for i, rgb in zip(view.pose_ids, view.pose_colors):
        assert np.allclose(rgb, pose_color(int(i)), atol=1e-6)
    for label in np.unique(view.face_labels):
        sel = view.face_labels == label
        assert np.allclose(view.face_colors[sel], pose_color(int(label)), atol=1e-6)


def test_pose_colours_distinct_and_stable():
    colours = [pose_color(i) for i in range(1, 65)]
    assert colours[0] == POSE_COLORS[0]
    assert len(set(colours)) == 64
    assert all(0.0 <= c <= 1.0 for rgb in colours for c in rgb)
    # Neighbouring ids differ clearly (the grid's neighbouring rows and columns).
    diff = np.abs(np.diff(np.array(colours), axis=0)).sum(axis=1)
    assert diff.min() > 0.15
    assert pose_color(-1) != pose_color(1)


def test_plain_picklable_data(case):
    _, _, view = case
    again = pickle.loads(pickle.dumps(view))
    for name, value in vars(view).items():
        other = getattr(again, name)
        if name == "part_key":
            assert isinstance(value, str) and value == other
        elif isinstance(value, tuple):
            assert all(isinstance(a, np.ndarray) for a in value)
            assert all(np.array_equal(a, b) for a, b in zip(value, other))
        else:
            assert isinstance(value, np.ndarray), name
            assert np.array_equal(value, other, equal_nan=True), name
    assert not any(type(v).__module__.startswith(("vtk", "pyvista", "PySide6"))
                   for v in vars(view).values())


def test_capture_view_imports_no_qt_or_vtk():
    import subprocess
    import sys
    code = ("import sys, planner.capture_view as m; "
            "bad = [k for k in ('PySide6', 'vtkmodules', 'pyvista') if k in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=False)
    assert out.returncode == 0, out.stdout + out.stderr
