"""Units and COG through projects, the JSON, the CLI table and the PDF."""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

from planner import GripperOptions, transition_matrix
from planner.report import format_table, plan_report

from app.editing import COM_OP, EditError, apply_edit, describe_edit, validate_edit
from app.service.project import Project, ProjectError, load_input, load_project, save_project

from .conftest import box_part

ROOT = Path(__file__).resolve().parents[2]
PARTS = ROOT / "tests" / "data" / "parts"
CUT = {"op": "difference", "tool": {"kind": "cylinder", "radius": 1, "height": 4,
                                    "center": [0, 0, 5]}}


def _pdf_text(path) -> str:
    if shutil.which("pdftotext"):
        return subprocess.run(["pdftotext", "-layout", str(path), "-"], capture_output=True,
                              text=True, check=True).stdout
    import pypdf  # the report tests' reader, where poppler is not installed
    return "\n".join(page.extract_text() for page in pypdf.PdfReader(str(path)).pages)


# --- COG entries of the history ----------------------------------------------------------

def test_com_entries_validate_apply_and_describe():
    box = box_part()
    edit = validate_edit({"op": COM_OP, "com": [1, 2, 3]})
    assert edit == {"op": COM_OP, "com": [1.0, 2.0, 3.0]}
    moved = apply_edit(box, edit)
    np.testing.assert_array_equal(moved.com, [1, 2, 3])
    assert moved.com_given and describe_edit(edit) == "Set COG (1, 2, 3)"
    back = apply_edit(moved, {"op": COM_OP, "com": None})
    assert not back.com_given and back.key == box.key
    for bad in ({"op": COM_OP, "com": [1, 2]}, {"op": COM_OP, "com": [1, 2, float("nan")]},
                {"op": COM_OP, "com": [1, 2, 3], "tool": {}}):
        with pytest.raises(EditError):
            validate_edit(bad)
    with pytest.raises(EditError) as err:
        apply_edit(box, {"op": COM_OP, "com": [6, 0, 0]})  # the cube is ±5
    assert "outside the part's convex hull" in err.value.message


def test_a_boolean_keeps_a_com_set_before_it():
    box = box_part()
    moved = apply_edit(box, {"op": COM_OP, "com": [1, 1, 1]})
    cut = apply_edit(moved, CUT)
    np.testing.assert_array_equal(cut.com, [1, 1, 1])
    assert cut.com_given


# --- projects remember units and COG -------------------------------------------------------

def test_project_round_trip_of_units_and_com_entries(tmp_path):
    box = box_part(source="bracket.stl").with_units("inch")
    edits = [CUT, {"op": COM_OP, "com": [0.5, -1.0, 1.5]}, {"op": COM_OP, "com": None}]
    project = Project(base=box, edits=edits, undo_index=2, units="inch",
                      options=GripperOptions(max_opening=3.0))
    path = tmp_path / "p.pivotfeed"
    save_project(path, project)
    doc = json.loads(zipfile.ZipFile(path).read("project.json"))
    assert doc["units"] == "inch" and doc["edits"][1] == {"op": COM_OP, "com": [0.5, -1.0, 1.5]}
    loaded = load_project(path)
    assert loaded.units == "inch" and loaded.base.units == "inch"
    assert loaded.edits == project.edits and loaded.undo_index == 2
    part = loaded.part()
    np.testing.assert_array_equal(part.com, [0.5, -1.0, 1.5])
    assert part.com_given and part.units == "inch"
    assert not loaded.part(3).com_given  # the last entry: back to uniform density
    cli_part, _ = load_input(path)
    assert cli_part.key == part.key and cli_part.units == "inch"
    relabelled, _ = load_input(path, units="mm")  # --units wins, and says nothing more
    assert relabelled.units == "mm" and relabelled.key == part.key


def test_older_projects_without_units_load(tmp_path):
    path = tmp_path / "old.pivotfeed"
    save_project(path, Project(base=box_part(source="housing.unitsinch.stl")))
    with zipfile.ZipFile(path) as zf:
        doc = json.loads(zf.read("project.json"))
        members = {n: zf.read(n) for n in zf.namelist()}
    del doc["units"]
    members["project.json"] = json.dumps(doc).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    loaded = load_project(path)
    assert loaded.units is None and loaded.base.units == "mm"
    part, _ = load_input(path)  # the recorded source name states inch
    assert part.units == "inch"


def test_a_project_with_unknown_units_is_refused(tmp_path):
    path = tmp_path / "p.pivotfeed"
    save_project(path, Project(base=box_part(), units="mm"))
    with zipfile.ZipFile(path) as zf:
        members = {n: zf.read(n) for n in zf.namelist()}
    doc = json.loads(members["project.json"])
    doc["units"] = "furlong"
    members["project.json"] = json.dumps(doc).encode()
    with zipfile.ZipFile(path, "w") as zf:
        for name, data in members.items():
            zf.writestr(name, data)
    with pytest.raises(ProjectError) as err:
        load_project(path)
    assert "units" in err.value.message


