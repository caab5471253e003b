"""Transition matrix, plans, options, invariance, caching and cancellation."""
from __future__ import annotations

import threading
from pathlib import Path

import numpy as np
import pytest
import trimesh

import planner
from planner import Cancelled, GripperOptions, make_part, stable_poses, transition_matrix
from planner.caching import CACHE


def _box(extents=(1.0, 2.0, 3.0), offset=(4.0, -2.0, 1.0)):
    mesh = trimesh.creation.box(extents)
    return make_part(np.asarray(mesh.vertices) + offset, mesh.faces, source="box")


def _pose(poses, normal):
    (pose,) = [p for p in poses if np.allclose(p.normal, normal, atol=1e-9)]
    return pose


def _wedge():
    """Right triangular prism: legs 2 (x) and 1 (z), depth 1 (y)."""
    profile = np.array([[0, 0], [2, 0], [0, 1]], float)
    vertices = np.array([[x, y, z] for y in (0.0, 1.0) for x, z in profile])
    tri = [[0, 2, 1], [3, 4, 5], [0, 1, 4], [0, 4, 3], [1, 2, 5], [1, 5, 4], [2, 0, 3], [2, 3, 5]]
    mesh = trimesh.Trimesh(vertices, tri, process=True)
    mesh.fix_normals()
    return make_part(mesh.vertices, mesh.faces, source="wedge")


def test_cube_cells_need_no_friction_and_antiparallel_pairs_need_two_grasps():
    part = _box((1.0, 1.0, 1.0))
    matrix = transition_matrix(part)
    assert matrix.n_poses == 6
    off = ~np.eye(6, dtype=bool)
    finite = np.isfinite(matrix.min_mu)
    # Exactly the 6 anti-parallel pairs have no single grasp.
    assert (~finite & off).sum() == 6
    assert np.all(matrix.min_mu[finite & off] < 1e-12)
    assert matrix.feasible(0.0).sum() == 24
    plans = matrix.plans(0.0)
    for p in matrix.poses:
        for q in matrix.poses:
            plan = plans[(p.id, q.id)]
            anti = np.allclose(p.normal, -q.normal)
            assert len(plan.steps) == (0 if p is q else 2 if anti else 1)
            if plan.steps:
                assert plan.poses[0] == p.id and plan.poses[-1] == q.id
                assert all(s.target == n.source for s, n in zip(plan.steps, plan.steps[1:]))
    assert len(np.unique(matrix.components(0.0))) == 1


def test_plans_prefer_fewest_grasps_then_least_friction():
    part = _wedge()
    matrix = transition_matrix(part)
    mu = np.where(np.isfinite(matrix.min_mu), matrix.min_mu, np.inf)
    plans = matrix.plans(None)
    m = matrix.n_poses
    for (a, b), plan in plans.items():
        if a == b:
            continue
        i, j = a - 1, b - 1
        if np.isfinite(mu[i, j]):
            assert len(plan.steps) == 1 and plan.mu == pytest.approx(mu[i, j])
        else:
            # Two grasps: the bottleneck is the best over all intermediate poses.
            best = min(max(mu[i, k], mu[k, j]) for k in range(m) if k not in (i, j))
            assert len(plan.steps) == 2 and plan.mu == pytest.approx(best)
    # With friction below every cell's need, nothing is feasible.
    low = float(np.nanmin(np.where(matrix.min_mu > 1e-9, matrix.min_mu, np.nan))) / 2
    feasible = matrix.feasible(low)
    assert not feasible[matrix.min_mu > low].any()


def test_max_opening_drops_grasps_wider_than_the_jaws():
    part = _box()
    poses = stable_poses(part)
    s, f = _pose(poses, (1, 0, 0)), _pose(poses, (0, 1, 0))  # axis z: opening 3
    assert planner.pivot_cell(part, s, f).accessible
    assert not planner.pivot_cell(part, s, f, GripperOptions(max_opening=2.9)).accessible
    cell = planner.pivot_cell(part, s, f, GripperOptions(max_opening=3.1))
    assert cell.accessible and cell.grasp.opening == pytest.approx(3.0)


