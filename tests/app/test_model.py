"""``TransitionModel`` under pytest-qt's model tester, through its whole life.

Each test attaches two testers before the model changes: Qt's C++
``QAbstractItemModelTester`` (it checks every signal the model emits later and
reports through ``qWarning``, which :func:`_no_tester_failures` turns into a
failure) and pytest-qt's Python one (``force_py=True``, it re-checks the whole
model on every signal and raises). Inputs are real planner results on small
parts: angle_block.STL and a generated cube.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

import planner
from app.gui.models import TransitionModel

PART = Path(__file__).resolve().parents[2] / "resources" / "parts" / "angle_block.STL"


@pytest.fixture(scope="module")
def angle_block():
    return planner.transition_matrix(planner.load_part(PART))


@pytest.fixture(scope="module")
def cube():
    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0))
    part = planner.make_part(box.vertices, box.faces, source="cube")
    return planner.transition_matrix(part)


@pytest.fixture(scope="module")
def tetrahedron():
    corners = np.array([(1, 1, 1), (1, -1, -1), (-1, 1, -1), (-1, -1, 1)], float)
    hull = trimesh.convex.convex_hull(corners)
    part = planner.make_part(hull.vertices, hull.faces, source="tetrahedron")
    return planner.transition_matrix(part)


@pytest.fixture
def model(qtmodeltester, qtlog):
    """An empty model with both testers attached (see the module docstring)."""
    model = TransitionModel()
    qtmodeltester.check(model)                 # C++: watches every later signal
    qtmodeltester.check(model, force_py=True)  # Python: raises on a broken check
    yield model
    _no_tester_failures(qtlog)


def _no_tester_failures(qtlog) -> None:
    failures = [r.message for r in qtlog.records if "FAIL" in r.message]
    assert not failures, "\n".join(failures)


def test_parts_have_the_sizes_the_tests_need(angle_block, cube, tetrahedron):
    # Same size (a new part without a reset) and a new size (a reset) below.
    assert cube.n_poses == angle_block.n_poses == 6
    assert tetrahedron.n_poses == 4


def test_empty(model, qtmodeltester):
    assert model.rowCount() == model.columnCount() == 0
    qtmodeltester.check(model, force_py=True)


def test_after_set_poses(model, qtmodeltester, angle_block):
    model.set_poses(angle_block.poses)
    m = angle_block.n_poses
    assert model.rowCount() == model.columnCount() == m
    assert model.n_known() == 0
    qtmodeltester.check(model, force_py=True)


def test_cells_streamed_in(model, qtmodeltester, angle_block):
    model.set_poses(angle_block.poses)
    cells = list(angle_block.cells.values())
    # In chunks of a few cells, as CellsReady replies bring them, last row first.
    for k in range(len(cells), 0, -5):
        model.set_cells(cells[max(0, k - 5):k])
        qtmodeltester.check(model, force_py=True)
    assert model.is_complete()
    m = angle_block.n_poses
    assert model.n_known() == m * (m - 1)


def test_full_matrix(model, qtmodeltester, angle_block):
    model.set_matrix(angle_block)
    assert model.is_complete()
    np.testing.assert_array_equal(model.min_mu_by_id() >= 0, ~np.eye(angle_block.n_poses, dtype=bool))
    model.set_mu(0.2)
    model.mark_changed({(0, 1), (1, 0)})
    model.clear_changed()
    qtmodeltester.check(model, force_py=True)


def test_same_size_new_part(model, qtmodeltester, angle_block, cube):
    model.set_matrix(angle_block)
    model.set_matrix(cube)  # same size, other poses: dataChanged, no reset
    assert model.rowCount() == cube.n_poses and model.is_complete()
    assert [p.normal.tobytes() for p in model.poses] == [
        p.normal.tobytes() for p in sorted(cube.poses, key=lambda p: p.id)]
    qtmodeltester.check(model, force_py=True)


def test_size_change(model, qtmodeltester, angle_block, tetrahedron):
    model.set_matrix(angle_block)
    model.set_matrix(tetrahedron)  # a new size: a model reset
    assert model.rowCount() == model.columnCount() == tetrahedron.n_poses
    assert model.is_complete()
    model.set_poses(angle_block.poses)  # and back, no cells yet
    assert model.rowCount() == angle_block.n_poses and model.n_known() == 0
    model.set_cells(list(angle_block.cells.values())[:3])
    model.set_poses(())
    assert model.rowCount() == 0
    qtmodeltester.check(model, force_py=True)
