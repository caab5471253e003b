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

from planner.capture_view import pose_color  # one colour per pose, in every picture

__all__ = [
    "pose_transform", "part_polydata", "table_polydata", "cog_marker", "cell_overlay",
    "friction_color", "text_color", "FRICTION_LEGEND", "FRICTION_MU_MAX", "NO_GRASP_COLOR",
    "VIRIDIS", "PALETTE", "OVERLAY_LEGEND", "JAW_SIZE", "jaw_boxes", "swing_arrow",
    "pose_color", "capture_overlay", "capture_swing", "swing_rotation",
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
    "jaws": (0.36, 0.40, 0.47),         # the two fingers: gripper steel, darker than the part
    "swing": (0.05, 0.62, 0.35),        # the swing arrow: green, apart from every other overlay
})
"""RGB in [0, 1] of each part of a picture, by the name of its actor.

Read-only (a mapping proxy): a widget that changed it would change the report.
"""

OVERLAY_LEGEND = (
    ("plane", "grasp plane", "pale yellow"),
    ("envelope_p1", "envelope of the finger from +axis", "red"),
    ("envelope_p2", "envelope of the finger from \u2212axis", "blue"),
    ("contacts", "contacts", "orange"),
    ("jaws", "jaws", "grey"),
    ("axis", "grasp axis", "black"),
    ("swing", "swing", "green"),
)
"""``(overlay name, label, colour in words)`` of a cell's overlay, in drawing order: the
viewport's legend and the report's caption, both in :data:`PALETTE`'s colours."""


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
        along the axis; ``"jaws"``: the two fingers (:func:`jaw_boxes`), one
        outside each contact, hanging from above in the start pose;
        ``"axis"``: the grasp axis through both contacts, extended 15% of the
        part size each side; ``"swing"``: an arc about the axis beyond the
        +axis finger with an arrowhead (:func:`swing_arrow`), spanning the swing
        angle in its sense (:func:`planner.frames.grasp_in_table`). Empty for a
        cell without a grasp. Transform with :func:`pose_transform` of
        ``cell.source``.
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
    source, target = poses[cell.source], poses[cell.target]
    out["jaws"] = jaw_boxes(part, source, g)
    from planner.frames import grasp_in_table

    swing = grasp_in_table(part, source, target, g)["swing_deg"]
    centre = p1 + (JAW_SIZE["gap"] + JAW_SIZE["thickness"] + 0.05) * scale * a
    out["swing"] = swing_arrow(centre, a, -np.asarray(source.normal, float), swing,
                               JAW_SIZE["swing_radius"] * scale)
    return out


JAW_SIZE = MappingProxyType({
    "width": 0.10,         # across the axis, horizontal
    "thickness": 0.035,    # along the axis
    "below": 0.04,         # how far the tip reaches below the contact
    "above": 0.06,         # how far the finger rises above the part's top
    "gap": 0.004,          # off the contact, outward: the pad and the disk do not z-fight
    "swing_radius": 0.14,  # of the swing arrow's arc
})
"""Finger and swing-arrow proportions, in units of the part's size (``part.scale``).

The gripper limits (:class:`planner.GripperOptions`) give no finger size, so the
fingers are drawn to the part's scale: they say where the jaws touch and from
which side, not how big a real finger is."""


_BOX_CORNERS = np.array([[i >> 2 & 1, i >> 1 & 1, i & 1] for i in range(8)], float)
_BOX_QUADS = np.array([[0, 1, 3, 2], [4, 6, 7, 5], [0, 4, 5, 1],
                       [2, 3, 7, 6], [0, 2, 6, 4], [1, 5, 7, 3]])


