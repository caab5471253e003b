"""The worker processes (app.service.process, app.gui.render_lane) through the GUI's client.

Results must be exactly the planner's; a dead process must fail what it had
and come back for the next request; a part it dropped is sent again. Replies
are the dataclasses of app.service.protocol.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

import planner
from tests.generated import plate_with_holes
from app.resources import sample_part

from app.editing import apply_edit
from app.gui.jobs import RENDER_LANE, PlannerClient
from app.service import protocol as p

EDIT = {"op": "difference", "tool": {"kind": "cylinder", "radius": 0.12, "height": 3.0,
                                     "center": [0.0, 0.0, 0.55], "rotation": [90, 0, 0]}}
MISS = {"op": "difference", "tool": {"kind": "box", "size": [0.1, 0.1, 0.1],
                                     "center": [50.0, 50.0, 50.0]}}


@pytest.fixture
def client(qtbot):
    c = PlannerClient()
    yield c
    c.close()


@pytest.fixture
def lane(qtbot):
    c = PlannerClient(entry=RENDER_LANE, start=False)
    yield c
    c.close()


def collect(qtbot, client, rid, timeout=20000):
    """Every reply to request ``rid`` (and every Prepared) until its final one."""
    replies = []

    def on_reply(reply):
        if p.job_of(reply) == rid or isinstance(reply, p.Prepared):
            replies.append(reply)

    client.replied.connect(on_reply)
    try:
        qtbot.waitUntil(lambda: any(isinstance(r, p.FINAL_REPLIES) for r in replies),
                        timeout=timeout)
    finally:
        client.replied.disconnect(on_reply)
    return replies


def test_plan_in_the_service_is_the_planners_matrix(qtbot, client):
    part = planner.load_part(sample_part())
    job = client.plan(part, planner.GripperOptions())
    replies = [r for r in collect(qtbot, client, job) if not isinstance(r, p.Prepared)]
    kinds = [type(r) for r in replies]
    assert kinds[0] is p.PosesReady and kinds[-1] is p.PlanFinished
    assert set(kinds[1:-1]) == {p.CellsReady}
    poses = replies[0]
    cells = {}
    for r in replies[1:-1]:
        for c in r.cells:
            assert (c.source, c.target) not in cells, "a cell was sent twice"
            cells[(c.source, c.target)] = c
    got = planner.assemble_matrix(part, poses.poses, planner.GripperOptions(), cells,
                                  marginal=poses.marginal)
    expected = planner.transition_matrix(part)
    np.testing.assert_array_equal(got.min_mu, expected.min_mu)
    assert [q.normal.tobytes() for q in got.poses] == [q.normal.tobytes() for q in expected.poses]
    some = next(c for c in got.cells.values() if c.grasp is not None)
    with pytest.raises(ValueError):
        some.grasp.p1[0] = 0.0  # results from the other process are read-only too
    assert job not in client.pending


def test_plan_replies_arrive_as_typed_signals(qtbot, client):
    part = planner.load_part(sample_part())
    with qtbot.waitSignal(client.plan_finished, timeout=20000) as finished:
        with qtbot.waitSignal(client.poses_ready, timeout=20000) as poses:
            job = client.plan(part, planner.GripperOptions(), criterion="least-friction")
    assert isinstance(poses.args[0], p.PosesReady) and poses.args[0].job == job
    assert isinstance(finished.args[0], p.PlanFinished) and finished.args[0].job == job


def test_edit_in_the_service_gives_the_same_part_and_clear_errors(qtbot, client):
    part = planner.load_part(sample_part())
    with qtbot.waitSignal(client.edit_done, timeout=20000) as done:
        ticket = client.edit(part, EDIT)
    got_ticket, before, edit, edited = done.args
    assert got_ticket == ticket and before is part and edit == EDIT
    assert edited.key == apply_edit(part, EDIT).key
    assert edited.volume == pytest.approx(apply_edit(part, EDIT).volume)
    with qtbot.waitSignal(client.edit_failed, timeout=20000) as failed:
        ticket = client.edit(part, MISS)
    reply = failed.args[0]
    assert reply.ticket == ticket and reply.kind == "EditError"
    assert "does not change the part" in reply.message and reply.hint


def test_a_dropped_part_is_sent_again(qtbot, client):
    part = planner.load_part(sample_part())
    client._known.add(part.key)  # the client believes the service has it; it has not
    job = client.plan(part, planner.GripperOptions())
    replies = collect(qtbot, client, job)
    assert isinstance(replies[-1], p.PlanFinished)


def test_a_killed_service_fails_its_work_and_restarts(qtbot, client):
    qtbot.waitUntil(lambda: client.alive, timeout=5000)
    big = planner.make_part(*plate_with_holes(100_000))
    job = client.plan(big, planner.GripperOptions())
    with qtbot.waitSignal(client.lost, timeout=20000) as lost:
        client._proc.kill()
        replies = collect(qtbot, client, job)
    assert isinstance(lost.args[0], p.ProcessLost)
    assert isinstance(replies[-1], p.PlanFailed)
    assert "planner process stopped" in replies[-1].message
    assert not client.pending
    part = planner.load_part(sample_part())
    job = client.plan(part, planner.GripperOptions())
    assert isinstance(collect(qtbot, client, job)[-1], p.PlanFinished)
    assert client.starts == 2


def test_cancel_stops_a_plan(qtbot, client):
    big = planner.make_part(*plate_with_holes(100_000))
    job = client.plan(big, planner.GripperOptions())
    client.cancel(job)
    assert isinstance(collect(qtbot, client, job)[-1], p.PlanCancelled)


def test_a_service_that_cannot_start_is_reported(qtbot, client, monkeypatch):
    import subprocess

    client.close()

    def refuse(*args, **kwargs):
        raise OSError("no such interpreter")

    monkeypatch.setattr(subprocess, "Popen", refuse)
    part = planner.load_part(sample_part())
    job = client.plan(part, planner.GripperOptions())
    failed = collect(qtbot, client, job)[-1]
    assert isinstance(failed, p.PlanFailed) and "could not start" in failed.message
    ticket = client.edit(part, EDIT)
    assert isinstance(collect(qtbot, client, ticket)[-1], p.EditFailed)


def test_the_render_lane_draws_the_cells_it_is_sent(qtbot, lane, tmp_path):
    part = planner.load_part(sample_part())
    matrix = planner.transition_matrix(part)
    assert not lane.alive  # started by the first request, not before
    job = lane.pose_pictures(part, matrix.poses, (60, 45))
    replies = collect(qtbot, lane, job, timeout=60000)
    assert isinstance(replies[-1], p.PicturesDone)
    pictures = [r for r in replies if isinstance(r, p.PictureReady)]
    assert sorted(r.ident for r in pictures) == [q.id for q in matrix.poses]
    assert pictures[0].image.shape == (45, 60, 3) and pictures[0].image.dtype == np.uint8
    # Cell pictures come from the cells sent along: a matrix with only one grasp
    # left gives one picture (the lane does not plan the part again).
    keep = next(k for k, c in sorted(matrix.cells.items()) if c.grasp is not None)
    cells = {k: c if k == keep else dataclasses.replace(c, grasp=None)
             for k, c in matrix.cells.items()}
    one = planner.assemble_matrix(part, matrix.poses, matrix.options, cells, 0.0,
                                  matrix.marginal)
    job = lane.cell_pictures(one, (40, 30))
    replies = collect(qtbot, lane, job, timeout=60000)
    assert isinstance(replies[-1], p.PicturesDone)
    assert [r.ident for r in replies if isinstance(r, p.PictureReady)] == [keep]


def test_the_render_lane_writes_and_cancels_reports(qtbot, lane, tmp_path):
    part = planner.load_part(sample_part())
    matrix = planner.transition_matrix(part)
    out = tmp_path / "report.pdf"
    job = lane.report(matrix, 0.5, out)
    replies = collect(qtbot, lane, job, timeout=120000)
    assert any(isinstance(r, p.ReportProgress) for r in replies)
    assert isinstance(replies[-1], p.ReportDone) and out.read_bytes()[:4] == b"%PDF"
    cancelled = tmp_path / "cancelled.pdf"
    job = lane.report(matrix, 0.5, cancelled)
    lane.cancel(job)
    last = collect(qtbot, lane, job, timeout=120000)[-1]
    assert isinstance(last, p.ReportFailed) and last.cancelled
    assert not cancelled.exists()


def test_killing_the_lane_cancels_its_pictures_and_spares_a_report(qtbot, lane, tmp_path):
    part = planner.load_part(sample_part())
    matrix = planner.transition_matrix(part)
    job = lane.pose_pictures(part, matrix.poses, (60, 45))
    assert lane.kill_for([job]) and not lane.alive
    last = collect(qtbot, lane, job)[-1]
    assert isinstance(last, p.PicturesFailed) and last.cancelled
    # A report in the lane is not killed for pictures: they are cancelled by message.
    report = lane.report(matrix, None, tmp_path / "kept.pdf")
    job = lane.pose_pictures(part, matrix.poses, (60, 45))
    assert not lane.kill_for([job])
    lane.cancel(job)
    assert isinstance(collect(qtbot, lane, report, timeout=120000)[-1], p.ReportDone)
    assert lane.starts == 2
