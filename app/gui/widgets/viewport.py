"""The 3-D viewport: the part on the table in a pose, with cell overlays.

Wraps ``pyvistaqt.QtInteractor(parent, auto_update=False)`` and renders
explicitly. Everything part-related is built in the part file frame (by
:mod:`app.render.scene`) and placed with one 4x4 ``user_matrix``, so the play
animation only updates matrices.

Frames: the world of the viewport is the *table frame* of the pose shown
(:func:`planner.frames.to_table`): origin on the table under the COG, z up, x
along the part file's x seen from above. The axis triad (lower left), the view
gizmo (upper right), the X/Y marks on the table and the standard views
(Front looks along +y, Right along -x, Top down -z) are all in that frame, the
frame of the Grasp dock's "table frame" numbers. The part file's own origin
and axes (the frame of the edit tool's centre and rotation) ride on the part
as a small grey triad labelled "file x", "file y", "file z".
"""
from __future__ import annotations

import numpy as np
from pyvistaqt import QtInteractor
from PySide6.QtCore import QSignalBlocker, Qt, QTimer, Signal
from PySide6.QtGui import QAction, QKeySequence
from PySide6.QtWidgets import QHBoxLayout, QStyle, QToolButton, QVBoxLayout, QWidget

from app.gui.widgets.capture_sphere import CaptureSphere, great_circle
from app.render import scene
from app.render.scene import PALETTE
from planner.caching import LRU

__all__ = ["CAPTURE_NAMES", "OVERLAY_NAMES", "VIEWS", "Viewport", "capture_frames"]

OVERLAY_NAMES = ("plane", "envelope_p1", "envelope_p2", "contacts", "axis", "jaws", "swing")
CAPTURE_NAMES = ("contacts", "axis", "jaws", "swing", "ghost", "ghost_axis")
"""A capturing grasp's overlay (:func:`app.render.scene.capture_overlay`)."""
_PART_FRAME = ("part", "edges", "cog", "tool", "file_axes", *OVERLAY_NAMES, "ghost",
               "ghost_axis")