def jaw_boxes(part, source, grasp) -> pv.PolyData:
    """The two fingers of ``grasp`` in the start pose ``source``, part file frame.

    Each finger is a box outside its contact: its pad (the face towards the
    part) lies ``JAW_SIZE["gap"]`` off the contact along the axis, it is
    ``thickness`` thick along the axis and ``width`` wide across it, and it runs
    from ``below`` under the contact (never under the table) up to ``above``
    over the part's highest point: a parallel-jaw finger coming from above.
    Finger 1 (the one from +axis) touches ``grasp.p1``.

    Returns
    -------
    pyvista.PolyData
        12 quads: finger 1's six faces, then finger 2's.
    """
    scale = float(part.scale)
    a = np.asarray(grasp.axis, float)
    a = a / np.linalg.norm(a)
    up = -np.asarray(source.normal, float)
    up = up - (up @ a) * a  # the axis is horizontal in its start pose; guard rounding
    up /= np.linalg.norm(up)
    across = np.cross(a, up)
    com = np.asarray(part.com, float)
    # Heights above the table in the start pose: the COG is at source.distance.
    heights = (np.asarray(part.vertices, float) - com) @ up + float(source.distance)
    top = float(heights.max()) + JAW_SIZE["above"] * scale
    half = 0.5 * JAW_SIZE["width"] * scale
    points, quads = [], []
    for k, (p, out) in enumerate(((grasp.p1, a), (grasp.p2, -a))):
        p = np.asarray(p, float)
        h = float((p - com) @ up) + float(source.distance)
        bottom = max(h - JAW_SIZE["below"] * scale, 0.01 * scale)
        base = p + (bottom - h) * up + JAW_SIZE["gap"] * scale * out - half * across
        edges = np.stack([JAW_SIZE["thickness"] * scale * out, 2 * half * across,
                          (top - bottom) * up])
        points.append(base + _BOX_CORNERS @ edges)
        quads.append(_BOX_QUADS + 8 * k)
    faces = np.hstack([np.full((12, 1), 4), np.vstack(quads)]).ravel()
    return pv.PolyData(np.vstack(points), faces=faces)


def swing_arrow(centre, axis, up, swing_deg: float, radius: float,
                n: int = 48) -> pv.PolyData:
    """A curved arrow about ``axis`` through ``centre``, turning by ``swing_deg``.

    The arc lies in the plane through ``centre`` perpendicular to ``axis``, at
    ``radius``, centred on the direction ``up`` (so it stays above the axis for
    any swing under 180 degrees), and runs from angle ``-swing/2`` to
    ``+swing/2`` about ``axis`` (right hand); the arrowhead, a cone at the end,
    points along the turn. Any frame: build it in the part's and transform it
    with the part.

    Returns
    -------
    pyvista.PolyData
        One polyline (the arc, ``n`` + 1 points) and the cone's triangles.
    """
    centre = np.asarray(centre, float)
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    up = np.asarray(up, float)
    up = up - (up @ a) * a
    up /= np.linalg.norm(up)
    side = np.cross(a, up)  # +90 degrees from up about a
    phi = np.radians(float(swing_deg)) * np.linspace(-0.5, 0.5, n + 1)
    arc = centre + radius * (np.cos(phi)[:, None] * up + np.sin(phi)[:, None] * side)
    # Arrowhead: a cone from the arc's end along the tangent of the turn.
    sense = 1.0 if swing_deg >= 0 else -1.0
    end = arc[-1] - centre
    tangent = sense * np.cross(a, end)
    tangent /= np.linalg.norm(tangent)
    length = 0.32 * radius
    ring_u = end / np.linalg.norm(end)
    ring_v = np.cross(tangent, ring_u)
    m = 16
    theta = np.linspace(0.0, 2.0 * np.pi, m, endpoint=False)
    ring = arc[-1] + 0.38 * length * (np.cos(theta)[:, None] * ring_u
                                      + np.sin(theta)[:, None] * ring_v)
    apex = arc[-1] + length * tangent
    i = np.arange(m)
    first = len(arc)
    cone = np.column_stack([np.full(m, 3), first + i, first + (i + 1) % m, np.full(m, first + m)])
    base = np.column_stack([np.full(m, 3), first + (i + 1) % m, first + i,
                            np.full(m, first + m + 1)])
    points = np.vstack([arc, ring, apex[None], arc[-1][None]])
    lines = np.concatenate([[len(arc)], np.arange(len(arc))])
    return pv.PolyData(points, faces=np.vstack([cone, base]).ravel(), lines=lines)


