"""The plan panel says why there is no plan, and what would give one (issue 9)."""
from __future__ import annotations

import pytest

import planner
from app.gui.widgets.plan_panel import PlanPanel
from planner import GripperOptions
from tests.conftest import sample_part_path


@pytest.fixture(scope="module")
def part():
    return planner.load_part(sample_part_path("angle_block.STL"))


def _advice(qtbot, matrix, mu, a, b):
    panel = PlanPanel()
    qtbot.addWidget(panel)
    panel.set_matrix(matrix, {p.id: p.id for p in matrix.poses}, mu)
    panel.start.setCurrentIndex(panel.start.findData(a))
    panel.goal.setCurrentIndex(panel.goal.findData(b))
    assert (a, b) not in matrix.plans(mu)  # the case is one without a plan
    return panel.summary.text()


def test_too_little_friction_says_how_much_would_do(qtbot, part):
    m = planner.transition_matrix(part)
    text = _advice(qtbot, m, 0.0, 1, 4)
    need = m.cells[(1, 4)].min_mu
    assert f"The direct grasp needs μ ≥ {need:.2f}" in text
    assert f"With more friction: {len(m.plans(None)[(1, 4)].steps)} grasp(s)" in text


def test_opposite_faces_are_named(qtbot, part):
    m = planner.transition_matrix(part)
    parallel = next(k for k, c in m.cells.items() if c.parallel and k not in m.plans(0.0))
    assert "opposite faces" in _advice(qtbot, m, 0.0, *parallel)


def test_a_limit_that_rules_it_out_is_named(qtbot, part):
    m = planner.transition_matrix(part, GripperOptions(max_opening=1.0))
    text = _advice(qtbot, m, 0.5, 1, 2)
    assert "excluded by the max jaw opening" in text
    assert "Loosen the gripper limits" in text
