"""The cell overlay's jaws and swing arrow, checked against the physics they draw.

The jaws must sit at the contacts, outside the part along the axis, hang from
above in the start pose and stay above the table; the swing arrow must turn, in
the table frame of the start pose, by the rotation that brings the target pose
down: rotating the target normal by the arrow's own angle (measured from its
points, not read from the code that made it) must point it along gravity. Parts:
the bundled angle block, and generated parts rotated, moved far from the origin
and jittered with float32 noise. Tolerances are relative to the part's size.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import planner
from app.render import scene
from planner.frames import grasp_in_table, to_table
from tests.generated import generated_parts

ROOT = Path(__file__).resolve().parents[2]
REL = 1e-9  # geometry tolerance, times the part's size
CELLS_PER_PART = 12


def _parts():
    out = [("angle_block", planner.load_part(ROOT / "resources/parts/angle_block.STL"))]
    rng = np.random.default_rng(9)
    for name, vertices, triangles in generated_parts({"l_bracket": 1, "star_prism": 1,
                                                      "stepped_shaft": 1}):
        if not name.endswith("-rot"):
            continue
        scale = float(np.ptp(vertices, axis=0).max())
        far = vertices + rng.uniform(-1, 1, 3) * 1e3 * scale  # far from the file origin
        jittered = far.astype(np.float32).astype(float)  # an STL's float32 coordinates
        out.append((name + "-far-f32", planner.make_part(jittered, triangles, source=name)))
    return out


PARTS = _parts()


@pytest.fixture(scope="module", params=[name for name, _ in PARTS])
def planned(request):
    part = dict(PARTS)[request.param]
    matrix = planner.transition_matrix(part)
    cells = [c for _, c in sorted(matrix.cells.items()) if c.grasp is not None]
    assert cells, "a test part without a single grasp checks nothing"
    step = max(1, len(cells) // CELLS_PER_PART)
    return matrix, cells[::step][:CELLS_PER_PART]


def _world(T, points):
    return np.asarray(points, float) @ T[:3, :3].T + T[:3, 3]


def _signed_angle(u, v, axis) -> float:
    """Angle from u to v about the unit ``axis`` (right hand), in (-pi, pi]."""
    return float(np.arctan2(axis @ np.cross(u, v), u @ v))


def test_jaws_sit_at_the_contacts_and_hang_from_above(planned):
    matrix, cells = planned
    part = matrix.part
    scale = float(part.scale)
    poses = {p.id: p for p in matrix.poses}
    for cell in cells:
        overlay = scene.cell_overlay(part, matrix, cell)
        T = to_table(part, poses[cell.source])
        g = cell.grasp
        fingers = _world(T, overlay["jaws"].points).reshape(2, 8, 3)
        assert overlay["jaws"].n_cells == 12
        d = T[:3, :3] @ np.asarray(g.axis, float)  # the axis in the table frame
        assert abs(d[2]) < 1e-9, "the grasp axis is horizontal in its start pose"
        across = np.cross((0.0, 0.0, 1.0), d)
        part_top = float(_world(T, part.vertices)[:, 2].max())
        for finger, contact, outward in ((fingers[0], g.p1, d), (fingers[1], g.p2, -d)):
            c = _world(T, contact)
            along = (finger - c) @ outward
            # The pad faces the contact from outside, a small gap off it.
            assert along.min() > 0
            assert along.min() < 0.01 * scale
            assert along.max() - along.min() > 0.01 * scale
            # Centred on the contact across the axis, spanning its height.
            side = (finger - c) @ across
            assert abs(side.min() + side.max()) < REL * scale * 1e3
            assert finger[:, 2].min() < c[2] < finger[:, 2].max()
            # From above the part down to the contact, never into the table.
            assert finger[:, 2].max() > part_top
            assert finger[:, 2].min() >= -REL * scale
            # Vertical: its eight corners stand on four points of the table.
            footprint = np.unique(np.round(finger[:, :2] / (1e-6 * scale)), axis=0)
            assert len(footprint) == 4


def test_swing_arrow_turns_the_target_pose_down(planned):
    matrix, cells = planned
    part = matrix.part
    scale = float(part.scale)
    poses = {p.id: p for p in matrix.poses}
    for cell in cells:
        source, target = poses[cell.source], poses[cell.target]
        overlay = scene.cell_overlay(part, matrix, cell)
        swing = overlay["swing"]
        T = to_table(part, source)
        points = _world(T, swing.points)
        lines = np.asarray(swing.lines)
        arc = points[lines[1:1 + lines[0]]]
        # The axis line in the table frame, through both contacts.
        p1, p2 = _world(T, cell.grasp.p1), _world(T, cell.grasp.p2)
        d = (p1 - p2) / np.linalg.norm(p1 - p2)
        foot = p2 + np.outer((arc - p2) @ d, d)
        radial = arc - foot
        radius = np.linalg.norm(radial, axis=1)
        # A circle about the axis, in one plane across it, above the axis.
        np.testing.assert_allclose(radius, radius[0], atol=1e-9 * scale)
        assert np.ptp((arc - p2) @ d) < 1e-9 * scale
        assert radial[:, 2].min() > -1e-9 * scale
        angle = _signed_angle(radial[0], radial[-1], d)
        # The physics: turning the part by the arrow's angle about its axis puts the
        # target pose's face down (its normal along gravity, -z).
        f_world = T[:3, :3] @ np.asarray(target.normal, float)
        turned = Rotation.from_rotvec(d * angle).apply(f_world)
        np.testing.assert_allclose(turned, (0.0, 0.0, -1.0), atol=1e-7)
        # And the table-frame numbers say the same (angle and sense).
        numbers = grasp_in_table(part, source, target, cell.grasp)
        expected = np.radians(numbers["swing_deg"]) * np.sign(
            np.asarray(numbers["axis"]["direction"]) @ d)
        assert angle == pytest.approx(expected, abs=1e-7)
        # The head points on along the turn, past the arc's end.
        apex = points[len(arc) + 16]
        head_foot = p2 + ((apex - p2) @ d) * d
        assert np.sign(_signed_angle(radial[-1], apex - head_foot, d)) == np.sign(angle)


def test_swing_arrow_sense_follows_the_angle():
    # Independent of any part: the same arc for +40 and -40 degrees runs opposite ways.
    a, up = np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    for deg in (40.0, -40.0, 170.0, -5.0):
        arrow = scene.swing_arrow((0.0, 0.0, 0.0), a, up, deg, 1.0)
        lines = np.asarray(arrow.lines)
        arc = arrow.points[lines[1:1 + lines[0]]]
        assert _signed_angle(arc[0], arc[-1], a) == pytest.approx(np.radians(deg), abs=1e-9)
        # Centred on "up": the arc's middle point is straight above the centre.
        np.testing.assert_allclose(arc[len(arc) // 2], up, atol=1e-12)


def test_no_grasp_no_overlay():
    part = planner.load_part(ROOT / "resources/parts/angle_block.STL")
    matrix = planner.transition_matrix(part)
    empty = next(c for c in matrix.cells.values() if c.grasp is None)
    assert scene.cell_overlay(part, matrix, empty) == {}


def test_legend_names_every_overlay_part():
    from app.gui.widgets.viewport import OVERLAY_NAMES

    names = [name for name, _, _ in scene.OVERLAY_LEGEND]
    assert sorted(names) == sorted(OVERLAY_NAMES)
    assert all(name in scene.PALETTE for name in names)
