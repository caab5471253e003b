"""Pose names a person can say: which side of the part file a pose rests on.

A pose is named from its resting normal (the direction of gravity in the part
file's frame), against the six sides of the file's frame, because those are
the directions a designer sees in the CAD tool that drew the part:

- within :data:`ALIGNED_DEG` of a side: ``"on the base (-Z)"``, ``"on the top
  (+Z)"``, ``"on the +X side"``, ``"on the -Y side"``. *Base* is the file's -Z
  side, always with ``(-Z)`` beside it: most CAD tools draw a part standing on
  the XY plane. It is not "the biggest face" nor "the likeliest pose": those
  move from face to face as the part is edited, and a name must keep meaning
  one face. (A Y-up file, as SolidWorks writes, reads "on the -Y side".)
- tilted in the plane of two sides: ``"tilted 15° from +Y toward -Z"``,
  measured from the nearest side; at 45° between two sides ``"on the 45°
  chamfer between the base and +X"``.
- tilted otherwise: ``"tilted 25.2° from the base toward +X+Y"`` (halfway
  between two directions) or ``"tilted 25.2° from the base toward +X, 20° to
  +Y"``.
- a round rim (at least :data:`RIM_POSES` poses whose normals are all square
  to one file axis, most of them off the sides): ``"on the rim, 30° from
  +X"``, the angle about the rim's axis (about Z from +X toward +Y, about X
  from +Y toward +Z, about Y from +Z toward +X).

Names are in the file's frame, so a rigid motion of the file changes them
exactly as it changes the file's axes: a quarter turn about an axis permutes
the sides' names, a spin about Z keeps the base, the top and every angle from
them, a translation changes nothing. Angles are whole degrees where within
0.05° of one, else one decimal; where two poses would get the same name the
angles of those are given with more decimals, and as a last resort the pose's
number is added. Nothing here imports Qt.
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

__all__ = ["ALIGNED_DEG", "RIM_POSES", "describe_pose", "name_poses", "pose_names"]

ALIGNED_DEG = 0.5
"""A normal within this many degrees of a side (or of a plane of two sides) is on it:
far above float32 noise (1e-5°), far below what a designer would call a tilt."""

RIM_POSES = 8
"""Poses square to one axis that make a rim (an octagon or finer: a round edge)."""

_TIE = 1e-6
_LETTERS = "XYZ"
_MINUS = "-"  # ASCII: a name is typed and searched for as well as read


def _side(axis: int, sign: int) -> str:
    """``"+X"``, ``"-Z"``: a side of the file's frame."""
    return f"{'+' if sign > 0 else _MINUS}{_LETTERS[axis]}"


def _side_noun(axis: int, sign: int) -> str:
    """The side as a noun after "from" / "between": the base, the top, or +X."""
    if axis == 2:
        return "the base" if sign < 0 else "the top"
    return _side(axis, sign)


def _deg(value: float, digits: int) -> str:
    if digits == 0 and abs(value - round(value)) < 0.05:
        return f"{round(value):d}°"
    text = f"{value:.{max(digits, 1)}f}".rstrip("0").rstrip(".")
    return f"{text}°"


def _aligned_name(axis: int, sign: int) -> str:
    if axis == 2:
        return f"on the base ({_MINUS}Z)" if sign < 0 else "on the top (+Z)"
    return f"on the {_side(axis, sign)} side"


def _name(n: np.ndarray, digits: int) -> str:
    """The name of a pose with unit normal ``n`` (see the module's rules)."""
    a = np.abs(n)
    # The nearest side. Two sides as near (a chamfer at 45° between them) tie
    # within _TIE, well above float32 noise, so noise cannot flip the name;
    # a tie goes to Z (the base or the top), then X, then Y.
    rank = np.array([1, 2, 0])  # tie order: Z, X, Y
    near = np.flatnonzero(a >= a.max() - _TIE)
    axis = int(near[np.argmin(rank[near])])
    sign = 1 if n[axis] > 0 else -1
    theta = math.degrees(math.atan2(math.hypot(*np.delete(n, axis)), a[axis]))
    if theta <= ALIGNED_DEG:
        return _aligned_name(axis, sign)
    others = [k for k in range(3) if k != axis]
    t = n[others]  # tilt direction, in the plane square to the side
    # Which perpendicular direction the tilt leans to: the larger component.
    k_main = 0 if abs(t[0]) >= abs(t[1]) else 1
    k_other = 1 - k_main
    lean = math.degrees(math.atan2(abs(t[k_other]), abs(t[k_main])))  # 0..45
    main = (others[k_main], 1 if t[k_main] > 0 else -1)
    other = (others[k_other], 1 if t[k_other] > 0 else -1)
    frm = _side_noun(axis, sign)
    if lean <= ALIGNED_DEG:
        if abs(theta - 45.0) <= ALIGNED_DEG:
            pair = sorted([(axis, sign), main], key=lambda s: (rank[s[0]], s[1]))
            return (f"on the 45° chamfer between {_side_noun(*pair[0])} and "
                    f"{_side_noun(*pair[1])}")
        return f"tilted {_deg(theta, digits)} from {frm} toward {_side(*main)}"
    if lean >= 45.0 - ALIGNED_DEG:
        pair = sorted([main, other], key=lambda s: s[0])
        return (f"tilted {_deg(theta, digits)} from {frm} toward "
                f"{_side(*pair[0])}{_side(*pair[1])}")
    return (f"tilted {_deg(theta, digits)} from {frm} toward {_side(*main)}, "
            f"{_deg(lean, digits)} to {_side(*other)}")


