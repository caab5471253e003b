"""Capturing pivots in the window: the grid's mode switch and marker, streaming and
cancelling capturing rows, the basins in the poses strip, the feedability figure.

The capturing planner is replaced by :func:`tests.capture_fixtures.from_exact`
with a few cells made cheaper (``LOWER``), so that some cells only capturing
makes feasible; every expectation is computed here from the exact matrix and
``LOWER``, not read from the window.
"""
from __future__ import annotations

import json
import math
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from PySide6.QtCore import Qt

import planner
from app.gui.models.transition_model import (
    CapturingOnlyRole,
    CapturingRole,
    PaintRole,
    StateRole,
)
from app.service import protocol as p
from planner import capturing as capturing_module
from tests.capture_fixtures import fake_capturing_cells

from .conftest import open_and_wait

PART = Path(__file__).resolve().parents[1] / "data" / "parts" / "7_8ths_cube.stl"
# (source id, target id) -> capturing friction. Exact: 1->5 0.667, 3->4 none (anti-parallel),
# 7->1 and 1->7 1.0.
LOWER = {(1, 5): 0.3, (3, 4): 0.2, (7, 1): 0.45, (1, 7): 0.6}


@pytest.fixture
def capturing(monkeypatch):
    monkeypatch.setattr(capturing_module, "capturing_cells", fake_capturing_cells(LOWER))


@pytest.fixture
def window(qtbot, make_window, fake_client, capturing):
    w = make_window(client=fake_client, render_client=fake_client)
    with qtbot.waitSignal(w.scheduler.capturing_finished, timeout=20000):
        open_and_wait(qtbot, w, PART)
    ungroup(w)
    return w


def ungroup(w):
    """Every pose its own row (the part has alike poses; a group's cell shows their best)."""
    w.grid.grouping.setChecked(False)
    assert w.model.rowCount() == len(w.model.poses)


def exact_matrix():
    return planner.transition_matrix(planner.load_part(str(PART)))


def cell_index(w, s, t):
    m = w.model
    return m.index(m.row_of(s), m.row_of(t))


def set_mu(w, mu):
    w.grid.friction.spin.setValue(mu)
    assert w.mu == pytest.approx(mu)


def test_mode_switch_changes_the_numbers_and_is_remembered(qtbot, window, make_window,
                                                           fake_client, settings):
    exact = exact_matrix()
    w = window
    assert w.labels == {p.id: p.id for p in exact.poses}  # a fresh file: numbers are ids
    assert w.grid.mode == "exact"
    for (s, t), mu in LOWER.items():
        e = exact.cell(s, t).min_mu
        shown = cell_index(w, s, t).data(Qt.DisplayRole)
        assert shown == ("–" if e is None or not math.isfinite(e) else f"{e:.2f}")
    w.grid._mode_button["capturing"].click()
    assert w.grid.mode == "capturing" and settings.grid_mode == "capturing"
    for (s, t), mu in LOWER.items():
        index = cell_index(w, s, t)
        assert index.data(Qt.DisplayRole) == f"{mu:.2f}"
        assert index.data(CapturingRole).min_mu == mu
    # A cell capturing does not improve shows the same friction in every mode.
    same = next(k for k, c in exact.cells.items() if k not in LOWER and c.min_mu is not None
                and math.isfinite(c.min_mu) and c.min_mu > 0.1)
    texts = {}
    for mode in ("exact", "capturing", "best"):
        w.grid._mode_button[mode].click()
        texts[mode] = cell_index(w, *same).data(Qt.DisplayRole)
        for (s, t), mu in LOWER.items():
            e = exact.cell(s, t).min_mu
            e = math.inf if e is None else e
            want = {"exact": e, "capturing": mu, "best": min(mu, e)}[mode]
            assert cell_index(w, s, t).data(Qt.UserRole + 2) == pytest.approx(want)
    assert len(set(texts.values())) == 1
    # Remembered: a new window starts in the last mode.
    w.grid._mode_button["best"].click()
    other = make_window(client=fake_client, render_client=fake_client)
    assert other.grid.mode == "best" and other.model.mode == "best"


@pytest.mark.parametrize("mode", ["exact", "capturing", "best"])
def test_marker_exactly_where_only_capturing_is_feasible(qtbot, window, mode):
    exact = exact_matrix()
    w = window
    w.grid._mode_button[mode].click()
    ids = [p.id for p in exact.poses]
    for mu in (0.1, 0.25, 0.5, 0.65, 0.7, 1.0, 2.0):
        set_mu(w, mu)
        want = set()
        for s in ids:
            for t in ids:
                if s == t:
                    continue
                e = exact.cell(s, t).min_mu
                e = math.inf if e is None else e
                c = LOWER.get((s, t), e)
                if c <= mu < e:
                    want.add((s, t))
        assert w.model.capturing_only_ids() == want, mu
        for s in ids:
            for t in ids:
                if s == t:
                    continue
                index = cell_index(w, s, t)
                assert index.data(CapturingOnlyRole) == ((s, t) in want)
                assert (index.data(PaintRole).mark == "capturing") == ((s, t) in want)
    set_mu(w, 0.5)
    tip = cell_index(w, 3, 4).data(Qt.ToolTipRole)
    assert "ONLY a capturing pivot" in tip and "0.200" in tip
    if mode != "exact":
        assert "capturing pivot" in tip.splitlines()[0]
    tip = cell_index(w, 1, 5).data(Qt.ToolTipRole)
    assert "0.300" in tip and "0.667" in tip  # both kinds, with their friction