def test_min_height_is_the_height_of_the_horizontal_axis():
    part = _box()
    poses = stable_poses(part)
    s, f = _pose(poses, (1, 0, 0)), _pose(poses, (0, 1, 0))  # s.f = 0: height = COG height 0.5
    assert planner.pivot_cell(part, s, f, GripperOptions(min_height=0.49)).accessible
    assert not planner.pivot_cell(part, s, f, GripperOptions(min_height=0.51)).accessible
    # Wedge: a tilted target makes the height linear in lambda.
    wedge = _wedge()
    wp = stable_poses(wedge)
    for s in wp:
        for f in wp:
            if s is f:
                continue
            full = planner.pivot_cell(wedge, s, f)
            h = 0.2
            cut = planner.pivot_cell(wedge, s, f, GripperOptions(min_height=h))
            sf = float(s.normal @ f.normal)
            for iv in cut.intervals:
                for lam in (iv.lo, iv.hi):
                    assert s.distance + lam * sf >= h - 1e-9
            assert sum(iv.width for iv in cut.intervals) <= sum(iv.width for iv in full.intervals) + 1e-9


def test_edge_margin_shrinks_the_faces():
    part = _box()
    poses = stable_poses(part)
    s, f = _pose(poses, (1, 0, 0)), _pose(poses, (0, 1, 0))
    # Contacts at (0, -lambda, +-1.5) on the z faces (x in +-0.5, y in +-1):
    # at least eps from the edges means lambda <= 1 - eps, and eps <= 0.5.
    (full,) = planner.pivot_cell(part, s, f).intervals
    assert (full.lo, full.hi) == pytest.approx((0.0, 1.0), abs=1e-9)
    (iv,) = planner.pivot_cell(part, s, f, GripperOptions(edge_margin=0.2)).intervals
    assert (iv.lo, iv.hi) == pytest.approx((0.0, 0.8), abs=1e-9)
    assert not planner.pivot_cell(part, s, f, GripperOptions(edge_margin=0.55)).accessible


def test_rigid_motion_only_relabels_poses():
    rng = np.random.default_rng(3)
    part = _wedge()
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    moved = make_part(part.vertices @ q.T + (10.0, -5.0, 2.0), part.triangles)
    a, b = transition_matrix(part), transition_matrix(moved)
    assert a.n_poses == b.n_poses
    # Match poses by rotated normal, then compare the matrices.
    perm = [int(np.argmax([pb.normal @ (q @ pa.normal) for pb in b.poses])) for pa in a.poses]
    assert sorted(perm) == list(range(a.n_poses))
    np.testing.assert_allclose(b.min_mu[np.ix_(perm, perm)], a.min_mu, atol=1e-9)


def test_results_are_cached_by_content_and_rows_stream_in_order():
    part = _box((1.0, 1.5, 2.0))
    rows = []
    first = transition_matrix(part, on_row=lambda i, cells: rows.append((i, len(cells))))
    assert rows == [(i, first.n_poses - 1) for i in range(first.n_poses)]
    again = make_part(part.vertices.copy(), part.triangles.copy())
    assert again.key == part.key
    hits = CACHE.hits
    second = transition_matrix(again)
    assert CACHE.hits - hits >= first.n_poses * (first.n_poses - 1)
    np.testing.assert_array_equal(first.min_mu, second.min_mu)


def test_cells_stream_in_small_first_chunk_then_all_once():
    from planner.transitions import _FIRST_CHUNK, assemble_matrix
    part = planner.load_part(Path(__file__).resolve().parents[2] / "resources" / "parts"
                             / "angle_block.STL")
    CACHE.clear()
    chunks = []
    matrix = transition_matrix(part, on_cells=lambda cells: chunks.append(list(cells)),
                               workers=2)
    streamed = [c for chunk in chunks for c in chunk]
    keys = [(c.source, c.target) for c in streamed]
    assert len(keys) == len(set(keys)) == matrix.n_poses * (matrix.n_poses - 1)
    assert {k: matrix.cells[k] for k in keys} == dict(matrix.cells)
    # Work-free cells (parallel normals) come first, then a small chunk of real work.
    assert all(c.parallel for c in chunks[0]) and chunks[0]
    assert 0 < len(chunks[1]) <= _FIRST_CHUNK and not any(c.parallel for c in chunks[1])
    # Cells computed elsewhere assemble into the same matrix.
    again = assemble_matrix(part, matrix.poses, matrix.options, {k: c for k, c in zip(keys, streamed)})
    np.testing.assert_array_equal(again.min_mu, matrix.min_mu)
    assert again.marginal == matrix.marginal
    with pytest.raises(ValueError):
        assemble_matrix(part, matrix.poses, matrix.options, dict(list(matrix.cells.items())[:3]))


def test_cancel_stops_the_matrix():
    part = _box((1.0, 1.7, 2.3), offset=(0.5, 0.25, 0.125))
    stop = threading.Event()
    stop.set()
    with pytest.raises(Cancelled):
        transition_matrix(part, cancel=stop)