def test_a_project_whose_com_entry_left_the_hull_is_refused_with_a_message(tmp_path):
    path = tmp_path / "p.pivotfeed"
    save_project(path, Project(base=box_part(), edits=[{"op": COM_OP, "com": [50, 0, 0]}]))
    with pytest.raises(ProjectError) as err:
        load_input(path)
    assert "convex hull" in err.value.message


# --- the JSON, the table, the PDF ---------------------------------------------------------

@pytest.fixture(scope="module")
def inch_matrix():
    part = box_part((4.0, 2.0, 1.0), source="block.stl").with_units("inch")
    return transition_matrix(part, GripperOptions(max_opening=3.5))


def test_json_states_the_units(inch_matrix):
    report = plan_report(inch_matrix, None)
    assert report["units"] == "inch" and report["part"]["units"] == "inch"
    for key in ("format", "part", "mu", "stable_poses", "cells", "tolerances"):  # the contract
        assert key in report
    # The numbers are the file's: relabelling changes no number of the report.
    mm = plan_report(transition_matrix(inch_matrix.part.with_units("mm"), inch_matrix.options),
                     None)
    assert mm["units"] == "mm"
    assert json.dumps(mm["cells"]) == json.dumps(report["cells"])
    assert json.dumps(mm["stable_poses"]) == json.dumps(report["stable_poses"])


def test_cli_table_labels_lengths(inch_matrix):
    text = format_table(inch_matrix, None)
    assert "units     inch" in text
    assert "volume 8 inch³" in text
    assert "COG height in inch" in text
    assert ") inch" in text.splitlines()[2]  # the COG line


def test_cli_units_option_and_the_size_suggestion(tmp_path):
    run = lambda *a: subprocess.run([sys.executable, "-m", "app.cli", *map(str, a)],  # noqa: E731
                                    capture_output=True, text=True, cwd=ROOT)
    out = run("plan", PARTS / "octagonal_pocket.stl", "--json", tmp_path / "a.json")
    assert out.returncode == 0, out.stderr
    assert "looks like metres" in out.stdout and "--units m" in out.stdout
    assert json.loads((tmp_path / "a.json").read_text())["units"] == "mm"
    out = run("plan", PARTS / "octagonal_pocket.stl", "--units", "m", "--json", tmp_path / "b.json")
    assert out.returncode == 0 and "units     m " in out.stdout and "looks like" not in out.stdout
    a, b = (json.loads((tmp_path / n).read_text()) for n in ("a.json", "b.json"))
    assert b["units"] == "m" and b["part"]["units"] == "m"
    assert a["stable_poses"] == b["stable_poses"]  # a label: nothing rescaled
    bad = run("plan", PARTS / "octagonal_pocket.stl", "--units", "furlong")
    assert bad.returncode == 2 and "--units" in bad.stderr


def test_pdf_prints_units_on_lengths(inch_matrix, tmp_path):
    from app.render.report import build_report

    out = tmp_path / "r.pdf"
    build_report(inch_matrix, None, out, pictures=False)
    text = _pdf_text(out)
    assert "Units" in text and "inch: every length" in text
    assert "inch³" in text
    assert "max opening 3.5 inch" in text
    # Column headers carry the unit (on a second line where the column is narrow: the
    # grasp table's Height, lambda, lambda interval, Opening; the table frame's own).
    assert "Axis height (inch)" in text and "Opening (inch)" in text
    assert text.count("(inch)") >= 6
    assert "COG height" in text and " inch" in text.split("COG height", 1)[1][:30]
    assert "file units" not in text


@pytest.mark.parametrize("units", ["inch", "m", "mm"])
def test_3mf_export_states_the_part_units_and_reads_back(tmp_path, units):
    from planner.units import detect_units

    from app.service.project import export_mesh

    part = box_part((4.0, 2.0, 1.0)).with_units(units)
    path = tmp_path / "out.3mf"
    export_mesh(part, path)
    guess = detect_units(path)
    assert (guess.units, guess.source) == (units, "file")
    with zipfile.ZipFile(path) as zf:
        model = next(zf.read(n) for n in zf.namelist() if n.endswith(".model"))
    assert model.count(b"unit=") == 1
    try:
        import lxml  # noqa: F401  (trimesh's 3MF reader)
    except ImportError:
        return
    back, _ = load_input(path)
    assert back.units == units
    np.testing.assert_allclose(np.ptp(back.vertices, axis=0), [4.0, 2.0, 1.0])  # not rescaled