def test_rows_stream_as_pending_and_an_edit_cancels_them(qtbot, make_window, fake_client,
                                                         capturing):
    w = make_window(client=fake_client, render_client=fake_client)
    w.grid.set_mode("capturing", emit=True)
    fake_client.capturing_paused = True
    open_and_wait(qtbot, w, PART)
    ungroup(w)
    assert w.model.capturing_status == "pending"
    states = {cell_index(w, 1, t).data(StateRole) for t in (2, 3, 4)}
    assert states == {"pending"}
    fake_client.flush()  # the capturing request, asked as the grid completed
    fake_client.step_capturing(2)  # regions and probabilities, then pose 1's row
    first = w.scheduler._current_capture
    assert cell_index(w, 1, 5).data(Qt.DisplayRole) == "0.30"
    assert cell_index(w, 2, 1).data(StateRole) == "pending"
    assert cell_index(w, 2, 1).data(Qt.DisplayRole) == "…"
    # The next change (a COG edit, undoable, replans) cancels the capturing job.
    part = w.document.part
    com = np.asarray(part.com) + 0.05 * np.ptp(part.vertices, axis=0)
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        w.document.set_com(com)
    assert first in fake_client._cancelled
    rows = []
    w.scheduler.capturing_rows.connect(lambda rev, source, cells: rows.append(rev))
    fake_client.flush()
    while fake_client.step_capturing():
        pass
    assert rows and set(rows) == {w.document.revision}  # nothing of the old job
    qtbot.waitUntil(lambda: w.model.capturing_status == "done", timeout=10000)
    # Undo: the cancelled job is asked again; redo: the finished one comes from the cache.
    fake_client.capturing_paused = False
    with qtbot.waitSignal(w.scheduler.capturing_finished, timeout=10000):
        w.document.undo_stack.undo()
    assert cell_index(w, 1, 5).data(Qt.DisplayRole) == "0.30"
    asked = sum(isinstance(r, p.CapturingRequest) for r in fake_client.requests)
    with qtbot.waitSignal(w.scheduler.capturing_finished, timeout=10000):
        w.document.undo_stack.redo()
    assert sum(isinstance(r, p.CapturingRequest) for r in fake_client.requests) == asked
    assert w.model.capturing_status == "done"


def reference_feeding(exact, lower, mu, with_capturing):
    """(best target, share fed, expected grasps) by breadth-first search, here."""
    ids = [p.id for p in exact.poses]
    prob = {p.id: p.probability for p in exact.poses}

    def edge(s, t):
        e = exact.cell(s, t).min_mu
        e = math.inf if e is None else e
        if with_capturing:
            e = min(e, lower.get((s, t), e))
        return math.isfinite(e) and e <= mu

    best = None
    for goal in ids:
        dist = {goal: 0}
        todo = deque([goal])
        while todo:
            t = todo.popleft()
            for s in ids:
                if s not in dist and s != t and edge(s, t):
                    dist[s] = dist[t] + 1
                    todo.append(s)
        fed = sum(prob[s] for s in dist)
        grasps = sum(prob[s] * d for s, d in dist.items()) / fed
        key = (-round(fed, 9), grasps, goal)
        if best is None or key < best[0]:
            best = (key, goal, fed, grasps)
    return best[1:]


def test_feedability_label_follows_friction(qtbot, window):
    w = window
    exact = exact_matrix()
    texts = {}
    for mu in (0.5, 1.5, 0.5):
        set_mu(w, mu)
        f = w.capturing.feedability
        target, fed, grasps = reference_feeding(exact, LOWER, mu, f.capturing)
        assert f.target == target
        assert f.share_fed == pytest.approx(fed, abs=1e-9)
        assert f.expected_grasps == pytest.approx(grasps, abs=1e-9)
        text = w.capturing.label.text()
        assert f"pose {w.labels[target]}" in text and f"{100 * fed:.0f} % fed" in text
        texts[mu] = text
    assert texts[0.5] != texts[1.5]  # at 0.5 pose 7 cannot leave: not every part is fed


