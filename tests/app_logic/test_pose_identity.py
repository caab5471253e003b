"""One pose identity: the numbers the window shows are the numbers of every output.

The issue's reproduction (angle_block, a 45° box cut) numbered the poses 4, 5, 6
in the window and 6, 4, 5 in the report. Here the outputs are read back (the
JSON, the CSV, the terminal table, the PDF's text) and each number is checked
against the window's by the pose's normal, with an independent matching of
normals written in the test.
"""
from __future__ import annotations

import csv
import io
import json
import math
import zipfile

import numpy as np
import pytest

import planner
from app.cli import main as cli
from app.editing import apply_edit
from app.service import protocol
from app.service.project import Project, ProjectError, load_project, save_project
from planner.identity import PoseNumbering, relabel
from planner.report import format_table, matrix_csv, plan_report
from tests.conftest import sample_part_path

CUT = {"op": "difference", "tool": {"kind": "box", "size": [0.6, 0.6, 3],
                                    "center": [0.669, 1, -0.676], "rotation": [0, 0, 45]}}


def angle(a, b) -> float:
    return math.atan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b)))


def same_normal(a, b) -> bool:
    return angle(np.asarray(a, float), np.asarray(b, float)) < 1e-6


@pytest.fixture(scope="module")
def block():
    """The issue's part before and after the cut, numbered as the window numbers them."""
    base = planner.load_part(sample_part_path("angle_block.STL"))
    after = apply_edit(base, CUT)
    numbering = PoseNumbering()
    numbering.number(planner.stable_poses(base))  # the window shows the part as opened
    labels = dict(numbering.number(planner.stable_poses(after)))  # then the cut
    return base, after, numbering, labels, planner.transition_matrix(after)


def window_numbers(base, after):
    """The test's own numbering: a pose of the cut part keeps the number (the planner's id
    on the opened part) of the pose of the opened part with the same normal."""
    old = planner.stable_poses(base)
    out, next_free = {}, len(old) + 1
    for p in planner.stable_poses(after):
        match = [q.id for q in old if same_normal(q.normal, p.normal)]
        out[p.id] = match[0] if match else next_free
        next_free += not match
    return out


def test_the_issue_reproduces_without_relabel(block):
    """The cut renumbers the planner's poses: the window's 4, 5, 6 are its 6, 4, 5."""
    base, after, _, labels, _ = block
    assert labels == window_numbers(base, after)
    assert [labels[i] for i in (6, 4, 5)] == [4, 5, 6]


def test_json_csv_and_table_use_the_window_numbers(block):
    _, _, _, labels, matrix = block
    by_number = {labels[p.id]: p for p in matrix.poses}  # the planner's pose of each number
    out = relabel(matrix, labels)
    report = json.loads(json.dumps(plan_report(out, None)))
    assert [p["id"] for p in report["stable_poses"]] == sorted(by_number)
    for p in report["stable_poses"]:
        assert same_normal(p["normal"], by_number[p["id"]].normal)
        assert p["name"] == by_number[p["id"]].name
    for cell in report["cells"]:
        planned = matrix.cell(by_number[cell["from"]].id, by_number[cell["to"]].id)
        assert cell["min_mu"] == planned.min_mu
        if cell["grasp"] is not None:
            assert cell["grasp"]["p1"] == planned.grasp.p1.tolist()
            lands = cell["grasp"]["table"]["lands_on"]
            assert lands == cell["to"]
    assert len(report["cells"]) == 30
    for plan in report["plans"]:
        original = matrix.plan(by_number[plan["from"]].id, by_number[plan["to"]].id, None)
        assert [labels[i] for i in original.poses] == plan["poses"]

    rows = list(csv.reader(io.StringIO(matrix_csv(out))))
    assert rows[0] == ["from\\to"] + [str(n) for n in sorted(by_number)]
    for row in rows[1:]:
        src = by_number[int(row[0])]
        for number, text in zip(sorted(by_number), row[1:]):
            if number == int(row[0]):
                assert text == ""
                continue
            mu = matrix.cell(src.id, by_number[number].id).min_mu
            assert text == ("-" if mu is None else f"{mu:.6g}")

    table = format_table(out, None)
    for number, pose in by_number.items():
        line = next(line for line in table.splitlines()
                    if line.startswith(f"  {number:4d}  ") and "deg" in line)
        normal = [float(x) for x in line.split()[1:4]]
        assert same_normal(normal, pose.normal) or angle(normal, pose.normal) < 1e-4
        assert line.endswith(pose.name)


