"""Alike poses in the window: one grid row and one strip entry that expand, sorting,
the fit-to-window overview, the fragile-poses bar and the Min tip angle field."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from manifold3d import CrossSection
from PySide6.QtCore import Qt

from app.gui.models.transition_model import CellRole
from app.gui.widgets.poses_strip import MembersRole

from .conftest import open_and_wait


@pytest.fixture
def cube_file(tmp_path):
    path = tmp_path / "cube.stl"
    trimesh.creation.box(extents=(20.0, 20.0, 20.0)).export(path)
    return path


@pytest.fixture
def disc_file(tmp_path):
    """A 24-gon disc, 40 across and 1.2 thick: its 24 rim poses tip at 1.7 degrees."""
    angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    solid = CrossSection([20 * np.column_stack([np.cos(angles), np.sin(angles)])]).extrude(1.2)
    mesh = solid.to_mesh64()
    tm = trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts))
    tm.merge_vertices()
    path = tmp_path / "disc.stl"
    tm.export(path)
    return path


@pytest.fixture
def cube_window(qtbot, make_window, fake_client, cube_file):
    window = make_window(client=fake_client, render_client=fake_client)
    return open_and_wait(qtbot, window, cube_file)


def _strip_entries(window):
    strip = window.poses
    return [(strip.item(k).text(), strip.item(k).data(MembersRole)) for k in range(strip.count())]


def test_cube_shows_one_group_that_expands_and_folds(qtbot, cube_window):
    w = cube_window
    model, grid = w.model, w.grid
    assert model.rowCount() == model.columnCount() == 1
    (text, members), = _strip_entries(w)
    assert text.startswith("6 × alike faces") and len(members) == 6
    # The collapsed cell: the least friction of its 30 cells, selectable, with its grasp.
    cell = model.index(0, 0).data(CellRole)
    mus = [c.min_mu for c in w.matrix.cells.values() if c.min_mu is not None]
    assert cell is not None and cell.min_mu == pytest.approx(min(mus))
    grid.select(0, 0)
    assert w.selection.cell == (w.labels[cell.source], w.labels[cell.target])
    # Double-click the header: the grid and the strip expand, the same cell stays selected.
    grid.view.verticalHeader().sectionDoubleClicked.emit(0)
    assert model.rowCount() == 6 and len(_strip_entries(w)) == 6
    current = grid.view.currentIndex()
    assert current.data(CellRole) is cell
    # A member's header folds the group again, in both.
    grid.view.horizontalHeader().sectionDoubleClicked.emit(3)
    assert model.rowCount() == 1 and len(_strip_entries(w)) == 1
    # And from the strip.
    w.poses.itemDoubleClicked.emit(w.poses.item(0))
    assert model.rowCount() == 6 and len(_strip_entries(w)) == 6
    # Grouping off: every pose on its own.
    grid.grouping.setChecked(False)
    w.poses.itemDoubleClicked.emit(w.poses.item(0))
    assert model.rowCount() == 6 and model.groups == []
    grid.grouping.setChecked(True)
    assert model.rowCount() == 1


def test_sort_and_fit(qtbot, make_window, fake_client):
    from app.resources import sample_part
    w = open_and_wait(qtbot, make_window(client=fake_client, render_client=fake_client),
                      sample_part())
    grid, model = w.grid, w.model
    grid.grouping.setChecked(False)
    numbers = list(model.labels)
    grid.sort.setChecked(True)
    chances = [model.pose_at(r).probability for r in range(model.rowCount())]
    assert chances == sorted(chances, reverse=True) and sorted(model.labels) == sorted(numbers)
    grid.sort.setChecked(False)
    assert model.labels == numbers
    # Fit: every section fits in the view, no scroll bars, no header pictures.
    grid.fit.setChecked(True)
    qtbot.wait(20)
    view = grid.view
    n = model.rowCount()
    assert view.horizontalHeader().length() <= view.viewport().width() + n
    assert view.horizontalScrollBarPolicy() == Qt.ScrollBarAlwaysOff
    assert model.headerData(0, Qt.Horizontal, Qt.DecorationRole) is None
    grid.fit.setChecked(False)
    assert view.horizontalHeader().minimumSectionSize() >= 40


def test_fragile_disc_says_so_and_offers_the_filter(qtbot, make_window, fake_client, disc_file):
    w = open_and_wait(qtbot, make_window(client=fake_client, render_client=fake_client),
                      disc_file)
    banner = w.grid.banner
    n = len(w.matrix.poses)
    rim = sum(1 for p in w.matrix.poses if np.degrees(p.tip_angle) < 2)
    assert rim == 24 and n == 26
    assert not banner.isHidden()
    assert banner.label.text().startswith(f"24 of {n} poses are practically unstable")
    assert w.model.rowCount() == 2  # top and bottom (a half turn apart), the rim
    assert sorted(t.split("\n")[0] for t, _ in _strip_entries(w)) == [
        "2 × opposite faces", "24 × on the rim"]
    assert banner.button.isVisible()
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        banner.button.click()
    assert w.document.options.min_tip_angle == pytest.approx(2.0)
    assert w.pose_filter.value() == pytest.approx(2.0)
    # The rim poses are left out of planning and the bar says which.
    assert {p.id for p in w.matrix.removed_poses} and len(w.matrix.poses) == 2
    banner.close_button.click()
    assert banner.isHidden()


def test_a_pose_cell_inside_a_group_is_shown_itself(qtbot, cube_window):
    # A plan step (or select_cell) names one pose cell: the group opens to show it,
    # not the group's best cell.
    w = cube_window
    best = w.model.index(0, 0).data(CellRole)
    other = next(c for c in w.matrix.cells.values()
                 if (c.source, c.target) != (best.source, best.target) and c.grasp is not None)
    w.select_cell(w.labels[other.source], w.labels[other.target])
    assert w.model.rowCount() == 6 and len(_strip_entries(w)) == 6
    assert w.grid.view.currentIndex().data(CellRole) is other
    assert w.selection.cell == (w.labels[other.source], w.labels[other.target])


def test_min_tip_angle_sets_the_option(qtbot):
    from planner import GripperOptions

    from app.gui.widgets import pose_filter
    widget = pose_filter.PoseFilter()
    qtbot.addWidget(widget)
    assert widget.check.isEnabled() and widget.value() is None  # off by default
    seen = []
    widget.changed.connect(seen.append)
    widget.check.setChecked(True)
    assert seen == [2.0]
    limits = GripperOptions(max_opening=3.0)
    assert widget.apply(limits) == GripperOptions(max_opening=3.0, min_tip_angle=2.0)
    widget.set_options(GripperOptions(min_tip_angle=0.5))  # a project: shown, not emitted
    assert widget.value() == 0.5 and seen == [2.0]
    widget.set_value(None, emit=True)
    assert seen == [2.0, None]
    assert widget.apply(GripperOptions(min_tip_angle=1.0)) == GripperOptions()
