"""The capture-region view (the corner sphere) and a capturing grasp in the viewport.

Capturing grasps come from :mod:`tests.capture_grasps` (q inside C(f), off f, contacts
by ray casting), so these tests need no capturing planner.
"""
from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest

import planner
from app.render import scene
from planner.capture_view import capture_view
from app.resources import sample_part
from planner import capture
from tests.capture_grasps import capture_grasp


@pytest.fixture(scope="module")
def planned():
    part = planner.load_part(sample_part())
    poses = planner.stable_poses(part)
    return part, poses, capture_view(part, poses)


@pytest.fixture(scope="module")
def cells(planned):
    part, poses, _ = planned
    out = [c for s in poses for t in poses if s.id != t.id
           for c in [capture_grasp(part, poses, s.id, t.id)] if c is not None]
    assert len(out) >= 2
    return out


@pytest.fixture
def viewport(qtbot, planned):
    from app.gui.widgets.viewport import Viewport

    part, poses, _ = planned
    widget = Viewport()
    qtbot.addWidget(widget)
    widget.resize(640, 480)
    widget.show()
    qtbot.waitExposed(widget)
    widget.show_part(part, poses[0], reset_camera=True)
    yield widget
    widget.close_plotter()


def _corner_pixels(viewport):
    """RGB of the corner renderer's rectangle in the last frame."""
    from vtkmodules.util.numpy_support import vtk_to_numpy
    from vtkmodules.vtkRenderingCore import vtkWindowToImageFilter

    viewport.plotter.render()
    grab = vtkWindowToImageFilter()
    grab.SetInput(viewport.plotter.render_window)
    grab.ReadFrontBufferOff()
    grab.Update()
    image = grab.GetOutput()
    w, h, _ = image.GetDimensions()
    rgb = vtk_to_numpy(image.GetPointData().GetScalars()).reshape(h, w, -1)[..., :3]
    x0, y0, x1, y1 = viewport.capture_sphere.renderer.GetViewport()
    return rgb[int(y0 * h) + 2:int(y1 * h) - 2, int(x0 * w) + 2:int(x1 * w) - 2]


def _coloured_share(pixels, view):
    """Share of ``pixels`` in a (shaded) pose colour: shading scales a colour (ambient
    0.6 + diffuse), so chromaticities are compared."""
    colours = np.array([scene.pose_color(int(i)) for i in view.pose_ids]) * 255
    px = pixels.reshape(-1, 3).astype(float)
    chroma = px / px.sum(axis=1, keepdims=True).clip(1)
    ref = colours / colours.sum(axis=1, keepdims=True)
    nearest = np.linalg.norm(chroma[:, None] - ref[None], axis=2).min(axis=1)
    return float(((nearest < 0.02) & (px.sum(axis=1) > 60)).mean())


def test_sphere_drawn_in_the_poses_colours_and_toggled(viewport, planned):
    _, _, view = planned
    assert not viewport.capture_sphere.visible and not viewport.sphere_action.isEnabled()
    viewport.set_capture_view(view)
    assert viewport.sphere_action.isEnabled() and viewport.capture_sphere.visible
    shown = _corner_pixels(viewport)
    assert shown.shape[0] == pytest.approx(shown.shape[1], abs=2)   # a square: a round sphere
    # The sphere fills pi/4 of its square at most; most of that in basin colours.
    assert _coloured_share(shown, view) > 0.3
    viewport.sphere_action.setChecked(False)          # the View menu's toggle
    assert not viewport.capture_sphere.visible
    hidden = _corner_pixels(viewport)
    assert _coloured_share(hidden, view) < 0.02
    viewport.sphere_action.setChecked(True)
    assert np.array_equal(_corner_pixels(viewport), shown)
    viewport.set_capture_view(None)                   # a new part, its view not there yet
    assert not viewport.sphere_action.isEnabled()
    assert np.array_equal(_corner_pixels(viewport), hidden)