def test_the_pdf_uses_the_window_numbers(block, tmp_path):
    import re

    pypdf = pytest.importorskip("pypdf")
    from app.render.report import build_report

    _, _, _, labels, matrix = block
    by_number = {labels[p.id]: p for p in matrix.poses}
    pdf = tmp_path / "report.pdf"
    build_report(relabel(matrix, labels), None, pdf, pictures=False)
    text = "\n".join(page.extract_text() for page in pypdf.PdfReader(str(pdf)).pages)
    captions = re.findall(r"Pose (\d+) – tip angle [\d.]+°.*\n(.+)\n.*\nnormal \(([^)]*)\)", text)
    assert sorted(int(n) for n, _, _ in captions) == sorted(by_number)
    for number, name, normal in captions:
        pose = by_number[int(number)]
        assert name == pose.name
        written = [float(x) for x in normal.split(",")]
        assert angle(written, pose.normal) < 1e-4  # four decimals
    flat = " ".join(text.split())
    for number, pose in by_number.items():
        assert f"From pose {number} – {pose.name}" in flat, number
        assert f"In the table frame of pose {number} " in flat
    assert by_number[4].name == "on the +X side"  # the window's pose 4


def test_numbers_with_gaps_survive_every_writer_and_the_render_lane(block):
    _, after, _, _, matrix = block
    # A vanished pose's number is never reused: numbers can have gaps.
    labels = {1: 9, 2: 2, 3: 4, 4: 11, 5: 1, 6: 7}
    out = relabel(matrix, labels)
    assert [p.id for p in out.poses] == [1, 2, 4, 7, 9, 11]
    back = {v: k for k, v in labels.items()}
    for (s, t), cell in out.cells.items():
        assert (cell.source, cell.target) == (s, t)
        i, j = [p.id for p in out.poses].index(s), [p.id for p in out.poses].index(t)
        mu = matrix.cell(back[s], back[t]).min_mu
        assert out.min_mu[i, j] == (np.inf if mu is None else mu)
    # Plans, components and feeding are the same graph under the new names.
    for (s, t), plan in out.plans(0.3).items():
        assert [labels[i] for i in matrix.plan(back[s], back[t], 0.3).poses] == list(plan.poses)
    assert sorted(d["target"] for d in out.feeding(0.3)) == sorted(labels.values())
    # The report lane rebuilds the matrix from its cells: ids with gaps included.
    again = protocol.MatrixData.of(out).matrix(after)
    np.testing.assert_array_equal(again.min_mu, out.min_mu)
    assert [p.id for p in again.poses] == [p.id for p in out.poses]
    json.dumps(plan_report(again, 0.3))  # every writer works with the gaps
    matrix_csv(again)
    format_table(again, 0.3)


def test_project_keeps_the_window_numbers_and_the_cli_prints_them(block, tmp_path, capsys):
    base, after, numbering, labels, _ = block
    path = tmp_path / "cut.pivotfeed"
    save_project(path, Project(base=base, edits=[CUT], pose_numbers=numbering.numbers()))
    loaded = load_project(path)
    assert loaded.pose_numbers == numbering.numbers()  # every number given, exactly
    restored = loaded.numbering()
    assert restored.number(planner.stable_poses(loaded.part())) == labels

    out = tmp_path / "cut.json"
    table = tmp_path / "cut.csv"
    assert cli(["plan", str(path), "--json", str(out), "--csv", str(table)]) == 0
    printed = capsys.readouterr().out
    report = json.loads(out.read_text())
    by_number = {labels[p.id]: p for p in planner.stable_poses(after)}
    assert [p["id"] for p in report["stable_poses"]] == [1, 2, 3, 4, 5, 6]
    for p in report["stable_poses"]:
        assert same_normal(p["normal"], by_number[p["id"]].normal)
        line = next(line for line in printed.splitlines() if line.startswith(f"  {p['id']:4d}  "))
        assert line.endswith(p["name"])
    assert table.read_text().splitlines()[0] == "from\\to,1,2,3,4,5,6"


