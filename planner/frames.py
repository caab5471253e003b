"""The table frame of a pose: where a robot programmer measures a grasp.

For a pose s the *table frame* has its origin on the table directly under the
COG, z up, and x along the part file's x axis as seen from above (its
projection onto the table; the file's y axis when x stands vertical, within
1°). The part resting on the table in pose s is the part file transformed by
:func:`to_table`: the COG goes to ``(0, 0, distance)`` and the pose normal s
(the direction of gravity in the part frame) to ``(0, 0, -1)``.

A pivot grasp s -> f in that frame: both contacts, the axis (horizontal: its
height above the table and its direction as an angle about z from x), the
jaw opening, and the swing: the part turns about the axis direction by
``swing_deg`` (signed, right-hand rule) until f points down.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["to_table", "grasp_in_table", "grasps_in_table", "REFERENCE"]

REFERENCE = ("origin on the table under the COG, z up, x along the part file's x axis "
             "projected onto the table (its y axis when x stands within 1° of vertical)")
"""The table frame in words, for reports."""

_VERTICAL = math.sin(math.radians(1.0))  # |x x up| below this: x stands vertical


def to_table(part, pose) -> np.ndarray:
    """The rigid transform part file -> table frame of ``pose``.

    Returns
    -------
    T : (4, 4) float
        ``T @ [x, y, z, 1]`` is a point of the part file in the table frame.
    """
    up = -np.asarray(pose.normal, float)
    up /= np.linalg.norm(up)
    x = np.array([1.0, 0.0, 0.0])
    if np.linalg.norm(np.cross(x, up)) < _VERTICAL:
        x = np.array([0.0, 1.0, 0.0])
    x = x - (x @ up) * up
    x /= np.linalg.norm(x)
    y = np.cross(up, x)
    rotation = np.stack([x, y, up])  # rows: the table's axes in part coordinates
    T = np.eye(4)
    T[:3, :3] = rotation
    T[:3, 3] = np.array([0.0, 0.0, pose.distance]) - rotation @ np.asarray(part.com, float)
    return T


def grasp_in_table(part, source, target, grasp, T: np.ndarray | None = None) -> dict:
    """The grasp of a cell ``source -> target`` in the table frame of ``source``.

    Parameters
    ----------
    part : Part
    source, target : Pose
    grasp : Grasp
        In the part file's frame (``Cell.grasp``).
    T : (4, 4) float, optional
        ``to_table(part, source)``, if known.

    Returns
    -------
    dict
        ``p1``, ``p2`` (contacts), ``axis`` (``height`` above the table,
        ``angle_deg`` of its direction about z from x in (-180, 180],
        ``direction``), ``opening``, ``swing_deg`` (signed, right-hand about
        ``axis.direction``) and ``lands_on`` (the target pose's id).
    """
    return grasps_in_table(part, source, [target], [grasp], T)[0]


def grasps_in_table(part, source, targets, grasps, T: np.ndarray | None = None) -> list[dict]:
    """:func:`grasp_in_table` of many cells out of one pose, in one pass (a report's
    thousands of cells: per-cell numpy calls would cost more than the whole JSON)."""
    if not len(grasps):
        return []
    T = to_table(part, source) if T is None else T
    R, t = T[:3, :3], T[:3, 3]
    p1 = np.array([g.p1 for g in grasps], float) @ R.T + t
    p2 = np.array([g.p2 for g in grasps], float) @ R.T + t
    direction = np.array([g.axis for g in grasps], float) @ R.T
    lam = np.array([g.lam for g in grasps], float)
    s = np.asarray(source.normal, float)
    f = np.array([q.normal for q in targets], float)
    # The axis line passes through com - lambda f; in the table frame it is
    # horizontal (the axis is perpendicular to s), at that point's height.
    height = ((np.asarray(part.com, float) - lam[:, None] * f) @ R.T + t)[:, 2]
    angle = np.degrees(np.arctan2(direction[:, 1], direction[:, 0]))
    opening = np.linalg.norm(p1 - p2, axis=1)
    # Gravity turns the part until f points down: about a = s x f by -angle(s, f).
    swing = -np.degrees(np.arctan2(np.linalg.norm(np.cross(s, f), axis=1), f @ s))
    rows = zip(p1.tolist(), p2.tolist(), height.tolist(), angle.tolist(),
               direction.tolist(), opening.tolist(), swing.tolist(), targets)
    return [{"p1": a, "p2": b, "axis": {"height": h, "angle_deg": ang, "direction": d},
             "opening": w, "swing_deg": sw, "lands_on": q.id}
            for a, b, h, ang, d, w, sw, q in rows]
