"""The window's units bar, lengths with units, the COG field and the edit tool's frame."""
from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from planner.loading import PartError, with_com

from .conftest import open_and_wait

PARTS = Path(__file__).resolve().parents[1] / "data" / "parts"


def _pdf_text(path) -> str:
    if shutil.which("pdftotext"):
        return subprocess.run(["pdftotext", "-layout", str(path), "-"], capture_output=True,
                              text=True, check=True).stdout
    import pypdf
    return "\n".join(page.extract_text() for page in pypdf.PdfReader(str(path)).pages)


@pytest.fixture
def metres_window(qtbot, fake_window):
    """The fake window on octagonal_pocket.stl: a part in metres whose file says nothing."""
    return open_and_wait(qtbot, fake_window, PARTS / "octagonal_pocket.stl")


def test_a_file_without_units_asks_in_a_bar_and_relabels(qtbot, metres_window):
    w = metres_window
    panel = w.part_panel
    assert w.document.units == "mm" and not w.document.units_guess.stated
    assert "not stated" in panel.units_reason.text().lower()
    assert "looks like metres" in panel.units_reason.text()
    assert panel.units_suggest.isVisible() and panel.units_suggest.text() == "Use m"
    assert "#fff4d6" in panel.units_bar.styleSheet()  # the bar asks
    part, revision, jobs = w.document.part, w.document.revision, w.scheduler.jobs_started
    panel.units_suggest.click()
    # A label: the same part, no new revision, nothing replanned.
    assert w.document.units == "m" and w.document.units_guess.source == "chosen"
    assert w.document.part is part and w.document.revision == revision
    assert w.scheduler.jobs_started == jobs
    assert not panel.units_suggest.isVisible() and panel.units_bar.styleSheet() == ""
    assert panel.units_combo.currentData() == "m"
    assert all(s.suffix() == " m" for s in panel.spins.values())
    assert panel.info["volume"].text().endswith(" m³")
    assert panel.info["size"].text().endswith(" m") and panel.info["com"].text().count(") m")
    assert panel.com_units.text() == "m"
    # The edit panel: units on the vector rows' labels and the lengths' suffixes.
    edit = w.edit_panel
    centre = edit.fields["center"]
    assert edit.form.labelForField(centre).text().endswith("(m)")
    assert edit.fields["radius"].suffix() == " m"
    assert "file's coordinates (m)" in edit.frame_note.text()
    assert "not the table's" in edit.frame_note.text()
    # The combo too.
    panel.units_combo.setCurrentIndex(panel.units_combo.findData("inch"))
    panel.units_combo.activated.emit(panel.units_combo.currentIndex())
    assert w.document.units == "inch" and edit.fields["radius"].suffix() == " inch"


def test_the_grasp_panel_prints_units(qtbot, metres_window):
    w = metres_window
    m = w.model
    r, c = next((r, c) for r in range(m.rowCount()) for c in range(m.rowCount())
                if r != c and w.matrix.cell(m.pose_at(r).id, m.pose_at(c).id).grasp is not None)
    w.grid.select(r, c)
    qtbot.waitUntil(lambda: w.grasp_panel.copy_button.isEnabled(), timeout=5000)
    assert "jaw opening" in w.grasp_panel.text.text()
    assert " mm" in w.grasp_panel.text.text()
    w.document.set_units("m")
    text = w.grasp_panel.text.text()
    assert "mm" not in text and "height" in text and " m<br>" in text
    # Decimals follow the part's size (0.28 across: 1e-5 of it needs 5), not a fixed 4.
    import re
    assert re.search(r"axis at height -?\d+\.\d{5} m,", text), text
    assert w.grid.legend.units == "m"
    assert json.loads(w.grasp_panel.copy())["units"] == "m"
    from PySide6.QtCore import Qt
    tip = m.index(r, c).data(Qt.ToolTipRole)
    assert "jaw opening" in tip and tip.split("jaw opening", 1)[1].split("\n")[0].endswith(" m")
    assert m.headerData(0, Qt.Vertical, Qt.ToolTipRole).endswith(" m")
    assert w.poses.item(0).toolTip().splitlines()[0].endswith(" m")  # the COG height, in the units


