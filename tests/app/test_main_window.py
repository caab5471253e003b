"""The real window, driven like a user would, checked against the planner."""
from __future__ import annotations

import json

import numpy as np
import pytest
from PySide6.QtCore import Qt
from PySide6.QtGui import QColor

import planner
from app.resources import sample_part

from app.editing import apply_edit
from app.gui.models.transition_model import InfeasibleRole, StateRole
from app.render.scene import NO_GRASP_COLOR
from app.gui.widgets.viewport import OVERLAY_NAMES

from .conftest import open_and_wait

# A through-hole across the sample block: changes poses and cells.
EDIT = {"op": "difference", "tool": {"kind": "cylinder", "radius": 0.12, "height": 3.0,
                                     "center": [0.0, 0.0, 0.55], "rotation": [90, 0, 0]}}


# Slopes the top face: a new stable pose whose cells need 0.21, 0.65 and 1.0.
SLOPE = {"op": "difference", "tool": {"kind": "box", "size": [8.0, 4.0, 2.0],
                                      "center": [0.0, 0.0, 2.1], "rotation": [0, 12, 0]}}


def planner_matrix(part, options=planner.GripperOptions()):
    return planner.transition_matrix(part, options)


def assert_grid_matches(window, part, options=planner.GripperOptions()):
    expected = planner_matrix(part, options).min_mu
    # The grid's cells come from the planner's own process; a cell computed in
    # another batch can differ in the last bit (2.2809614904042182e-33 against
    # ...219e-33 for a friction that is zero), never more.
    np.testing.assert_allclose(window.model.min_mu_by_id(), expected, rtol=1e-12, atol=1e-15)
    assert window.model.is_complete()


def apply_and_wait(qtbot, window, edit, timeout=15000):
    revision = window.document.revision
    window.edit_panel.set_edit(edit)
    with qtbot.waitSignal(window.grid_completed, timeout=timeout):
        qtbot.mouseClick(window.edit_panel.apply_button, Qt.LeftButton)
    qtbot.waitUntil(window.is_idle, timeout=timeout)
    assert window.document.revision > revision


def test_opens_sample_and_grid_matches_planner(sample_window):
    w = sample_window
    part = planner.load_part(sample_part())
    assert w.document.part.key == part.key
    assert_grid_matches(w, part)
    m = w.model
    # The numbers are printed, the diagonal is blank, "no grasp" is grey with a dash.
    states = {m.index(r, c).data(StateRole) for r in range(m.rowCount()) for c in range(m.rowCount())}
    assert "diagonal" in states and "none" in states
    assert m.index(0, 0).data(Qt.DisplayRole) == ""
    r, c = next((r, c) for r in range(m.rowCount()) for c in range(m.rowCount())
                if m.index(r, c).data(StateRole) == "none")
    assert m.index(r, c).data(Qt.DisplayRole) == "–"
    assert m.index(r, c).data(Qt.BackgroundRole).color() == QColor.fromRgbF(*NO_GRASP_COLOR)
    assert "planned in" in w.timing_label.text()
    assert w.viewport.actor_names >= {"part", "table", "cog", "edges"}


def test_friction_only_re_evaluates(qtbot, fake_window):
    w = fake_window
    jobs = w.scheduler.jobs_started
    w.grid.friction.infinite.setChecked(False)
    w.grid.friction.spin.setValue(0.0)
    m = w.model
    mu = w.matrix.min_mu
    for r in range(m.rowCount()):
        for c in range(m.rowCount()):
            i, j = m.pose_at(r).id - 1, m.pose_at(c).id - 1
            expected = bool(np.isfinite(mu[i, j]) and mu[i, j] > 0.0)
            assert m.index(r, c).data(InfeasibleRole) == expected
    w.grid.friction.infinite.setChecked(True)
    assert not any(m.index(r, c).data(InfeasibleRole) for r in range(m.rowCount())
                   for c in range(m.rowCount()))
    assert w.scheduler.jobs_started == jobs


