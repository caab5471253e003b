"""The 3-D viewport reads like a CAD tool: orthographic standard views in the table
frame, a labelled axis triad and a view gizmo, the table frame's origin, a
see-through part and a legend while a cell is shown."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import planner
from app.render import scene

PART = Path(__file__).resolve().parents[2] / "resources" / "parts" / "angle_block.STL"

# Where each standard view looks (the camera's direction of projection) and which
# table-frame direction is up on screen, written out here rather than read back
# from the viewport's table.
EXPECTED = {
    "front": ((0, 1, 0), (0, 0, 1)),
    "back": ((0, -1, 0), (0, 0, 1)),
    "left": ((1, 0, 0), (0, 0, 1)),
    "right": ((-1, 0, 0), (0, 0, 1)),
    "top": ((0, 0, -1), (0, 1, 0)),
    "bottom": ((0, 0, 1), (0, -1, 0)),
    "iso": (np.array([-1, 1, -1]) / np.sqrt(3), np.array([-1, 1, 2]) / np.sqrt(6)),
}


@pytest.fixture(scope="module")
def planned():
    return planner.transition_matrix(planner.load_part(PART))


@pytest.fixture
def viewport(qtbot, planned):
    from app.gui.widgets.viewport import Viewport

    widget = Viewport()
    qtbot.addWidget(widget)
    widget.resize(480, 360)
    widget.show()
    qtbot.waitExposed(widget)
    widget.show_part(planned.part, planned.poses[0], reset_camera=True)
    yield widget
    widget.close_plotter()


def _cell(planned):
    return next(c for _, c in sorted(planned.cells.items()) if c.grasp is not None)


def _part_on_screen(viewport) -> np.ndarray:
    """Display coordinates of the part's (world) vertices."""
    renderer = viewport.plotter.renderer
    T = viewport._transform
    points = np.asarray(viewport._part.vertices, float) @ T[:3, :3].T + T[:3, 3]
    out = []
    for x in points[:: max(1, len(points) // 200)]:
        renderer.SetWorldPoint(*x, 1.0)
        renderer.WorldToDisplay()
        out.append(renderer.GetDisplayPoint()[:2])
    return np.asarray(out)


@pytest.mark.parametrize("key", list(EXPECTED))
def test_standard_views_are_orthographic_and_look_the_right_way(viewport, key):
    viewport.set_perspective(True)
    viewport.set_view(key)
    cam = viewport.plotter.renderer.GetActiveCamera()
    assert cam.GetParallelProjection()
    assert not viewport.perspective_action.isChecked()
    direction, up = (np.asarray(v, float) for v in EXPECTED[key])
    np.testing.assert_allclose(cam.GetDirectionOfProjection(), direction, atol=1e-9)
    cam.OrthogonalizeViewUp()
    np.testing.assert_allclose(cam.GetViewUp(), up, atol=1e-9)
    # The whole part in the picture, filling a good part of it.
    w, h = viewport.plotter.window_size
    xy = _part_on_screen(viewport)
    assert xy.min() >= 0 and (xy[:, 0].max() <= w) and (xy[:, 1].max() <= h)
    assert max(np.ptp(xy[:, 0]) / w, np.ptp(xy[:, 1]) / h) > 0.4


def test_perspective_toggle_keeps_the_view(viewport):
    viewport.set_view("front")
    cam = viewport.plotter.renderer.GetActiveCamera()
    before = _part_on_screen(viewport)
    scale, focal = cam.GetParallelScale(), np.asarray(cam.GetFocalPoint())
    viewport.perspective_action.trigger()
    assert viewport.perspective_action.isChecked() and not cam.GetParallelProjection()
    # Same direction and focal point; the focal plane shows what the drawing showed.
    np.testing.assert_allclose(cam.GetDirectionOfProjection(), (0, 1, 0), atol=1e-9)
    np.testing.assert_allclose(cam.GetFocalPoint(), focal, atol=1e-12)
    half = cam.GetDistance() * np.tan(np.radians(cam.GetViewAngle()) / 2)
    assert half == pytest.approx(scale, rel=1e-9)
    viewport.perspective_action.trigger()
    assert cam.GetParallelProjection()
    np.testing.assert_allclose(_part_on_screen(viewport), before, atol=1.0)


def test_view_actions_and_shortcuts(viewport):
    keys = [k for k in EXPECTED] + ["fit"]
    assert set(viewport.view_actions) == set(keys)
    shortcuts = {a.shortcut().toString() for a in viewport.view_actions.values()}
    assert len(shortcuts) == len(keys) and "" not in shortcuts
    viewport.view_actions["top"].trigger()
    cam = viewport.plotter.renderer.GetActiveCamera()
    np.testing.assert_allclose(cam.GetDirectionOfProjection(), (0, 0, -1), atol=1e-9)
    with pytest.raises(ValueError, match="unknown view"):
        viewport.set_view("sideways")


def test_triad_gizmo_and_table_origin(viewport, planned):
    triad = viewport.triad
    assert triad is not None and triad.GetVisibility()
    assert (triad.GetXAxisLabelText(), triad.GetYAxisLabelText(),
            triad.GetZAxisLabelText()) == ("X", "Y", "Z")
    assert viewport.view_gizmo is not None and viewport.view_gizmo.GetEnabled()
    viewport.gizmo_action.trigger()  # View > View gizmo turns it off and on
    assert not viewport.view_gizmo.GetEnabled()
    viewport.gizmo_action.trigger()
    assert viewport.view_gizmo.GetEnabled()
    # The table frame's X and Y marks start at the origin under the COG.
    actors = viewport.plotter.renderer.actors
    marks = actors["table_axes"].mapper.dataset.points
    np.testing.assert_allclose(marks[[0, 2], :2], 0.0, atol=1e-12)
    np.testing.assert_allclose(marks[:, 2], marks[0, 2])  # flat, just above the table
    assert 0 < marks[0, 2] < 0.01 * float(planned.part.scale)
    np.testing.assert_allclose(marks[1, :2] / np.linalg.norm(marks[1, :2]), (1, 0), atol=1e-12)
    np.testing.assert_allclose(marks[3, :2] / np.linalg.norm(marks[3, :2]), (0, 1), atol=1e-12)
    cog = (viewport._transform @ np.append(planned.part.com, 1.0))[:3]
    np.testing.assert_allclose(cog[:2], 0.0, atol=1e-9 * float(planned.part.scale))
    labels = actors["frame_labels"].GetMapper().GetInput().GetPointData().GetAbstractArray("labels")
    assert [labels.GetValue(k) for k in range(labels.GetNumberOfValues())][:2] == ["X", "Y"]


def test_cell_shows_see_through_part_and_legend(viewport, planned):
    actors = viewport.plotter.renderer.actors
    assert actors["part"].prop.opacity == 1.0
    cell = _cell(planned)
    viewport.show_cell(planned.part, planned.poses, cell)
    assert actors["part"].prop.opacity < 0.7  # the contacts show through the part
    assert {"jaws", "swing", "legend"} <= viewport.actor_names
    legend = viewport.plotter.renderer.actors["legend"]
    labels = [legend.GetEntryString(k) for k in range(legend.GetNumberOfEntries())]
    assert len(labels) == len(scene.OVERLAY_LEGEND)
    assert labels[0] == "grasp plane" and labels[-1].startswith("swing ")
    swing = planner.frames.grasp_in_table(
        planned.part, *(next(p for p in planned.poses if p.id == i)
                        for i in (cell.source, cell.target)), cell.grasp)["swing_deg"]
    assert f"{abs(swing):.0f}\u00b0" in labels[-1]
    jaws = next(label for label in labels if label.startswith("jaws"))
    assert jaws.endswith(f"{cell.grasp.opening:.3g} {planned.part.units})")
    # Each swatch in its overlay's palette colour.
    for k, (name, _, _) in enumerate(scene.OVERLAY_LEGEND):
        rgb = np.asarray(legend.GetEntrySymbol(k).GetCellData().GetScalars().GetTuple3(0))
        np.testing.assert_allclose(rgb / 255.0, scene.PALETTE[name], atol=1 / 255)
    # Back to a pose: opaque, no legend.
    viewport.show_part(planned.part, planned.poses[1])
    assert actors["part"].prop.opacity == 1.0
    assert "legend" not in viewport.actor_names


def test_window_view_menu_has_the_views(qtbot, tmp_path):
    from PySide6.QtCore import QSettings

    from app.gui.main_window import MainWindow
    from app.gui.settings import Settings

    window = MainWindow(settings=Settings(QSettings(str(tmp_path / "s.ini"), QSettings.IniFormat)),
                        autosave_dir=False, thumbnails=False)
    qtbot.addWidget(window)
    try:
        menu = next(a.menu() for a in window.menuBar().actions() if a.text() == "&View")
        texts = [a.text() for a in menu.actions()]
        for text in ("Front", "Back", "Left", "Right", "Top", "Bottom", "Iso", "Fit",
                     "Perspective", "View gizmo"):
            assert text in texts
    finally:
        window.close()


def test_view_gizmo_clicks_look_along_each_axis(viewport):
    # A click on each of the gizmo's six handles looks along that axis of the table
    # frame, and the projection stays orthographic. The handles sit around the
    # gizmo's centre along the axes as the main camera sees them.
    iren = viewport.plotter.iren.interactor
    cam = viewport.plotter.renderer.GetActiveCamera()
    gizmo = viewport.view_gizmo.GetRepresentation().GetRenderer()
    w, h = viewport.plotter.window_size
    x0, y0, x1, y1 = gizmo.GetViewport()
    centre = np.array([(x0 + x1) / 2 * w, (y0 + y1) / 2 * h])
    size = min((x1 - x0) * w, (y1 - y0) * h)
    seen = set()
    for axis in np.vstack([np.eye(3), -np.eye(3)]):
        for reach in np.linspace(0.2, 0.45, 6) * size:
            viewport.set_view("iso")
            up = np.asarray(cam.GetViewUp())
            right = np.cross(np.asarray(cam.GetDirectionOfProjection()), up)
            x, y = centre + reach * np.array([axis @ right, axis @ up])
            iren.SetEventInformation(round(x), round(y), 0, 0, "\0", 0)
            for event in ("MouseMoveEvent", "LeftButtonPressEvent", "LeftButtonReleaseEvent"):
                iren.InvokeEvent(event)
            d = np.round(cam.GetDirectionOfProjection(), 6)
            if np.count_nonzero(d) == 1:
                # The +X handle gives the Right view: looking from +X, along -X.
                np.testing.assert_allclose(d, -axis, atol=1e-6)
                assert cam.GetParallelProjection()
                seen.add(tuple(axis))
                break
    assert len(seen) == 6, "some handle did not respond to a click"
