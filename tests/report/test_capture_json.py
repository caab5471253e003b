"""``pivotfeed plan PART --capture --json OUT``: the fields of CONTRACT-capture-json.md.

The capturing planner (``planner.capturing.capturing_cells``) is replaced here by
:func:`tests.capture_fixtures.from_exact` of the part's exact matrix, with the
inversions (anti-parallel pairs, which no exact pivot has) faked feasible at
``FAKE_MU``: these tests are of the report, the numbering and the feeding plan,
not of the planner, and must not wait for it. The report is checked against the
contract by an independent reading: the potential u(q) = max (v - com) . q over
the mesh's own vertices, the arcs on their circles, breadth-first search over the
report's own cells for the feeding plan.
"""
from __future__ import annotations

import collections
import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

import planner
import planner.capturing
from app.cli import main as cli
from planner import GripperOptions, transition_matrix
from tests import generated
from tests.capture_fixtures import from_exact

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "resources" / "parts" / "featuretype.STL"
FAKE_MU = 0.2  # the faked inversions' friction: below the default 0.5, above 0.1


def fake_capturing_cells(part, options=None, **_):
    """from_exact(transition_matrix(part)), every inversion feasible at FAKE_MU."""
    matrix = transition_matrix(part, options or GripperOptions())
    lower = {(s.id, f.id): FAKE_MU for s in matrix.poses for f in matrix.poses
             if np.dot(s.normal, f.normal) < -1 + 1e-6}
    return from_exact(matrix, lower=lower)


@pytest.fixture
def fake_planner(monkeypatch):
    monkeypatch.setattr(planner.capturing, "capturing_cells", fake_capturing_cells)


@pytest.fixture(scope="module")
def bracket_file(tmp_path_factory):
    """A generated L bracket with a hole, rotated far from the origin, as a float32 STL."""
    rng = np.random.default_rng(4)
    vertices, faces = generated.rotated(generated.l_bracket(rng), rng, shift=50.0)
    path = tmp_path_factory.mktemp("parts") / "bracket.stl"
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    return path


def run_plan(tmp_path, capsys, part, *extra):
    out = tmp_path / "plan.json"
    assert cli(["plan", str(part), "--capture", "--json", str(out), *map(str, extra)]) == 0
    return json.loads(out.read_text()), capsys.readouterr().out


# --------------------------------------------------------------------------- the checker

