"""Pose numbers and changed cells across an edit."""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from planner import stable_poses, transition_matrix

from app.editing import apply_edit
from planner.identity import changed_cells, match_poses, stable_order

POCKET = {"op": "difference", "tool": {"kind": "cylinder", "radius": 1, "height": 2,
                                       "center": [1, 1, 5], "segments": 32}}
CORNER = {"op": "difference", "tool": {"kind": "box", "size": [4, 4, 4], "center": [5, 5, 5]}}


def pose(id, normal):
    n = np.asarray(normal, float)
    return SimpleNamespace(id=id, normal=n / np.linalg.norm(n))


def test_pocket_keeps_six_poses_and_numbers(box):
    old = stable_poses(box)
    new = stable_poses(apply_edit(box, POCKET))
    assert len(old) == len(new) == 6
    mapping = match_poses(old, new)
    assert sorted(mapping) == [p.id for p in new]
    assert sorted(mapping.values()) == [p.id for p in old]
    by_id = {p.id: p for p in old}
    for p in new:
        np.testing.assert_allclose(p.normal, by_id[mapping[p.id]].normal, atol=1e-9)
    numbers = stable_order(old, new)
    assert [numbers[i] for i in range(6)] == [mapping[p.id] for p in new]


def test_corner_cut_adds_a_pose(box):
    old = stable_poses(box)
    new = stable_poses(apply_edit(box, CORNER))
    assert len(new) == 7
    mapping = match_poses(old, new)
    assert len(mapping) == 6
    (added,) = [p for p in new if p.id not in mapping]
    np.testing.assert_allclose(added.normal, np.ones(3) / np.sqrt(3), atol=1e-9)
    numbers = stable_order({p.id: p.normal for p in old}, new)
    assert sorted(numbers) == list(range(1, 8))
    assert numbers[new.index(added)] == 7


def test_match_is_one_to_one_and_respects_angle():
    old = [pose(1, [0, 0, 1]), pose(2, [1, 0, 0])]
    new = [pose(1, [1, 0, 1e-3]), pose(2, [0, 0, 1]), pose(3, [0, 0, 1])]
    assert match_poses(old, new) == {2: 1}
    assert match_poses(old, new, angle=2e-3) == {1: 2, 2: 1}
    assert match_poses([], new) == {} and match_poses(old, []) == {}


def test_stable_order_never_reuses_a_vanished_number():
    old = [(1, [0, 0, 1]), (2, [1, 0, 0]), (5, [0, 1, 0])]  # 3 and 4 vanished earlier
    new = [pose(1, [0, 1, 0]), pose(2, [0, 0, -1]), pose(3, [0, 0, 1]), pose(4, [-1, 0, 0])]
    assert stable_order(old, new) == [5, 6, 1, 7]
    assert stable_order([], new) == [1, 2, 3, 4]


def test_changed_cells_synthetic():
    nan, inf = np.nan, np.inf
    old = np.array([[nan, 0.5, inf], [0.2, nan, 0.3], [0.7, 0.1, nan]])
    # New pose 1 is old 3, new 2 is old 1, new 3 is new.
    new = np.array([[nan, 0.7 + 1e-12, 0.4], [inf, nan, 0.9], [0.1, 0.2, nan]])
    mapping = {1: 3, 2: 1}
    assert changed_cells(old, new, mapping) == {(1, 3), (3, 1), (2, 3), (3, 2)}
    new[0, 1] = 0.8
    assert (1, 2) in changed_cells(old, new, mapping)
    new[1, 0] = 0.5  # old 1 -> 3 was impossible
    assert (2, 1) in changed_cells(old, new, mapping)


def test_changed_cells_after_pocket(box):
    cut = apply_edit(box, POCKET)
    old, new = transition_matrix(box), transition_matrix(cut)
    mapping = match_poses(old.poses, new.poses)
    changed = changed_cells(old, new, mapping)
    assert changed == changed_cells(old.min_mu, new.min_mu, mapping)
    assert changed_cells(old, old, {p.id: p.id for p in old.poses}) == set()
    assert all(1 <= i <= 6 and 1 <= j <= 6 and i != j for i, j in changed)
    corner = transition_matrix(apply_edit(box, CORNER))
    mapping = match_poses(old.poses, corner.poses)
    (added,) = set(p.id for p in corner.poses) - set(mapping)
    changed = changed_cells(old, corner, mapping)
    assert {(added, j) for j in range(1, 8) if j != added} <= changed
