"""The command line and the JSON/CSV reports (plan-report contract)."""
from __future__ import annotations

import csv
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

ROOT = Path(__file__).resolve().parents[2]
SAMPLE = ROOT / "resources" / "parts" / "featuretype.STL"


def _run(*args):
    return subprocess.run([sys.executable, "-m", "app.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


@pytest.fixture(scope="module")
def wedge_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("parts") / "wedge.stl"
    mesh = trimesh.creation.extrude_triangulation(
        np.array([[0, 0], [2, 0], [0, 1]], float), np.array([[0, 1, 2]]), height=1.0)
    mesh.apply_translation((10.0, 20.0, 30.0))  # file frame far from the COG
    mesh.export(path)
    return path, mesh


def test_plan_prints_poses_and_matrix_of_the_sample():
    proc = _run("plan", SAMPLE)
    assert proc.returncode == 0, proc.stderr
    assert "featuretype.STL" in proc.stdout
    assert "6 stable poses" in proc.stdout
    assert "from\\to" in proc.stdout


def test_json_report_follows_the_contract(wedge_file, tmp_path):
    path, mesh = wedge_file
    out, table = tmp_path / "r.json", tmp_path / "m.csv"
    proc = _run("plan", path, "--mu", "0.3", "--json", out, "--csv", table)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert report["format"] == "pivotfeed.plan/1"
    assert report["mu"] == 0.3
    part = report["part"]
    assert part["source"] == "wedge.stl" and part["triangles"] == len(mesh.faces)
    assert part["volume"] == pytest.approx(mesh.volume)
    np.testing.assert_allclose(part["com"], mesh.center_mass, atol=1e-9)
    m = len(report["stable_poses"])
    assert [p["id"] for p in report["stable_poses"]] == list(range(1, m + 1))
    assert len(report["cells"]) == m * (m - 1)
    poses = {p["id"]: np.array(p["normal"]) for p in report["stable_poses"]}
    for p in report["stable_poses"]:
        assert np.linalg.norm(p["normal"]) == pytest.approx(1.0)
        assert "probability" in p and p["distance"] > 0
    com = np.array(part["com"])
    for cell in report["cells"]:
        s, f = poses[cell["from"]], poses[cell["to"]]
        if np.linalg.norm(np.cross(s, f)) < 1e-9:
            assert not cell["accessible"] and cell["min_mu"] is None
            assert cell["grasp"] is None and cell["intervals"] == []
            continue
        assert cell["accessible"] == bool(cell["intervals"])
        if not cell["accessible"]:
            assert cell["min_mu"] is None and cell["grasp"] is None
            continue
        assert cell["min_mu"] == min(iv["mu_required"] for iv in cell["intervals"])
        assert cell["feasible"] == (cell["min_mu"] <= 0.3)
        g = cell["grasp"]
        a = np.cross(s, f) / np.linalg.norm(np.cross(s, f))
        np.testing.assert_allclose(g["axis"], a, atol=1e-12)
        assert g["mu_required"] == cell["min_mu"]
        # Contacts lie on the axis line com - lambda f + t a, in the file's frame,
        # p1 on the +a side.
        for p in (g["p1"], g["p2"]):
            r = np.array(p) - com + g["lambda"] * f
            np.testing.assert_allclose(r - (r @ a) * a, 0.0, atol=1e-9)
        assert (np.array(g["p1"]) - np.array(g["p2"])) @ a > 0
        assert mesh.nearest.signed_distance([g["p1"], g["p2"]]) == pytest.approx([0, 0], abs=1e-9)
        best = [iv for iv in cell["intervals"] if iv["mu_required"] == cell["min_mu"]]
        assert any(iv["lambda"][0] <= g["lambda"] <= iv["lambda"][1] for iv in best)
    rows = list(csv.reader(table.open()))
    assert rows[0][1:] == [str(i) for i in range(1, m + 1)]
    for cell in report["cells"]:
        text = rows[cell["from"]][cell["to"]]
        assert (text == "-") == (cell["min_mu"] is None)  # '-': no grasp; '': the diagonal
        if text != "-":
            assert float(text) == pytest.approx(cell["min_mu"], rel=1e-6, abs=1e-12)
    assert all(rows[i][i] == "" for i in range(1, m + 1))


def test_user_com_outside_the_part(tmp_path):
    box = trimesh.creation.box((3.0, 1.0, 1.0)).difference(
        trimesh.creation.box((2.0, 1.2, 0.6)).apply_translation((0, 0, 0.3)), engine="manifold")
    path = tmp_path / "u.stl"
    box.export(path)
    out = tmp_path / "u.json"
    proc = _run("plan", path, "--com", "0,0,0.2", "--json", out)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert report["part"]["com"] == [0.0, 0.0, 0.2] and report["part"]["com_given"]
    assert report["stable_poses"]


@pytest.mark.parametrize("content,expect", [
    (b"solid nothing\nendsolid nothing\n", "empty"),
    (b"hello, this is not a mesh at all", "not an stl file"),
])
def test_bad_files_give_a_message_not_a_traceback(tmp_path, content, expect):
    path = tmp_path / "bad.stl"
    path.write_bytes(content)
    proc = _run("plan", path)
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and expect in proc.stderr.lower()
    assert proc.stderr.count("\n") >= 2  # the message, then what to do


def test_missing_file_and_bad_arguments(tmp_path):
    proc = _run("plan", tmp_path / "nope.stl")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    proc = _run("plan", SAMPLE, "--com", "1,2")
    assert proc.returncode == 2 and "--com" in proc.stderr and "Traceback" not in proc.stderr
    proc = _run("plan", SAMPLE, "--mu", "-1")
    assert proc.returncode == 2 and "Traceback" not in proc.stderr


def test_infinite_mu_is_null_in_json(tmp_path):
    out = tmp_path / "r.json"
    assert _run("plan", SAMPLE, "--mu", "inf", "--json", out).returncode == 0
    report = json.loads(out.read_text())
    assert report["mu"] is None
    assert all(c["feasible"] == c["accessible"] for c in report["cells"])


def test_default_friction_is_the_planner_s_and_said(tmp_path):
    from planner.types import DEFAULT_MU

    out = tmp_path / "r.json"
    proc = _run("plan", SAMPLE, "--json", out)
    assert proc.returncode == 0
    assert f"μ = {DEFAULT_MU:g} (default; --mu to change)" in proc.stdout
    report = json.loads(out.read_text())
    assert report["mu"] == DEFAULT_MU
    assert all(c["feasible"] == (c["min_mu"] is not None and c["min_mu"] <= DEFAULT_MU)
               for c in report["cells"])
    proc = _run("plan", SAMPLE, "--mu", str(DEFAULT_MU))
    assert "(default" not in proc.stdout  # asked for, not assumed


def test_plan_with_a_grasp_criterion(tmp_path):
    """--criterion picks the recommended grasps; the JSON says which, with the value per cell."""
    out = tmp_path / "plan.json"
    proc = _run("plan", SAMPLE, "--criterion", "widest-interval", "--mu", "0.3", "--json", out)
    assert proc.returncode == 0, proc.stderr
    report = json.loads(out.read_text())
    assert report["criterion"]["id"] == "widest-interval" and report["criterion"]["mu"] == 0.3
    for cell in report["cells"]:
        if cell["grasp"] is None:
            continue
        assert cell["grasp"]["mu_required"] <= 0.3
        widths = [iv["lambda"][1] - iv["lambda"][0] for iv in cell["intervals"]
                  if iv["mu_required"] <= 0.3]
        assert cell["value"] == pytest.approx(max(widths))  # the widest feasible interval


def test_unknown_criterion_is_refused_with_the_installed_ones():
    proc = _run("plan", SAMPLE, "--criterion", "sharpest")
    assert proc.returncode == 2
    assert "sharpest" in proc.stderr and "least-friction" in proc.stderr


def test_plan_needs_a_part():
    """A script that forgets the part gets an error, not the sample's answers."""
    proc = _run("plan")
    assert proc.returncode == 2 and "part" in proc.stderr


def test_version_and_every_subcommand_in_help():
    proc = _run("--version")
    assert proc.returncode == 0 and proc.stdout.startswith("pivotfeed ")
    proc = _run("--help")
    for command in ("gui", "plan", "report", "export", "bench"):
        assert command in proc.stdout


def test_write_error_names_the_users_path(tmp_path):
    out = tmp_path / "missing-folder" / "plan.json"
    proc = _run("plan", SAMPLE, "--json", out)
    assert proc.returncode == 2
    assert str(out) in proc.stderr and ".tmp" not in proc.stderr
    assert "folder exists" in proc.stderr


def test_gui_without_a_display_says_so(tmp_path):
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    proc = subprocess.run([sys.executable, "-m", "app.cli", "gui", SAMPLE], capture_output=True,
                          text=True, cwd=ROOT, env=env, timeout=60)
    assert proc.returncode == 2 and "no display" in proc.stderr


def test_wide_matrices_print_a_summary():
    """A disc with 64 poses prints, per pose, its ways out and in, and points to --csv."""
    counter = ROOT / "tests" / "data" / "parts" / "counter.unitsmm.STL"
    proc = _run("plan", counter, "--mu", "inf")
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    pose_rows = [line for line in lines if " deg " in line]
    # Every line fits a terminal; a pose's row ends with its name (up to ~35 characters).
    assert max(len(line) for line in lines if line not in pose_rows) <= 100
    assert max(len(line) for line in pose_rows) <= 120
    assert "--csv OUT writes the whole matrix" in proc.stdout
    assert len(lines) < 120  # not 6 blocks of 64 rows
    from planner import load_part, transition_matrix
    matrix = transition_matrix(load_part(counter))
    feasible = matrix.feasible(None)
    rows = {}
    for line in pose_rows:  # pose, normal, height, tip, deg, probability, %, out, in, name
        tokens = line.split()
        at = tokens.index("%")
        rows[int(tokens[0])] = tokens[at + 1:at + 3]
    assert len(rows) == matrix.n_poses
    for k, pose in enumerate(matrix.poses):
        assert rows[pose.id] == [str(feasible[k].sum()), str(feasible[:, k].sum())]


def test_a_closed_pipe_still_writes_the_files(tmp_path):
    """`pivotfeed plan PART --json out | head`: the reader leaves early, the JSON is written."""
    out = tmp_path / "plan.json"
    proc = subprocess.Popen([sys.executable, "-m", "app.cli", "plan", SAMPLE, "--json", out],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT)
    proc.stdout.close()  # the reader is gone before the first line
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 0, err
    assert "Traceback" not in err and "Broken pipe" not in err, err
    assert json.loads(out.read_text())["format"] == "pivotfeed.plan/1"
