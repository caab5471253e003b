"""Off-screen pictures of a part, its poses and its cells (for the PDF report).

Uses one ``pyvista.Plotter(off_screen=True)`` per :class:`Renderer` and reuses
it for every picture: creating a plotter (an OpenGL context) costs about a
second; a picture with a reused one (featuretype.STL, 3.5k triangles, Mesa
llvmpipe on 2 CPU cores) ~20 ms at 96x80 px, ~60 ms at 300x240 and ~70 ms
at 400x300. Actors are plain VTK actors (pyvista's ``add_mesh`` costs ~10 ms
of Python each) and the part's mappers are kept between pictures.

Display: under X (``DISPLAY`` set, e.g. ``xvfb-run -a``) VTK's default X window
is used; with no ``DISPLAY`` at all VTK is told to render through EGL
(``VTK_DEFAULT_OPENGL_WINDOW=vtkEGLRenderWindow``, needs ``libegl1``). That
variable is read when VTK creates its first render window, so it is set at
import time of this module (and of :mod:`app.render.report`) and only if the caller
has not set it.

Threads: a VTK/OpenGL context belongs to the thread that uses it. Create a
:class:`Renderer` on the thread that renders and call it from that thread
only. A worker thread with its own Renderer next to a main-thread
plotter works (checked under Xvfb and EGL), sharing one Renderer does not.
"""
from __future__ import annotations

import os

if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    # Headless: no X server to open a window on; EGL renders on the GPU or Mesa.
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

import numpy as np
import pyvista as pv
from vtkmodules.vtkCommonMath import vtkMatrix4x4
from vtkmodules.vtkRenderingCore import vtkActor, vtkPolyDataMapper, vtkRenderer

from planner.caching import LRU

from . import scene

__all__ = ["Renderer"]

# Colours come from scene.PALETTE, the viewport's too: screen and paper agree.
_C = scene.PALETTE

# View directions (from the focal point towards the camera), world frame.
_ISO = np.array([1.0, -1.3, 0.9])
_TOP = np.array([0.0, 0.0, 1.0])
_FRONT = np.array([0.0, -1.0, 0.0])


