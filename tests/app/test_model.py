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
from PySide6.QtCore import Qt

import planner
from app.gui.models import TransitionModel
from app.gui.models.transition_model import CellRole, ChangedRole, MuRole, StateRole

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


# -- groups of alike poses, sorting -------------------------------------------------
def _groups_of(matrix):
    from planner.groups import pose_groups
    return pose_groups(matrix.part, matrix.poses)


def test_cube_collapses_to_one_section(model, qtmodeltester, cube):
    from app.gui.models.transition_model import GroupRole
    model.set_poses(cube.poses)
    groups = _groups_of(cube)
    assert [len(g) for g in groups] == [6]
    model.set_groups(groups)
    assert model.rowCount() == model.columnCount() == 1
    assert model.index(0, 0).data(Qt.DisplayRole) == "…"  # nothing planned yet
    cells = list(cube.cells.values())
    model.set_cells(cells[:7])  # the fixture's testers check every signal
    model.set_cells(cells[7:])
    # The collapsed cell is the best (least friction) of its 30 cells; its CellRole is
    # that cell, its tooltip says so.
    index = model.index(0, 0)
    best = min((c for c in cells if c.min_mu is not None), key=lambda c: c.min_mu)
    assert index.data(MuRole) == pytest.approx(best.min_mu)
    assert index.data(CellRole).min_mu == pytest.approx(best.min_mu)
    assert index.flags() & Qt.ItemIsSelectable
    assert "least friction of their 30 cells" in index.data(Qt.ToolTipRole)
    assert index.data(GroupRole) == (model.members(0), model.members(0))
    assert model.headerData(0, Qt.Horizontal) == "▸6×"
    # Expand and collapse: a reset each, the pose numbers unchanged.
    assert model.set_expanded(cube.poses[3].id, True)
    assert model.rowCount() == 6 and model.labels == [1, 2, 3, 4, 5, 6]
    assert model.row_of(cube.poses[3].id) == 3
    assert model.set_expanded(cube.poses[0].id, False)
    assert model.rowCount() == 1 and model.row_of(cube.poses[5].id) == 0
    assert not model.set_expanded(cube.poses[0].id, False)
    qtmodeltester.check(model, force_py=True)


def test_collapsed_cell_matches_an_independent_minimum(model, angle_block):
    # angle_block has no alike poses; pretend two pairs are a group to check the
    # aggregate against a brute-force minimum over the pose cells.
    ids = [p.id for p in angle_block.poses]
    model.set_matrix(angle_block)
    model.set_groups([(ids[0], ids[2]), (ids[1], ids[4], ids[5])])
    assert model.rowCount() == 3
    mu = {k: (c.min_mu if c.min_mu is not None else np.inf)
          for k, c in angle_block.cells.items()}
    for r in range(3):
        for c in range(3):
            a, b = model.members(r), model.members(c)
            want = min((mu[(s, t)] for s in a for t in b if s != t), default=None)
            got = model.index(r, c).data(MuRole)
            if want is None:
                assert model.index(r, c).data(StateRole) == "diagonal"
            else:
                assert got == pytest.approx(want), (a, b)


def test_sort_by_probability_keeps_numbers(model, qtmodeltester, angle_block):
    model.set_matrix(angle_block)
    numbers = list(model.labels)
    pairs = {(model.labels[r], model.labels[c]): model.index(r, c).data(MuRole)
             for r in range(6) for c in range(6)}
    model.set_sort(True)
    chances = [model.pose_at(r).probability for r in range(6)]
    assert chances == sorted(chances, reverse=True)
    assert sorted(model.labels) == numbers
    for r in range(6):
        for c in range(6):
            assert model.index(r, c).data(MuRole) == pairs[(model.labels[r], model.labels[c])]
    model.set_sort(False)
    assert model.labels == numbers
    qtmodeltester.check(model, force_py=True)


def test_changes_by_id_under_a_group(model, cube):
    model.set_matrix(cube)
    model.set_groups(_groups_of(cube))
    s, t = cube.poses[1].id, cube.poses[4].id
    model.mark_changed_ids({(s, t): (0.5, 0.25)})
    assert model.index(0, 0).data(ChangedRole)
    assert "1 of them changed" in model.index(0, 0).data(Qt.ToolTipRole)
    model.set_expanded(s, True)
    assert model.index(model.row_of(s), model.row_of(t)).data(ChangedRole)
    assert not model.index(model.row_of(t), model.row_of(s)).data(ChangedRole)


def test_a_collapsed_cell_streams_and_follows_the_criterion(model, angle_block):
    from planner.criteria import CriterionInfo
    ids = [p.id for p in angle_block.poses]
    model.set_poses(angle_block.poses)
    a, b = (ids[0], ids[2], ids[3]), (ids[1], ids[4], ids[5])
    model.set_groups([a, b])  # pretend: two groups of three (a 2 x 2 grid)
    index = model.index(0, 1)
    members = [angle_block.cells[(s, t)] for s in a for t in b]
    model.set_cells(members[:1])
    assert "1 of 9 planned so far" in index.data(Qt.ToolTipRole)
    assert index.data(CellRole) is members[0]
    model.set_cells(list(angle_block.cells.values()))
    assert "planned so far" not in index.data(Qt.ToolTipRole)
    finite = [c for c in members if c.min_mu is not None]
    assert index.data(CellRole).min_mu == pytest.approx(min(c.min_mu for c in finite))
    # Under a criterion coloured by value, the best value wins (here higher is better:
    # the largest of the member cells' values), not the least friction.
    valued = [c.value for c in members if c.value is not None]
    assert len(set(valued)) > 1
    higher = CriterionInfo("widest", "Widest", "width", "length", True, False, None)
    model.set_criterion(higher)
    assert index.data(CellRole).value == pytest.approx(max(valued))
    model.set_criterion(None)
    assert index.data(CellRole).value == pytest.approx(min(valued))