def test_old_projects_and_mesh_files_number_in_the_planners_order(block, tmp_path, capsys):
    """Without saved numbers (an older project, a mesh file) the numbers are the planner's:
    what the window shows when it opens the file afresh (it numbers the part it shows
    first, the project's last part, in the planner's order)."""
    base, after, _, _, _ = block
    path = tmp_path / "old.pivotfeed"
    save_project(path, Project(base=base, edits=[CUT]))
    with zipfile.ZipFile(path) as zf:  # as an older version wrote it
        doc = json.loads(zf.read("project.json"))
        members = {n: zf.read(n) for n in zf.namelist()}
    doc.pop("pose_numbers")
    members["project.json"] = json.dumps(doc).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    assert load_project(path).pose_numbers == {}
    out = tmp_path / "old.json"
    assert cli(["plan", str(path), "--json", str(out)]) == 0
    fresh = PoseNumbering().number(planner.stable_poses(after))
    assert fresh == {p.id: p.id for p in planner.stable_poses(after)}
    ids = {p["id"]: p["normal"] for p in json.loads(out.read_text())["stable_poses"]}
    for p in planner.stable_poses(after):
        assert same_normal(ids[p.id], p.normal)
    capsys.readouterr()


@pytest.mark.parametrize("bad", [
    "nope", [[1]], [[0, [0, 0, 1]]], [[1, [0, 0, 2]]], [[1, [0, 0, 1]], [1, [1, 0, 0]]],
    [[True, [0, 0, 1]]], [[1, [0, "0", 1]]],
])
def test_damaged_pose_numbers_are_refused(block, tmp_path, bad):
    base = block[0]
    path = tmp_path / "bad.pivotfeed"
    save_project(path, Project(base=base))
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    doc = json.loads(members["project.json"])
    doc["pose_numbers"] = bad
    members["project.json"] = json.dumps(doc).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    with pytest.raises(ProjectError, match="pose numbers"):
        load_project(path)


def test_a_vanished_number_is_not_reused_after_the_project_is_reopened(block, tmp_path):
    """The window numbered the opened part, then a cut that removes a face: the face's
    number is saved with the project, so a pose that is new after reopening gets a new
    number, and the face's number comes back with the face (an undo)."""
    base, _, _, _, _ = block
    slab = {"op": "difference", "tool": {"kind": "box", "size": [3, 1.2, 4],
                                         "center": [0, -0.45, -0.676], "rotation": [10, 0, 0]}}
    shaved = apply_edit(base, slab)  # the -Y side tilted by 10°: a new face, the old one gone
    numbering = PoseNumbering()
    first = numbering.number(planner.stable_poses(base))
    second = numbering.number(planner.stable_poses(shaved))
    gone = set(first.values()) - set(second.values())
    new = set(second.values()) - set(first.values())
    assert gone and new and min(new) > max(first.values())
    path = tmp_path / "shaved.pivotfeed"
    save_project(path, Project(base=base, edits=[slab], pose_numbers=numbering.numbers()))
    restored = load_project(path).numbering()
    assert restored.number(planner.stable_poses(shaved)) == second
    again = restored.number(planner.stable_poses(base))  # undo: the old face is back
    assert again == first
    report = plan_report(restored.relabel(planner.transition_matrix(shaved)), None)
    assert sorted(p["id"] for p in report["stable_poses"]) == sorted(second.values())
    assert not gone & {p["id"] for p in report["stable_poses"]}  # a gap where it was