def test_cancel_from_a_row_callback():
    part = _box((1.1, 1.9, 2.9), offset=(0.25, 0.5, 0.125))
    stop = threading.Event()
    seen = []

    def on_row(i, cells):
        seen.append(i)
        stop.set()

    with pytest.raises(Cancelled):
        transition_matrix(part, cancel=stop, on_row=on_row, workers=1)
    assert seen and len(seen) < 6


def test_results_are_immutable():
    part = _box()
    cell = transition_matrix(part).cell(1, 3)
    with pytest.raises(ValueError):
        cell.grasp.p1[0] = 1.0
    with pytest.raises(Exception):
        cell.intervals[0].lo = 3.0
    with pytest.raises(ValueError):
        part.vertices[0, 0] = 1.0


def test_envelope_segments_pass_through_the_recommended_contacts():
    part = planner.load_part(Path(__file__).resolve().parents[2] / "resources" / "parts"
                             / "angle_block.STL")
    matrix = transition_matrix(part)
    for cell in matrix.cells.values():
        if not cell.accessible:
            continue
        seg = planner.envelope_segments(part, cell)
        assert seg.shape == (len(cell.intervals), 2, 2, 3)
        g = cell.grasp
        (k,) = [i for i, iv in enumerate(cell.intervals)
                if iv.lo <= g.lam <= iv.hi and iv.mu == g.mu][:1]
        iv = cell.intervals[k]
        r = (g.lam - iv.lo) / iv.width
        np.testing.assert_allclose(seg[k, 0, 0] + r * (seg[k, 0, 1] - seg[k, 0, 0]), g.p1, atol=1e-6)
        np.testing.assert_allclose(seg[k, 1, 0] + r * (seg[k, 1, 1] - seg[k, 1, 0]), g.p2, atol=1e-6)


def test_quasi_static_pose_probabilities():
    # Box from its centre: a face of half-sides a, b at distance d subtends
    # 4 atan(ab / (d sqrt(a^2 + b^2 + d^2))); nothing rolls.
    part = _box((1.0, 2.0, 3.0))
    expect = {}
    for axis, (d, a, b) in enumerate([(0.5, 1.0, 1.5), (1.0, 0.5, 1.5), (1.5, 0.5, 1.0)]):
        expect[axis] = 4 * np.arctan(a * b / (d * np.sqrt(a * a + b * b + d * d))) / (4 * np.pi)
    for pose in stable_poses(part):
        assert pose.probability == pytest.approx(expect[int(np.argmax(np.abs(pose.normal)))])
    # Unstable hull faces roll onto stable ones: the probabilities still sum to one.
    for name in ("featuretype.STL", "angle_block.STL", "idler_riser.STL"):
        p = planner.load_part(Path(__file__).resolve().parents[2] / "resources" / "parts" / name)
        probs = [q.probability for q in stable_poses(p)]
        assert sum(probs) == pytest.approx(1.0, abs=1e-9)
        assert all(0 < x < 1 for x in probs)


def test_feeding_summary_weights_plans_by_pose_probability():
    part = _box((1.0, 2.0, 3.0))
    feeding = transition_matrix(part).feeding(0.0)
    poses = {p.id: p for p in stable_poses(part)}
    for entry in feeding:
        assert entry["reachable"] == pytest.approx(1.0)
        target = poses[entry["target"]]
        anti = [p for p in poses.values() if np.allclose(p.normal, -target.normal)][0]
        # Every other pose needs one grasp, the anti-parallel one two, the target none.
        expect = 1.0 - target.probability + anti.probability
        assert entry["expected_grasps"] == pytest.approx(expect)


def test_friction_ties_go_to_the_widest_interval():
    """Frictions within the tolerance of the least are ties; rounding bins must not split them."""
    from planner.pivot import best_runs

    cell = np.array([0, 0, 0, 1, 1, 2])
    # Cell 0: 0.26794917 and 3e-10 above it straddle a 1e-9 rounding bin boundary; the
    # wider run (1.507) must win over the narrower (0.165) one. A run needing clearly
    # more friction never wins on width.
    mu = np.array([0.2679491705, 0.2679491702, 0.2679492, 0.5, 0.3, 0.0])
    lo = np.array([0.0, 2.0, 4.0, 0.0, 1.0, 0.0])
    hi = np.array([1.507, 2.165, 9.0, 5.0, 1.1, 1.0])
    best = best_runs(cell, mu, lo, hi, 3, tie=1e-9)
    assert best.tolist() == [0, 4, 5]
    # Exactly equal frictions and widths: the lower run, whatever the order of the others.
    best = best_runs(np.array([0, 0]), np.array([0.1, 0.1]), np.array([0.0, 1.0]),
                     np.array([0.5, 1.5]), 1, tie=1e-9)
    assert best.tolist() == [0]
