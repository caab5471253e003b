"""Capturing requests in the planner's process: regions and basins first, rows streamed,
a failing planner said, cancelled like plans, and yielding to queued work (an edit
never waits for capturing cells)."""
from __future__ import annotations

import math

import pytest

import planner
from app.gui.jobs import CAPTURE_LANE, PLANNER, PlannerClient
from app.resources import sample_part
from app.service import process
from app.service import protocol as p
from planner import capturing as capturing_module
from planner.capture import basin_probabilities, capture_regions
from planner.types import Cancelled
from tests.capture_fixtures import from_exact

from .test_planner_process import collect


@pytest.fixture(params=[PLANNER, CAPTURE_LANE])
def client(qtbot, request):
    c = PlannerClient(entry=request.param, start=False)
    yield c
    c.close()


def test_the_process_sends_regions_and_basins_then_rows_or_a_clear_failure(qtbot, client):
    part = planner.load_part(sample_part())
    options = planner.GripperOptions()
    replies = collect(qtbot, client, client.capturing(part, options), timeout=120000)
    replies = [r for r in replies if not isinstance(r, p.Prepared)]
    ready = replies[0]
    assert isinstance(ready, p.CaptureReady)
    want = basin_probabilities(part)
    assert set(ready.probabilities) == set(want)
    for k, v in want.items():
        assert ready.probabilities[k] == pytest.approx(v, abs=1e-12)
    regions = ready.view["regions"] if isinstance(ready.view, dict) and "regions" in ready.view \
        else None
    if regions is not None:  # the fallback view: the arcs as points on the unit sphere
        assert len(regions) == len(capture_regions(part))
        for region in regions:
            for arc in region["arcs"]:
                assert arc.shape[1] == 3
                assert abs((arc ** 2).sum(axis=1) - 1).max() < 1e-9
    final = replies[-1]
    if isinstance(final, p.CapturingFailed):  # until the capturing planner is written
        assert not final.cancelled and "not available" in final.message
    else:
        assert isinstance(final, p.CapturingFinished)
        rows = [r for r in replies if isinstance(r, p.CapturingRows)]
        poses = planner.transition_matrix(part, options).poses
        assert sorted(r.source for r in rows) == sorted(q.id for q in poses)
    if client.entry == PLANNER:  # the planner's process still plans
        done = collect(qtbot, client, client.plan(part, options))
        assert isinstance(done[-1], p.PlanFinished)


def test_the_capture_lane_is_killed_for_a_new_part_and_comes_back(qtbot):
    from tests.generated import plate_with_holes

    lane = PlannerClient(entry=CAPTURE_LANE, start=False)
    try:
        big = planner.make_part(*plate_with_holes(20000))
        replies = []
        lane.replied.connect(replies.append)
        job = lane.capturing(big, planner.GripperOptions())
        assert lane.kill_for([job]) and not lane.alive
        qtbot.waitUntil(lambda: any(p.job_of(r) == job for r in replies), timeout=5000)
        final = [r for r in replies if p.job_of(r) == job]
        assert len(final) == 1 and isinstance(final[0], p.CapturingFailed)
        assert final[0].cancelled
        part = planner.load_part(sample_part())
        again = collect(qtbot, lane, lane.capturing(part, planner.GripperOptions()),
                        timeout=120000)
        assert lane.starts == 2 and isinstance(again[0], p.CaptureReady)
    finally:
        lane.close()


class _Out:
    def __init__(self):
        self.sent = []

    def send(self, reply):
        self.sent.append(reply)


def _service_with(part):
    service = process.Service(_Out())
    service.parts.add(part)
    return service


def test_capturing_yields_to_queued_work_and_runs_again(monkeypatch):
    part = planner.load_part(sample_part())
    exact = planner.transition_matrix(part)
    calls = []

    def capturing_cells(part, options=None, *, poses=None, cancel=None, on_row=None, **_kw):
        matrix = from_exact(exact)
        calls.append(len(calls))
        for k, s in enumerate(matrix.poses):
            if len(calls) == 1 and k == 1:
                service.tasks.put("an edit")  # queued behind the running job
            if cancel.is_set():
                raise Cancelled()
            on_row(s.id, [c for (a, _b), c in matrix.cells.items() if a == s.id])
        return matrix

    monkeypatch.setattr(capturing_module, "capturing_cells", capturing_cells)
    service = _service_with(part)
    request = p.CapturingRequest(7, part.key, planner.GripperOptions())
    process._capturing(service, request)
    kinds = [type(r).__name__ for r in service._out.sent]
    assert kinds == ["CaptureReady", "CapturingRows"]  # stopped after one row, said nothing
    assert service.tasks.get_nowait() == "an edit"
    assert service.tasks.get_nowait() is request  # queued again behind it
    process._capturing(service, request)
    kinds = [type(r).__name__ for r in service._out.sent]
    # Regions and basins are not sent twice; every row comes, then the end.
    assert kinds.count("CaptureReady") == 1
    assert kinds[-1] == "CapturingFinished"
    rows = [r for r in service._out.sent[2:] if isinstance(r, p.CapturingRows)]
    assert sorted(r.source for r in rows) == sorted(q.id for q in exact.poses)
    assert math.isclose(service._out.sent[-1].resolution, math.pi / 120)


def test_a_cancelled_capturing_job_ends_and_is_not_queued_again(monkeypatch):
    part = planner.load_part(sample_part())
    exact = planner.transition_matrix(part)

    def capturing_cells(part, options=None, *, poses=None, cancel=None, on_row=None, **_kw):
        service.cancel(3)
        service.tasks.put("an edit")
        assert cancel.is_set()
        raise Cancelled()

    monkeypatch.setattr(capturing_module, "capturing_cells", capturing_cells)
    service = _service_with(part)
    process._capturing(service, p.CapturingRequest(3, part.key, planner.GripperOptions()))
    final = service._out.sent[-1]
    assert isinstance(final, p.CapturingFailed) and final.cancelled
    assert service.tasks.get_nowait() == "an edit" and service.tasks.empty()
    del exact


def test_a_crashing_capturing_planner_is_a_failure_reply(monkeypatch):
    part = planner.load_part(sample_part())

    def capturing_cells(*_args, **_kwargs):
        raise ValueError("no good")

    monkeypatch.setattr(capturing_module, "capturing_cells", capturing_cells)
    service = _service_with(part)
    process._capturing(service, p.CapturingRequest(4, part.key, planner.GripperOptions()))
    final = service._out.sent[-1]
    assert isinstance(final, p.CapturingFailed) and not final.cancelled
    assert "ValueError: no good" in final.message


def test_capturing_waits_behind_work_already_queued(monkeypatch):
    part = planner.load_part(sample_part())
    monkeypatch.setattr(capturing_module, "capturing_cells",
                        lambda *_a, **_k: pytest.fail("ran before the queued work"))
    service = _service_with(part)
    service.tasks.put("an edit")
    request = p.CapturingRequest(5, part.key, planner.GripperOptions())
    process._capturing(service, request)
    assert service._out.sent == []
    assert service.tasks.get_nowait() == "an edit"
    assert service.tasks.get_nowait() is request