# Standard views in the table frame: (direction from the focal point to the
# camera, view up). Bottom is Top turned over about x (front edge at the top).
VIEWS = {
    "front": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "back": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "left": ((-1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "right": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "top": ((0.0, 0.0, 1.0), (0.0, 1.0, 0.0)),
    "bottom": ((0.0, 0.0, -1.0), (0.0, -1.0, 0.0)),
    "iso": ((1.0, -1.0, 1.0), (0.0, 0.0, 1.0)),  # front, right and top: the CAD isometric
}
# (key, button text, tooltip, shortcut): SolidWorks' Ctrl+1..7 for the seven views.
_VIEW_ACTIONS = (
    ("front", "Front", "front view (orthographic), looking along +Y", "Ctrl+1"),
    ("back", "Back", "back view (orthographic), looking along \u2212Y", "Ctrl+2"),
    ("left", "Left", "left view (orthographic), looking along +X", "Ctrl+3"),
    ("right", "Right", "right view (orthographic), looking along \u2212X", "Ctrl+4"),
    ("top", "Top", "top view (orthographic), looking down \u2212Z", "Ctrl+5"),
    ("bottom", "Bottom", "bottom view (orthographic), looking up +Z", "Ctrl+6"),
    ("iso", "Iso", "isometric view (orthographic) from front, right and above", "Ctrl+7"),
    ("fit", "Fit", "fit the part in the view, keeping the direction", "F"),
)

# Colours from scene.PALETTE (the report's too); sizes and opacities are the screen's.
_STYLE = {
    "plane": dict(color=PALETTE["plane"], opacity=0.25, show_edges=False, lighting=False),
    "envelope_p1": dict(color=PALETTE["envelope_p1"], line_width=7, render_lines_as_tubes=True),
    "envelope_p2": dict(color=PALETTE["envelope_p2"], line_width=7, render_lines_as_tubes=True),
    "contacts": dict(color=PALETTE["contacts"], show_edges=True, edge_color=PALETTE["axis"]),
    "axis": dict(color=PALETTE["axis"], line_width=3),
    # Translucent: a finger seen along the axis must not hide its contact.
    "jaws": {"color": PALETTE["jaws"], "opacity": 0.5, "show_edges": True,
             "edge_color": PALETTE["edges"], "line_width": 1},
    "swing": {"color": PALETTE["swing"], "line_width": 5, "render_lines_as_tubes": True,
              "lighting": False},
    # The part as it hangs after a capturing swing: a pale, see-through copy.
    "ghost": {"color": PALETTE["swing"], "opacity": 0.22, "show_edges": False,
              "ambient": 0.4, "diffuse": 0.6, "specular": 0.0},
    "ghost_axis": {"color": PALETTE["axis"], "line_width": 2, "opacity": 0.6},
}
# Frames of a capturing grasp's animation (at 30 ms): lift, swing, set down, then
# the settling roll, its frames by the angle it rolls through.
_CAPTURE_FRAMES = {"lift": 16, "swing": 28, "down": 16, "roll_per_rad": 30, "roll_max": 48}
# A selected cell draws the part see-through (as the report's cell pictures do), so
# both contacts, both envelopes and both jaws show whichever side they are on.
_SEE_THROUGH = 0.55


def _rotation(axis, angle) -> np.ndarray:
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    x, y, z = axis
    k = np.array([[0, -z, y], [z, 0, -x], [-y, x, 0]])
    return np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * (k @ k)


# Module-level: the window builds a part's meshes ahead (part_meshes with the
# outline the planner's process sent) and the viewport picks them up. Keyed by
# the part's content hash, all the meshes depend on (an outline given from
# elsewhere is the same feature_edges of the same part). 16 parts cover a
# stretch of undo history without holding every mesh ever opened.
_MESHES = LRU(maxsize=16)


def part_meshes(part, outline=None):
    """``(surface, outline edges, COG marker, table, table axes, file axes)`` PolyData
    of a part, cached by key.

    The outline is CAD-style: face boundaries and creases over 8 degrees
    (:func:`planner.part.feature_edges`, or ``outline`` if computed elsewhere),
    not every triangle. Thread-safe.
    """
    import pyvista as pv

    from planner.part import feature_edges

    hit = _MESHES.get(part.key)
    if hit is not None:
        return hit
    mesh = scene.part_polydata(part)
    if outline is None:
        outline = feature_edges(part)
    lines = np.hstack([np.full((len(outline), 1), 2, np.int64), outline]).ravel()
    edges = pv.PolyData(np.asarray(part.vertices, float), lines=lines)
    meshes = (mesh, edges, scene.cog_marker(part), scene.table_polydata(part),
              _table_axes(part), _file_axes(part))
    # Two threads missing at once both build it; the second put wins, same content.
    _MESHES.put(part.key, meshes)
    return meshes


_FIT_MARGIN = 1.8  # view height over the part's: room for the caption, gizmo and legend
_TABLE_AXIS_LENGTH = 0.55  # of part.scale: past the part's footprint in any pose
_FILE_AXIS_LENGTH = 0.15
_FILE_ORIGIN_NEAR = 1.5    # file axes drawn only this close to the COG (in part.scale)


def _segments(points):
    """Independent line segments from consecutive pairs of ``points`` (PolyData)."""
    import pyvista as pv

    points = np.asarray(points, float).reshape(-1, 3)
    n = len(points) // 2
    lines = np.hstack([np.full((n, 1), 2), np.arange(2 * n).reshape(n, 2)]).ravel()
    return pv.PolyData(points, lines=lines)


def _table_axes(part):
    """The table frame's origin mark, world frame: X and Y from the origin (under
    the COG) along the table, a hair above it, past the part's footprint."""
    length = _TABLE_AXIS_LENGTH * float(part.scale)
    z = 4e-3 * float(part.scale)  # clear of the table's depth
    return _segments([(0, 0, z), (length, 0, z), (0, 0, z), (0, length, z)])


def _file_axes(part):
    """The part file's origin and axes (x, y, z), part frame; empty when the origin
    is far from the part (a file placed far from its origin: the triad would be
    off screen), then a single point with no line."""
    import pyvista as pv

    scale = float(part.scale)
    if np.linalg.norm(np.asarray(part.com, float)) > _FILE_ORIGIN_NEAR * scale:
        # One point and no line: nothing drawn, and pyvista plots no empty mesh.
        return pv.PolyData(np.asarray(part.com, float)[None])
    length = _FILE_AXIS_LENGTH * scale
    return _segments([((0, 0, 0), length * e) for e in np.eye(3)])


_SYMBOLS = {}


def _legend_entries(part, cell, overlay, swing_deg: float) -> list:
    """The overlay legend's (symbol, label) of each piece of ``overlay`` drawn."""
    entries = []
    for name, label, _ in scene.OVERLAY_LEGEND:
        if name not in overlay or not overlay[name].n_points:
            continue
        if name == "swing":
            label = f"swing {abs(swing_deg):.0f}\u00b0 about the axis"
        elif name == "jaws":
            label = f"jaws (opening {cell.grasp.opening:.3g} {part.units})"
        entries.append((_legend_symbol(name), label))
    return entries


def _legend_symbol(name: str):
    """The legend's swatch of an overlay part, coloured by RGB cell scalars (the
    legend's text is drawn in the entry colour, black; the swatch in its own)."""
    hit = _SYMBOLS.get(name)
    if hit is None:
        from pyvista.plotting.renderer import make_legend_face

        face = {"plane": "rectangle", "contacts": "circle", "jaws": "rectangle",
                "swing": "triangle"}.get(name, "line")
        if face == "line":  # pyvista's line swatch is a hairline at legend size
            import pyvista as pv

            face = pv.Rectangle().scale((1.0, 0.35, 1.0))
        hit = make_legend_face(face)
        rgb = np.round(np.asarray(PALETTE[name]) * 255).astype(np.uint8)
        hit.cell_data["rgb"] = np.tile(rgb, (hit.n_cells, 1))
        hit.set_active_scalars("rgb", preference="cell")
        _SYMBOLS[name] = hit
    return hit


def tool_polydata(edit: dict, tools, meshes=None, part=None):
    """Preview mesh of an edit's tool, in the part frame (None when it cannot be built).

    The tool's own ``preview`` (its solid's mesh): the preview and the boolean
    use one convention and can never disagree.
    """
    import logging

    import pyvista as pv

    from planner.types import UserError

    tool = edit.get("tool") or {}
    plugin = tools.get(tool.get("kind"))
    if plugin is None:
        return None
    try:
        vertices, triangles = plugin.preview(tool, part, meshes or {})
    except UserError:
        return None  # fields being typed; Apply says what is wrong
    except Exception:  # a plugin's bug must not take the window down
        logging.getLogger(__name__).exception("preview of the %s tool failed", tool.get("kind"))
        return None
    vertices = np.asarray(vertices, float)
    triangles = np.asarray(triangles, np.int64)
    if len(triangles) == 0 or np.ptp(vertices, axis=0).min() <= 0:
        return None
    faces = np.hstack([np.full((len(triangles), 1), 3, np.int64), triangles]).ravel()
    return pv.PolyData(vertices, faces=faces)


class Viewport(QWidget):
    """Part, table, COG and the overlay of the selected cell."""

    animation_finished = Signal()
    tool_moved = Signal(object)
    """The user dragged the tool handle: new tool centre, (3,) in the part frame."""
    animation_frames = 72  # at 30 ms: lift, pivot and set-down in about 2 s

    def __init__(self, parent=None, edit_tools=None):
        super().__init__(parent)
        from app import plugins
        self.edit_tools = plugins.edit_tools() if edit_tools is None else edit_tools
        self.tool_meshes: dict[str, bytes] = {}  # sha256 -> bytes: mesh tools' files
        self.plotter = QtInteractor(self, auto_update=False)
        # Flat, not a gradient: on software GL the gradient pass costs ~4 ms a frame.
        self.plotter.set_background("#e6ebf0")
        # A headlight and a key light above-right of the camera, instead of the
        # five-light kit: on software GL every light costs per pixel, and this
        # frame (with the unlit table) is ~30% cheaper and reads as well.
        import pyvista as pv
        self.plotter.remove_all_lights()
        self.plotter.add_light(pv.Light(light_type="headlight", intensity=0.75))
        self.plotter.add_light(pv.Light(position=(1.0, 1.0, 1.0), light_type="camera light",
                                        intensity=0.45))
        self.plotter.enable_trackball_style()
        if "llvmpipe" in self._gl_renderer() or "softpipe" in self._gl_renderer():
            # Software GL: 4x MSAA doubles every frame; smooth lines instead.
            self.plotter.render_window.SetMultiSamples(0)  # rotate / pan (middle, shift) / zoom (wheel), as in CAD
        self._part = None
        self._pose = None
        self._cell = None
        self._caption = ""  # the cell's caption (restored when a replay starts)
        self._matrix_poses = ()
        self._transform = np.eye(4)
        self._legend = None  # the overlay's vtkLegendBoxActor, made on the first cell
        self._labelled = None  # (part key, placement) the frame labels were made for
        self._anim = None
        self._capture = None  # (cell, poses, path) of a capturing grasp shown, or None
        self._replay = None   # (show, args): redraws the grasp shown (Stop goes back to it)
        self.capture_frame_counts = dict(_CAPTURE_FRAMES)  # of its animation's phases
        self._capture_views = LRU(maxsize=8)   # part key -> CaptureView
        self._anim_timer = QTimer(self)
        self._anim_timer.setInterval(30)
        self._anim_timer.timeout.connect(self._on_anim_timer_timeout)

        bar = QHBoxLayout()
        bar.setContentsMargins(4, 2, 4, 2)
        bar.setSpacing(1)
        # One QAction per view: the buttons here and the window's View menu share them
        # (and their shortcuts).
        self.view_actions: dict[str, QAction] = {}
        self.buttons = {}
        for key, text, tip, shortcut in _VIEW_ACTIONS:
            action = QAction(text, self)
            action.setToolTip(f"{tip} ({shortcut})")
            action.setStatusTip(tip)
            action.setShortcut(QKeySequence(shortcut))
            action.setShortcutContext(Qt.WindowShortcut)
            action.triggered.connect(lambda _=False, k=key: self.set_view(k))
            self.view_actions[key] = action
            b = QToolButton(self)
            b.setDefaultAction(action)
            b.setAutoRaise(True)
            bar.addWidget(b)
            self.buttons[key] = b
            if key in ("bottom", "iso"):
                bar.addSpacing(8)
        self.perspective_action = QAction("Perspective", self)
        self.perspective_action.setCheckable(True)
        self.perspective_action.setToolTip(
            "perspective projection (off: orthographic, as a drawing; the standard views "
            "switch it off)")
        self.perspective_action.toggled.connect(self.set_perspective)
        b = QToolButton(self)
        b.setDefaultAction(self.perspective_action)
        b.setAutoRaise(True)
        bar.addWidget(b)
        self.buttons["perspective"] = b
        bar.addStretch(1)
        self.play_button = QToolButton(self)
        self.play_button.setIcon(self.style().standardIcon(QStyle.SP_MediaPlay))
        self.play_button.setText("Play")
        self.play_button.setToolButtonStyle(Qt.ToolButtonTextBesideIcon)
        self.play_button.setToolTip("animate the selected grasp: lift, pivot, set down")
        self.play_button.setEnabled(False)
        self.play_button.clicked.connect(self.play)
        bar.addWidget(self.play_button)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 0, 0, 0)
        layout.setSpacing(0)
        layout.addLayout(bar)
        # The GL widget lives in a native child window of its own. A QOpenGLWidget
        # directly in the window makes Qt compose the *whole* window through OpenGL
        # on every update of any widget (a grid cell, the progress bar): 25-80 ms a
        # flush on software GL. In a native child only the viewport is composed so.
        self._gl_host = QWidget(self)
        self._gl_host.setAttribute(Qt.WA_NativeWindow)
        host = QVBoxLayout(self._gl_host)
        host.setContentsMargins(0, 0, 0, 0)
        host.addWidget(self.plotter.interactor)
        layout.addWidget(self._gl_host, 1)
        self._add_orientation_aids()
        self.gizmo_action = QAction("View gizmo", self)
        self.gizmo_action.setCheckable(True)
        self.gizmo_action.setChecked(self.view_gizmo is not None)
        self.gizmo_action.setEnabled(self.view_gizmo is not None)
        self.gizmo_action.setToolTip(
            "the clickable axes in the upper right corner (a click on an axis end looks "
            "along it); off saves ~6 ms a frame on software GL")
        self.gizmo_action.toggled.connect(self.set_gizmo_visible)
        self.capture_sphere = CaptureSphere(self.plotter)
        self.sphere_action = QAction("Capture regions", self)
        self.sphere_action.setCheckable(True)
        self.sphere_action.setChecked(True)
        self.sphere_action.setEnabled(False)
        self.sphere_action.setToolTip(
            "the sphere of orientations in the lower left corner: basins in the poses' "
            "colours, capture regions' boundaries in black, turning with the part")
        self.sphere_action.toggled.connect(self.set_sphere_visible)

    def _add_orientation_aids(self) -> None:
        """The table frame's axis triad (lower left) and the view gizmo (upper right).

        The gizmo (``vtkCameraOrientationWidget``) is the view cube: a click on
        an axis end looks along it; it keeps the projection (the standard views
        set it orthographic). Both show the viewport's world, the table frame.
        """
        p = self.plotter
        self.triad = p.add_axes(interactive=False, line_width=2, color="#212529",
                                xlabel="X", ylabel="Y", zlabel="Z",
                                viewport=(0.0, 0.0, 0.14, 0.2))
        try:
            self.view_gizmo = p.add_camera_orientation_widget(animate=False)
        except AttributeError:  # VTK < 9.1: the view buttons remain
            self.view_gizmo = None
        else:
            rep = self.view_gizmo.GetRepresentation()
            rep.AnchorToUpperRight()
            rep.SetSize(90, 90)
            rep.SetPadding(4, 4)
            # Coarser discs and shafts: the gizmo is a second renderer drawn every
            # frame, and at 90 px 16 segments look as round as 32.
            rep.SetHandleCircumferentialResolution(16)
            rep.SetContainerCircumferentialResolution(16)
            rep.SetShaftResolution(6)

    def set_capture_view(self, view, render: bool = True) -> None:
        """The capture-region view's data (:func:`planner.capture_view.capture_view`).

        Shown over its own part only (``view.part_key``): one that arrives before
        its part is kept and shown when the part is (the last few are kept, so undo
        and redo find theirs); None hides the sphere until the next one.
        """
        if view is not None:
            self._capture_views.put(view.part_key, view)
            if self._part is None or view.part_key != self._part.key:
                return
        self._show_capture_view(view)
        if render:
            self._render()
        else:
            self._dirty = True

    def _show_capture_view(self, view) -> None:
        self.capture_sphere.set_view(view)
        self.sphere_action.setEnabled(view is not None)
        if self._capture is not None and view is not None:
            self._mark_capture()

    def set_sphere_visible(self, on: bool) -> None:
        """The View menu's toggle of the capture-region view."""
        self.capture_sphere.set_enabled(on)
        if self.sphere_action.isChecked() != bool(on):
            blocker = QSignalBlocker(self.sphere_action)
            self.sphere_action.setChecked(bool(on))
            del blocker
        self._render()

    def set_gizmo_visible(self, on: bool) -> None:
        if self.view_gizmo is not None:
            self.view_gizmo.SetEnabled(bool(on))
            self._render()

    def _gl_renderer(self) -> str:
        if not hasattr(self, "_gl_name"):
            try:
                self._gl_name = self.plotter.render_window.ReportCapabilities().lower()
            except Exception:
                self._gl_name = ""
        return self._gl_name

    # -- public -------------------------------------------------------------
    @property
    def actor_names(self) -> set[str]:
        return set(self.plotter.renderer.actors)

    def show_part(self, part, pose, *, reset_camera: bool = False, render: bool = True) -> None:
        """The part resting in ``pose`` (a planner Pose), no overlay."""
        if (part is self._part and pose is self._pose and self._cell is None
                and self._capture is None and self._anim is None and not reset_camera):
            if render and self._dirty:
                self._render()
            return  # already on screen: a frame costs tens of ms on software GL
        first = self._part is None
        if part is not self._part:
            self._part = part
            self._set_part_actors(part)
            shown = self.capture_sphere.view
            if shown is None or shown.part_key != part.key:
                self._show_capture_view(self._capture_views.get(part.key))
        self._stop_animation()
        self._cell = None
        self._capture = None
        self.capture_sphere.set_marks()
        self._clear_overlay()
        self._pose = pose
        self._set_play_state("play", False)
        self._replay = None
        self._see_through(False)
        self._place(scene.pose_transform(part, pose) if pose is not None else np.eye(4))
        self._label_frames()
        if first or reset_camera:
            self.set_view("iso")
        elif render:
            self._render()
        else:
            self._dirty = True

    _dirty = False

    def _render(self) -> None:
        self._dirty = False
        self.plotter.render()

    def _set_part_actors(self, part) -> None:
        p = self.plotter
        mesh, edges, cog, table, table_axes, file_axes = part_meshes(part)
        actors = p.renderer.actors
        if "part" in actors:
            # Swap the data under the existing actors: far cheaper than add_mesh.
            actors["part"].mapper.dataset = mesh
            actors["edges"].mapper.dataset = edges
            actors["cog"].mapper.dataset = cog
            actors["table"].mapper.dataset = table
            actors["table_axes"].mapper.dataset = table_axes
            actors["file_axes"].mapper.dataset = file_axes
            return
        # The part is closed and outward-wound: its back faces are never seen, and
        # culling them halves the part's share of a software-GL frame.
        p.add_mesh(mesh, name="part", color=PALETTE["part"], show_edges=False, ambient=0.25,
                   diffuse=0.75, specular=0.0, smooth_shading=False, reset_camera=False,
                   render=False, culling="back")
        p.add_mesh(edges, name="edges", color=PALETTE["edges"], line_width=1.0,
                   reset_camera=False, render=False, pickable=False)
        p.add_mesh(cog, name="cog", color=PALETTE["cog"], reset_camera=False,
                   render=False)
        # Culled from below: the Bottom view sees the part, not the table's underside.
        p.add_mesh(table, name="table", color=PALETTE["table"], lighting=False,
                   show_edges=False, reset_camera=False, render=False, pickable=False,
                   culling="back")
        p.add_mesh(table_axes, name="table_axes", color=PALETTE["edges"], line_width=2.0,
                   lighting=False, reset_camera=False, render=False, pickable=False)
        p.add_mesh(file_axes, name="file_axes", color=PALETTE["edges"], line_width=1.0,
                   lighting=False, reset_camera=False, render=False,
                   pickable=False)

    def set_caption(self, text: str, render: bool = True) -> None:
        """The line in the upper left corner (what the view shows)."""
        self.plotter.add_text(text, position="upper_left", font_size=11, color="#212529",
                              name="mu_text", render=render)

    def render_if_needed(self) -> None:
        if self._dirty:
            self._render()

    def show_cell(self, part, poses, cell, label: str = "") -> None:
        """Part on ``cell.source`` with the overlay of ``cell``."""
        by_id = {p.id: p for p in poses}
        self._matrix_poses = tuple(poses)
        self.show_part(part, by_id[cell.source], render=False)
        self._cell = cell
        overlay = scene.cell_overlay(part, poses, cell)
        for name, mesh in overlay.items():
            if mesh.n_points:
                self.plotter.add_mesh(mesh, name=name, reset_camera=False, render=False, **_STYLE[name])
        if overlay:
            self._see_through(True)
            self._show_legend(part, by_id, cell, overlay)
        mu = cell.min_mu
        self._caption = (label + ("   no exact pivot grasp" if mu is None
                                  else f"   μ ≥ {mu:.2f}")).strip()
        self.set_caption(self._caption, render=False)
        self._set_play_state("play", cell.grasp is not None)
        self._replay = (self.show_cell, (part, poses, cell, label))
        self._place(self._transform)
        self.plotter.render()

    def show_capturing_grasp(self, part, poses, cell, label: str = "", path=None) -> None:
        """Part on ``cell.source`` with the capturing grasp of ``cell`` drawn.

        Parameters
        ----------
        part : planner.Part
        poses : sequence of planner.Pose
            The poses on screen (``cell.source`` and ``cell.target`` among them).
        cell : planner.types.CapturingCell
            Its ``grasp`` (a :class:`planner.types.CaptureGrasp`) is drawn as an
            exact grasp is (jaws, contacts, axis, swing arrow) with a ghost of the
            part hanging after the swing (gravity along ``grasp.q``); the capture
            view marks ``q``, the swing's path and the settling roll's.
        label : str
            The caption's start (``"pose 2 to pose 5"``); the friction follows
            unless the label says it (contains "μ").
        path : (k, 3) float, optional
            The settling roll from ``q`` (:func:`planner.capture.settle_path`);
            computed here when not given.

        Play (or :meth:`play`) animates lift, swing, set-down and the settling
        roll; a new selection stops it.
        """
        by_id = {p.id: p for p in poses}
        self._matrix_poses = tuple(poses)
        self.show_part(part, by_id[cell.source], render=False)
        g = cell.grasp
        if g is not None and path is None:
            path = settle_path(part, poses, g.q)
        self._capture = (cell, tuple(poses), path)
        overlay = scene.capture_overlay(part, poses, cell)
        for name, mesh in overlay.items():
            if mesh.n_points:
                self.plotter.add_mesh(mesh, name=name, reset_camera=False, render=False,
                                      **_STYLE[name])
        if overlay:
            self._see_through(True)
            self._show_capture_legend(part, by_id, cell, overlay)
        mu = cell.min_mu
        suffix = ("   no capturing pivot grasp" if mu is None else f"   capturing: μ ≥ {mu:.2f}")
        # A caller's caption that already says the friction (the capturing controller's) stays.
        self._caption = (label if "μ" in label else label + suffix).strip()
        self.set_caption(self._caption, render=False)
        self._mark_capture()
        self._set_play_state("play", g is not None)
        self._replay = (self.show_capturing_grasp, (part, poses, cell, label, path))
        self._place(self._transform)
        self.plotter.render()

    def _mark_capture(self) -> None:
        cell, poses, path = self._capture
        g = cell.grasp
        if g is None:
            self.capture_sphere.set_marks()
            return
        source = next(p for p in poses if p.id == cell.source)
        self.capture_sphere.set_marks(q=g.q, swing=great_circle(source.normal, g.q),
                                      path=path, poses=(cell.source, cell.target))

    def _show_capture_legend(self, part, by_id, cell, overlay) -> None:
        _, angle = scene.capture_swing(by_id[cell.source], cell.grasp)
        entries = _legend_entries(part, cell, overlay, np.degrees(angle))
        entries.append((_legend_symbol("swing"), "after the swing (ghost), then it rolls"))
        self._fill_legend(entries)

    _handle = None
    _tool_center = None

    def show_tool(self, edit: dict | None, render: bool = True) -> None:
        """Translucent preview of the boolean tool where the edit would put it.

        A sphere handle at the tool's centre can be dragged to place it.
        """
        mesh = (tool_polydata(edit, self.edit_tools, self.tool_meshes, self._part)
                if edit else None)
        if mesh is None:
            self.plotter.remove_actor("tool", render=False)
            self._tool_center = None
            if self._handle is not None:
                self._handle.Off()
        else:
            center = edit["tool"].get("center")
            if center is None:
                b = np.asarray(mesh.bounds, float)
                center = 0.5 * (b[0::2] + b[1::2])
            self._tool_center = np.asarray(center, float)
            color = {"difference": "#e03131", "union": "#2f9e44"}.get(edit.get("op"), "#f08c00")
            self.plotter.add_mesh(mesh, name="tool", color=color, opacity=0.3, show_edges=True,
                                  edge_color=color, reset_camera=False, render=False,
                                  pickable=False)
            self._place(self._transform)
        if render:
            self._render()
        else:
            self._dirty = True

    def _update_handle(self) -> None:
        if self._tool_center is None or self._part is None:
            return
        world = (self._transform @ np.append(self._tool_center, 1.0))[:3]
        if self._handle is None:
            self._handle = self.plotter.add_sphere_widget(
                self._on_handle_moved, center=world, radius=0.03 * float(self._part.scale),
                color="#f08c00", selected_color="#ffd43b", interaction_event="end",
                test_callback=False)
        else:
            self._handle.SetCenter(*world)
            self._handle.SetRadius(0.03 * float(self._part.scale))
        self._handle.On()

    def _on_handle_moved(self, center) -> None:
        if self._anim is not None:
            return
        part_frame = np.linalg.inv(self._transform) @ np.append(np.asarray(center, float), 1.0)
        self.tool_moved.emit(part_frame[:3])

    def _see_through(self, on: bool) -> None:
        actors = self.plotter.renderer.actors
        if "part" in actors:
            actors["part"].prop.opacity = _SEE_THROUGH if on else 1.0
            # Hidden edges show through too: lighter, so the overlay stays in front.
            actors["edges"].prop.opacity = 0.45 if on else 1.0

    def _label_frames(self) -> None:
        """Labels X, Y at the table axes' ends and x, y, z at the file axes'
        (world positions: rebuilt when the pose changes, hidden while playing)."""
        p, part = self.plotter, self._part
        if part is None:
            return
        key = (part.key, self._transform.tobytes())
        if key == self._labelled:
            return  # a cell of the same start pose: the labels are where they were
        self._labelled = key
        length = _TABLE_AXIS_LENGTH * float(part.scale)
        points = [(length, 0.0, 0.0), (0.0, length, 0.0)]
        labels = ["X", "Y"]
        if p.renderer.actors["file_axes"].mapper.dataset.n_lines:
            tips = _FILE_AXIS_LENGTH * float(part.scale) * np.eye(3)
            world = tips @ self._transform[:3, :3].T + self._transform[:3, 3]
            points += [tuple(x) for x in world]
            labels += ["file x", "file y", "file z"]
        import pyvista as pv
        from vtkmodules.vtkRenderingCore import vtkActor2D
        from vtkmodules.vtkRenderingLabel import vtkLabeledDataMapper

        data = pv.PolyData(np.asarray(points, float))
        names = pv.pyvista_ndarray(np.array(labels))
        data.point_data["labels"] = names
        actor = p.renderer.actors.get("frame_labels")
        if actor is None:
            # A plain labeled-data mapper: pyvista's point labels use a placement
            # mapper that sorts and culls labels on every frame (~4 ms on llvmpipe).
            mapper = vtkLabeledDataMapper()
            mapper.SetLabelModeToLabelFieldData()
            text = mapper.GetLabelTextProperty()
            text.SetColor(*PALETTE["edges"])
            text.SetFontSize(12)
            text.SetBold(False)
            text.SetItalic(False)
            text.SetShadow(False)
            actor = vtkActor2D()
            actor.SetMapper(mapper)
            p.add_actor(actor, name="frame_labels", reset_camera=False, pickable=False,
                        render=False)
        actor.GetMapper().SetInputData(data)
        actor.GetMapper().SetFieldDataName("labels")
        actor.SetVisibility(True)

    def _show_legend(self, part, by_id, cell, overlay) -> None:
        """The overlay's key in the lower right corner: a swatch in the palette's
        colour and a label in black for each part of the overlay drawn."""
        from planner.frames import grasp_in_table

        swing = grasp_in_table(part, by_id[cell.source], by_id[cell.target], cell.grasp)
        self._fill_legend(_legend_entries(part, cell, overlay, swing["swing_deg"]))

    def _fill_legend(self, entries) -> None:
        legend = self._legend
        if legend is None:
            from vtkmodules.vtkRenderingAnnotation import vtkLegendBoxActor

            legend = self._legend = vtkLegendBoxActor()
            legend.SetScalarVisibility(True)  # swatches coloured by their own scalars
            legend.SetUseBackground(True)
            legend.SetBackgroundColor(1.0, 1.0, 1.0)
            legend.SetBackgroundOpacity(0.85)
            legend.SetBorder(True)
            legend.GetPositionCoordinate().SetCoordinateSystemToNormalizedViewport()
            legend.GetPosition2Coordinate().SetCoordinateSystemToNormalizedViewport()
            text = legend.GetEntryTextProperty()
            text.SetColor(*PALETTE["axis"])
            text.SetFontSize(12)
            text.SetBold(False)
            text.SetShadow(False)
        legend.SetNumberOfEntries(len(entries))
        for k, (symbol, label) in enumerate(entries):
            legend.SetEntry(k, symbol, label, PALETTE["axis"])
        # Normalized viewport units, sized for ~12 px text at the current size (the
        # box keeps its corner on a resize, its text scales with it).
        w_px, h_px = (max(int(v), 1) for v in self.plotter.window_size)
        width = min(0.45, 250.0 / w_px)
        height = min(0.6, (19.0 * len(entries) + 8.0) / h_px)
        legend.SetPosition(1.0 - width - 0.01, 0.01)
        legend.SetPosition2(width, height)
        self.plotter.add_actor(legend, name="legend", reset_camera=False, pickable=False,
                               render=False)

    def set_perspective(self, on: bool) -> None:
        """Perspective (``on``) or orthographic projection, keeping the apparent size."""
        cam = self.plotter.renderer.GetActiveCamera()
        if bool(cam.GetParallelProjection()) != (not on):
            half = np.tan(np.radians(cam.GetViewAngle()) / 2.0)
            if on:
                # Keep what the focal plane shows: distance * tan(angle / 2) = scale.
                distance = cam.GetParallelScale() / half
                fp = np.asarray(cam.GetFocalPoint())
                direction = np.asarray(cam.GetDirectionOfProjection())
                cam.SetPosition(*(fp - direction * distance))
            else:
                cam.SetParallelScale(cam.GetDistance() * half)
            cam.SetParallelProjection(not on)
            self.plotter.renderer.ResetCameraClippingRange()
        if self.perspective_action.isChecked() != on:
            blocker = QSignalBlocker(self.perspective_action)
            self.perspective_action.setChecked(on)
            del blocker
        self._render()

    def set_view(self, key: str) -> None:
        """A standard view (:data:`VIEWS`, orthographic) or ``"fit"`` (framing only)."""
        p = self.plotter
        cam = p.renderer.GetActiveCamera()
        if key in VIEWS:
            direction, up = (np.asarray(v, float) for v in VIEWS[key])
            direction /= np.linalg.norm(direction)
            fp = np.asarray(cam.GetFocalPoint())
            cam.SetPosition(*(fp + direction * max(cam.GetDistance(), 1e-6)))
            cam.SetViewUp(*up)
            cam.SetParallelProjection(True)
            p.renderer.camera_set = True
            if self.perspective_action.isChecked():
                blocker = QSignalBlocker(self.perspective_action)
                self.perspective_action.setChecked(False)
                del blocker
        elif key != "fit":
            raise ValueError(f"unknown view {key!r}: one of {', '.join(VIEWS)} or fit")
        self._fit()
        self._render()

    def _fit(self) -> None:
        """Frame the part (not the much larger table under it) as it is drawn now.

        Orthographic: the part's vertices (and a cell's jaws, axis and arrow),
        projected on the screen's axes, fill the view with a margin for the
        caption and the corner widgets (a bounding sphere would leave side views
        half empty). Perspective: VTK's reset on those points' bounds.
        """
        p = self.plotter
        renderer = p.renderer
        cam = renderer.GetActiveCamera()
        if self._part is None:
            p.reset_camera(render=False)
            return
        T = self._transform
        points = [np.asarray(self._part.vertices, float)]
        for name in ("jaws", "swing", "axis"):  # a cell's fingers and arrow stand out
            actor = renderer.actors.get(name)
            if actor is not None:
                points.append(np.asarray(actor.mapper.dataset.points, float))
        points = np.vstack(points) @ T[:3, :3].T + T[:3, 3]
        if not cam.GetParallelProjection():
            lo, hi = points.min(axis=0), points.max(axis=0)
            pad = 0.12 * float(np.linalg.norm(hi - lo))
            renderer.ResetCamera(lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad,
                                 0.0, hi[2] + pad)
            return
        forward = np.asarray(cam.GetDirectionOfProjection(), float)
        up = np.asarray(cam.GetViewUp(), float)
        up = up - (up @ forward) * forward
        up /= np.linalg.norm(up)
        right = np.cross(forward, up)
        x, y, z = points @ right, points @ up, points @ forward
        centre = (0.5 * (x.min() + x.max()) * right + 0.5 * (y.min() + y.max()) * up
                  + 0.5 * (z.min() + z.max()) * forward)
        w, h = (max(int(v), 1) for v in p.window_size)
        half = max(0.5 * np.ptp(y), 0.5 * np.ptp(x) * h / w, 1e-9 * float(self._part.scale))
        distance = 3.0 * float(self._part.scale)
        cam.SetFocalPoint(*centre)
        cam.SetPosition(*(centre - forward * distance))
        cam.SetViewUp(*up)
        cam.SetParallelScale(_FIT_MARGIN * half)
        renderer.ResetCameraClippingRange()

    def close_plotter(self) -> None:
        self._stop_animation()
        self.capture_sphere.close()
        if self._handle is not None:
            self._handle.Off()
            self._handle = None
            self.plotter.clear_sphere_widgets()
        self.plotter.close()

    def closeEvent(self, event):
        self.close_plotter()
        super().closeEvent(event)

    # -- animation ----------------------------------------------------------
    def play(self) -> None:
        """Lift, pivot about the grasp axis, set down into the target pose (a
        capturing grasp: and then the settling roll onto the target).

        While it plays the button says Stop: stopping puts the part back in the
        start pose with the grasp drawn; once it has played, Replay.
        """
        if self._anim is not None:
            self.stop()
            return
        if self._capture is not None:
            self._play_capture()
            return
        cell, part = self._cell, self._part
        if cell is None or cell.grasp is None:
            return
        by_id = {p.id: p for p in self._matrix_poses}
        s, f = by_id[cell.source].normal, by_id[cell.target].normal
        T0 = scene.pose_transform(part, by_id[cell.source])
        g = cell.grasp
        centre = 0.5 * (np.asarray(g.p1) + np.asarray(g.p2))
        angle = float(np.arccos(np.clip(np.dot(s, f), -1.0, 1.0)))
        # Gravity turns the part until f points down: rotate f onto s (part frame).
        axis = np.cross(f, s)
        if np.linalg.norm(axis) < 1e-9:
            axis = np.asarray(cell.axis, float)
        lift = 0.35 * part.scale
        R_end = T0[:3, :3] @ _rotation(axis, angle)
        verts = np.asarray(part.vertices) - centre
        c_world = T0[:3, :3] @ centre + T0[:3, 3]
        # Set down: lower until the lowest point of the turned part touches the table.
        drop = -(c_world[2] + lift + float((verts @ R_end.T)[:, 2].min()))
        self._anim = dict(R0=T0[:3, :3], axis=axis, angle=angle, centre=centre,
                          c_world=c_world, lift=lift, drop=drop, step=0, n=max(3, int(self.animation_frames)))
        self._set_play_state("stop", True)
        self.set_caption(self._caption, render=False)  # a replay starts from the source pose
        # The arrow shows the swing from the start pose, the labels sit where the
        # start pose put them: neither rides along.
        self._labelled = None  # shown again at the next pose
        for name in ("swing", "frame_labels"):
            actor = self.plotter.renderer.actors.get(name)
            if actor is not None:
                actor.SetVisibility(False)
        self._anim_timer.start()

    def _play_capture(self) -> None:
        cell, poses, path = self._capture
        if cell.grasp is None or self._part is None:
            return
        by_id = {p.id: p for p in poses}
        frames, phases = capture_frames(self._part, by_id[cell.source], cell.grasp, path,
                                        counts=self.capture_frame_counts)
        self._anim = dict(frames=frames, phases=phases, step=0, n=len(frames) - 1)
        self._set_play_state("stop", True)
        self.set_caption(self._caption, render=False)
        self._labelled = None
        for name in ("swing", "frame_labels", "ghost", "ghost_axis"):
            actor = self.plotter.renderer.actors.get(name)
            if actor is not None:
                actor.SetVisibility(False)
        self._anim_timer.start()

    def _capture_step(self, a) -> None:
        k = a["step"]
        self._place(a["frames"][k])
        if k == a["phases"]["released"]:
            # Set down: the jaws let go, the part rolls on by itself.
            for name in ("jaws", "contacts", "axis"):
                actor = self.plotter.renderer.actors.get(name)
                if actor is not None:
                    actor.SetVisibility(False)
        self._next_frame(a)

    def _next_frame(self, a) -> None:
        """Show the frame just placed; after the last, stop and offer a replay."""
        self.plotter.render()
        a["step"] += 1
        if a["step"] > a["n"]:
            self._stop_animation()
            self._set_play_state("replay", True)
            self.animation_finished.emit()

    def _on_anim_timer_timeout(self) -> None:
        a = self._anim
        if a is None:
            self._anim_timer.stop()
            return
        if "frames" in a:
            self._capture_step(a)
            return
        t = a["step"] / a["n"]
        third = 1.0 / 3.0
        ease = lambda x: 0.5 - 0.5 * np.cos(np.pi * min(max(x, 0.0), 1.0))  # noqa: E731
        if t < third:
            up, turn = a["lift"] * ease(t / third), 0.0
        elif t < 2 * third:
            up, turn = a["lift"], ease((t - third) / third)
        else:
            up, turn = a["lift"] + ease((t - 2 * third) / third) * a["drop"], 1.0
        R = a["R0"] @ _rotation(a["axis"], a["angle"] * turn)
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = a["c_world"] + np.array([0, 0, up]) - R @ a["centre"]
        self._place(T)
        self._next_frame(a)

    def stop(self) -> None:
        """Stop the animation playing: the selected grasp drawn again, from its start."""
        if self._anim is None:
            return
        self._stop_animation()
        if self._replay is not None:
            show, args = self._replay
            show(*args)

    def _set_play_state(self, state: str, enabled: bool) -> None:
        """The play button: ``"play"``, ``"stop"`` (while playing) or ``"replay"``."""
        icon, text, tip = {
            "play": (QStyle.SP_MediaPlay, "Play", "animate the selected grasp: lift, pivot, "
                     "set down (a capturing grasp: and the settling roll)"),
            "stop": (QStyle.SP_MediaStop, "Stop", "stop the animation: back to the start"),
            "replay": (QStyle.SP_MediaPlay, "Replay", "play the selected grasp again"),
        }[state]
        self.play_button.setIcon(self.style().standardIcon(icon))
        self.play_button.setText(text)
        self.play_button.setToolTip(tip)
        self.play_button.setEnabled(enabled)

    def _stop_animation(self) -> None:
        self._anim_timer.stop()
        self._anim = None

    # -- helpers ------------------------------------------------------------
    def _place(self, T) -> None:
        self._transform = np.asarray(T, float)
        actors = self.plotter.renderer.actors  # a new dict per call: ~0.5 ms, once
        for name in _PART_FRAME:
            actor = actors.get(name)
            if actor is not None:
                actor.user_matrix = self._transform
        self.capture_sphere.set_rotation(self._transform[:3, :3])
        if self._tool_center is not None and self._anim is None:
            self._update_handle()
        elif self._handle is not None:
            self._handle.Off()

    def _clear_overlay(self) -> None:
        for name in (*OVERLAY_NAMES, "ghost", "ghost_axis", "mu_text", "legend"):
            self.plotter.remove_actor(name, render=False)


def settle_path(part, poses, q) -> np.ndarray:
    """``(k, 3)`` the settling roll from ``q`` to its pose's normal
    (:func:`planner.capture.settle_path`)."""
    from planner import capture

    return np.asarray(capture.settle_path(part, np.asarray(q, float), tuple(poses)),
                      float).reshape(-1, 3)


def _rotation_onto(v, w) -> np.ndarray:
    """The least rotation (3, 3) taking unit vector ``v`` onto unit vector ``w``."""
    axis = np.cross(v, w)
    s = float(np.linalg.norm(axis))
    c = float(np.clip(v @ w, -1.0, 1.0))
    if s < 1e-12:
        return np.eye(3)   # never antipodal here: path steps are small
    return _rotation(axis / s, float(np.arctan2(s, c)))


def capture_frames(part, source, grasp, path, *, lift: float | None = None, counts=None):
    """The frames (4x4 part file -> world) of a capturing grasp's animation.

    Lift by ``lift`` (0.35 of the part's size), swing about the grasp axis until
    ``grasp.q`` points down (:func:`app.render.scene.capture_swing`), set down
    until the lowest point touches the table, then roll along ``path`` (the
    configurations from q to the target's normal): each frame turns the part by
    the least rotation that brings the next configuration down, about the point
    it rested on (no slip), then onto the table.

    Returns
    -------
    frames : list of (4, 4) float
    phases : dict
        ``released``: the index of the first frame of the roll.

    ``counts`` (default :data:`_CAPTURE_FRAMES`) sets the frames of each phase.
    """
    ease = lambda x: 0.5 - 0.5 * np.cos(np.pi * np.clip(x, 0.0, 1.0))  # noqa: E731
    T0 = scene.pose_transform(part, source)
    R0 = T0[:3, :3]
    verts = np.asarray(part.vertices, float)
    scale = float(part.scale)
    lift = 0.35 * scale if lift is None else float(lift)
    mid = 0.5 * (np.asarray(grasp.p1, float) + np.asarray(grasp.p2, float))
    c_world = R0 @ mid + T0[:3, 3]
    axis, angle = scene.capture_swing(source, grasp)

    def about_mid(R, height):
        T = np.eye(4)
        T[:3, :3] = R
        T[:3, 3] = c_world + np.array([0.0, 0.0, height]) - R @ mid
        return T

    frames = []
    n = _CAPTURE_FRAMES if counts is None else counts
    for k in range(n["lift"]):
        frames.append(about_mid(R0, lift * ease(k / n["lift"])))
    for k in range(n["swing"]):
        frames.append(about_mid(R0 @ _rotation(axis, angle * ease(k / n["swing"])), lift))
    R1 = R0 @ _rotation(axis, angle)
    low = float((verts @ R1.T)[:, 2].min() + (c_world[2] + lift) - (R1 @ mid)[2])
    for k in range(n["down"] + 1):
        frames.append(about_mid(R1, lift - low * ease(k / n["down"])))
    released = len(frames)   # the jaws let go: from here on the part rolls alone
    path = np.asarray(path, float).reshape(-1, 3)
    path = path / np.linalg.norm(path, axis=1, keepdims=True)
    if len(path) >= 2:
        steps = np.r_[0.0, np.cumsum(np.arccos(np.clip(
            np.einsum("ij,ij->i", path[1:], path[:-1]), -1.0, 1.0)))]
        total = float(steps[-1])
        m = int(np.clip(np.ceil(total * n["roll_per_rad"]), 2, n["roll_max"]))
        T = frames[-1]
        R, t = T[:3, :3].copy(), T[:3, 3].copy()
        down = np.array([0.0, 0.0, -1.0])
        for k in range(1, m + 1):
            # The configuration at this share of the roll's angle (geodesic between samples).
            x = ease(k / m) * total
            j = int(np.clip(np.searchsorted(steps, x) - 1, 0, len(path) - 2))
            w = (x - steps[j]) / max(steps[j + 1] - steps[j], 1e-12)
            qk = _slerp(path[j], path[j + 1], w)
            world = verts @ R.T + t
            pivot_i = int(np.argmin(world[:, 2]))
            pivot = world[pivot_i]
            R = _rotation_onto(R @ qk, down) @ R
            t = pivot - R @ verts[pivot_i]
            t[2] -= float((verts @ R.T)[:, 2].min() + t[2])
            T = np.eye(4)
            T[:3, :3], T[:3, 3] = R, t
            frames.append(T)
    return frames, {"released": released}


def _slerp(a, b, w) -> np.ndarray:
    omega = float(np.arccos(np.clip(a @ b, -1.0, 1.0)))
    if omega < 1e-12:
        return a
    return (np.sin((1 - w) * omega) * a + np.sin(w * omega) * b) / np.sin(omega)