def test_edit_replans_then_undo_restores_without_recompute(qtbot, sample_window):
    w = sample_window
    before = w.document.part
    before_grid = w.model.min_mu_by_id().copy()
    rows, done = [], []
    w.scheduler.row_ready.connect(lambda rev, i, cells: rows.append((len(done), i)))
    w.grid_completed.connect(lambda rev: done.append(rev))
    apply_and_wait(qtbot, w, EDIT)
    # The rows streamed in before the grid was complete.
    assert len(rows) >= w.model.rowCount() and all(n == 0 for n, _ in rows)
    edited = apply_edit(before, EDIT)
    assert w.document.part.key == edited.key
    assert_grid_matches(w, edited)
    assert w.document.undo_stack.count() == 1
    assert w.history.model().rowCount() == 2  # <opened part> + the edit
    jobs = w.scheduler.jobs_started
    with qtbot.waitSignal(w.grid_completed, timeout=2000):
        w.undo_action.trigger()
    assert w.document.part is before
    np.testing.assert_array_equal(w.model.min_mu_by_id(), before_grid)
    assert w.scheduler.jobs_started == jobs, "undo must not replan"
    assert "cache" in w.timing_label.text()
    with qtbot.waitSignal(w.grid_completed, timeout=2000):
        w.redo_action.trigger()
    assert w.document.part.key == edited.key
    assert w.scheduler.jobs_started == jobs


def test_pose_numbers_survive_edit(qtbot, fake_window):
    w = fake_window
    old = {n: w.model.pose_at(r).normal.copy() for r, n in enumerate(w.model.labels)}
    apply_and_wait(qtbot, w, EDIT)
    for r, n in enumerate(w.model.labels):
        if n in old:
            np.testing.assert_allclose(w.model.pose_at(r).normal, old[n], atol=1e-6)


def test_select_cell_shows_overlay(qtbot, sample_window):
    w = sample_window
    m = w.model
    r, c = next((r, c) for r in range(m.rowCount()) for c in range(m.rowCount())
                if m.index(r, c).data(StateRole) == "ok")
    rect = w.grid.view.visualRect(m.index(r, c))
    qtbot.mouseClick(w.grid.view.viewport(), Qt.LeftButton, pos=rect.center())
    names = w.viewport.actor_names
    assert set(OVERLAY_NAMES) | {"mu_text", "part", "table", "cog"} <= names
    assert w.viewport.play_button.isEnabled()
    # Selecting a pose drops the overlay and shows that pose.
    w.poses.setCurrentRow(1)
    assert not (set(OVERLAY_NAMES) & w.viewport.actor_names)
    # Play animates and ends.
    w.grid.select(r, c)
    assert "plane" in w.viewport.actor_names
    w.viewport.animation_frames = 6
    with qtbot.waitSignal(w.viewport.animation_finished, timeout=10000):
        w.viewport.play()
    # After Play the part rests in the target pose, and the caption and the strip say so.
    cell = w.model.index(r, c).data(Qt.UserRole + 1)
    source, target = w.labels[cell.source], w.labels[cell.target]
    assert w.selection.pose == target
    assert w.poses.currentItem().data(Qt.UserRole) == cell.target
    caption = w.viewport.plotter.actors["mu_text"].GetText(2)
    assert caption.startswith(f"pose {target}: set down after the pivot from pose {source}")


def test_bad_file_keeps_part_and_history(qtbot, sample_window, tmp_path):
    w = sample_window
    apply_and_wait(qtbot, w, EDIT)
    part, count, index = w.document.part, w.document.undo_stack.count(), w.document.undo_stack.index()
    bad = tmp_path / "notes.stl"
    bad.write_text("this is not a mesh\n")
    assert not w.open_part(bad)
    message, hint = w.last_error
    assert message and hint
    assert message in w.status_label.text()
    assert w.message_boxes and not w.message_boxes[-1].isModal()
    assert w.document.part is part
    assert (w.document.undo_stack.count(), w.document.undo_stack.index()) == (count, index)
    assert w.is_idle()


def test_failed_edit_changes_nothing(qtbot, fake_window):
    w = fake_window
    part = w.document.part
    far = {"op": "intersection", "tool": {"kind": "box", "size": [1, 1, 1],
                                          "center": [100, 100, 100]}}
    w.edit_panel.set_edit(far)
    with qtbot.waitSignal(w.error_shown, timeout=10000):
        w.edit_panel.apply_button.click()
    assert w.document.part is part
    assert w.document.undo_stack.count() == 0
    assert w.last_error[0]


