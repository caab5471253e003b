"""The sphere of orientations as plain data: basins, capture regions, poses, saddles.

A configuration is the direction of gravity in the part frame (a unit vector
``q``, pointing down: a stable pose's outward normal is its configuration).
:func:`capture_view` samples the sphere of them for the window's capture-region
view and the report's picture: an icosphere whose faces are coloured by the
gradient-flow basin they lie in (:func:`planner.capture.settle`), the capture
regions' boundary arcs as polylines, the poses as labelled points and the edge
saddles. Everything is numpy (no vtk, no Qt), so the planner's process builds
it in the background and pickles it to the window.

Pose colours
------------
:func:`pose_color` gives every pose id one colour, the same in every picture
(sphere, grid, poses strip, report): a categorical palette of 20 colours
(Tableau 20's dark and light tones alternated, so neighbouring ids differ),
then golden-angle hues for ids past 20.
"""
from __future__ import annotations

import colorsys
import functools
from dataclasses import dataclass

import numpy as np

__all__ = [
    "POSE_COLORS",
    "UNSETTLED_COLOR",
    "CaptureView",
    "capture_view",
    "icosphere",
    "pose_color",
]

# Tableau 20, dark tones first then light: ids 0-9 get the strong colours.
POSE_COLORS = tuple(tuple(c / 255.0 for c in rgb) for rgb in (
    (31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189),
    (140, 86, 75), (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207),
    (174, 199, 232), (255, 187, 120), (152, 223, 138), (255, 152, 150), (197, 176, 213),
    (196, 156, 148), (247, 182, 210), (199, 199, 199), (219, 219, 141), (158, 218, 229),
))
"""RGB in [0, 1] of pose ids 1..20 (:func:`pose_color` continues past them)."""

UNSETTLED_COLOR = (0.35, 0.35, 0.35)
"""Where the flow reaches no listed pose (a pose removed by a limit): dark grey."""


def pose_color(pose_id: int) -> tuple[float, float, float]:
    """The colour of pose ``pose_id`` in every picture: RGB in [0, 1].

    Pose 1 gets ``POSE_COLORS[0]`` (the planner numbers poses from 1); negative
    ids (no pose) are :data:`UNSETTLED_COLOR`.
    """
    i = int(pose_id)
    if i < 0:
        return UNSETTLED_COLOR
    k = i - 1 if i > 0 else len(POSE_COLORS)   # the planner numbers poses from 1
    if k < len(POSE_COLORS):
        return POSE_COLORS[k]
    hue = (k * 0.618033988749895) % 1.0
    light = 0.45 if k % 2 else 0.62
    r, g, b = colorsys.hls_to_rgb(hue, light, 0.65)
    return (r, g, b)


@functools.lru_cache(maxsize=4)
def icosphere(subdivisions: int = 5) -> tuple[np.ndarray, np.ndarray]:
    """``(vertices (n, 3), faces (k, 3))`` of the unit icosphere, read-only.

    Level 5: 10242 vertices, 20480 faces, an edge about 2 degrees long.
    """
    import trimesh

    mesh = trimesh.creation.icosphere(subdivisions=int(subdivisions))
    v = np.asarray(mesh.vertices, float)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    f = np.asarray(mesh.faces, np.int32)
    v.flags.writeable = False
    f.flags.writeable = False
    return v, f


@dataclass(frozen=True)
class CaptureView:
    """What the capture-region view draws, in the part file frame (all plain numpy).

    Attributes
    ----------
    vertices : (n, 3) float
        Unit vectors of the sphere mesh (configurations q).
    faces : (k, 3) int
        Its triangles, wound outward.
    vertex_labels : (n,) int
        Pose id each vertex's steepest descent settles on (-1: none listed).
    face_labels : (k,) int
        The same at each face's centroid: the colour of the face.
    face_colors : (k, 3) float
        :func:`pose_color` of ``face_labels``.
    pose_ids : (m,) int
    pose_normals : (m, 3) float
        Each pose's configuration (its outward normal).
    pose_probabilities : (m,) float
        ``Pose.probability`` (the basin estimate; nan where unknown).
    pose_colors : (m, 3) float
    region_levels : (m,) float
        Each pose's capture region's level (nan: the whole sphere).
    region_areas : (m,) float
        Steradians.
    arc_poses : (a,) int
        The pose whose capture region each arc bounds.
    arc_points : tuple of a (p, 3) float arrays
        Each arc as a polyline of unit vectors, start to end (:meth:`planner.capture.Arc.points`).
    saddle_points : (s, 3) float
        Edge saddles of the potential (unit vectors), lowest first.
    saddle_poses : (s, 2) int
        The poses the two downhill flows from each saddle reach.
    part_key : str
        ``Part.key`` of the part it was made for (the window shows a view only
        over its own part).
    """

    vertices: np.ndarray
    faces: np.ndarray
    vertex_labels: np.ndarray
    face_labels: np.ndarray
    face_colors: np.ndarray
    pose_ids: np.ndarray
    pose_normals: np.ndarray
    pose_probabilities: np.ndarray
    pose_colors: np.ndarray
    region_levels: np.ndarray
    region_areas: np.ndarray
    arc_poses: np.ndarray
    arc_points: tuple
    saddle_points: np.ndarray
    saddle_poses: np.ndarray
    part_key: str = ""

    @property
    def n_poses(self) -> int:
        return len(self.pose_ids)

    def polylines(self) -> tuple[np.ndarray, np.ndarray]:
        """All arcs as one ``(points (N, 3), lines)`` pair, ``lines`` in VTK's cell
        layout (``[p, i0 .. i_{p-1}, p, ...]``)."""
        if not self.arc_points:
            return np.zeros((0, 3)), np.zeros(0, np.int64)
        points = np.vstack(self.arc_points)
        lines, start = [], 0
        for arc in self.arc_points:
            lines.append(np.r_[len(arc), start + np.arange(len(arc))])
            start += len(arc)
        return points, np.concatenate(lines).astype(np.int64)

    def label_at(self, q) -> np.ndarray:
        """``(n,)`` the face label under each direction ``q`` (n, 3): what the picture shows there."""
        q = np.atleast_2d(np.asarray(q, float))
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        centroids = self.vertices[self.faces].mean(axis=1)
        # The face whose centroid is nearest: on a sphere mesh that is the face
        # the ray through q crosses, up to the faces' slight unevenness.
        return self.face_labels[np.argmax(q @ centroids.T, axis=1)]


