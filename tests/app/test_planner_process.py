"""The planner's own process (app.service.process) through the GUI's client.

Results must be exactly the planner's; a dead process must fail what it had
and come back for the next request; a part it dropped is sent again.
"""
from __future__ import annotations

import numpy as np
import pytest

import planner
from tests.generated import plate_with_holes
from app.resources import sample_part

from app.editing import apply_edit
from app.gui.jobs import PlannerClient

EDIT = {"op": "difference", "tool": {"kind": "cylinder", "radius": 0.12, "height": 3.0,
                                     "center": [0.0, 0.0, 0.55], "rotation": [90, 0, 0]}}
MISS = {"op": "difference", "tool": {"kind": "box", "size": [0.1, 0.1, 0.1],
                                     "center": [50.0, 50.0, 50.0]}}


@pytest.fixture
def client(qtbot):
    c = PlannerClient()
    yield c
    c.close()


def collect(qtbot, client, rid, until=("done", "cancelled", "failed", "edited", "edit_failed"),
            timeout=20000):
    replies = []

    def on_message(reply):
        if len(reply) > 1 and reply[1] == rid or reply[0] == "prepared":
            replies.append(reply)

    client.message.connect(on_message)
    try:
        qtbot.waitUntil(lambda: any(r[0] in until and r[1] == rid for r in replies),
                        timeout=timeout)
    finally:
        client.message.disconnect(on_message)
    return replies


def test_plan_in_the_service_is_the_planners_matrix(qtbot, client):
    part = planner.load_part(sample_part())
    job = client.plan(part, planner.GripperOptions())
    replies = collect(qtbot, client, job)
    kinds = [r[0] for r in replies if r[0] != "prepared"]
    assert kinds[0] == "poses" and kinds[-1] == "done" and set(kinds[1:-1]) == {"cells"}
    poses, marginal = replies[[r[0] for r in replies].index("poses")][2:4]
    cells = {}
    for r in replies:
        if r[0] == "cells":
            for c in r[2]:
                assert (c.source, c.target) not in cells, "a cell was sent twice"
                cells[(c.source, c.target)] = c
    got = planner.assemble_matrix(part, poses, planner.GripperOptions(), cells, marginal=marginal)
    expected = planner.transition_matrix(part)
    np.testing.assert_array_equal(got.min_mu, expected.min_mu)
    assert [p.normal.tobytes() for p in got.poses] == [p.normal.tobytes() for p in expected.poses]
    some = next(c for c in got.cells.values() if c.grasp is not None)
    with pytest.raises(ValueError):
        some.grasp.p1[0] = 0.0  # results from the other process are read-only too
    assert job not in client.pending


def test_edit_in_the_service_gives_the_same_part_and_clear_errors(qtbot, client):
    part = planner.load_part(sample_part())
    ticket = client.edit(part, EDIT)
    edited = [r for r in collect(qtbot, client, ticket) if r[0] == "edited"][0][2]
    assert edited.key == apply_edit(part, EDIT).key
    assert edited.volume == pytest.approx(apply_edit(part, EDIT).volume)
    ticket = client.edit(part, MISS)
    failed = [r for r in collect(qtbot, client, ticket) if r[0] == "edit_failed"][0]
    _, _, kind, message, hint = failed
    assert kind == "EditError" and "does not change the part" in message and hint


def test_a_dropped_part_is_sent_again(qtbot, client):
    part = planner.load_part(sample_part())
    client._known.add(part.key)  # the client believes the service has it; it has not
    job = client.plan(part, planner.GripperOptions())
    replies = collect(qtbot, client, job)
    assert replies[-1][0] == "done"


def test_a_killed_service_fails_its_work_and_restarts(qtbot, client):
    qtbot.waitUntil(lambda: client.alive, timeout=5000)
    big = planner.make_part(*plate_with_holes(100_000))
    job = client.plan(big, planner.GripperOptions())
    client._proc.kill()
    replies = collect(qtbot, client, job)
    assert replies[-1][0] == "failed" and "planner process stopped" in replies[-1][2]
    assert not client.pending
    part = planner.load_part(sample_part())
    job = client.plan(part, planner.GripperOptions())
    assert collect(qtbot, client, job)[-1][0] == "done"
    assert client.starts == 2


def test_cancel_stops_a_plan(qtbot, client):
    big = planner.make_part(*plate_with_holes(100_000))
    job = client.plan(big, planner.GripperOptions())
    client.cancel(job)
    assert collect(qtbot, client, job)[-1][0] == "cancelled"


def test_a_service_that_cannot_start_is_reported(qtbot, client, monkeypatch):
    import subprocess

    client.close()

    def refuse(*args, **kwargs):
        raise OSError("no such interpreter")

    monkeypatch.setattr(subprocess, "Popen", refuse)
    part = planner.load_part(sample_part())
    job = client.plan(part, planner.GripperOptions())
    failed = collect(qtbot, client, job)[-1]
    assert failed[0] == "failed" and "could not start" in failed[2]
    ticket = client.edit(part, EDIT)
    assert collect(qtbot, client, ticket)[-1][0] == "edit_failed"