def test_options_replan(qtbot, sample_window):
    w = sample_window
    panel = w.part_panel
    panel.spins["min_height"].setValue(0.3)
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        panel.checks["min_height"].setChecked(True)
    qtbot.waitUntil(w.is_idle)
    assert w.document.options.min_height == pytest.approx(0.3)
    assert_grid_matches(w, w.document.part, w.document.options)


def test_plan_panel(qtbot, fake_window):
    w = fake_window
    w.grid.friction.infinite.setChecked(True)
    plans = w.matrix.plans(None)
    pp = w.plan_panel
    for gi in range(pp.goal.count()):
        pp.goal.setCurrentIndex(gi)
        a, b = pp.start.currentData(), pp.goal.currentData()
        if a != b and (a, b) in plans:
            assert pp.steps.count() == len(plans[(a, b)].steps)
            pp.steps.setCurrentRow(0)
            step = plans[(a, b)].steps[0]
            assert w.grid.current_cell() is w.matrix.cell(step.source, step.target)
            assert "plane" in w.viewport.actor_names
            return
    pytest.fail("the sample has no plan")


def test_project_save_and_reopen(qtbot, make_window, tmp_path):
    w = open_and_wait(qtbot, make_window())
    apply_and_wait(qtbot, w, EDIT)
    w.grid.friction.infinite.setChecked(False)
    w.grid.friction.spin.setValue(0.3)
    path = tmp_path / "bracket.pivotfeed"
    assert w.save_project(path)
    assert path.is_file()
    key = w.document.part.key
    grid = w.model.min_mu_by_id().copy()
    other = make_window()
    with qtbot.waitSignal(other.grid_completed, timeout=15000):
        assert other.open_project(path)
    qtbot.waitUntil(other.is_idle, timeout=15000)
    assert other.document.part.key == key
    assert other.document.undo_stack.count() == 1
    assert other.mu == pytest.approx(0.3)
    np.testing.assert_array_equal(other.model.min_mu_by_id(), grid)
    # Undo in the reopened project goes back to the base part.
    with qtbot.waitSignal(other.grid_completed, timeout=15000):
        other.undo_action.trigger()
    assert other.document.part.key == planner.load_part(sample_part()).key
    assert str(path.resolve()) in [str(p) for p in other.settings.recent_files]


def test_autosave_written_after_edit(qtbot, sample_window):
    w = sample_window
    apply_and_wait(qtbot, w, EDIT)
    w.pool.waitForDone(5000)
    assert w.autosaver.path.is_file()
    from app.service.project import load_project
    assert len(load_project(w.autosaver.path).edits) == 1


def test_recovery_offered_after_crash(qtbot, make_window, tmp_path, monkeypatch):
    from PySide6.QtWidgets import QMessageBox

    crashed = make_window(autosave_dir=tmp_path / "crash")
    open_and_wait(qtbot, crashed)
    apply_and_wait(qtbot, crashed, EDIT)
    key = crashed.document.part.key
    crashed.pool.waitForDone(5000)
    # Simulate a crash: the slot is released but its autosave stays.
    crashed.autosaver.close()
    crashed.autosaver = None
    asked = []
    monkeypatch.setattr(QMessageBox, "question",
                        staticmethod(lambda *a, **k: asked.append(a) or QMessageBox.Yes))
    w = make_window(autosave_dir=tmp_path / "crash")
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        assert w.offer_recovery()
    assert asked
    assert w.document.part.key == key
    assert w.document.undo_stack.count() == 1
    assert w.autosaver.pending() is None