def test_sphere_turns_with_the_part(viewport, planned):
    part, poses, view = planned
    viewport.set_capture_view(view)
    for pose in poses[:3]:
        viewport.show_part(part, pose)
        viewport.plotter.render()
        M = np.array([[viewport.capture_sphere._actors["sphere"].GetUserMatrix().GetElement(i, j)
                       for j in range(4)] for i in range(4)])
        # The pose's configuration is drawn pointing down: the part rests on it.
        assert np.allclose(M[:3, :3] @ pose.normal, [0, 0, -1], atol=1e-9)
        cam = viewport.capture_sphere.renderer.GetActiveCamera()
        main = viewport.plotter.renderer.GetActiveCamera()
        assert np.allclose(cam.GetDirectionOfProjection(), main.GetDirectionOfProjection(),
                           atol=1e-9)


def _rotation_of(points, moved):
    """Kabsch: the rotation taking centred ``points`` to centred ``moved``."""
    a = points - points.mean(0)
    b = moved - moved.mean(0)
    u, _, vt = np.linalg.svd(a.T @ b)
    d = np.sign(np.linalg.det(u @ vt))
    return (u @ np.diag([1, 1, d]) @ vt).T


def test_capturing_grasp_drawn_with_the_ghost_hanging_along_q(viewport, planned, cells):
    from app.gui.widgets.viewport import CAPTURE_NAMES

    part, poses, view = planned
    viewport.set_capture_view(view)
    cell = cells[0]
    viewport.show_capturing_grasp(part, poses, cell, "pose a to pose b")
    assert set(CAPTURE_NAMES) <= viewport.actor_names
    assert "plane" not in viewport.actor_names   # a capturing grasp has no grasp plane
    assert viewport.play_button.isEnabled()
    caption = viewport.plotter.actors["mu_text"].GetText(2)
    assert "capturing" in caption and "0.42" in caption
    ghost = viewport.plotter.renderer.actors["ghost"]
    T = np.asarray(ghost.user_matrix)
    world = np.asarray(ghost.mapper.dataset.points, float) @ T[:3, :3].T + T[:3, 3]
    R = _rotation_of(np.asarray(part.vertices, float), world)
    # Gravity along q: the ghost's q points down, and it hangs clear of the table.
    assert np.allclose(R @ cell.grasp.q, [0, 0, -1], atol=1e-6)
    assert world[:, 2].min() > 0
    # The sphere marks q and both paths.
    marks = viewport.capture_sphere._actors
    assert all(marks[n].GetVisibility() for n in ("q", "swing", "path"))
    q_drawn = np.asarray(marks["q"].GetMapper().GetInput().GetPoint(0))
    assert np.allclose(q_drawn / np.linalg.norm(q_drawn), cell.grasp.q)
    path = capture.settle_path(part, cell.grasp.q, tuple(poses))
    n = marks["path"].GetMapper().GetInput().GetNumberOfPoints()
    assert n == len(path)


def test_animation_swings_rolls_and_ends_on_the_target(qtbot, viewport, planned, cells):
    part, poses, _ = planned
    by_id = {p.id: p for p in poses}
    cell = cells[0]
    viewport.show_capturing_grasp(part, poses, cell)
    viewport.capture_frame_counts.update(lift=3, swing=5, down=3, roll_per_rad=8, roll_max=10)
    transforms = []
    original = viewport._place
    viewport._place = lambda T: (transforms.append(np.array(T)), original(T))[1]
    with qtbot.waitSignal(viewport.animation_finished, timeout=10000):
        viewport.play()
    assert viewport._anim is None and not viewport._anim_timer.isActive()
    assert viewport.play_button.isEnabled()           # Replay
    end = transforms[-1]
    verts = np.asarray(part.vertices, float) @ end[:3, :3].T + end[:3, 3]
    # Resting on the target: its normal points down, the part touches the table.
    assert np.allclose(end[:3, :3] @ by_id[cell.target].normal, [0, 0, -1], atol=1e-6)
    assert abs(verts[:, 2].min()) < 1e-9 * part.scale
    assert verts[:, 2].min() > -1e-9 * part.scale
    # After the swing (before the roll) gravity was along q.
    start = viewport.capture_frame_counts
    hung = transforms[start["lift"] + start["swing"] + start["down"]]
    assert np.allclose(hung[:3, :3] @ cell.grasp.q, [0, 0, -1], atol=1e-6)
    # Smooth: no frame turns the part by more than 30 degrees.
    for a, b in itertools.pairwise(transforms):
        c = np.clip((np.trace(a[:3, :3].T @ b[:3, :3]) - 1) / 2, -1, 1)
        assert np.degrees(np.arccos(c)) < 30
    # The jaws let go for the roll.
    assert not viewport.plotter.renderer.actors["jaws"].GetVisibility()


