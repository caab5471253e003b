"""Parts with many poses (issue #9): shared cells, the tip-angle filter, the streamed JSON.

A gear standing on its tooth tips has hundreds of stable poses whose cells are
a few geometric problems (every tip pose has the gear's axis as its grasp axis
to every other): the planner solves each once. These tests check the shared
cells against the brute-force ray-casting reference and against the cells
solved one at a time, on gears rotated and moved away from the origin.
"""
from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner import GripperOptions, Part, pivot_cell, stable_poses, transition_matrix
from planner.caching import CACHE
from planner.report import plan_report, write_json
from planner.transitions import _shared_problems, planned_poses
from tests import generated
from tests.gears import spur_gear
from tests.reference import RefPart, check_cell

ROOT = Path(__file__).resolve().parents[2]
COUNTER = ROOT / "tests" / "data" / "parts" / "counter.unitsmm.STL"
SMALL_GEAR = {"teeth": 16, "module": 2.0, "flank_points": 5, "segments": 24, "width": 5.0,
              "hub_radius": 9.0, "hub_height": 4.0, "bore": 3.0}


def _gear(seed=None, **kw) -> Part:
    v, t = spur_gear(**{**SMALL_GEAR, **kw})
    if seed is not None:
        v, t = generated.rotated((v, t), np.random.default_rng(seed), shift=200.0)
    return Part(v, t, trimesh.Trimesh(v, t, process=False).center_mass)


@pytest.fixture(scope="module", params=[None, 3, 11], ids=["axis-aligned", "rot3", "rot11"])
def gear(request):
    return _gear(request.param)


def test_gear_has_many_fragile_tip_poses(gear):
    """Independent count: every tooth tip land and every bridge between two tips."""
    poses = stable_poses(gear)
    teeth = SMALL_GEAR["teeth"]
    tips = [p for p in poses if math.degrees(p.tip_angle) < 10]
    assert len(tips) >= 2 * teeth and len(poses) >= 2 * teeth + 2
    # A tip pose's normal lies in the gear's plane: perpendicular to the flat sides'.
    flat = max(poses, key=lambda p: p.tip_angle).normal
    assert all(abs(p.normal @ flat) < 1e-9 for p in tips)


def test_shared_cells_are_what_each_cell_alone_gives(gear):
    CACHE.clear()
    matrix = transition_matrix(gear)
    poses = matrix.poses
    m = len(poses)
    # The sharing is real (else this test would test nothing): far fewer problems.
    normals = np.array([p.normal for p in poses])
    from planner.pivot import grasp_axes
    axes, parallel = grasp_axes(gear, np.repeat(normals, m, 0), np.tile(normals, (m, 1)))
    axes, parallel = axes.reshape(m, m, 3), parallel.reshape(m, m)
    todo = [(i, j) for i in range(m) for j in range(m) if i != j and not parallel[i, j]]
    leaders, followers = _shared_problems(todo, axes, GripperOptions())
    assert len(leaders) < len(todo) / 5
    assert any(mirrored for group in followers.values() for *_, mirrored in group)
    rng = np.random.default_rng(5)
    followed = [pair for group in followers.values() for pair in group]
    for k in rng.choice(len(followed), 60, replace=False):
        i, j, _ = followed[k]
        alone = pivot_cell(gear, poses[i], poses[j])
        shared = matrix.cells[(poses[i].id, poses[j].id)]
        where = (poses[i].id, poses[j].id)
        assert [(x.face_p1, x.face_p2) for x in alone.intervals] == \
               [(x.face_p1, x.face_p2) for x in shared.intervals], where
        np.testing.assert_allclose([(x.lo, x.hi, x.mu) for x in alone.intervals],
                                   [(x.lo, x.hi, x.mu) for x in shared.intervals],
                                   rtol=1e-9, atol=1e-9 * gear.scale)
        np.testing.assert_array_equal(shared.axis, alone.axis)
        assert (alone.grasp is None) == (shared.grasp is None)
        if alone.grasp is not None:
            np.testing.assert_array_equal(shared.grasp.axis, alone.axis)
            for name in ("p1", "p2"):
                np.testing.assert_allclose(getattr(shared.grasp, name),
                                           getattr(alone.grasp, name), atol=1e-9 * gear.scale)


