"""Geometry shared by the 3-D viewport and the PDF reports.

Pure pyvista + numpy, never Qt: the GUI and the headless report build the very
same meshes from here, so what a designer sees on screen is what goes on paper.

Frames
------
Everything is built in the *part file frame* (the coordinates of the mesh file,
the frame the planner reports grasps in). :func:`pose_transform` gives the 4x4
matrix that puts the part on the table in a stable pose; apply it to the part
and to its overlays alike (``mesh.transform(T, inplace=False)``).

Colour scale
------------
:func:`friction_color` maps a minimum friction coefficient to the *viridis*
colormap (perceptually uniform, colour-blind safe, readable in greyscale):
dark blue-purple for ``mu = 0`` through teal and green to yellow at
``mu_max`` (1.5 by default) and above. Cells without a grasp are light grey
(:data:`NO_GRASP_COLOR`). The same table is used on screen and on paper.

Overlay colours
---------------
:data:`PALETTE` names the colour of every part of a picture (part, outline,
table, COG, grasp plane, the two fingers' envelopes, contacts, grasp axis).
The viewport and the off-screen renderer both read it, so a red envelope on
screen is a red envelope in the report; only sizes and opacities differ
between the two media.
"""
from __future__ import annotations

import math
from types import MappingProxyType

import numpy as np
import pyvista as pv

__all__ = [
    "pose_transform", "part_polydata", "table_polydata", "cog_marker", "cell_overlay",
    "friction_color", "text_color", "FRICTION_LEGEND", "FRICTION_MU_MAX", "NO_GRASP_COLOR",
    "VIRIDIS", "PALETTE",
]

# Matplotlib's viridis sampled at 9 evenly spaced points; linear interpolation
# between them stays within about 1% of the full 256-entry table, and keeps
# matplotlib (not a dependency) out of the picture.
VIRIDIS = np.array([
    (0.267004, 0.004874, 0.329415),
    (0.282623, 0.140926, 0.457517),
    (0.229739, 0.322361, 0.545706),
    (0.172719, 0.448791, 0.557885),
    (0.127568, 0.566949, 0.550556),
    (0.157851, 0.683765, 0.501686),
    (0.369214, 0.788888, 0.382914),
    (0.678489, 0.863742, 0.189503),
    (0.993248, 0.906157, 0.143936),
])

FRICTION_MU_MAX = 1.5
"""Top of the colour scale: friction numbers at or above it share the last colour."""

NO_GRASP_COLOR = (0.85, 0.85, 0.85)
"""Light grey: no exact pivot grasp in this cell (at any friction)."""


PALETTE = MappingProxyType({
    "part": (0.72, 0.76, 0.82),         # light steel: neutral under the viridis overlays
    "edges": (0.25, 0.27, 0.30),        # outline, dark enough to read as a drawing
    # A notch darker than the viewport's background (#e6ebf0), so the floor shows on
    # screen as well as on white paper.
    "table": (0.80, 0.83, 0.86),
    "cog": (0.84, 0.20, 0.42),          # crimson: apart from the black axis and the fingers
    "plane": (0.98, 0.85, 0.30),        # pale yellow grasp half-plane (translucent)
    "envelope_p1": (0.85, 0.15, 0.10),  # finger coming from +axis: red
    "envelope_p2": (0.10, 0.35, 0.85),  # finger coming from -axis: blue
    "contacts": (1.0, 0.60, 0.0),       # recommended contacts: orange disks
    "axis": (0.1, 0.1, 0.1),            # grasp axis: near black
})
"""RGB in [0, 1] of each part of a picture, by the name of its actor.

Read-only (a mapping proxy): a widget that changed it would change the report.
"""


def friction_color(mu: float | None, mu_max: float = FRICTION_MU_MAX) -> tuple[float, float, float]:
    """Colour of a minimum friction number on the shared viridis scale.

    Parameters
    ----------
    mu : float or None
        Minimum friction coefficient of a cell; ``None``, ``inf`` or ``nan``
        mean "no grasp".
    mu_max : float
        Friction at the top of the scale; larger values are clamped to it.

    Returns
    -------
    rgb : tuple of 3 floats in [0, 1]
    """
    if mu is None or not math.isfinite(mu):
        return NO_GRASP_COLOR
    x = min(max(float(mu) / float(mu_max), 0.0), 1.0) * (len(VIRIDIS) - 1)
    k = min(int(x), len(VIRIDIS) - 2)
    w = x - k
    rgb = (1.0 - w) * VIRIDIS[k] + w * VIRIDIS[k + 1]
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]))