def test_export_report_and_mesh(qtbot, sample_window, tmp_path):
    w = sample_window
    pdf = tmp_path / "report.pdf"
    # Written by the render lane, from the cells on screen; the window stays live.
    with qtbot.waitSignal(w.files.report_finished, timeout=120000) as finished:
        assert w.export_report(pdf)
        assert not w.export_report(tmp_path / "second.pdf"), "one report at a time"
    assert finished.args == [str(pdf), True]
    assert pdf.read_bytes()[:4] == b"%PDF"
    apply_and_wait(qtbot, w, EDIT)
    stl = tmp_path / "edited.stl"
    assert w.export_mesh(stl)
    assert planner.load_part(stl).n_triangles == w.document.part.n_triangles
    assert not w.export_mesh(tmp_path / "edited.xyz")
    assert "xyz" in w.last_error[0]
    qtbot.waitUntil(lambda: w.is_idle() and w.matrix is not None, timeout=20000)
    data = tmp_path / "edited.json"
    assert w.export_data(data)
    report = json.loads(data.read_text())
    assert report["format"] == "pivotfeed.plan/1"
    assert report["part"]["triangles"] == w.document.part.n_triangles
    assert w.export_data(tmp_path / "edited.csv")
    rows = (tmp_path / "edited.csv").read_text().splitlines()
    assert len(rows) == w.matrix.n_poses + 1


def test_undo_redo_shortcuts(main_window):
    from PySide6.QtGui import QKeySequence
    assert main_window.undo_action.shortcut() == QKeySequence(QKeySequence.Undo)
    assert main_window.redo_action.shortcut() == QKeySequence(QKeySequence.Redo)


def test_newer_edit_cancels_older_and_changes_are_highlighted(qtbot, make_window):
    from app.gui.models.transition_model import ChangedRole
    w = open_and_wait(qtbot, make_window(debounce_ms=100))
    first = w.document.part
    other = {"op": "difference", "tool": {"kind": "box", "size": [0.4, 3.0, 0.4],
                                          "center": [0.3, 0.0, 0.9]}}
    # Two changes in a burst: the second arrives while the first is pending.
    w.document.set_part(apply_edit(first, EDIT))
    w.document.set_part(apply_edit(first, other))
    with qtbot.waitSignal(w.grid_completed, timeout=15000) as blocker:
        pass
    assert blocker.args == [w.document.revision]
    qtbot.waitUntil(w.is_idle)
    assert_grid_matches(w, apply_edit(first, other))
    # An edit through the undo stack outlines the cells it changed.
    apply_and_wait(qtbot, w, SLOPE)
    m = w.model
    marked = {(r, c) for r in range(m.rowCount()) for c in range(m.rowCount())
              if m.index(r, c).data(ChangedRole)}
    assert marked, "the edit changed cells, they must be outlined"


def test_tool_preview_and_handle(qtbot, sample_window):
    w = sample_window
    w.edit_panel.set_edit(EDIT)
    assert "tool" in w.viewport.actor_names
    handle = w.viewport._handle
    assert handle is not None and handle.GetEnabled()
    # Dragging the handle (its callback) moves the tool centre in the part frame.
    T = w.viewport._transform
    target = (T @ np.array([0.5, 0.1, 0.6, 1.0]))[:3]
    w.viewport._on_handle_moved(target)
    np.testing.assert_allclose(w.edit_panel.edit()["tool"]["center"], [0.5, 0.1, 0.6], atol=1e-3)
    w.edit_panel.preview.setChecked(False)
    assert "tool" not in w.viewport.actor_names


def test_mesh_file_tool_and_project(qtbot, make_window, tmp_path):
    import trimesh
    w = open_and_wait(qtbot, make_window())
    tool = tmp_path / "peg.stl"
    trimesh.creation.box(extents=(0.3, 0.3, 3.0)).export(tool)
    w.edit_panel.set_mesh_file(tool)
    w.edit_panel.fields["place"].setChecked(True)
    w.edit_panel.fields["center"].set_value([1.0, 0.0, 0.6])
    edit = w.edit_panel.edit()
    assert edit["tool"]["kind"] == "mesh" and "tool" in w.viewport.actor_names
    before = w.document.part
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        w.edit_panel.apply_button.click()
    qtbot.waitUntil(w.is_idle)
    expected = apply_edit(before, edit, {edit["tool"]["sha256"]: tool.read_bytes()})
    assert w.document.part.key == expected.key
    path = tmp_path / "with-mesh.pivotfeed"
    assert w.save_project(path)
    other = make_window()
    with qtbot.waitSignal(other.grid_completed, timeout=15000):
        assert other.open_project(path)
    assert other.document.part.key == expected.key