class Renderer:
    """One reusable off-screen plotter; call from one thread only.

    Parameters
    ----------
    size : (int, int)
        Initial window size (width, height) in pixels; each call may change it.
    """

    def __init__(self, size=(400, 300)):
        self._plotter = pv.Plotter(off_screen=True, window_size=list(size))
        self._plotter.set_background("white")
        self._plotter.render()  # the first frame initialises the context; not a picture
        # No anti-aliasing: MSAA costs 4x the render time on software GL
        # (llvmpipe), and VTK's EGL builds replace FXAA by SSAA (as costly). At
        # print sizes the jaggies are below what the eye resolves.
        self._plotter.render_window.SetMultiSamples(0)
        # Per renderer, not the process-wide planner.caching.CACHE: mappers hold
        # buffers of this renderer's OpenGL context and are no use to another.
        # Two: one report draws one part; a caller alternating between two parts
        # does not re-upload either.
        self._mappers = LRU(maxsize=2)
        self._resized = False
        # A layer over the scene with the same camera: what is drawn there (a cell's
        # contacts) shows through the part and the jaws, as a CAD tool's highlight.
        self._top = vtkRenderer()
        self._top.SetLayer(1)
        self._top.InteractiveOff()
        self._top.SetActiveCamera(self._plotter.renderer.GetActiveCamera())
        self._plotter.render_window.SetNumberOfLayers(2)
        self._plotter.render_window.AddRenderer(self._top)

    def close(self) -> None:
        """Release the OpenGL context."""
        self._plotter.close()

    # -- helpers ------------------------------------------------------------
    def _add(self, pl, mesh, color, *, opacity=1.0, line_width=None, lighting=True,
             specular=0.0, matrix=None, mapper=None, on_top=False):
        """Add ``mesh`` as a plain VTK actor.

        pyvista's ``add_mesh`` costs ~10 ms of Python per call (themes, argument
        checks) and renders after each by default; a bare actor costs ~0.1 ms,
        which is what makes thousands of small pictures affordable.
        """
        if mapper is None:
            mapper = vtkPolyDataMapper()
            mapper.SetInputData(mesh)
            mapper.ScalarVisibilityOff()
        actor = vtkActor()
        actor.SetMapper(mapper)
        prop = actor.GetProperty()
        prop.SetColor(*color)
        prop.SetOpacity(opacity)
        prop.SetSpecular(specular)
        if line_width is not None:
            prop.SetLineWidth(line_width)
        if not lighting:
            prop.LightingOff()
        if matrix is not None:
            m = vtkMatrix4x4()
            for i in range(4):
                for j in range(4):
                    m.SetElement(i, j, float(matrix[i, j]))
            actor.SetUserMatrix(m)
        (self._top if on_top else pl.renderer).AddActor(actor)
        return actor

    def _begin(self, size):
        pl = self._plotter
        pl.renderer.RemoveAllViewProps()
        self._top.RemoveAllViewProps()
        if tuple(pl.window_size) != tuple(size):
            pl.window_size = list(size)
            # The first frame after a resize is drawn with the old viewport
            # aspect; draw one throw-away frame so the real shot is framed right.
            self._resized = True
        return pl

    def _part_mappers(self, part):
        """Mappers of the part and its feature edges, cached by ``part.key``
        (the mesh is all they depend on): the GPU buffers are then uploaded once
        for all pictures of a report. Feature edges (between merged faces) make
        a machined part read as a drawing rather than a blob."""
        return self._mappers.get_or_compute(part.key, lambda: self._make_part_mappers(part))

    @staticmethod
    def _make_part_mappers(part):
        mesh = scene.part_polydata(part)
        edges = mesh.extract_feature_edges(
            feature_angle=20, boundary_edges=False, non_manifold_edges=False,
            manifold_edges=False)
        mappers = []
        for data in (mesh, edges):
            mapper = vtkPolyDataMapper()
            mapper.SetInputData(data)
            mapper.ScalarVisibilityOff()
            mappers.append(mapper)
        return tuple(mappers)

    def _add_part(self, pl, part, T, *, opacity=1.0, line_width=1.0, table=True):
        part_mapper, edge_mapper = self._part_mappers(part)
        self._add(pl, None, _C["part"], opacity=opacity, specular=0.15, matrix=T,
                  mapper=part_mapper)
        if line_width > 0:
            self._add(pl, None, _C["edges"], line_width=line_width, matrix=T,
                      mapper=edge_mapper)
        if table:
            # Flat (unlit) so it reads as a neutral floor, not a tinted slab.
            self._add(pl, scene.table_polydata(part), _C["table"], lighting=False)
        self._add(pl, scene.cog_marker(part, T), _C["cog"])

    def _shoot(self, pl, points, direction, view_up=(0, 0, 1), margin=1.1):
        """Parallel projection along ``direction`` framing ``points`` tightly."""
        direction = np.asarray(direction, float)
        direction = direction / np.linalg.norm(direction)
        up = np.asarray(view_up, float)
        up = up - (up @ direction) * direction
        up = up / np.linalg.norm(up)
        right = np.cross(up, direction)
        points = np.asarray(points, float)
        x, y, z = points @ right, points @ up, points @ direction
        cx, cy = (x.min() + x.max()) / 2, (y.min() + y.max()) / 2
        center = cx * right + cy * up + ((z.min() + z.max()) / 2) * direction
        w, h = pl.window_size
        half_h = max((y.max() - y.min()) / 2, (x.max() - x.min()) / 2 * h / w, 1e-9)
        depth = float(np.ptp(points, axis=0).max()) + 1e-9
        cam = pl.camera
        cam.parallel_projection = True  # a drawing: no perspective, sizes comparable
        cam.focal_point = tuple(center)
        cam.position = tuple(center + direction * depth * 4.0)
        cam.up = tuple(up)
        cam.parallel_scale = half_h * margin
        # Keep pyvista from resetting our camera on the first render.
        pl.camera_set = True
        pl.renderer.ResetCameraClippingRange()
        self._top.ResetCameraClippingRange()
        if self._resized:
            pl.render()  # see _begin
            self._resized = False
        # screenshot() only grabs the frame buffer; actors were added with
        # render=False, so draw exactly one frame here.
        pl.render()
        return np.asarray(pl.screenshot(return_img=True))[..., :3].copy()

    @staticmethod
    def _points(part, T, *extra):
        """Hull-ish points to frame: the part's vertices in the world, plus extras."""
        v = np.asarray(part.vertices, float) @ T[:3, :3].T + T[:3, 3]
        pts = [v] + [np.asarray(e, float).reshape(-1, 3) for e in extra]
        return np.vstack(pts)

    # -- pictures -----------------------------------------------------------
    def render_pose(self, part, pose, size=(400, 300)) -> np.ndarray:
        """The part resting on the table in ``pose``, where it touches outlined.

        The camera is chosen per pose (:func:`_pose_view`): a part that stands up
        (a disc on its rim, a gear on a tooth) is seen from low down across its
        thinnest horizontal extent, so its features show how it is turned and 62
        rim poses give 62 different pictures; a part lying flat is seen from the
        usual iso angle. The contact face is outlined in orange on the table,
        grown a little so it shows beside the part.

        Returns
        -------
        image : (h, w, 3) uint8
        """
        pl = self._begin(size)
        T = scene.pose_transform(part, pose)
        world = np.asarray(part.vertices, float) @ T[:3, :3].T + T[:3, 3]
        direction = _pose_view(world, T)
        standing = direction[2] < np.sin(np.radians(30.0))
        self._add_part(pl, part, T, line_width=_line_width(size, 1.0), table=not standing)
        if standing:
            # Seen from low down the usual patch's far edge would cross the picture
            # like a wall: a table that reaches past the frame.
            self._add(pl, scene.table_polydata(part, size_factor=8.0), _C["table"],
                      lighting=False)
        outline = _contact_outline(world, float(part.scale))
        if outline is not None:
            self._add(pl, scene._lines(outline), _C["contacts"],
                      line_width=_line_width(size, 3.0), lighting=False)
        return self._shoot(pl, world, direction)

    def render_cell(self, part, poses, cell, size=(300, 240)) -> np.ndarray:
        """Cell (i, j) like the paper's Fig. 6: the part in pose ``cell.source``.

        Drawn: the part (translucent so both fingers' envelopes show), the
        accessible envelopes as thick lines (p1 red, p2 blue), the recommended
        contacts as orange disks drawn over everything (seen through the part
        and the jaws), the two jaws at them, the grasp axis and the
        swing arrow (:func:`scene.cell_overlay`, colours of
        :data:`scene.OVERLAY_LEGEND`). A cell without a grasp shows the part
        alone, faded.

        Parameters
        ----------
        poses : planner.TransitionMatrix or sequence of planner.Pose
        """
        pl = self._begin(size)
        by_id = scene._poses_by_id(poses)
        T = scene.pose_transform(part, by_id[cell.source])
        overlay = scene.cell_overlay(part, poses, cell)
        width = _line_width(size, 1.0)
        self._add_part(pl, part, T, opacity=0.35 if overlay else 0.2,
                       line_width=width * 0.8, table=False)
        framing = ()
        if overlay:
            thick = _line_width(size, 7.0)
            self._add(pl, overlay["plane"], _C["plane"], opacity=0.18, matrix=T)
            for name in ("envelope_p1", "envelope_p2"):
                if overlay[name].n_points:
                    self._add(pl, overlay[name], _C[name], line_width=thick, matrix=T)
            # On top and unlit: both contacts show in full orange, whichever side of
            # the part and behind whichever jaw they are.
            self._add(pl, overlay["contacts"], _C["contacts"], matrix=T, lighting=False,
                      on_top=True)
            # Faint: a finger seen along the axis must not hide its contact.
            self._add(pl, overlay["jaws"], _C["jaws"], opacity=0.3, matrix=T)
            self._add(pl, overlay["axis"], _C["axis"], line_width=max(1.0, width), matrix=T)
            self._add(pl, overlay["swing"], _C["swing"], line_width=_line_width(size, 4.0),
                      matrix=T, lighting=False)
            # Look across the grasp axis from above and a little along it, so
            # the axis reads as a line and both envelopes are seen.
            a = T[:3, :3] @ np.asarray(cell.axis, float)
            side = np.cross((0.0, 0.0, 1.0), a)
            direction = side + 0.35 * a + np.array([0.0, 0.0, 0.8])
            framing = tuple(overlay[name].transform(T, inplace=False).points
                            for name in ("axis", "jaws", "swing"))
        else:
            direction = _ISO
        return self._shoot(pl, self._points(part, T, *framing), direction)

    def render_views(self, part, size=(400, 300)) -> list[np.ndarray]:
        """Iso, top and front views of the part in its file frame (z up).

        Returns
        -------
        images : list of three (h, w, 3) uint8 arrays: [iso, top, front]
        """
        T = np.eye(4)
        out = []
        for direction, up in ((_ISO, (0, 0, 1)), (_TOP, (0, 1, 0)), (_FRONT, (0, 0, 1))):
            pl = self._begin(size)
            self._add_part(pl, part, T, line_width=_line_width(size, 1.0), table=False)
            out.append(self._shoot(pl, self._points(part, T), direction, view_up=up))
        return out