def text_color(rgb) -> tuple[float, float, float]:
    """Black or white, whichever reads better on background ``rgb``.

    Uses the relative luminance of sRGB (WCAG): the dark end of viridis needs
    white text, the bright end black.
    """
    def lin(c):
        return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4
    r, g, b = (lin(float(c)) for c in rgb[:3])
    luminance = 0.2126 * r + 0.7152 * g + 0.0722 * b
    return (0.0, 0.0, 0.0) if luminance > 0.18 else (1.0, 1.0, 1.0)


FRICTION_LEGEND = tuple((mu, friction_color(mu)) for mu in (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5))
"""Legend ticks ``(mu, rgb)``; the last tick stands for ``mu >= FRICTION_MU_MAX``."""


# ---------------------------------------------------------------------------
# Transforms and meshes
# ---------------------------------------------------------------------------

def pose_transform(part, pose) -> np.ndarray:
    """Part file frame -> world frame with the part resting in ``pose``.

    The world frame is the planner's table frame (:func:`planner.frames.to_table`),
    so the pictures show the part as the grasp numbers (JSON, PDF, Grasp dock)
    measure it: the pose normal maps to -z, the COG lies above the origin at
    height ``pose.distance``, and the part file's x axis, seen from above, is +x.

    Parameters
    ----------
    part : planner.Part
    pose : planner.Pose

    Returns
    -------
    T : (4, 4) float ndarray
        Homogeneous transform, ``world = T @ [x, y, z, 1]``.
    """
    from planner.frames import to_table

    return to_table(part, pose)


def part_polydata(part) -> pv.PolyData:
    """The part's triangles in the file frame."""
    tri = np.asarray(part.triangles, dtype=np.int64)
    faces = np.hstack([np.full((len(tri), 1), 3, dtype=np.int64), tri]).ravel()
    return pv.PolyData(np.asarray(part.vertices, float), faces)


def table_polydata(part, size_factor: float = 1.6) -> pv.PolyData:
    """A square table patch at z = 0 centred under the COG, in the world frame.

    Its side is ``size_factor`` times the part's bounding-box diagonal, so the
    part fits on it in every pose.
    """
    side = float(size_factor) * float(part.scale)
    return pv.Plane(center=(0.0, 0.0, 0.0), direction=(0.0, 0.0, 1.0),
                    i_size=side, j_size=side, i_resolution=1, j_resolution=1)


def cog_marker(part, transform=None) -> pv.PolyData:
    """A small sphere at the COG (radius 2% of the part size).

    ``transform`` (4x4), when given, places it in the world frame; otherwise it
    is in the part file frame like the other builders.
    """
    center = np.asarray(part.com, float)
    if transform is not None:
        center = (np.asarray(transform, float) @ np.append(center, 1.0))[:3]
    return pv.Sphere(radius=0.02 * float(part.scale), center=center,
                     theta_resolution=16, phi_resolution=12)


def _poses_by_id(matrix_or_poses):
    poses = getattr(matrix_or_poses, "poses", matrix_or_poses)
    return {p.id: p for p in poses}


def _lines(points: np.ndarray) -> pv.PolyData:
    """Independent line segments, ``points`` of shape (n, 2, 3)."""
    points = np.asarray(points, float).reshape(-1, 2, 3)
    n = len(points)
    if not n:
        return pv.PolyData()
    lines = np.hstack([np.full((n, 1), 2), np.arange(2 * n).reshape(n, 2)]).ravel()
    return pv.PolyData(points.reshape(-1, 3), lines=lines)