def test_layout_is_remembered(qtbot, make_window, settings):
    w = make_window()
    w.restore_layout()
    w.docks["plan"].hide()
    w.close()
    again = make_window()
    again.restore_layout()
    assert not again.docks["plan"].isVisible()
    assert again.docks["grid"].isVisible()


def test_planner_process_dying_loses_nothing(qtbot, sample_window):
    w = sample_window
    before, count = w.document.part, w.document.undo_stack.count()
    with qtbot.waitSignal(w.error_shown, timeout=15000) as shown:
        w.apply_edit(EDIT)
        w.planner._proc.kill()
    assert "planner process stopped" in shown.args[0]
    assert w.document.part is before and w.document.undo_stack.count() == count
    # The next edit starts a new process and lands.
    apply_and_wait(qtbot, w, EDIT)
    assert w.document.part.key == apply_edit(before, EDIT).key
    assert_grid_matches(w, w.document.part)


def test_cancelling_the_report_writes_nothing(qtbot, sample_window, tmp_path):
    w = sample_window
    pdf = tmp_path / "cancelled.pdf"
    with qtbot.waitSignal(w.files.report_finished, timeout=120000) as finished:
        assert w.export_report(pdf)
        w.files._dialog.canceled.emit()  # as the Cancel button does
    assert finished.args == [str(pdf), False]
    assert not pdf.exists()
    assert "nothing was written" in w.status_label.text()


def test_windows_share_no_state(qtbot, make_window, fake_client):
    first = open_and_wait(qtbot, make_window(client=fake_client, render_client=fake_client))
    # Cells held while a frame is underway go to the window that holds them.
    first.pacer._frame_underway = True
    first.pacer.add_cells(first.document.revision, list(first.matrix.cells.values())[:2])
    second = make_window(client=fake_client, render_client=fake_client)
    assert second.pacer._held_cells == []
    assert second.labels == {} and second.numbering is not first.numbering
    assert second.pictures is not first.pictures and second.files.meshes == {}
    first.pacer._release_held_cells()


def test_a_failing_autosave_is_reported_once(qtbot, fake_window, monkeypatch):
    from app.service.project import ProjectError
    w = fake_window

    def refuse(project):
        raise ProjectError("The disk is full.", "Free some space.")

    monkeypatch.setattr(w.autosaver, "save", refuse)
    failures, shown = [], []
    w.autosaving.failed.connect(failures.append)
    # Connected after the window's slot: sees the status bar as the window left it.
    w.autosaving.failed.connect(lambda _m: shown.append(w.status_label.text()))
    for edit in (EDIT, SLOPE):
        apply_and_wait(qtbot, w, edit)
        w.autosaving.save_if_due()
        w.pool.waitForDone(5000)
        qtbot.wait(20)
    assert failures == ["The disk is full."], "once, not at every edit"
    assert "Autosave failed" in shown[0] and "disk is full" in shown[0]


def test_the_fake_client_drives_pictures_and_the_report(qtbot, make_window, fake_client,
                                                        tmp_path):
    w = open_and_wait(qtbot, make_window(client=fake_client, render_client=fake_client,
                                         thumbnails=True))
    qtbot.waitUntil(lambda: not w.thumbnails_pending())
    assert len(w.pictures.pose_icons(w.document.part.key)) == w.model.rowCount()
    w.grid.pictures.setChecked(True)
    qtbot.waitUntil(lambda: not w.thumbnails_pending())
    cells = [r for r in fake_client.requests if type(r).__name__ == "CellPicturesRequest"]
    assert len(cells) == 1 and cells[0].matrix.cells == dict(w.matrix.cells)
    assert not [r for r in fake_client.requests if type(r).__name__ == "PlanRequest"][1:], \
        "pictures never plan again"
    with qtbot.waitSignal(w.files.report_finished, timeout=20000) as finished:
        assert w.export_report(tmp_path / "fake.pdf")
    assert finished.args[1] and (tmp_path / "fake.pdf").read_bytes()[:4] == b"%PDF"


ANGLE_CUT = {"op": "difference", "tool": {"kind": "box", "size": [0.6, 0.6, 3.0],
                                          "center": [0.669, 1.0, -0.676],
                                          "rotation": [0, 0, 45]}}


