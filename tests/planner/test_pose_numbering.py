"""planner.identity.PoseNumbering: display numbers survive edits, and a number means one face."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from planner.identity import PoseNumbering


def poses(*normals):
    return [SimpleNamespace(id=i + 1, normal=np.asarray(n, float)) for i, n in enumerate(normals)]


X, Y, Z, NZ = (1, 0, 0), (0, 1, 0), (0, 0, 1), (0, 0, -1)


def test_numbers_follow_normals_not_ids():
    numbering = PoseNumbering()
    assert numbering.number(poses(X, Y, Z)) == {1: 1, 2: 2, 3: 3}
    # After an edit the planner orders the poses differently and one is new.
    after = poses(Z, NZ, X)
    assert numbering.number(after) == {1: 3, 2: 4, 3: 1}
    assert numbering.labels == {1: 3, 2: 4, 3: 1}
    assert numbering.pose(after, 4) is after[1] and numbering.pose(after, 2) is None
    assert numbering.ids() == {3: 1, 4: 2, 1: 3}


def test_a_vanished_number_comes_back_with_its_face_and_reset_forgets():
    numbering = PoseNumbering()
    numbering.number(poses(X, Y))
    numbering.number(poses(X))          # Y vanished: its number is not reused
    assert numbering.number(poses(X, Z)) == {1: 1, 2: 3}
    assert numbering.number(poses(Y, X)) == {1: 2, 2: 1}  # undo: Y is 2 again
    numbering.reset()
    assert numbering.labels == {} and numbering.number(poses(Z)) == {1: 1}