def _rim_axis(normals: np.ndarray) -> tuple[int, np.ndarray] | None:
    """``(axis, mask)`` of the poses on a round rim about a file axis, or None."""
    square = math.sin(math.radians(ALIGNED_DEG))
    aligned = (np.abs(normals).max(axis=1) >= math.cos(math.radians(ALIGNED_DEG)))
    best = None
    for axis in range(3):
        mask = np.abs(normals[:, axis]) <= square
        off_sides = int((mask & ~aligned).sum())
        if (mask.sum() >= RIM_POSES and 2 * off_sides >= mask.sum()
                and (best is None or mask.sum() > best[1].sum())):
            best = (axis, mask)
    return best


def _rim_name(n: np.ndarray, axis: int, digits: int) -> str:
    u, v = (axis + 1) % 3, (axis + 2) % 3  # about Z: from +X toward +Y; about X: +Y to +Z
    phi = math.degrees(math.atan2(n[v], n[u])) % 360.0
    if phi >= 360.0 - 0.5 * 10.0 ** -max(digits, 1):
        phi = 0.0
    return f"on the rim, {_deg(phi, digits)} from +{_LETTERS[u]}"


def pose_names(normals) -> list[str]:
    """One name per pose, unique among them where the geometry allows.

    Parameters
    ----------
    normals : (m, 3) float or sequence of Pose
        Resting normals (unit, part file frame), or poses (their ``normal``).

    Returns
    -------
    list of str
        In the order given.
    """
    if len(normals) and hasattr(normals[0], "normal"):
        normals = [p.normal for p in normals]
    normals = np.asarray(normals, float).reshape(-1, 3)
    if not len(normals):
        return []
    normals = normals / np.linalg.norm(normals, axis=1, keepdims=True)
    rim = _rim_axis(normals)

    def name(i: int, digits: int) -> str:
        if rim is not None and rim[1][i]:
            return _rim_name(normals[i], rim[0], digits)
        return _name(normals[i], digits)

    names = [name(i, 0) for i in range(len(normals))]
    for digits in (2, 4):
        clash = _clashes(names)
        if not clash:
            break
        for i in clash:
            names[i] = name(i, digits)
    for i in _clashes(names):  # the same name at four decimals: say which pose
        names[i] = f"{names[i]} (#{i + 1})"
    return names


def _clashes(names: Sequence[str]) -> list[int]:
    seen: dict[str, list[int]] = {}
    for i, n in enumerate(names):
        seen.setdefault(n, []).append(i)
    return sorted(i for group in seen.values() if len(group) > 1 for i in group)


def name_poses(poses: Sequence) -> tuple:
    """``poses`` with their :attr:`planner.types.Pose.name` set (see :func:`pose_names`)."""
    poses = tuple(poses)
    return tuple(dataclasses.replace(p, name=n) for p, n in zip(poses, pose_names(poses)))


def describe_pose(pose, number, units: str = "mm") -> str:
    """One line on a pose for a tooltip: its number and name, the face it rests on,
    the COG height, how far it tips, how often it lands.

    >>> describe_pose(pose, 4)  # doctest: +SKIP
    'pose 4 on the +X side: resting on the face with outward normal (+1.000, +0.000,
    +0.000); tips over at 12.30°; 11 % of drops; COG height 0.664 mm'
    """
    n = pose.normal
    name = f" {pose.name}" if pose.name else ""
    chance = "" if pose.probability is None else f"; {100 * pose.probability:.2g} % of drops"
    return (f"pose {number}{name}: resting on the face with outward normal "
            f"({n[0]:+.3f}, {n[1]:+.3f}, {n[2]:+.3f}); tips over at "
            f"{math.degrees(pose.tip_angle):.2f}°{chance}; COG height {pose.distance:.4g} {units}")