def swing_rotation(axis, angle: float) -> np.ndarray:
    """``(3, 3)`` rotation by ``angle`` (radians, right hand) about the unit ``axis``."""
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


def capture_swing(source, grasp) -> tuple[np.ndarray, float]:
    """The swing of a capturing grasp, part file frame: ``(axis, angle)``.

    Gravity turns the part about the grasp axis until ``grasp.q`` points down:
    a rotation ``M`` of the part frame with ``M q = s``, ``M`` =
    :func:`swing_rotation` ``(axis, angle)``; ``angle`` is ``-angle(s, q)`` about
    ``grasp.axis`` (= s x q / |s x q|), as :func:`planner.frames.grasp_in_table`
    signs an exact pivot's swing about s x f.
    """
    s = np.asarray(source.normal, float)
    q = np.asarray(grasp.q, float)
    a = np.asarray(grasp.axis, float)
    a = a / np.linalg.norm(a)
    angle = float(np.arctan2(np.cross(q, s) @ a, q @ s))   # turns q onto s
    return a, angle


def capture_overlay(part, poses, cell) -> dict[str, pv.PolyData]:
    """Overlays of a capturing cell (``planner.types.CapturingCell``), part file frame.

    Like :func:`cell_overlay` (``"contacts"``, ``"axis"``, ``"jaws"``,
    ``"swing"``; a capturing grasp has no envelopes or grasp plane), plus
    ``"ghost"``: the part as it hangs after the swing, gravity along ``grasp.q``,
    turned about the grasp axis and lifted just clear of the table (with its axis
    drawn through it), given in the start pose's part frame so that it is placed
    with :func:`pose_transform` of ``cell.source`` like the rest. Empty for a cell
    without a grasp.
    """
    g = getattr(cell, "grasp", None)
    if g is None:
        return {}
    by_id = _poses_by_id(poses)
    source = by_id[cell.source]
    scale = float(part.scale)
    a, angle = capture_swing(source, g)
    p1, p2 = np.asarray(g.p1, float), np.asarray(g.p2, float)
    out = {"contacts": _disks([p1 + 0.002 * scale * a, p2 - 0.002 * scale * a], a,
                              0.055 * scale)}
    ext = 0.15 * scale
    direction = p1 - p2
    length = float(np.linalg.norm(direction))
    direction = direction / length if length > 0 else a
    out["axis"] = _lines(np.array([[p2 - ext * direction, p1 + ext * direction]]))
    out["jaws"] = jaw_boxes(part, source, g)
    centre = p1 + (JAW_SIZE["gap"] + JAW_SIZE["thickness"] + 0.05) * scale * a
    out["swing"] = swing_arrow(centre, a, -np.asarray(source.normal, float),
                               np.degrees(angle), JAW_SIZE["swing_radius"] * scale)
    # The hanging part: turned about the axis line through the contacts' midpoint.
    T0 = pose_transform(part, source)
    R0 = T0[:3, :3]
    mid = 0.5 * (p1 + p2)
    M = swing_rotation(a, angle)
    verts = (np.asarray(part.vertices, float) - mid) @ M.T + mid
    world_z = verts @ R0[2] + T0[2, 3]
    lift = max(0.0, -float(world_z.min())) + 0.03 * scale
    up_part = R0[2]                           # world +z in the part frame
    verts = verts + lift * up_part
    tri = np.asarray(part.triangles, dtype=np.int64)
    faces = np.hstack([np.full((len(tri), 1), 3, dtype=np.int64), tri]).ravel()
    out["ghost"] = pv.PolyData(verts, faces)
    out["ghost_axis"] = _lines(np.array([[p2 - ext * direction, p1 + ext * direction]])
                               + lift * up_part)
    return out
