"""The capture-region view: the sphere of orientations in a corner of the 3-D view.

A small second renderer in the viewport's own render window (not a second
``QtInteractor``: a second GL widget would compose and render on its own, and
on software GL every widget's frame costs tens of milliseconds). It draws a
:class:`planner.capture_view.CaptureView`: the sphere coloured by basin (the
poses' colours, :func:`planner.capture_view.pose_color`), the capture
regions' boundary arcs in black, the stable poses as points labelled with their
ids and probabilities (as many as fit without overlapping), the saddles as small white
points, and for a selected capturing grasp the configuration ``q`` after the
swing (a black dot in a white ring), the swing's path from the start pose (green, as the swing
arrow) and the settling roll's path to the target (white).

It rotates with the part: a point q of the sphere is drawn where the direction
q of the part frame points on screen (the sphere is the part's directions, the
start pose's point at its bottom), seen with the main camera's orientation.
"""
from __future__ import annotations

import numpy as np
import pyvista as pv
from vtkmodules.vtkRenderingCore import (
    vtkActor,
    vtkActor2D,
    vtkPolyDataMapper,
    vtkRenderer,
    vtkTextActor,
)
from vtkmodules.vtkRenderingLabel import vtkLabeledDataMapper

from app.render.scene import PALETTE

__all__ = ["CORNER", "CaptureSphere"]

CORNER = (0.0, 0.2, 0.3, (150, 260))
"""Where the sphere goes: its square's lower left corner (x, y: normalized, at the left
edge above the axis triad), its side (a share of the window's smaller side, clamped
to (min, max) pixels)."""

_RADIUS = 1.0
_LIFT = 1.004      # arcs and marks a hair above the sphere: no z-fighting


def _polyline(points) -> pv.PolyData:
    points = np.asarray(points, float).reshape(-1, 3)
    if len(points) < 2:
        return pv.PolyData(points if len(points) else np.zeros((1, 3)))
    return pv.PolyData(points, lines=np.r_[len(points), np.arange(len(points))])


def great_circle(a, b, n: int = 48) -> np.ndarray:
    """``(n, 3)`` unit vectors from ``a`` to ``b`` along the shorter great circle."""
    a = np.asarray(a, float) / np.linalg.norm(a)
    b = np.asarray(b, float) / np.linalg.norm(b)
    omega = float(np.arccos(np.clip(a @ b, -1.0, 1.0)))
    t = np.linspace(0.0, 1.0, n)[:, None]
    if omega < 1e-9:
        return np.repeat(a[None], n, axis=0)
    if np.pi - omega < 1e-9:   # antipodal: any great circle; one through a perpendicular
        c = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        c /= np.linalg.norm(c)
        th = t * np.pi
        return np.cos(th) * a + np.sin(th) * c
    return (np.sin((1 - t) * omega) * a + np.sin(t * omega) * b) / np.sin(omega)


def _percent(p: float) -> str:
    """A probability as the poses strip writes it: ``38%``, ``3.2%``, ``0.4%``."""
    value = 100.0 * float(p)
    return f"{value:.0f}%" if value >= 10 else f"{value:.1f}%"


