"""The 3-D viewport: the part on the table in a pose, with cell overlays.

Wraps ``pyvistaqt.QtInteractor(parent, auto_update=False)`` and renders
explicitly. Everything part-related is built in the part file frame (by
:mod:`app.render.scene`) and placed with one 4x4 ``user_matrix``, so the play
animation only updates matrices.
"""
from __future__ import annotations

import numpy as np
from pyvistaqt import QtInteractor
from PySide6.QtCore import Qt, QTimer, Signal
from PySide6.QtWidgets import QHBoxLayout, QStyle, QToolButton, QVBoxLayout, QWidget

from app.render import scene
from app.render.scene import PALETTE
from planner.caching import LRU

__all__ = ["Viewport", "OVERLAY_NAMES"]

OVERLAY_NAMES = ("plane", "envelope_p1", "envelope_p2", "contacts", "axis")
_PART_FRAME = ("part", "edges", "cog", "tool", *OVERLAY_NAMES)

# Colours from scene.PALETTE (the report's too); sizes and opacities are the screen's.
_STYLE = {
    "plane": dict(color=PALETTE["plane"], opacity=0.25, show_edges=False, lighting=False),
    "envelope_p1": dict(color=PALETTE["envelope_p1"], line_width=7, render_lines_as_tubes=True),
    "envelope_p2": dict(color=PALETTE["envelope_p2"], line_width=7, render_lines_as_tubes=True),
    "contacts": dict(color=PALETTE["contacts"], show_edges=True, edge_color=PALETTE["axis"]),
    "axis": dict(color=PALETTE["axis"], line_width=3),
}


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
    """``(surface, outline edges, COG marker, table)`` PolyData of a part, cached by key.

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
    meshes = (mesh, edges, scene.cog_marker(part), scene.table_polydata(part))
    # Two threads missing at once both build it; the second put wins, same content.
    _MESHES.put(part.key, meshes)
    return meshes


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
        self._anim = None
        self._anim_timer = QTimer(self)
        self._anim_timer.setInterval(30)
        self._anim_timer.timeout.connect(self._on_anim_timer_timeout)

        bar = QHBoxLayout()
        bar.setContentsMargins(4, 2, 4, 2)
        self.buttons = {}
        for key, text, tip in (("iso", "Iso", "isometric view"), ("top", "Top", "view from above"),
                               ("front", "Front", "view from the front"),
                               ("fit", "Fit", "fit the part in the view")):
            b = QToolButton(self)
            b.setText(text)
            b.setToolTip(tip)
            b.clicked.connect(lambda _=False, k=key: self.set_view(k))
            bar.addWidget(b)
            self.buttons[key] = b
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
                and self._anim is None and not reset_camera):
            if render and self._dirty:
                self._render()
            return  # already on screen: a frame costs tens of ms on software GL
        first = self._part is None
        if part is not self._part:
            self._part = part
            self._set_part_actors(part)
        self._stop_animation()
        self._cell = None
        self._clear_overlay()
        self._pose = pose
        self.play_button.setEnabled(False)
        self._place(scene.pose_transform(part, pose) if pose is not None else np.eye(4))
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
        mesh, edges, cog, table = part_meshes(part)
        actors = p.renderer.actors
        if "part" in actors:
            # Swap the data under the existing actors: far cheaper than add_mesh.
            actors["part"].mapper.dataset = mesh
            actors["edges"].mapper.dataset = edges
            actors["cog"].mapper.dataset = cog
            actors["table"].mapper.dataset = table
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
        p.add_mesh(table, name="table", color=PALETTE["table"], lighting=False,
                   show_edges=False, reset_camera=False, render=False, pickable=False)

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
        mu = cell.min_mu
        self._caption = (label + ("   no exact pivot grasp" if mu is None
                                  else f"   μ ≥ {mu:.2f}")).strip()
        self.set_caption(self._caption, render=False)
        self.play_button.setEnabled(cell.grasp is not None)
        self._place(self._transform)
        self.plotter.render()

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

    def set_view(self, key: str) -> None:
        p = self.plotter
        if key == "iso":
            p.view_isometric(render=False)
        elif key == "top":
            p.view_xy(render=False)
        elif key == "front":
            p.view_xz(render=False)
        actor = p.renderer.actors.get("part")
        if actor is not None:
            # Frame the part, not the (much larger) table under it.
            b = np.asarray(actor.GetBounds(), float)
            pad = 0.12 * np.linalg.norm(b[1::2] - b[0::2])
            b[0::2] -= pad
            b[1::2] += pad
            b[4] = 0.0
            p.renderer.ResetCamera(*b)
        else:
            p.reset_camera(render=False)
        p.render()

    def close_plotter(self) -> None:
        self._stop_animation()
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
        """Lift, pivot about the grasp axis, set down into the target pose."""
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
        self.play_button.setEnabled(False)
        self.set_caption(self._caption, render=False)  # a replay starts from the source pose
        self._anim_timer.start()

    def _on_anim_timer_timeout(self) -> None:
        a = self._anim
        if a is None:
            self._anim_timer.stop()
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
        self.plotter.render()
        a["step"] += 1
        if a["step"] > a["n"]:
            self._stop_animation()
            self.play_button.setEnabled(True)
            self.animation_finished.emit()

    def _stop_animation(self) -> None:
        self._anim_timer.stop()
        self._anim = None

    # -- helpers ------------------------------------------------------------
    def _place(self, T) -> None:
        self._transform = np.asarray(T, float)
        for name in _PART_FRAME:
            actor = self.plotter.renderer.actors.get(name)
            if actor is not None:
                actor.user_matrix = self._transform
        if self._tool_center is not None and self._anim is None:
            self._update_handle()
        elif self._handle is not None:
            self._handle.Off()

    def _clear_overlay(self) -> None:
        for name in (*OVERLAY_NAMES, "mu_text"):
            self.plotter.remove_actor(name, render=False)