def test_units_travel_to_the_json_the_pdf_and_the_project(qtbot, metres_window, tmp_path):
    w = metres_window
    w.document.set_units("m")
    assert w.export_data(tmp_path / "plan.json")
    report = json.loads((tmp_path / "plan.json").read_text())
    assert report["units"] == "m" and report["part"]["units"] == "m"
    with qtbot.waitSignal(w.files.report_finished, timeout=60000) as finished:
        assert w.export_report(tmp_path / "r.pdf")
    assert finished.args[1]
    text = _pdf_text(tmp_path / "r.pdf")
    assert "m: every length" in text and " m³" in text
    assert w.save_project(tmp_path / "p.pivotfeed")
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        assert w.open_part(PARTS / "counter.unitsmm.STL")
    assert w.document.units == "mm" and w.document.units_guess.source == "name"
    assert "file name" in w.part_panel.units_reason.text().lower()
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        assert w.open_project(tmp_path / "p.pivotfeed")
    assert w.document.units == "m" and w.document.units_guess.stated
    assert "remembered in the project" in w.part_panel.units_reason.text().lower()


def test_a_cog_outside_the_hull_is_refused_beside_the_field(qtbot, fake_window):
    w = fake_window
    part, count, revision = w.document.part, w.document.undo_stack.count(), w.document.revision
    hi = part.vertices.max(axis=0)
    far = hi + 0.5 * part.scale
    with pytest.raises(PartError) as planner_says:
        with_com(part, far)
    panel = w.part_panel
    panel.com_edit.setText(", ".join(f"{x:.6g}" for x in far))
    panel.com_set.click()
    assert not panel.com_error.isHidden()
    assert planner_says.value.message.split(" lies ")[1][:40] in panel.com_error.text()
    assert "convex hull" in panel.com_error.text()
    assert w.document.part is part and w.document.undo_stack.count() == count
    assert w.document.revision == revision
    w.document.set_units("inch")  # the refusal speaks the window's units
    panel.com_set.click()
    assert " inch:" in panel.com_error.text() and w.document.part is part
    panel.com_edit.setText("1, two, 3")
    panel.com_set.click()
    assert "three numbers" in panel.com_error.text()
    assert w.document.part is part
    panel.com_edit.textEdited.emit("1")  # typing again clears the message
    assert panel.com_error.isHidden()


def test_a_valid_cog_replans_and_undo_restores(qtbot, fake_window):
    w = fake_window
    before = w.document.part
    grid_before = w.model.min_mu_by_id().copy()
    # Off the centroid by a fifth of the way to the hull's lowest vertex: inside the hull.
    low = before.vertices[np.argmin(before.vertices[:, 2])]
    com = before.com + 0.2 * (low - before.com)
    panel = w.part_panel
    jobs_before = w.scheduler.jobs_started
    panel.com_edit.setText(", ".join(repr(float(x)) for x in com))
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        panel.com_edit.returnPressed.emit()
    qtbot.waitUntil(w.is_idle, timeout=15000)
    after = w.document.part
    np.testing.assert_array_equal(after.com, com)
    assert after.com_given and after is not before
    assert w.document.undo_stack.count() == 1
    assert w.document.undo_stack.text(0).startswith("Set COG")
    assert panel.com_error.isHidden() and "given" in panel.info["com"].text()
    assert w.matrix.part.key == after.key
    assert w.scheduler.jobs_started > jobs_before, "a new COG replans"
    # The project keeps it, as a history entry.
    edits = w.project().edits
    assert edits == [{"op": "set_com", "com": [float(x) for x in com]}]
    jobs = w.scheduler.jobs_started
    with qtbot.waitSignal(w.grid_completed, timeout=5000):
        w.undo_action.trigger()
    assert w.document.part is before and not w.document.part.com_given
    np.testing.assert_array_equal(w.model.min_mu_by_id(), grid_before)
    assert w.scheduler.jobs_started == jobs, "undo shows the cached grid"
    assert "uniform density" in panel.info["com"].text()
    # Back to uniform density from a given COG: an entry of its own.
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        w.redo_action.trigger()
    assert panel.com_uniform.isEnabled()
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        panel.com_uniform.click()
    assert not w.document.part.com_given
    assert w.document.part.key == before.key
    assert w.document.undo_stack.count() == 2
