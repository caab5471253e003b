"""Grasps in the robot's frame: the table frame of a pose, checked by geometry alone."""
from __future__ import annotations

import math

import numpy as np
import pytest

import planner
from planner.frames import grasp_in_table, to_table
from tests.conftest import sample_part_path
from tests.generated import generated_parts


def _rotation(axis, angle):
    """Right-hand rotation by ``angle`` (radians) about unit ``axis`` (Rodrigues)."""
    k = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _parts():
    out = [planner.load_part(sample_part_path(name))
           for name in ("angle_block.STL", "featuretype.STL", "idler_riser.STL")]
    for _, v, t in generated_parts({"l_bracket": 1, "star_prism": 1, "u_shape": 1}):
        out.append(planner.make_part(v, t))
    return out


PARTS = _parts()


@pytest.mark.parametrize("part", PARTS, ids=lambda p: p.source or "generated")
def test_the_part_rests_on_the_table(part):
    """COG to (0, 0, distance), the normal to -z, every vertex on or above the table."""
    eps = part.tol.planar * part.scale * 10
    for pose in planner.stable_poses(part):
        T = to_table(part, pose)
        R = T[:3, :3]
        np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)
        np.testing.assert_allclose(R @ part.com + T[:3, 3], [0, 0, pose.distance], atol=eps)
        np.testing.assert_allclose(R @ pose.normal, [0, 0, -1], atol=1e-12)
        z = (np.asarray(part.vertices) @ R.T + T[:3, 3])[:, 2]
        assert z.min() == pytest.approx(0.0, abs=eps)
        # x: the file's x axis seen from above (or its y where x stands vertical).
        x_file = np.array([1.0, 0, 0]) if abs(pose.normal[0]) < 0.9998 else np.array([0, 1.0, 0])
        assert R[0] @ x_file > 0 and abs(R[1] @ x_file) < 1e-12


@pytest.mark.parametrize("part", PARTS, ids=lambda p: p.source or "generated")
def test_grasps_in_the_table_frame(part):
    """Contacts on a horizontal axis at its height; the swing sets the part down on f."""
    matrix = planner.transition_matrix(part)
    poses = {p.id: p for p in matrix.poses}
    eps = part.tol.planar * part.scale * 10
    checked = 0
    for (s, f), cell in matrix.cells.items():
        if cell.grasp is None:
            continue
        g = grasp_in_table(part, poses[s], poses[f], cell.grasp)
        T = to_table(part, poses[s])
        R = T[:3, :3]
        np.testing.assert_allclose(g["p1"], R @ cell.grasp.p1 + T[:3, 3], atol=eps)
        assert g["axis"]["direction"][2] == pytest.approx(0.0, abs=1e-9)  # horizontal
        assert g["p1"][2] == pytest.approx(g["axis"]["height"], abs=eps)
        assert g["p2"][2] == pytest.approx(g["axis"]["height"], abs=eps)
        assert g["opening"] == pytest.approx(cell.grasp.opening, rel=1e-9, abs=eps)
        d = g["axis"]["direction"]
        assert math.degrees(math.atan2(d[1], d[0])) == pytest.approx(g["axis"]["angle_deg"])
        # Turned by swing_deg about the axis, the target normal points down.
        turn = _rotation(d, math.radians(g["swing_deg"]))
        np.testing.assert_allclose(turn @ (R @ poses[f].normal), [0, 0, -1], atol=1e-9)
        assert g["lands_on"] == f
        checked += 1
    assert checked


def test_plan_json_has_poses_and_grasps_in_the_table_frame(tmp_path):
    from planner.report import plan_report

    part = PARTS[0]
    matrix = planner.transition_matrix(part)
    report = plan_report(matrix, None)
    assert "table" in report["table_frame"] or "COG" in report["table_frame"]
    for pose, data in zip(matrix.poses, report["stable_poses"]):
        np.testing.assert_allclose(np.array(data["to_table"]), to_table(part, pose))
    grasps = [c["grasp"] for c in report["cells"] if c["grasp"] is not None]
    assert grasps and all({"p1", "p2", "axis", "opening", "swing_deg", "lands_on"}
                          <= set(g["table"]) for g in grasps)
