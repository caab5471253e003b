"""``pivotfeed feed``: the feeding plan on the terminal and as JSON.

Capturing cells come from :func:`tests.capture_fixtures.from_exact` standing in
for ``planner.capturing.capturing_cells`` (monkeypatched: the CLI runs in this
process), with the inversions faked feasible at ``FAKE_MU``.
"""
from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import planner
import planner.capturing
from app.cli import main as cli
from planner import GripperOptions, transition_matrix
from planner.feeding import feedability
from tests.capture_fixtures import from_exact

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "resources" / "parts" / "featuretype.STL"
COUNTER = ROOT / "tests" / "data" / "parts" / "counter.unitsmm.STL"
FAKE_MU = 0.2


def _fake(part, options=None, **_):
    matrix = transition_matrix(part, options or GripperOptions())
    return from_exact(matrix, lower={(s.id, f.id): FAKE_MU for s in matrix.poses
                                     for f in matrix.poses
                                     if np.dot(s.normal, f.normal) < -1 + 1e-6})


@pytest.fixture
def fake_planner(monkeypatch):
    monkeypatch.setattr(planner.capturing, "capturing_cells", _fake)


def _rows(printed):
    """``{pose: (probability %, grasps, plan text)}`` of the printed start table."""
    out = {}
    for line in printed.splitlines():
        m = re.match(r"^\s+(\d+)\s+([\d.]+) %\s+(\S+)\s+(.*)$", line)
        if m:
            out[int(m[1])] = (float(m[2]), m[3], m[4])
    return out


def test_feed_auto_prints_the_best_target_and_every_start(fake_planner, tmp_path, capsys):
    out = tmp_path / "feed.json"
    assert cli(["feed", str(SAMPLE), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    part = planner.load_part(SAMPLE)
    matrix = transition_matrix(part)
    expect = feedability(matrix, _fake(part), 0.5)
    best = expect[0]
    assert f"target    pose {best.target}" in printed and "the best of 6" in printed
    assert "exact and capturing" in printed
    assert f"{best.expected_grasps:.2f} grasps each on average" in printed
    rows = _rows(printed)
    assert sorted(rows) == [p.id for p in matrix.poses]
    for start in best.starts:
        prob, grasps, text = rows[start.pose.id]
        assert prob == pytest.approx(100 * start.probability, abs=0.051)
        assert grasps == str(start.grasps)
        for st in start.steps:
            assert f"{st.source} -> {st.target} {st.kind} μ {st.mu:.3f}" in text
    assert "runner-up targets:" in printed
    for other in expect[1:6]:
        assert f"pose {other.target} " in printed.split("runner-up targets:")[1]
    # The JSON: the plan's own dict, with the poses' ids and normals.
    report = json.loads(out.read_text())
    assert report["format"] == "pivotfeed.feed/1"
    assert report["target"] == best.target and report["capturing"] is True
    assert report["expected_grasps"] == pytest.approx(best.expected_grasps)
    for start, pose in zip(report["starts"], matrix.poses):
        assert start["pose"] == pose.id and start["normal"] == pose.normal.tolist()
    assert [r["target"] for r in report["runners_up"]] == [p.target for p in expect[1:]]


def test_feed_a_given_target_without_capturing(monkeypatch, tmp_path, capsys):
    def refuse(*a, **k):
        raise AssertionError("--no-capture planned capturing pivots")

    monkeypatch.setattr(planner.capturing, "capturing_cells", refuse)
    assert cli(["feed", str(SAMPLE), "--target", "2", "--no-capture", "--mu", "inf"]) == 0
    printed = capsys.readouterr().out
    assert "target    pose 2" in printed and "best of" not in printed
    assert "exact only" in printed and "capturing μ" not in printed
    assert "runner-up" not in printed
    matrix = transition_matrix(planner.load_part(SAMPLE))
    rows = _rows(printed)
    for s in matrix.poses:
        plan = matrix.plan(s.id, 2, None)
        assert rows[s.id][1] == str(len(plan.steps))


def test_capturing_inversion_shows_in_the_plan(fake_planner, capsys):
    """The sample's pose 6 reaches pose 5 (its opposite) in one capturing grasp at 0.2."""
    matrix = transition_matrix(planner.load_part(SAMPLE))
    a, b = next((s, f) for s in matrix.poses for f in matrix.poses
                if np.dot(s.normal, f.normal) < -1 + 1e-6)
    assert cli(["feed", str(SAMPLE), "--target", str(b.id)]) == 0
    rows = _rows(capsys.readouterr().out)
    assert rows[a.id][1:] == ("1", f"{a.id} -> {b.id} capturing μ {FAKE_MU:.3f}")
    assert cli(["feed", str(SAMPLE), "--target", str(b.id), "--mu", "0.1"]) == 0
    rows = _rows(capsys.readouterr().out)
    assert rows[a.id][1] == "2" and "capturing" not in rows[a.id][2]


def test_removed_poses_count_as_not_fed(fake_planner, capsys):
    assert cli(["feed", str(COUNTER), "--min-tip-angle", "2", "--target", "1"]) == 0
    printed = capsys.readouterr().out
    matrix = transition_matrix(planner.load_part(COUNTER), GripperOptions(min_tip_angle=2))
    removed = sum(p.probability for p in matrix.removed_poses)
    fed = sum(p.probability for p in matrix.poses)  # 2 -> 1 by a capturing inversion
    assert f"{100 * fed:.1f} % of dropped parts" in printed
    assert f"{100 * removed:.1f} % cannot be fed (with the poses --min-tip-angle removed)" \
        in printed


@pytest.mark.parametrize("args, message", [
    (["--target", "99"], "there is no planned pose 99"),
    (["--target", "x"], "expected a pose number or 'auto'"),
    (["--mu", "0"], "friction must be a positive number"),
    (["--mu", "-1"], "friction must be zero or positive"),
    (["--mu", "nan"], "friction must be zero or positive"),
])
def test_feed_errors_are_messages(fake_planner, capsys, args, message):
    try:
        code = cli(["feed", str(SAMPLE), "--no-capture", *args])
    except SystemExit as exit_:  # argparse
        code = exit_.code
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err


def test_feed_a_removed_target_says_why(fake_planner, capsys):
    assert cli(["feed", str(COUNTER), "--min-tip-angle", "2", "--target", "5"]) == 2
    err = capsys.readouterr().err
    assert "tip-angle filter" in err and "--min-tip-angle" in err


def test_feed_a_project_uses_its_numbers(fake_planner, tmp_path, capsys):
    from app.service.project import Project, save_project

    part = planner.load_part(SAMPLE)
    poses = planner.stable_poses(part)
    numbers = {10 * (k + 1): tuple(p.normal) for k, p in enumerate(reversed(poses))}
    path = tmp_path / "sample.pivotfeed"
    save_project(path, Project(base=part, pose_numbers=numbers))
    out = tmp_path / "feed.json"
    assert cli(["feed", str(path), "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert sorted(s["pose"] for s in report["starts"]) == sorted(numbers)
    for s in report["starts"]:
        np.testing.assert_allclose(s["normal"], numbers[s["pose"]], atol=1e-12)
        for st in s["steps"] or ():
            assert st["from"] in numbers and st["to"] in numbers
    # The same plan as the planner's, pose by pose through the normals.
    plain = feedability(transition_matrix(part), _fake(part), 0.5)[0]
    by_normal = {tuple(np.round(s["normal"], 9)): s for s in report["starts"]}
    for start in plain.starts:
        assert by_normal[tuple(np.round(start.pose.normal, 9))]["grasps"] == start.grasps