def test_shared_cells_against_the_reference(gear):
    """Ray casting, cell by cell, on the cells copied from another pose's solution."""
    CACHE.clear()
    matrix = transition_matrix(gear)
    ref = RefPart(gear.vertices, gear.triangles, gear.com, gear.face_ids)
    pairs = list(itertools.permutations(matrix.poses, 2))
    rng = np.random.default_rng(len(pairs))
    problems = []
    for k in sorted(rng.choice(len(pairs), 40, replace=False)):
        src, dst = pairs[k]
        problems += check_cell(ref, src.normal, dst.normal, matrix.cells[(src.id, dst.id)],
                               label="gear")
    assert not problems, "\n".join(problems[:20])


def test_min_height_is_not_shared():
    """Under a minimum contact height a cell depends on its start pose: solved alone."""
    part = _gear(3)
    limits = GripperOptions(min_height=0.3 * part.scale)
    CACHE.clear()
    matrix = transition_matrix(part, limits)
    for src, dst in list(itertools.permutations(matrix.poses, 2))[::97]:
        alone = pivot_cell(part, src, dst, limits)
        shared = matrix.cells[(src.id, dst.id)]
        assert [tuple(iv)[3:] for iv in alone.intervals] == \
               [tuple(iv)[3:] for iv in shared.intervals]


# -------------------------------------------------------------------------- tip-angle filter

def test_min_tip_angle_is_validated():
    for bad in (-1.0, 90.0, 120.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="min_tip_angle"):
            GripperOptions(min_tip_angle=bad)
    assert GripperOptions(min_tip_angle=0.0).limits == GripperOptions()
    assert not GripperOptions(min_tip_angle=2.0).active  # not a gripper limit


def test_min_tip_angle_removes_fragile_poses_and_keeps_ids():
    part = _gear(11)
    everything = stable_poses(part)
    options = GripperOptions(min_tip_angle=2.0)
    kept, removed = planned_poses(part, options)
    assert {p.id for p in kept} | {p.id for p in removed} == {p.id for p in everything}
    assert all(math.degrees(p.tip_angle) < 2.0 for p in removed) and removed
    assert all(math.degrees(p.tip_angle) >= 2.0 for p in kept)
    matrix = transition_matrix(part, options)
    assert matrix.poses == kept and matrix.removed_poses == removed
    assert set(matrix.cells) == {(s.id, f.id) for s, f in itertools.permutations(kept, 2)}
    # The kept cells are the unfiltered matrix's, pose by pose.
    full = transition_matrix(part)
    for key, cell in matrix.cells.items():
        assert cell.intervals == full.cells[key].intervals
        i, j = matrix.index_of[key[0]], matrix.index_of[key[1]]
        fi, fj = full.index_of[key[0]], full.index_of[key[1]]
        assert matrix.min_mu[i, j] == full.min_mu[fi, fj] or not np.isfinite(matrix.min_mu[i, j])
    # Removed poses' parts count as not fed: the best target reaches at most the
    # planned poses' share, never renormalised to all of it.
    kept_share = sum(p.probability for p in kept)
    assert matrix.removed_probability == pytest.approx(sum(p.probability for p in removed))
    assert kept_share + matrix.removed_probability == pytest.approx(1.0)
    assert all(d["reachable"] <= kept_share + 1e-12 for d in matrix.feeding(None))
    # No plan goes through a removed pose.
    gone = {p.id for p in removed}
    assert all(not gone & set(p.poses) for p in matrix.plans(None).values())