def check_capture_report(report, mesh_vertices):
    """Every capture field of ``report`` against the contract, read independently."""
    com = np.array(report["part"]["com"], float)
    rel = mesh_vertices - com
    size = float(np.linalg.norm(np.ptp(mesh_vertices, axis=0)))
    # The planner's hull is rebuilt from merged face planes: its vertices move from the
    # file's by the file's float32 noise (6e-8 of the coordinates, far from the origin
    # much more than of the part's size).
    tol = 1e-6 * size + 1e-6 * float(np.abs(mesh_vertices).max())

    def u(q):
        return float(np.max(rel @ np.asarray(q, float)))

    poses = report["stable_poses"]
    ids = [p["id"] for p in poses]
    by_id = {p["id"]: p for p in poses}
    # Probabilities: numbers that sum to 1 with the removed poses' shares.
    removed = sum(p["probability"] for p in report["removed_poses"])
    assert sum(p["probability"] for p in poses) + removed == pytest.approx(1.0, abs=1e-9)
    for p in poses:
        assert "probability_solid_angle" in p
        if p["probability_solid_angle"] is not None:  # the basins helper's estimator
            assert 0 <= p["probability_solid_angle"] <= 1
    solid = [p["probability_solid_angle"] for p in poses]
    if None not in solid and not report["removed_poses"]:
        assert sum(solid) == pytest.approx(1.0, abs=1e-9)
    # Capture regions: each arc on its circle (vertex - com) . q = level, where u = level.
    total = 0.0
    for p in poses:
        region = p["capture_region"]
        assert set(region) >= {"level", "area", "saddle", "arcs"}
        total += region["area"]
        assert -1e-12 <= region["area"] <= 4 * math.pi + 1e-9
        if region["level"] is None:
            assert len(poses) + len(report["removed_poses"]) == 1
            continue
        level = region["level"]
        # The pose itself lies inside its region, below the level.
        assert u(p["normal"]) == pytest.approx(p["distance"], abs=tol)
        assert p["distance"] < level + tol
        saddle = np.array(region["saddle"])
        assert np.linalg.norm(saddle) == pytest.approx(1.0, abs=1e-9)
        assert u(saddle) == pytest.approx(level, abs=tol)
        ends = []
        for arc in region["arcs"]:
            vertex = np.array(arc["vertex"], float) - com
            for key in ("from", "to"):
                q = np.array(arc[key], float)
                assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-9)
                assert vertex @ q == pytest.approx(level, abs=tol)
                assert u(q) == pytest.approx(level, abs=tol)  # on the boundary of {u < level}
                ends.append(q)
        # Closed loops: every end meets another arc's end (or its own: a whole circle).
        if ends:
            ends = np.array(ends)
            close = np.linalg.norm(ends[:, None] - ends[None], axis=2) < 1e-6
            assert np.all(close.sum(axis=1) % 2 == 0)
    assert total <= 4 * math.pi + 1e-6  # the regions are disjoint
    # Tolerances of the capturing search.
    tols = report["tolerances"]
    assert 0 < tols["capture_angular_resolution"] < 0.5 and 0 < tols["capture_margin"] < 0.1
    # Capturing cells: every ordered pair once, never worse than the exact cell.
    exact = {(c["from"], c["to"]): c for c in report["cells"]}
    cells = {(c["from"], c["to"]): c for c in report["capturing_cells"]}
    assert len(cells) == len(report["capturing_cells"]) == len(ids) * (len(ids) - 1)
    assert set(cells) == {(s, t) for s in ids for t in ids if s != t}
    mu = report["mu"]
    for key, c in cells.items():
        e = exact[key]
        assert c["accessible"] == (c["min_mu"] is not None)
        assert c["feasible"] == (c["min_mu"] is not None and (mu is None or c["min_mu"] <= mu))
        if e["min_mu"] is not None:
            assert c["min_mu"] is not None and c["min_mu"] <= e["min_mu"] + 1e-12
        g = c["grasp"]
        if g is None:
            continue
        s = np.array(by_id[key[0]]["normal"])
        q, axis = np.array(g["q"]), np.array(g["axis"])
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-9)
        np.testing.assert_allclose(axis, np.cross(s, q) / np.linalg.norm(np.cross(s, q)),
                                   atol=1e-9)
        target = by_id[key[1]]["capture_region"]
        assert target["level"] is None or u(q) < target["level"] + tol
        assert g["mu_required"] >= c["min_mu"] - 1e-12 and len(g["faces"]) == 2
        foot = com - g["lambda"] * q  # the axis line {com - lambda q + t a}
        for name in ("p1", "p2"):
            off = np.array(g[name]) - foot
            assert np.linalg.norm(np.cross(off, axis)) < 1e-6 * size
        assert (np.array(g["p1"]) - foot) @ axis > (np.array(g["p2"]) - foot) @ axis
    return cells


def check_feeding_plan(report, cells):
    """The feeding plan against breadth-first search over the report's own cells."""
    poses = report["stable_poses"]
    ids = [p["id"] for p in poses]
    prob = {p["id"]: p["probability"] for p in poses}
    step = collections.defaultdict(dict)  # source -> {target: (friction, kind)}
    for c in report["cells"]:
        if c["feasible"]:
            step[c["from"]][c["to"]] = (c["min_mu"], "exact")
    for key, c in cells.items():
        if c["feasible"] and (key[1] not in step[key[0]]
                              or c["min_mu"] < step[key[0]][key[1]][0]):
            step[key[0]][key[1]] = (c["min_mu"], "capturing")

    def hops_to(target):
        hops, layer = {target: 0}, [target]
        while layer:
            layer = [s for s in ids if s not in hops and any(t in step[s] for t in layer)]
            hops.update({s: max(hops.values()) + 1 for s in layer})
        return hops

    def figures(target):
        hops = hops_to(target)
        fed = sum(prob[s] for s in hops)
        return fed, sum(prob[s] * h for s, h in hops.items()) / fed

    plan = report["feeding_plan"]
    hops = hops_to(plan["target"])
    fed, grasps = figures(plan["target"])
    assert plan["share_fed"] == pytest.approx(fed, abs=1e-12)
    assert plan["expected_grasps"] == pytest.approx(grasps, rel=1e-12)
    removed = sum(p["probability"] for p in report["removed_poses"])
    assert plan["share_unfed"] == pytest.approx(1.0 - fed, abs=1e-9)
    assert plan["share_unfed"] == pytest.approx(
        sum(prob[s] for s in ids if s not in hops) + removed, abs=1e-12)
    best = max(ids, key=lambda t: (round(figures(t)[0], 9), -round(figures(t)[1], 9), -t))
    assert plan["target"] == best
    assert [s["pose"] for s in plan["starts"]] == ids
    for start in plan["starts"]:
        pose = next(p for p in poses if p["id"] == start["pose"])
        assert start["normal"] == pose["normal"]
        if start["pose"] not in hops:
            assert start["steps"] is None and start["grasps"] is None
            continue
        assert start["grasps"] == len(start["steps"]) == hops[start["pose"]]
        at = start["pose"]
        for st in start["steps"]:
            assert st["from"] == at
            table = report["cells"] if st["kind"] == "exact" else report["capturing_cells"]
            (cell,) = [c for c in table if (c["from"], c["to"]) == (st["from"], st["to"])]
            assert cell["feasible"] and st["mu_required"] == cell["min_mu"]
            at = st["to"]
        assert at == plan["target"]
    return plan