def test_new_selection_stops_the_animation(qtbot, viewport, planned, cells):
    part, poses, _ = planned
    viewport.show_capturing_grasp(part, poses, cells[0])
    finished = []
    viewport.animation_finished.connect(lambda: finished.append(True))
    viewport.play()
    qtbot.wait(100)
    assert viewport._anim is not None
    viewport.show_capturing_grasp(part, poses, cells[1])
    assert viewport._anim is None and not viewport._anim_timer.isActive()
    assert viewport.play_button.isEnabled()
    qtbot.wait(200)
    assert not finished
    # A pose selected meanwhile stops it as well, and clears the marks.
    viewport.play()
    qtbot.wait(60)
    viewport.show_part(part, poses[1])
    assert viewport._anim is None
    assert not viewport.capture_sphere._actors["q"].GetVisibility()


def test_view_menu_has_the_toggle(main_window):
    actions = [a for m in main_window.menuBar().actions() if m.menu()
               for a in m.menu().actions()]
    assert main_window.viewport.sphere_action in actions


def test_a_view_shows_over_its_own_part_only(viewport, planned):
    part, poses, view = planned
    other = planner.load_part(Path(__file__).resolve().parents[2] / "resources" / "parts"
                              / "angle_block.STL")
    other_poses = planner.stable_poses(other)
    other_view = capture_view(other, other_poses)
    assert other_view.part_key == other.key != part.key
    viewport.set_capture_view(other_view)     # arrives before its part is on screen
    assert viewport.capture_sphere.view is None
    viewport.set_capture_view(view)
    assert viewport.capture_sphere.view is view
    viewport.show_part(other, other_poses[0])  # its own view, kept meanwhile
    assert viewport.capture_sphere.view is other_view
    viewport.show_part(part, poses[0])          # and back (undo): the first one again
    assert viewport.capture_sphere.view is view


def test_toggle_keeps_the_marks(viewport, planned, cells):
    part, poses, view = planned
    viewport.set_capture_view(view)
    viewport.show_capturing_grasp(part, poses, cells[0])
    marks = viewport.capture_sphere._actors
    assert marks["q"].GetVisibility() and marks["path"].GetVisibility()
    viewport.sphere_action.setChecked(False)
    assert not marks["q"].GetVisibility()
    viewport.sphere_action.setChecked(True)
    assert marks["q"].GetVisibility() and marks["q_ring"].GetVisibility()


def test_play_button_stops_and_replays(qtbot, viewport, planned, cells):
    part, poses, _ = planned
    viewport.show_capturing_grasp(part, poses, cells[0])
    start = viewport._transform.copy()
    button = viewport.play_button
    assert button.text() == "Play" and button.isEnabled()
    button.click()
    qtbot.wait(120)
    assert viewport._anim is not None and button.text() == "Stop" and button.isEnabled()
    button.click()                                  # Stop: back to the start, grasp drawn
    assert viewport._anim is None and not viewport._anim_timer.isActive()
    assert np.allclose(viewport._transform, start)
    assert viewport.plotter.renderer.actors["ghost"].GetVisibility()
    assert button.text() == "Play"
    viewport.capture_frame_counts.update(lift=2, swing=2, down=2, roll_per_rad=4, roll_max=4)
    with qtbot.waitSignal(viewport.animation_finished, timeout=10000):
        button.click()
    assert button.text() == "Replay" and button.isEnabled()