def test_poses_strip_shows_basin_probabilities(qtbot, window):
    from app.gui.widgets.poses_strip import MembersRole
    from planner.capture import basin_probabilities
    w = window
    basins = basin_probabilities(w.document.part)
    for pose_id in list(basins):
        w.poses.set_expanded(pose_id, True)
    assert w.poses.count() == len(basins)
    for k in range(w.poses.count()):
        item = w.poses.item(k)
        pose_id = int(item.data(Qt.UserRole))
        members = item.data(MembersRole)
        if len(members) > 1:  # a folded group: their sum
            assert f"{100 * sum(basins[i] for i in members):.2g}%" in item.text()
            w.poses.set_expanded(pose_id, True)
            continue
        assert f"{100 * basins[pose_id]:.0f}%" in item.text().splitlines()[0]
        tip = item.toolTip()
        assert "gradient-flow basin" in tip and "solid angle" in tip
        assert f"{100 * basins[pose_id]:.1f} %" in tip


def test_selecting_a_capturing_cell_asks_the_viewport_for_its_grasp(qtbot, window):
    w = window
    calls = []
    w.viewport.show_capturing_grasp = lambda part, poses, cell, label="": calls.append(
        (part, cell, label))
    w.grid._mode_button["capturing"].click()
    w.grid.select_pose_cell(1, 5)
    assert calls and calls[-1][1].min_mu == pytest.approx(0.3)
    assert calls[-1][0] is w.document.part and calls[-1][2] == "pose 1 to pose 5"
    # The grasp dock says it is a capturing pivot, with its own numbers.
    data = json.loads(w.grasp_panel.copy())
    cell = calls[-1][1]
    assert data["kind"] == "capturing" and data["q"] == pytest.approx(list(cell.grasp.q))
    assert data["mu_required"] == pytest.approx(cell.grasp.mu)
    assert "capturing pivot" in w.grasp_panel.text.text()
    calls.clear()
    w.grid._mode_button["exact"].click()  # re-shows the selected cell: the exact grasp
    w.grid.select_pose_cell(2, 1)
    assert not calls


def test_a_failing_capturing_planner_is_said_not_fatal(qtbot, make_window, fake_client):
    # A crash in the capturing planner.
    def broken(*_args, **_kwargs):
        raise RuntimeError("boom in the capturing planner")

    import unittest.mock
    with unittest.mock.patch.object(capturing_module, "capturing_cells", broken):
        w = make_window(client=fake_client, render_client=fake_client)
        with qtbot.waitSignal(w.scheduler.capturing_failed, timeout=20000):
            open_and_wait(qtbot, w, PART)
    ungroup(w)
    assert "boom in the capturing planner" in w.status_label.text()
    assert not w.message_boxes  # no dialog at every edit
    assert "capturing unavailable" in w.capturing.label.text()
    w.grid._mode_button["capturing"].click()
    index = cell_index(w, 1, 5)
    assert index.data(Qt.DisplayRole) == "?"
    assert "boom" in index.data(Qt.ToolTipRole)
    w.grid._mode_button["exact"].click()
    assert index.data(Qt.DisplayRole) == "0.67"  # exact pivots are unaffected


def test_an_edit_pauses_capturing_and_a_failed_one_resumes_it(qtbot, make_window, fake_client,
                                                              capturing):
    w = make_window(client=fake_client, render_client=fake_client)
    fake_client.capturing_paused = True
    open_and_wait(qtbot, w, PART)
    fake_client.flush()
    first = w.scheduler._current_capture
    assert first is not None
    miss = {"op": "difference", "tool": {"kind": "box", "size": [1.0, 1.0, 1.0],
                                         "center": [500.0, 500.0, 500.0]}}
    part = w.document.part
    with qtbot.waitSignal(fake_client.edit_failed, timeout=10000):
        w.apply_edit(miss)
        assert first in fake_client._cancelled  # the boolean does not share the CPU
    assert w.document.part is part
    again = w.scheduler._current_capture
    assert again is not None and again != first
    fake_client.capturing_paused = False
    with qtbot.waitSignal(w.scheduler.capturing_finished, timeout=10000):
        while fake_client.step_capturing():
            pass
    assert w.model.capturing_status == "done"


def test_the_windows_report_carries_its_capturing_cells(qtbot, window, tmp_path):
    """Once the capturing rows are in, Export report writes them (numbered as the window)."""
    import shutil
    import subprocess

    w = window
    with qtbot.waitSignal(w.files.report_finished, timeout=60000) as finished:
        assert w.export_report(tmp_path / "r.pdf")
    assert finished.args[1]
    if shutil.which("pdftotext"):
        text = subprocess.run(["pdftotext", "-layout", str(tmp_path / "r.pdf"), "-"],
                              capture_output=True, text=True, check=True).stdout
    else:
        import pypdf
        text = "\n".join(page.extract_text()
                         for page in pypdf.PdfReader(str(tmp_path / "r.pdf")).pages)
    assert "Capturing pivot grasps" in text
    assert "were not computed" not in text
