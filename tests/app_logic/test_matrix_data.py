"""A matrix sent to the render lane comes back the same, its grasp criterion included.

The window's PDF export rebuilds the matrix in the render process from
MatrixData; a report under a non-default criterion must not say "least friction".
"""
from __future__ import annotations

import pickle

import planner
from app import plugins
from app.service.protocol import MatrixData
from tests.conftest import sample_part_path


def test_the_criterion_survives_the_trip():
    part = planner.load_part(sample_part_path("angle_block.STL"))
    criterion = plugins.grasp_criterion("widest-interval")
    matrix = planner.transition_matrix(part, criterion=criterion, mu=0.5)
    assert matrix.criterion_info.id == "widest-interval"
    data = pickle.loads(pickle.dumps(MatrixData.of(matrix)))
    back = data.matrix(part)
    assert back.criterion_info == matrix.criterion_info
    assert back.criterion_info.mu == 0.5
    assert {k: c.value for k, c in back.cells.items()} == {k: c.value for k, c in matrix.cells.items()}


def test_removed_poses_survive_the_trip():
    from planner import GripperOptions
    part = planner.load_part(sample_part_path("counter.unitsmm.STL"))
    matrix = planner.transition_matrix(part, GripperOptions(min_tip_angle=2.0))
    assert len(matrix.removed_poses) == 62 and len(matrix.poses) == 2
    back = pickle.loads(pickle.dumps(MatrixData.of(matrix))).matrix(part)
    assert [p.id for p in back.removed_poses] == [p.id for p in matrix.removed_poses]