def _disks(centers, normal, radius: float, n: int = 24) -> pv.PolyData:
    """Flat disks (triangle fans) facing ``normal``, one per centre.

    Built with numpy: ``pv.Disc`` + ``merge`` cost ~9 ms per cell, which
    dominated the report's thousands of small pictures.
    """
    normal = np.asarray(normal, float)
    normal = normal / np.linalg.norm(normal)
    u = np.cross(normal, (1.0, 0.0, 0.0))
    if np.linalg.norm(u) < 0.1:
        u = np.cross(normal, (0.0, 1.0, 0.0))
    u /= np.linalg.norm(u)
    v = np.cross(normal, u)
    phi = np.linspace(0.0, 2.0 * np.pi, n, endpoint=False)
    ring = radius * (np.cos(phi)[:, None] * u + np.sin(phi)[:, None] * v)
    points, faces = [], []
    for k, c in enumerate(np.asarray(centers, float)):
        base = k * (n + 1)
        points.append(c[None, :])
        points.append(c + ring)
        i = np.arange(n)
        faces.append(np.column_stack([np.full(n, 3), np.full(n, base),
                                      base + 1 + i, base + 1 + (i + 1) % n]))
    return pv.PolyData(np.vstack(points), faces=np.vstack(faces).ravel())


def cell_overlay(part, matrix_or_poses, cell) -> dict[str, pv.PolyData]:
    """Overlays of one cell (Fig. 6-9 of the paper), in the part file frame.

    Parameters
    ----------
    part : planner.Part
    matrix_or_poses : planner.TransitionMatrix or sequence of planner.Pose
        Where the target pose's normal ``f`` comes from.
    cell : planner.Cell

    Returns
    -------
    dict of str -> pyvista.PolyData
        ``"plane"``: the grasp half-plane patch {com - lambda f + t a},
        lambda in [0, lambda_max], t across the part;
        ``"envelope_p1"``, ``"envelope_p2"``: the accessible envelopes as line
        segments (one per lambda interval) for the finger from +a and from -a;
        ``"contacts"``: two disks at the recommended grasp's contacts, facing
        along the axis; ``"axis"``: the grasp axis through both contacts,
        extended 15% of the part size each side. Empty for a cell without a
        grasp. Transform with :func:`pose_transform` of ``cell.source``.
    """
    if cell.grasp is None or cell.axis is None or not cell.intervals:
        return {}
    from planner import (
        envelope_segments,  # the planner is the one source of the geometry
    )

    poses = _poses_by_id(matrix_or_poses)
    f = np.asarray(poses[cell.target].normal, float)
    a = np.asarray(cell.axis, float)
    com = np.asarray(part.com, float)
    scale = float(part.scale)
    rel = np.asarray(part.vertices, float) - com

    # The plane patch covers the part's extent in plane coordinates plus a
    # small border, so it reads as "the plane the axis sweeps" without
    # swallowing the picture.
    lam_max = max(float(np.max(-(rel @ f))), 0.0) + 0.05 * scale
    t = rel @ a
    border = 0.08 * scale
    t0, t1 = float(t.min()) - border, float(t.max()) + border
    corners = np.array([com + t0 * a, com + t1 * a,
                        com + t1 * a - lam_max * f, com + t0 * a - lam_max * f])
    plane = pv.PolyData(corners, faces=np.array([4, 0, 1, 2, 3]))

    seg = envelope_segments(part, cell)  # (n, finger, 2, 3)
    out = {
        "plane": plane,
        "envelope_p1": _lines(seg[:, 0]),
        "envelope_p2": _lines(seg[:, 1]),
    }
    g = cell.grasp
    p1, p2 = np.asarray(g.p1, float), np.asarray(g.p2, float)
    radius = 0.055 * scale
    # Disks lifted a hair off the surface along the axis, outward, so they are
    # not z-fighting with the face they sit on.
    lift = 0.002 * scale
    out["contacts"] = _disks([p1 + lift * a, p2 - lift * a], a, radius)
    ext = 0.15 * scale
    direction = p1 - p2
    length = float(np.linalg.norm(direction))
    direction = direction / length if length > 0 else a
    # float64 points (pv.Line would store float32: 1e-8 relative error)
    out["axis"] = _lines(np.array([[p2 - ext * direction, p1 + ext * direction]]))
    return out
