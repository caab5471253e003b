"""The issue's reproduction in the window: its pose numbers are those of its exports,
of its project file (reopened in a window and on the command line), and its
tooltips name the poses."""
from __future__ import annotations

import csv
import json
import math
import re

import numpy as np
import pytest
from PySide6.QtCore import Qt

import planner
from app.cli import main as cli
from tests.conftest import sample_part_path

from .conftest import open_and_wait
from .test_main_window import apply_and_wait

CUT = {"op": "difference", "tool": {"kind": "box", "size": [0.6, 0.6, 3],
                                    "center": [0.669, 1, -0.676], "rotation": [0, 0, 45]}}


def same_normal(a, b, tol=1e-6) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return math.atan2(np.linalg.norm(np.cross(a, b)), float(a @ b)) < tol


def shown(window) -> dict[int, np.ndarray]:
    """``{number in the grid's header: normal of that row's pose}``, as a user reads it."""
    model = window.model
    out = {}
    for row in range(model.rowCount()):
        number = int(model.headerData(row, Qt.Vertical, Qt.DisplayRole))
        out[number] = model.pose_at(row).normal.copy()
    return out


@pytest.fixture
def cut_window(qtbot, make_window, fake_client):
    window = make_window(client=fake_client, render_client=fake_client)
    open_and_wait(qtbot, window, sample_part_path("angle_block.STL"))
    opened = shown(window)
    # Opened afresh, the window shows the planner's numbers (what the CLI prints).
    for pose in planner.stable_poses(window.document.part):
        assert same_normal(opened[pose.id], pose.normal)
    apply_and_wait(qtbot, window, CUT)
    return window, opened


def test_exports_use_the_numbers_on_screen(qtbot, cut_window, tmp_path):
    pypdf = pytest.importorskip("pypdf")
    w, opened = cut_window
    numbers = shown(w)
    # The cut keeps every face: each number still means the face it meant.
    for n, normal in numbers.items():
        assert same_normal(opened[n], normal), n
    planned = {p.id: p for p in planner.stable_poses(w.document.part)}
    assert any(not same_normal(planned[n].normal, v) for n, v in numbers.items()), \
        "the planner's own order differs (else this test would prove nothing)"

    data = tmp_path / "cut.json"
    assert w.export_data(data)
    report = json.loads(data.read_text())
    assert sorted(p["id"] for p in report["stable_poses"]) == sorted(numbers)
    for p in report["stable_poses"]:
        assert same_normal(p["normal"], numbers[p["id"]])
    frictions = {(c["from"], c["to"]): c["min_mu"] for c in report["cells"]}
    by_number = {w.labels[p.id]: p for p in w.matrix.poses}
    for (a, b), mu in frictions.items():
        assert mu == w.matrix.cell(by_number[a].id, by_number[b].id).min_mu

    table = tmp_path / "cut.csv"
    assert w.export_data(table)
    header = next(csv.reader(table.open()))
    assert header == ["from\\to"] + [str(n) for n in sorted(numbers)]

    pdf = tmp_path / "cut.pdf"
    with qtbot.waitSignal(w.files.report_finished, timeout=60000) as finished:
        assert w.export_report(pdf)
    assert finished.args == [str(pdf), True]
    text = "\n".join(page.extract_text() for page in pypdf.PdfReader(str(pdf)).pages)
    captions = re.findall(r"Pose (\d+) – tip angle.*\n.*\n.*\nnormal \(([^)]*)\)", text)
    assert sorted(int(n) for n, _ in captions) == sorted(numbers)
    for n, normal in captions:
        assert same_normal([float(x) for x in normal.split(",")], numbers[int(n)], 1e-4)


def test_project_keeps_the_numbers_in_a_window_and_on_the_command_line(
        qtbot, cut_window, make_window, fake_client, tmp_path, capsys):
    w, _ = cut_window
    numbers = shown(w)
    path = tmp_path / "cut.pivotfeed"
    assert w.save_project(path)

    other = make_window(client=fake_client, render_client=fake_client)
    with qtbot.waitSignal(other.grid_completed, timeout=15000):
        assert other.open_project(path)
    qtbot.waitUntil(other.is_idle, timeout=15000)
    again = shown(other)
    assert sorted(again) == sorted(numbers)
    for n in numbers:
        assert same_normal(again[n], numbers[n])

    out = tmp_path / "cli.json"
    assert cli(["plan", str(path), "--json", str(out)]) == 0
    printed = capsys.readouterr().out
    for p in json.loads(out.read_text())["stable_poses"]:
        assert same_normal(p["normal"], numbers[p["id"]])
        line = next(line for line in printed.splitlines()
                    if line.startswith(f"  {p['id']:4d}  "))
        assert line.endswith(p["name"])


def test_tooltips_and_plan_panel_name_the_poses(qtbot, cut_window):
    w, _ = cut_window
    model = w.model
    for row in range(model.rowCount()):
        pose = model.pose_at(row)
        assert pose.name
        tip = model.headerData(row, Qt.Horizontal, Qt.ToolTipRole)
        assert f"pose {model.headerData(row, Qt.Horizontal, Qt.DisplayRole)} {pose.name}:" in tip
    strip = w.poses
    for k in range(strip.count()):
        item = strip.item(k)
        pose = next(p for p in model.poses if p.id == item.data(Qt.UserRole))
        assert f" {pose.name}:" in item.toolTip()
    qtbot.waitUntil(lambda: w.plan_panel.start.count() == model.rowCount(), timeout=5000)
    combo = w.plan_panel.start
    names = {p.id: p.name for p in model.poses}
    for k in range(combo.count()):
        assert combo.itemData(k, Qt.ToolTipRole) == names[combo.itemData(k)]


def test_an_older_project_opens_with_the_planners_numbers_as_the_cli_prints(
        qtbot, cut_window, make_window, fake_client, tmp_path):
    """A project saved without pose numbers: the window numbers the part it shows (the
    project's last) in the planner's order, which is what the CLI prints for it."""
    import zipfile

    w, _ = cut_window
    path = tmp_path / "old.pivotfeed"
    assert w.save_project(path)
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    doc = json.loads(members["project.json"])
    del doc["pose_numbers"]
    members["project.json"] = json.dumps(doc).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    other = make_window(client=fake_client, render_client=fake_client)
    with qtbot.waitSignal(other.grid_completed, timeout=15000):
        assert other.open_project(path)
    qtbot.waitUntil(other.is_idle, timeout=15000)
    numbers = shown(other)
    out = tmp_path / "old.json"
    assert cli(["plan", str(path), "--json", str(out)]) == 0
    poses = json.loads(out.read_text())["stable_poses"]
    assert sorted(p["id"] for p in poses) == sorted(numbers)
    for p in poses:
        assert same_normal(p["normal"], numbers[p["id"]])