# --------------------------------------------------------------------------- tests

def test_sample_plan_capture_json_follows_the_contract(fake_planner, tmp_path, capsys):
    report, printed = run_plan(tmp_path, capsys, SAMPLE)
    mesh = trimesh.load(SAMPLE)
    cells = check_capture_report(report, np.asarray(mesh.vertices, float))
    plan = check_feeding_plan(report, cells)
    # The sample's inversions are faked feasible at 0.2 < mu = 0.5: one capturing grasp.
    only = [k for k, c in cells.items() if c["feasible"] and not next(
        e for e in report["cells"] if (e["from"], e["to"]) == k)["feasible"]]
    assert only and all(cells[k]["min_mu"] == FAKE_MU for k in only)
    assert plan["capturing"] is True and plan["capturing_steps"] >= 1
    # The terminal's summary counts the same cells.
    n_exact = sum(c["feasible"] for c in report["cells"])
    n_cap = sum(c["feasible"] for c in cells.values())
    assert (f"{n_exact} exact, {n_cap} capturing, {len(only)} only by capturing"
            in printed)
    assert f"best feeding target with capturing pivots: pose {plan['target']}" in printed
    assert "capture regions" in printed and "0.200+" in printed


@pytest.mark.parametrize("which", ["sample", "bracket"])
def test_the_real_capturing_planner_follows_the_contract(which, tmp_path, capsys, bracket_file):
    """No stand-in: planner.capturing itself, through the CLI, checked as above."""
    part = SAMPLE if which == "sample" else bracket_file
    report, printed = run_plan(tmp_path, capsys, part)
    cells = check_capture_report(report, np.asarray(trimesh.load(part).vertices, float))
    check_feeding_plan(report, cells)
    exact = {(e["from"], e["to"]): e for e in report["cells"]}
    for k, c in cells.items():  # exact pivots are capturing ones (q = f)
        if exact[k]["min_mu"] is not None:
            assert c["min_mu"] is not None and c["min_mu"] <= exact[k]["min_mu"] + 1e-12
    if which == "sample":
        # Its opposite faces have no exact pivot (no axis); capturing pivots turn it over.
        inversions = [k for k, e in exact.items() if e["min_mu"] is None]
        assert inversions and any(cells[k]["feasible"] for k in inversions)
    assert "only by capturing" in printed


def test_generated_bracket_and_low_friction(fake_planner, tmp_path, capsys, bracket_file):
    report, _ = run_plan(tmp_path, capsys, bracket_file, "--mu", "0.1")
    vertices = np.asarray(trimesh.load(bracket_file).vertices, float)
    cells = check_capture_report(report, vertices)
    plan = check_feeding_plan(report, cells)
    # Below the faked inversions' friction, capturing adds nothing.
    assert all(c["feasible"] <= next(e for e in report["cells"] if (e["from"], e["to"]) == k)
               ["feasible"] for k, c in cells.items())
    assert plan["capturing_steps"] == 0