# A fixed direction in the part's file frame: the side a standing part is seen
# from is the one facing it, so the poses of one part are all seen the same way
# round and a disc's features turn from picture to picture as the part does.
_PART_SIDE = np.array([0.31, 0.52, 0.80])


def _pose_view(world, T) -> np.ndarray:
    """Camera direction (towards the camera) for a part resting as ``world`` points.

    Standing parts (taller than their footprint is thin) are seen across the
    footprint's thinnest direction at 20 degrees up and 20 degrees round; flat
    ones from 35 degrees up, 45 degrees round from it.
    """
    xy = world[:, :2] - world[:, :2].mean(axis=0)
    _, s, vt = np.linalg.svd(xy[:: max(1, len(xy) // 4000)], full_matrices=False)
    thin = vt[-1]  # horizontal direction of least extent
    extent = np.ptp(xy @ thin)
    height = np.ptp(world[:, 2])
    # Seen from the side of the part facing _PART_SIDE (in the part's frame).
    side = T[:3, :3] @ _PART_SIDE
    if side[:2] @ thin < 0:
        thin = -thin
    along = np.array([-thin[1], thin[0]])
    standing = height > 1.2 * extent
    turn, up = (np.radians(20.0), np.radians(20.0)) if standing else (np.radians(45.0),
                                                                    np.radians(35.0))
    horizontal = np.cos(turn) * thin + np.sin(turn) * along
    return np.array([np.cos(up) * horizontal[0], np.cos(up) * horizontal[1], np.sin(up)])


def _contact_outline(world, scale, *, grow=0.04):
    """Segments (k, 2, 3) around where the part touches the table (z = 0), grown by
    ``grow * scale`` so the outline shows beside the part; None if nothing touches."""
    from scipy.spatial import ConvexHull, QhullError

    touching = world[world[:, 2] <= 1e-4 * scale][:, :2]
    if not len(touching):
        return None
    center = touching.mean(axis=0)
    try:
        ring = touching[ConvexHull(touching).vertices]
    except (QhullError, ValueError):  # a point or a line: draw a small square round it
        half = np.ptp(touching, axis=0) / 2
        ring = center + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    # Grown outwards from the centre (a convex ring stays convex), at least a little.
    offset = ring - center
    norm = np.linalg.norm(offset, axis=1, keepdims=True).clip(1e-12)
    ring = ring + offset / norm * grow * scale
    z = np.full((len(ring), 1), 2e-3 * scale)
    points = np.hstack([ring, z])
    return np.stack([points, np.roll(points, -1, axis=0)], axis=1)


def _line_width(size, base: float) -> float:
    """Line width in pixels scaled with the picture: ``base`` at 300 px."""
    return max(1.0, base * min(size) / 300.0)
