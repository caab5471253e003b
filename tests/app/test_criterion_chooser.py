"""The transition grid's criterion chooser, the model's colours by value, the legend's caption."""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import Qt

import planner
from app.gui.models.transition_model import (PaintRole, StateRole, TransitionModel, ValueRole,
                                             value_color)
from app.gui.widgets.transition_grid import TransitionGrid
from app.render.scene import NO_GRASP_COLOR, friction_color
from planner.criteria import LEAST_FRICTION
from plugins.criteria.largest_lambda import LargestLambda
from plugins.criteria.least_friction import LeastFriction
from plugins.criteria.smallest_opening import SmallestOpening
from plugins.criteria.widest import WidestInterval
from tests.conftest import sample_part_path

CRITERIA = [LeastFriction(), WidestInterval(), LargestLambda(), SmallestOpening()]


def _rgb(color):
    return np.array(color.getRgbF()[:3])


def _grid(qtbot, matrix):
    model = TransitionModel()
    grid = TransitionGrid(model, 0.5, criteria=CRITERIA)
    qtbot.addWidget(grid)
    model.set_matrix(matrix)
    return model, grid


def test_chooser_lists_the_criteria_and_emits_the_id(qtbot):
    part = planner.load_part(sample_part_path("angle_block.STL"))
    model, grid = _grid(qtbot, planner.transition_matrix(part))
    ids = [grid.criterion.itemData(k) for k in range(grid.criterion.count())]
    assert ids == [c.id for c in CRITERIA]
    assert grid.current_criterion() == LEAST_FRICTION and not model.by_value()
    with qtbot.waitSignal(grid.criterion_changed) as blocker:
        grid.criterion.setCurrentIndex(2)
    assert blocker.args == ["largest-lambda"] and model.criterion.id == "largest-lambda"
    with qtbot.assertNotEmitted(grid.criterion_changed):
        grid.set_criterion("widest-interval")
    assert grid.current_criterion() == "widest-interval"
    # Without a list, least friction alone.
    alone = TransitionGrid(TransitionModel(), 0.5)
    qtbot.addWidget(alone)
    assert alone.criterion.count() == 1 and alone.current_criterion() == LEAST_FRICTION


def test_least_friction_keeps_the_friction_colours(qtbot):
    part = planner.load_part(sample_part_path("angle_block.STL"))
    matrix = planner.transition_matrix(part)
    model, grid = _grid(qtbot, matrix)
    for r in range(model.rowCount()):
        for c in range(model.columnCount()):
            index = model.index(r, c)
            if index.data(StateRole) in ("ok", "infeasible"):
                np.testing.assert_allclose(_rgb(index.data(PaintRole).background),
                                           friction_color(model.min_mu_by_id()[
                                               model.pose_at(r).id - 1, model.pose_at(c).id - 1]),
                                           atol=1 / 255)
                assert index.data(Qt.DisplayRole) == f"{model._min_mu[r, c]:.2f}"
    assert "minimum friction" in grid.legend.caption()


def test_other_criteria_colour_by_value_and_the_legend_says_what_it_measures(qtbot, qtmodeltester):
    part = planner.load_part(sample_part_path("angle_block.STL"))
    criterion = WidestInterval()
    matrix = planner.transition_matrix(part, criterion=criterion, mu=0.5)
    model, grid = _grid(qtbot, matrix)
    grid.set_criterion(criterion.id)
    low, high = model.value_range
    values = matrix.values[np.isfinite(matrix.values)]
    assert (low, high) == (values.min(), values.max()) and high > low
    seen_none = 0
    for r in range(model.rowCount()):
        for c in range(model.columnCount()):
            index = model.index(r, c)
            state = index.data(StateRole)
            if state not in ("ok", "infeasible"):
                continue
            cell = matrix.cell(model.pose_at(r).id, model.pose_at(c).id)
            assert index.data(ValueRole) == cell.value
            color = _rgb(index.data(PaintRole).background)
            if cell.value is None:
                seen_none += 1
                np.testing.assert_allclose(color, NO_GRASP_COLOR, atol=1 / 255)
            else:
                np.testing.assert_allclose(color, value_color(cell.value, low, high), atol=1 / 255)
                assert index.data(Qt.DisplayRole) == f"{cell.value:.3g}"
    caption = grid.legend.caption()
    assert "width" in caption and "length" in caption and "higher is better" in caption
    assert grid.legend.ticks()[0][1] == f"{low:.3g}" and grid.legend.ticks()[-1][1] == f"{high:.3g}"
    grid.legend.grab()  # paints
    qtmodeltester.check(model)
    grid.set_criterion(LEAST_FRICTION)
    assert "minimum friction" in grid.legend.caption()


def test_window_plans_with_the_chosen_criterion(qtbot, fake_window):
    """Choosing a criterion replans: the window's matrix, its grasps and the colours follow it."""
    w = fake_window
    assert w.grid.criterion.count() >= 4  # the built-ins, found through the registry
    w.grid.friction.set_mu(0.4)
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        w.grid.set_criterion("widest-interval")
        w.grid.criterion_changed.emit("widest-interval")
    qtbot.waitUntil(w.is_idle, timeout=15000)
    matrix = w.matrix
    assert matrix.criterion == "widest-interval" and w.model.by_value()
    want = planner.transition_matrix(matrix.part, matrix.options,
                                     criterion=WidestInterval(), mu=0.4)
    assert np.array_equal(np.isnan(matrix.values), np.isnan(want.values))
    assert np.allclose(matrix.values[~np.isnan(want.values)], want.values[~np.isnan(want.values)])
    # The friction now matters to the choice: a new mu replans, back to least friction too.
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        w.grid.friction.set_mu(0.1)
        w._on_friction_mu_changed(0.1)
    qtbot.waitUntil(w.is_idle, timeout=15000)
    assert w.matrix.criterion_info.mu == 0.1
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        w.grid.set_criterion("least-friction")
        w.grid.criterion_changed.emit("least-friction")
    qtbot.waitUntil(w.is_idle, timeout=15000)
    assert w.matrix.criterion == "least-friction" and not w.model.by_value()