class CaptureSphere:
    """The corner renderer and its actors; the viewport owns one.

    Parameters
    ----------
    plotter : pyvistaqt.QtInteractor
        Whose render window gets the corner renderer and whose camera it follows.
    """

    def __init__(self, plotter, corner=CORNER):
        self.plotter = plotter
        self.view = None          # the CaptureView drawn (None: nothing to draw)
        self.enabled = True       # the View menu's toggle
        self._rotation = np.eye(4)
        self._matrix_set = False
        self.renderer = vtkRenderer()
        self._corner = corner
        self._size = None
        self.renderer.InteractiveOff()   # the main view keeps the mouse
        window = plotter.render_window
        window.SetNumberOfLayers(max(3, window.GetNumberOfLayers()))
        self.renderer.SetLayer(1)        # drawn over the scene, background left as is
        # The marks once more, faint, over the sphere (its own layer: no depth test
        # against it): a q or path on the far side shows through as a ghost.
        self._xray = vtkRenderer()
        self._xray.SetLayer(2)
        self._xray.InteractiveOff()
        self._xray.SetActiveCamera(self.renderer.GetActiveCamera())
        cam = self.renderer.GetActiveCamera()
        cam.ParallelProjectionOn()
        cam.SetParallelScale(1.32)
        # Lit from the camera only, mostly ambient: the basin colours read true.
        self.renderer.AutomaticLightCreationOff()
        light = pv.Light(light_type="headlight", intensity=0.45)
        self.renderer.AddLight(light)
        self._actors: dict[str, vtkActor] = {}
        for name in ("sphere", "arcs", "saddles", "poses", "swing", "path", "q", "q_ring"):
            actor = vtkActor()
            actor.SetMapper(vtkPolyDataMapper())
            actor.SetVisibility(False)
            actor.PickableOff()
            self.renderer.AddActor(actor)
            self._actors[name] = actor
        sphere = self._actors["sphere"].GetProperty()
        sphere.SetAmbient(0.6)
        sphere.SetDiffuse(0.45)
        sphere.SetSpecular(0.0)
        sphere.BackfaceCullingOn()
        mapper = self._actors["sphere"].GetMapper()
        mapper.SetScalarModeToUseCellData()
        mapper.SetColorModeToDirectScalars()
        for name, color, width in (("arcs", (0.0, 0.0, 0.0), 2.0),
                                   ("swing", PALETTE["swing"], 4.0),
                                   ("path", (1.0, 1.0, 1.0), 4.0),
                                   ("q_ring", (1.0, 1.0, 1.0), 3.0)):
            prop = self._actors[name].GetProperty()
            prop.SetColor(*color)
            prop.SetLineWidth(width)
            prop.LightingOff()
        for name, size in (("poses", 9.0), ("saddles", 5.0), ("q", 8.0)):
            prop = self._actors[name].GetProperty()
            prop.SetPointSize(size)
            prop.SetRenderPointsAsSpheres(True)
            prop.LightingOff()
        self._actors["saddles"].GetProperty().SetColor(1.0, 1.0, 1.0)
        self._actors["q"].GetProperty().SetColor(0.0, 0.0, 0.0)
        self._ghosts: dict[str, vtkActor] = {}
        for name in ("swing", "path", "q", "q_ring"):
            ghost = vtkActor()
            ghost.SetMapper(self._actors[name].GetMapper())
            ghost.GetProperty().DeepCopy(self._actors[name].GetProperty())
            ghost.GetProperty().SetOpacity(0.35)
            ghost.SetVisibility(False)
            ghost.PickableOff()
            self._xray.AddActor(ghost)
            self._ghosts[name] = ghost
        self._actors["poses"].GetMapper().SetScalarModeToUsePointData()
        self._actors["poses"].GetMapper().SetColorModeToDirectScalars()
        # Pose labels: plain labeled-data mappers over the front half's poses only
        # (refiltered as the view turns; labels through the sphere would be noise),
        # right of points on the left half, left of those on the right: inside the corner.
        self._label_mappers, self._labels = [], []
        for side in ("left", "right"):
            mapper = vtkLabeledDataMapper()
            mapper.SetLabelModeToLabelFieldData()
            text = mapper.GetLabelTextProperty()
            text.SetColor(0.0, 0.0, 0.0)
            text.SetFontSize(12)
            text.SetBold(True)
            text.SetItalic(False)
            text.SetShadow(False)
            text.SetBackgroundColor(1.0, 1.0, 1.0)
            text.SetBackgroundOpacity(0.7)
            if side == "left":
                text.SetJustificationToLeft()
            else:
                text.SetJustificationToRight()
            actor = vtkActor2D()
            actor.SetMapper(mapper)
            actor.SetVisibility(False)
            self.renderer.AddViewProp(actor)
            self._label_mappers.append(mapper)
            self._labels.append(actor)
        self._title = vtkTextActor()
        self._title.SetInput("capture regions")
        self._title.GetTextProperty().SetFontSize(11)
        self._title.GetTextProperty().SetColor(*PALETTE["edges"])
        self._title.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
        self._title.SetPosition(0.03, 0.02)
        self._title.SetVisibility(False)
        self.renderer.AddViewProp(self._title)
        self._label_text: list[str] = []
        self._marked: tuple[int, ...] = ()
        self._marks: set[str] = set()   # the marks that have data now
        self._observer = window.AddObserver("StartEvent", self._on_render_start)
        window.AddRenderer(self.renderer)
        window.AddRenderer(self._xray)

    # -- public -------------------------------------------------------------
    @property
    def visible(self) -> bool:
        """Whether the corner shows a sphere now (data and the toggle on)."""
        return self.enabled and self.view is not None

    def set_view(self, view) -> None:
        """Draw ``view`` (a :class:`~planner.capture_view.CaptureView`; None: nothing)."""
        self.view = view
        self.set_marks()
        if view is None:
            self._update_visibility()
            return
        faces = np.hstack([np.full((len(view.faces), 1), 3, np.int64),
                           np.asarray(view.faces, np.int64)]).ravel()
        sphere = pv.PolyData(_RADIUS * np.asarray(view.vertices, float), faces)
        sphere.cell_data["rgb"] = np.round(np.asarray(view.face_colors) * 255).astype(np.uint8)
        sphere.set_active_scalars("rgb", preference="cell")
        self._set("sphere", sphere)
        points, lines = view.polylines()
        self._set("arcs", pv.PolyData(_LIFT * points, lines=lines) if len(lines)
                  else pv.PolyData(np.zeros((1, 3))))
        self._set("saddles", pv.PolyData(_LIFT * np.asarray(view.saddle_points).reshape(-1, 3))
                  if len(view.saddle_points) else pv.PolyData(np.zeros((1, 3))))
        poses = pv.PolyData(_LIFT * np.asarray(view.pose_normals, float))
        poses.point_data["rgb"] = np.round(np.asarray(view.pose_colors) * 255).astype(np.uint8)
        poses.set_active_scalars("rgb")
        self._set("poses", poses)
        self._label_text = [f" {int(i)} ({_percent(p)})" if np.isfinite(p) else f" {int(i)}"
                            for i, p in zip(view.pose_ids, view.pose_probabilities)]
        self._actors["saddles"].SetVisibility(len(view.saddle_points) > 0)
        self._update_visibility()

    def set_marks(self, q=None, swing=None, path=None, poses=()) -> None:
        """The selected capturing grasp: ``q`` (3,), the swing's path ``swing`` (k, 3)
        from the start pose to q, the settling roll's ``path`` (k, 3) from q on; None
        clears each. ``poses`` (ids: the cell's source and target) are labelled first."""
        self._marked = tuple(int(i) for i in poses)
        ring = None
        if q is not None:   # a white circle 5 degrees about q: findable on any colour
            q = np.asarray(q, float) / np.linalg.norm(q)
            u = np.cross(q, [1.0, 0.0, 0.0] if abs(q[0]) < 0.9 else [0.0, 1.0, 0.0])
            u /= np.linalg.norm(u)
            th = np.linspace(0.0, 2 * np.pi, 33)[:, None]
            r = np.radians(5.0)
            ring = np.cos(r) * q + np.sin(r) * (np.cos(th) * u + np.sin(th) * np.cross(q, u))
        for name, data in (("q", None if q is None else q[None]), ("q_ring", ring),
                           ("swing", swing), ("path", path)):
            if data is None:
                self._marks.discard(name)
                self._actors[name].SetVisibility(False)
                self._ghosts[name].SetVisibility(False)
                continue
            self._marks.add(name)
            data = np.asarray(data, float).reshape(-1, 3)
            data = _LIFT * 1.002 * data / np.linalg.norm(data, axis=1, keepdims=True)
            self._set(name, pv.PolyData(data) if name == "q" else _polyline(data))
            self._actors[name].SetVisibility(self.visible)
            self._ghosts[name].SetVisibility(self.visible)
        # The x-ray pass only while there is something to show through.
        self._xray.SetDraw(self.visible and q is not None)

    def set_rotation(self, rotation) -> None:
        """Part frame -> world rotation (3, 3) of the part on screen."""
        M = np.eye(4)
        M[:3, :3] = np.asarray(rotation, float)[:3, :3]
        if self._matrix_set and np.array_equal(M, self._rotation):
            return
        self._rotation, self._matrix_set = M, True
        matrix = pv.vtkmatrix_from_array(M)
        for actor in (*self._actors.values(), *self._ghosts.values()):
            actor.SetUserMatrix(matrix)

    def set_enabled(self, on: bool) -> None:
        """The View menu's toggle (the caller renders)."""
        self.enabled = bool(on)
        self._update_visibility()

    def close(self) -> None:
        window = self.plotter.render_window
        if window is not None and self._observer is not None:
            window.RemoveObserver(self._observer)
            window.RemoveRenderer(self.renderer)
            window.RemoveRenderer(self._xray)
        self._observer = None

    # -- internals ----------------------------------------------------------
    def _declutter(self, world, forward, up) -> list[int]:
        """The poses to label: on the side facing the camera, the selected cell's
        first, then by probability, each only where its label overlaps none placed
        (a disc's dozens of rim poses would be one white band), 16 at most."""
        view = self.view
        up = up - (up @ forward) * forward
        up /= max(np.linalg.norm(up), 1e-12)
        right = np.cross(forward, up)
        x, y = world @ right, world @ up
        front = world @ forward < -0.05
        p = np.nan_to_num(np.asarray(view.pose_probabilities, float), nan=-1.0)
        marked = np.isin(view.pose_ids, self._marked)
        order = np.lexsort((-p, ~marked))
        # A label's box in sphere radii (the corner shows 2.64 radii a side): text
        # about 12 px high, 7 px a character, beside its point.
        side = max(min(self._size or (200, 200)), 1)
        px = 2 * 1.32 / float(np.clip(0.3 * side, *self._corner[3]))
        height = 14 * px
        placed: list[int] = []
        for i in order:
            if not front[i] or len(placed) >= 16:
                continue
            width = 7 * len(self._label_text[i]) * px
            if all(abs(x[i] - x[j]) > max(width, 7 * len(self._label_text[j]) * px)
                   or abs(y[i] - y[j]) > height for j in placed):
                placed.append(int(i))
        return placed

    def _set(self, name, data) -> None:
        self._actors[name].GetMapper().SetInputData(data)

    def _update_visibility(self) -> None:
        on = self.visible
        self.renderer.SetDraw(on)
        self._xray.SetDraw(on and bool(self._marks))
        for name in ("sphere", "arcs", "poses"):
            self._actors[name].SetVisibility(on)
        self._actors["saddles"].SetVisibility(
            on and self.view is not None and len(self.view.saddle_points) > 0)
        for actor in self._labels:
            actor.SetVisibility(on)
        self._title.SetVisibility(on)
        for name in ("q", "q_ring", "swing", "path"):
            self._actors[name].SetVisibility(on and name in self._marks)
            self._ghosts[name].SetVisibility(on and name in self._marks)

    def _on_render_start(self, *_) -> None:
        """Before every frame: the main camera's orientation, and the labels of the
        poses on the side facing it."""
        if not self.visible:
            return
        size = tuple(self.plotter.render_window.GetSize())
        if size != self._size and min(size) > 0:
            self._size = size
            x, y, share, (lo, hi) = self._corner
            side = float(np.clip(share * min(size), lo, hi))
            rect = (x, y, min(1.0, x + side / size[0]), min(1.0, y + side / size[1]))
            self.renderer.SetViewport(*rect)
            self._xray.SetViewport(*rect)
        main = self.plotter.renderer.GetActiveCamera()
        forward = np.asarray(main.GetDirectionOfProjection(), float)
        cam = self.renderer.GetActiveCamera()
        cam.SetFocalPoint(0.0, 0.0, 0.0)
        cam.SetPosition(*(-4.0 * forward))
        cam.SetViewUp(*main.GetViewUp())
        self.renderer.ResetCameraClippingRange(-1.5, 1.5, -1.5, 1.5, -1.5, 1.5)
        view = self.view
        world = np.asarray(view.pose_normals, float) @ self._rotation[:3, :3].T
        up = np.asarray(main.GetViewUp(), float)
        key = (forward.round(4).tobytes(), up.round(4).tobytes(), self._rotation.tobytes(),
               self._marked, self._size)
        if key == getattr(self, "_label_key", None):
            return
        self._label_key = key
        shown = np.array(self._declutter(world, forward, up), np.int64)
        right = np.cross(forward, up - (up @ forward) * forward)
        on_right = (world[shown] @ right > 0.25) if len(shown) else np.zeros(0, bool)
        for mapper, pick in zip(self._label_mappers, (~on_right, on_right)):
            chosen = shown[pick]
            data = pv.PolyData(world[chosen] * 1.06 if len(chosen) else np.zeros((0, 3)))
            if len(chosen):
                data.point_data["labels"] = pv.pyvista_ndarray(
                    np.array([self._label_text[i] for i in chosen]))
            mapper.SetInputData(data)
            mapper.SetFieldDataName("labels")