def test_change_outlines_ignore_rounding_noise_and_say_undone(qtbot, fake_window):
    """Outlines mark what a user can see change, say before -> after, last until the next change."""
    from tests.conftest import sample_part_path
    from app.gui.models.transition_model import ChangedRole, MuRole

    w = fake_window
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        assert w.open_part(sample_part_path("angle_block.STL"))
    qtbot.waitUntil(w.is_idle, timeout=15000)
    before = {(w.labels[s], w.labels[t]): c.min_mu for (s, t), c in w.matrix.cells.items()}
    apply_and_wait(qtbot, w, ANGLE_CUT)
    m = w.model
    after = {(w.labels[s], w.labels[t]): c.min_mu for (s, t), c in w.matrix.cells.items()}
    outlined = 0
    for r in range(m.rowCount()):
        for c in range(m.columnCount()):
            index = m.index(r, c)
            key = (int(m.headerData(r, Qt.Vertical)), int(m.headerData(c, Qt.Horizontal)))
            if r == c:
                continue
            a, b = before.get(key, "new"), after[key]
            visible = a == "new" or (a is None) != (b is None) or (
                a is not None and b is not None and abs(a - b) > 5e-4)
            assert bool(index.data(ChangedRole)) == visible, (key, a, b)
            if visible:
                outlined += 1
                assert "→" in index.data(Qt.ToolTipRole) or "new" in index.data(Qt.ToolTipRole)
    qtbot.wait(3000)  # outlines stay (they used to fade after 2.5 s)
    assert sum(bool(m.index(r, c).data(ChangedRole)) for r in range(m.rowCount())
               for c in range(m.columnCount())) == outlined
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        w.undo_action.trigger()
    qtbot.waitUntil(w.is_idle, timeout=15000)
    assert w.status_label.text().startswith("Undone")


def test_grasp_panel_shows_and_copies_the_selected_grasp(qtbot, fake_window):
    """The selected cell's grasp in numbers, both frames, and on the clipboard as JSON."""
    import json

    from PySide6.QtGui import QGuiApplication

    from planner.frames import grasp_in_table

    w = fake_window
    m = w.model
    r, c = next((r, c) for r in range(m.rowCount()) for c in range(m.rowCount())
                if r != c and m.index(r, c).data(Qt.UserRole + 1) is not None
                and m.index(r, c).data(Qt.UserRole + 1).grasp is not None)
    w.grid.select(r, c)
    cell = m.index(r, c).data(Qt.UserRole + 1)
    panel = w.grasp_panel
    assert panel.copy_button.isEnabled()
    poses = {p.id: p for p in w.matrix.poses}
    want = grasp_in_table(w.document.part, poses[cell.source], poses[cell.target], cell.grasp)
    text = panel.text.text()
    assert f"swing {want['swing_deg']:+.1f}°" in text and "Part file frame" in text
    data = json.loads(panel.copy())
    assert json.loads(QGuiApplication.clipboard().text()) == data
    assert data["table"]["p1"] == pytest.approx(want["p1"])
    assert data["p1"] == pytest.approx(list(cell.grasp.p1))
    assert data["from"] == w.labels[cell.source] and data["table"]["lands_on"] == data["to"]
    other = next(k for k in range(w.poses.count()) if k != w.poses.currentRow())
    w.poses.setCurrentRow(other)  # a pose, no cell: the panel empties
    assert not panel.copy_button.isEnabled()


def test_grey_cell_says_which_gripper_limit_excludes_it(qtbot, fake_window):
    """'no grasp' apart from 'excluded by the max jaw opening', in the cell's tooltip."""
    from planner import GripperOptions

    w = fake_window
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        w.document.set_options(GripperOptions(max_opening=1e-3 * w.document.part.scale))
    qtbot.waitUntil(w.is_idle, timeout=15000)
    m = w.model
    tips = [m.index(r, c).data(Qt.ToolTipRole) for r in range(m.rowCount())
            for c in range(m.columnCount()) if r != c]
    excluded = [t for t in tips if "excluded by the max jaw opening" in t]
    assert excluded, tips[:3]
    assert all("gripper limits" in t for t in excluded)