def capture_view(part, poses, regions=None, *, subdivisions: int = 5,
                 arc_points: int = 96, arc_step: float = np.radians(2.0)) -> CaptureView:
    """The sphere of orientations of ``part`` for drawing (see :class:`CaptureView`).

    Parameters
    ----------
    part : planner.Part
    poses : sequence of planner.Pose
        The poses on screen (their ids label the basins).
    regions : sequence of planner.capture.CaptureRegion, optional
        :func:`planner.capture.capture_regions` of ``part`` and ``poses`` (computed
        here when not given: seconds for a part with many poses).
    subdivisions : int
        Of the icosphere (5: 20480 faces, boundaries to about 2 degrees).
    arc_points, arc_step : int, float
        Each arc's polyline has a point every ``arc_step`` radians along it (2 degrees)
        and every 3 ``arc_step`` about its circle's centre (a chord strays under 0.1
        degree from the circle), ``arc_points`` at most.

    Returns
    -------
    CaptureView
        Picklable, no references to the part.
    """
    from planner import capture

    poses = tuple(poses)
    if regions is None:
        regions = capture.capture_regions(part, poses)
    vertices, faces = icosphere(subdivisions)
    centroids = vertices[faces].mean(axis=1)
    centroids = centroids / np.linalg.norm(centroids, axis=1, keepdims=True)
    vertex_labels = capture.settle(part, vertices, poses).astype(np.int64)
    corner = vertex_labels[faces]
    face_labels = corner[:, 0].copy()
    # A face whose corners agree lies in their basin but for slivers thinner than
    # the mesh; only the faces across a boundary need their own descent.
    mixed = np.flatnonzero((corner[:, 0] != corner[:, 1]) | (corner[:, 0] != corner[:, 2]))
    if len(mixed):
        face_labels[mixed] = capture.settle(part, centroids[mixed], poses)

    def colors(ids):
        uniq, inverse = np.unique(np.asarray(ids, np.int64), return_inverse=True)
        table = np.array([pose_color(i) for i in uniq], float).reshape(-1, 3)
        return table[inverse.reshape(-1)].astype(np.float32)

    by_pose = {r.pose: r for r in regions}
    pose_ids = np.array([p.id for p in poses], np.int64)
    levels = np.array([np.nan if by_pose.get(p.id) is None or by_pose[p.id].level is None
                       else float(by_pose[p.id].level) for p in poses])
    areas = np.array([float(by_pose[p.id].area) if p.id in by_pose else np.nan for p in poses])
    step = float(arc_step)
    arc_pose, arcs = [], []
    for r in regions:
        for arc in r.arcs:
            pieces = max(arc.sweep * np.sin(arc.radius) / step, arc.sweep / (3 * step))
            n = int(np.clip(np.ceil(pieces) + 1, 2, arc_points))
            arc_pose.append(int(r.pose))
            arcs.append(np.ascontiguousarray(arc.points(n), float))
    sad = capture.saddles(part, poses)
    saddle_points = (np.array([s["q"] for s in sad], float).reshape(-1, 3))
    saddle_poses = np.array([s["poses"] for s in sad], np.int64).reshape(-1, 2)
    probs = np.array([np.nan if p.probability is None else float(p.probability) for p in poses])
    return CaptureView(
        vertices=vertices, faces=faces, vertex_labels=vertex_labels, face_labels=face_labels,
        face_colors=colors(face_labels), pose_ids=pose_ids,
        pose_normals=np.array([np.asarray(p.normal, float) for p in poses]).reshape(-1, 3),
        pose_probabilities=probs, pose_colors=colors(pose_ids), region_levels=levels,
        region_areas=areas, arc_poses=np.array(arc_pose, np.int64), arc_points=tuple(arcs),
        saddle_points=saddle_points, saddle_poses=saddle_poses, part_key=str(part.key))
