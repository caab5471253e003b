"""One palette for screen and paper: the viewport and the off-screen renderer
colour every overlay from :data:`app.render.scene.PALETTE`."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import planner
from app.render.scene import PALETTE

PART = Path(__file__).resolve().parents[2] / "resources" / "parts" / "angle_block.STL"
# pyvista stores a colour as 8-bit RGB: equal within one step.
STEP = 1.0 / 255.0


@pytest.fixture(scope="module")
def planned():
    return planner.transition_matrix(planner.load_part(PART))


@pytest.fixture(scope="module")
def cell(planned):
    return next(c for c in planned.cells.values() if c.grasp is not None)


@pytest.fixture
def viewport(qtbot):
    from app.gui.widgets.viewport import Viewport

    widget = Viewport()
    qtbot.addWidget(widget)
    widget.resize(320, 240)
    widget.show()
    qtbot.waitExposed(widget)
    yield widget
    widget.close_plotter()


def test_palette_names_every_overlay():
    from app.gui.widgets.viewport import OVERLAY_NAMES

    assert set(OVERLAY_NAMES) | {"part", "edges", "cog", "table"} == set(PALETTE)
    for rgb in PALETTE.values():
        assert len(rgb) == 3 and all(0.0 <= c <= 1.0 for c in rgb)
    with pytest.raises(TypeError):
        PALETTE["part"] = (1.0, 0.0, 0.0)  # read-only: one widget cannot recolour the report


def test_viewport_actors_have_the_palettes_colours(viewport, planned, cell):
    viewport.show_cell(planned.part, planned.poses, cell)
    actors = viewport.plotter.renderer.actors
    assert set(PALETTE) <= set(actors)
    for name, rgb in PALETTE.items():
        np.testing.assert_allclose(actors[name].prop.color.float_rgb, rgb, atol=STEP,
                                   err_msg=name)


def test_offscreen_pictures_use_only_the_palettes_colours(planned, cell):
    from app.render.offscreen import Renderer

    renderer = Renderer(size=(120, 90))
    try:
        renderer.render_cell(planned.part, planned, cell, (120, 90))
        colors = {tuple(a.GetProperty().GetColor()) for r in (renderer._plotter.renderer,
                                                              renderer._top)
                  for a in r.GetActors()}
        renderer.render_pose(planned.part, planned.poses[0], (120, 90))
        colors |= {tuple(a.GetProperty().GetColor()) for a in renderer._plotter.renderer.GetActors()}
    finally:
        renderer.close()
    # Every overlay and every part of the pose picture, in the palette's colours only.
    np.testing.assert_allclose(sorted(colors), sorted(set(PALETTE.values())), atol=1e-12)