def test_project_numbers_capturing_cells_and_regions_as_its_window(fake_planner, tmp_path,
                                                                   capsys):
    """A project whose window numbered the poses 101.. in reverse: every capture field
    carries those numbers, and each is the planner's field of the pose with that normal."""
    from app.service.project import Project, save_project
    from planner.capture import capture_regions

    part = planner.load_part(SAMPLE)
    poses = planner.stable_poses(part)
    numbers = {100 + len(poses) - k: tuple(p.normal) for k, p in enumerate(poses)}
    path = tmp_path / "sample.pivotfeed"
    save_project(path, Project(base=part, pose_numbers=numbers))
    report, _ = run_plan(tmp_path, capsys, path)
    ids = [p["id"] for p in report["stable_poses"]]
    assert sorted(ids) == sorted(numbers) and ids == sorted(ids)
    cells = check_capture_report(report, np.asarray(trimesh.load(SAMPLE).vertices, float))
    check_feeding_plan(report, cells)
    normal = {p["id"]: np.array(p["normal"]) for p in report["stable_poses"]}
    for n, v in numbers.items():
        np.testing.assert_allclose(normal[n], v, atol=1e-12)
    by_id = {p.id: p for p in poses}
    regions = {tuple(np.round(by_id[r.pose].normal, 9)): r for r in capture_regions(part)}
    for p in report["stable_poses"]:
        r = regions[tuple(np.round(p["normal"], 9))]
        assert p["capture_region"]["area"] == r.area and p["capture_region"]["level"] == r.level
    for (s, t), c in cells.items():
        # from_exact: q is the target's normal, the friction the exact cell's (but inversions).
        if c["grasp"] is not None:
            np.testing.assert_allclose(c["grasp"]["q"], normal[t], atol=1e-12)
        e = next(e for e in report["cells"] if (e["from"], e["to"]) == (s, t))
        inversion = normal[s] @ normal[t] < -1 + 1e-6
        assert c["min_mu"] == (FAKE_MU if inversion else e["min_mu"])


def test_plan_without_capture_has_no_capture_fields(tmp_path, capsys, monkeypatch):
    def refuse(*a, **k):
        raise AssertionError("plan without --capture planned capturing pivots")

    monkeypatch.setattr(planner.capturing, "capturing_cells", refuse)
    out = tmp_path / "plain.json"
    assert cli(["plan", str(SAMPLE), "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert "capturing_cells" not in report and "feeding_plan" not in report
    assert all("capture_region" not in p for p in report["stable_poses"])
    assert "capture_margin" not in report["tolerances"]
    assert "capturing pivots" not in capsys.readouterr().out


def test_checker_catches_a_wrong_report(fake_planner, tmp_path, capsys):
    """The checks above can fail: a few wrong reports, each caught."""
    report, _ = run_plan(tmp_path, capsys, SAMPLE)
    vertices = np.asarray(trimesh.load(SAMPLE).vertices, float)

    def broken(edit):
        bad = json.loads(json.dumps(report))
        edit(bad)
        return bad

    def arc_off_circle(r):
        pose = next(p for p in r["stable_poses"] if p["capture_region"]["arcs"])
        arc = pose["capture_region"]["arcs"][0]
        q, v = np.array(arc["from"]), np.array(arc["vertex"]) - r["part"]["com"]
        toward = v - (v @ q) * q  # 1e-3 rad toward the vertex: off the circle
        q = q + 1e-3 * toward / np.linalg.norm(toward)
        arc["from"] = list(q / np.linalg.norm(q))

    def worse_than_exact(r):
        accessible = {(c["from"], c["to"]) for c in r["cells"] if c["accessible"]}
        c = next(c for c in r["capturing_cells"] if (c["from"], c["to"]) in accessible)
        c["min_mu"] += 0.01
        c["feasible"] = c["min_mu"] <= r["mu"]

    def missing_pair(r):
        r["capturing_cells"].pop()

    def not_summing(r):
        r["stable_poses"][0]["probability"] += 0.01

    for edit in (arc_off_circle, worse_than_exact, missing_pair, not_summing):
        with pytest.raises(AssertionError):
            check_capture_report(broken(edit), vertices)

    cells = check_capture_report(report, vertices)

    def wrong_target(r):
        plan = r["feeding_plan"]
        plan["target"] = next(p["id"] for p in r["stable_poses"] if p["id"] != plan["target"])

    def one_grasp_short(r):
        start = next(s for s in r["feeding_plan"]["starts"] if s["grasps"])
        start["steps"].pop()
        start["grasps"] -= 1

    for edit in (wrong_target, one_grasp_short):
        with pytest.raises(AssertionError):
            check_feeding_plan(broken(edit), cells)