def test_counter_without_its_rim_poses(tmp_path):
    """The counter of issue #9: 64 poses, 62 on the rim at 1.44°; --min-tip-angle 2."""
    out = tmp_path / "plan.json"
    proc = subprocess.run([sys.executable, "-m", "app.cli", "plan", str(COUNTER), "--mu", "inf",
                           "--min-tip-angle", "2", "--json", str(out)],
                          capture_output=True, text=True, cwd=ROOT, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "removed 62 poses with tip angle under 2°: 3-64" in proc.stdout
    report = json.loads(out.read_text())
    assert [p["id"] for p in report["stable_poses"]] == [1, 2]
    assert len(report["removed_poses"]) == 62
    for p in report["removed_poses"]:
        assert {"id", "normal", "tip_angle_deg", "probability"} <= set(p)
        assert p["tip_angle_deg"] < 2 and abs(p["normal"][2]) < 1e-4  # on the rim (float32 STL)
    assert report["options"]["min_tip_angle"] == 2.0
    assert len(report["cells"]) == 2
    # Without the rim, no plan 1 -> 2 goes through a rim pose (the two faces are
    # opposite: no single grasp joins them, so there is no plan at all).
    assert all(set(plan["poses"]) <= {1, 2} for plan in report["plans"])
    unfiltered = transition_matrix(__import__("planner").load_part(COUNTER))
    assert len(unfiltered.plan(1, 2, None).poses) == 3  # through a rim pose, before


def test_cli_rejects_a_bad_min_tip_angle():
    proc = subprocess.run([sys.executable, "-m", "app.cli", "plan", str(COUNTER),
                           "--min-tip-angle", "95"], capture_output=True, text=True, cwd=ROOT,
                          check=False)
    assert proc.returncode == 2 and "under 90 degrees" in proc.stderr
    assert "Traceback" not in proc.stderr


def test_min_tip_angle_round_trips_through_a_project(tmp_path):
    from app.service.project import Project, load_project, save_project
    part = _gear(None)
    project = Project(base=part, options=GripperOptions(max_opening=40.0, min_tip_angle=1.5))
    save_project(tmp_path / "p.pivotfeed", project)
    assert load_project(tmp_path / "p.pivotfeed").options == project.options


def test_min_tip_angle_round_trips_through_the_protocol():
    import pickle

    from app.service import protocol as p
    part = _gear(None)
    options = GripperOptions(min_tip_angle=2.0)
    matrix = transition_matrix(part, options)
    data = pickle.loads(pickle.dumps(p.MatrixData.of(matrix)))
    again = data.matrix(part)
    assert again.options == options
    assert [p.id for p in again.removed_poses] == [p.id for p in matrix.removed_poses]
    assert [p.id for p in again.poses] == [p.id for p in matrix.poses]
    assert again.removed_poses and len(again.cells) == len(matrix.cells)


# -------------------------------------------------------------------------- the JSON writer

def test_streamed_json_is_the_report(tmp_path):
    part = _gear(3)
    matrix = transition_matrix(part, GripperOptions(min_tip_angle=2.0))
    size = write_json(matrix, 0.5, tmp_path / "r.json")
    text = (tmp_path / "r.json").read_text()
    assert size == len(text.encode())
    # Parsed floats are the same doubles: full precision survives the compact writer.
    assert json.loads(text) == json.loads(json.dumps(plan_report(matrix, 0.5)))
    import re
    outside_strings = re.sub(r'"(?:[^"\\]|\\.)*"', '""', text)
    assert ", " not in outside_strings and ": " not in outside_strings  # compact separators
    assert len(text.splitlines()) > len(matrix.cells)  # still one cell a line


def test_pdf_lists_the_removed_poses_and_the_default_friction(tmp_path):
    import pypdf

    from app.render.report import build_report
    from planner.report import id_ranges
    from planner.types import DEFAULT_MU

    part = _gear(None)
    matrix = transition_matrix(part, GripperOptions(min_tip_angle=2.0))
    build_report(matrix, DEFAULT_MU, tmp_path / "r.pdf", pictures=False)
    text = pypdf.PdfReader(str(tmp_path / "r.pdf")).pages[0].extract_text()
    assert f"μ = {DEFAULT_MU:g} (the default;" in text
    assert f"{len(matrix.removed_poses)} with a tip angle under 2°" in " ".join(text.split())
    assert id_ranges(p.id for p in matrix.removed_poses) in " ".join(text.split())


def test_edit_changes_are_found_where_pose_ids_have_gaps():
    """planner.identity.cell_changes indexes a matrix by its poses, not by id - 1."""
    from manifold3d import Manifold

    from planner.identity import cell_changes, match_poses

    # A long 40-sided rod: its sides (tip angle 4.5°, the lowest COG) come first.
    v, t = generated.to_arrays(Manifold.cylinder(30.0, 4.0, 4.0, 40))
    v, t = generated.rotated((v, t), np.random.default_rng(2), shift=50.0)
    part = Part(v, t, trimesh.Trimesh(v, t, process=False).center_mass)
    matrix = transition_matrix(part, GripperOptions(min_tip_angle=10.0))
    ids = [p.id for p in matrix.poses]
    assert len(matrix.removed_poses) == 40 and ids == [41, 42]  # gaps: the test means something
    assert cell_changes(matrix, matrix, match_poses(matrix.poses, matrix.poses)) == {}
    full = transition_matrix(part)
    assert cell_changes(full, matrix, match_poses(full.poses, matrix.poses)) == {}
    # The other way, the rod's sides come back: exactly their cells are new.
    back = cell_changes(matrix, full, match_poses(matrix.poses, full.poses))
    assert set(back) == {key for key in full.cells if min(key) <= 40}


def test_shared_problems_are_solved_most_shared_first():
    """After a first answer, the problems that fill the most cells stream first."""
    from planner.transitions import _FIRST_CHUNK, _chunks

    part = _gear(3)
    chunks = []
    CACHE.clear()
    matrix = transition_matrix(part, on_cells=lambda cells: chunks.append(len(cells)),
                               workers=1)
    total = len(matrix.cells)
    # The problems without copies (the flat sides' rows, the costliest) come last:
    # 80% of the grid is there before them.
    done = np.cumsum(chunks)
    assert done[-3] >= 0.8 * total, chunks
    todo = [(0, j) for j in range(1, 9)] + [(1, j) for j in range(2, 9)]
    shares = {(1, 5): 40, (1, 6): 3}
    order = [p for c in _chunks(todo, 9, 1, shares) for p in c]
    assert order[:_FIRST_CHUNK] == todo[:_FIRST_CHUNK]
    assert order[_FIRST_CHUNK:_FIRST_CHUNK + 2] == [(1, 5), (1, 6)]
    assert sorted(order) == sorted(todo)


def test_intervals_text_is_what_json_writes():
    from planner.report import _intervals_json
    from planner.types import Interval

    values = [0.1, 1 / 3, 1e-17, 1e16, -0.0, 0.0, 123456789.123456789, 5e-324, 2.0 ** 0.5]
    rng = np.random.default_rng(1)
    intervals = tuple(Interval(lo, hi, mu, int(f1), int(f2)) for lo, hi, mu, f1, f2 in
                      zip(values, values[::-1], rng.permutation(values), range(9), range(9, 18)))
    expected = json.dumps([iv.as_dict() for iv in intervals], separators=(",", ":"),
                          allow_nan=False)
    assert _intervals_json(intervals, {}) == expected
    numpy_floats = tuple(Interval(np.float64(iv.lo), np.float64(iv.hi), np.float64(iv.mu),
                                  np.int64(iv.face_p1), iv.face_p2) for iv in intervals)
    assert _intervals_json(numpy_floats, {}) == expected
    for bad in (math.inf, math.nan, -math.inf):
        with pytest.raises(ValueError, match="non-finite"):
            _intervals_json((Interval(0.0, 1.0, bad, 1, 2),), {})


def test_relabelled_matrix_numbers_its_removed_poses_too():
    from planner.identity import PoseNumbering, relabel

    part = _gear(3)
    matrix = transition_matrix(part, GripperOptions(min_tip_angle=2.0))
    everyone = tuple(matrix.poses) + tuple(matrix.removed_poses)
    labels = {p.id: 1000 - p.id for p in everyone}
    again = relabel(matrix, labels)
    assert [p.id for p in again.removed_poses] == [1000 - p.id for p in matrix.removed_poses]
    assert {p.id for p in again.poses}.isdisjoint(p.id for p in again.removed_poses)
    numbered = PoseNumbering().relabel(matrix)
    ids = [p.id for p in numbered.poses] + [p.id for p in numbered.removed_poses]
    assert len(set(ids)) == len(ids) == len(everyone)
