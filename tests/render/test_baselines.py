"""Off-screen pictures against the baselines in ``tests/render/baseline/``.

A change of colour, framing, lighting or geometry in :mod:`app.render` shows
here. After an intended visual change run
``pytest tests/render --update-baselines`` and review the new PNGs before
committing them.

The pictures are small (200 x 150) and rendered without anti-aliasing, so a
software-GL render is bit-exact from run to run on one machine
(:func:`test_renders_are_deterministic`). :data:`TOLERANCE` is in
``pyvista.compare_images`` units (vtkImageDifference's error): measured on
Mesa llvmpipe, a recoloured contact disk scores ~28, the iso view moved by one
pixel ~117 and another pose ~3100; 10 lets a few edge pixels of another GL
driver differ and catches all of those.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import pyvista as pv
from PIL import Image

import planner

ROOT = Path(__file__).resolve().parents[2]
BASELINE = Path(__file__).resolve().parent / "baseline"
SIZE = (200, 150)
TOLERANCE = 10.0

PICTURES = ("pose_angle_block", "cell_angle_block",
            "views_featuretype_iso", "views_featuretype_top", "views_featuretype_front")


@pytest.fixture(scope="module")
def angle_block():
    return planner.transition_matrix(planner.load_part(ROOT / "resources/parts/angle_block.STL"))


@pytest.fixture(scope="module")
def featuretype():
    return planner.load_part(ROOT / "resources/parts/featuretype.STL")


def _cell(matrix):
    """The first cell with a grasp, in (source, target) order: a stable choice."""
    return matrix.cells[min(k for k, c in matrix.cells.items() if c.grasp is not None)]


def _render_all(renderer, angle_block, featuretype) -> dict[str, np.ndarray]:
    part = angle_block.part
    views = renderer.render_views(featuretype, SIZE)
    return {
        "pose_angle_block": renderer.render_pose(part, angle_block.poses[0], SIZE),
        "cell_angle_block": renderer.render_cell(part, angle_block, _cell(angle_block), SIZE),
        **{f"views_featuretype_{name}": image
           for name, image in zip(("iso", "top", "front"), views)},
    }


@pytest.fixture(scope="module")
def renderer():
    from app.render.offscreen import Renderer

    r = Renderer(size=SIZE)
    yield r
    r.close()


@pytest.fixture(scope="module")
def pictures(renderer, angle_block, featuretype):
    return _render_all(renderer, angle_block, featuretype)


def _read(name) -> np.ndarray:
    path = BASELINE / f"{name}.png"
    if not path.is_file():
        pytest.fail(f"no baseline {path.name}: run pytest tests/render --update-baselines")
    return np.asarray(Image.open(path).convert("RGB"))


def _error(image, baseline) -> float:
    assert image.shape == baseline.shape, "picture size changed"
    return float(pv.compare_images(image, baseline))


@pytest.mark.parametrize("name", PICTURES)
def test_matches_baseline(name, pictures, request):
    image = pictures[name]
    assert image.shape == (SIZE[1], SIZE[0], 3)
    if request.config.getoption("--update-baselines"):
        BASELINE.mkdir(exist_ok=True)
        Image.fromarray(image).save(BASELINE / f"{name}.png", optimize=True)
    error = _error(image, _read(name))
    assert error <= TOLERANCE, (
        f"{name} differs from its baseline (error {error:.1f} > {TOLERANCE}); if the change "
        "is intended, run pytest tests/render --update-baselines and review the PNGs")


def test_renders_are_deterministic(pictures, angle_block, featuretype):
    # A second renderer, and the pictures in another order: the same pixels.
    from app.render.offscreen import Renderer

    other = Renderer(size=(120, 90))
    try:
        again = dict(reversed(list(_render_all(other, angle_block, featuretype).items())))
    finally:
        other.close()
    for name in PICTURES:
        np.testing.assert_array_equal(again[name], pictures[name], err_msg=name)


def test_a_different_picture_fails(renderer, angle_block):
    # The comparison can fail: another pose of the same part is far over the tolerance.
    other = renderer.render_pose(angle_block.part, angle_block.poses[1], SIZE)
    assert _error(other, _read("pose_angle_block")) > 10 * TOLERANCE


def test_a_recoloured_overlay_fails(renderer, angle_block, monkeypatch):
    # And a small change: the contact disks in another colour, all else equal.
    from app.render import offscreen, scene

    palette = dict(scene.PALETTE, contacts=(0.0, 0.8, 0.0))
    monkeypatch.setattr(offscreen, "_C", palette)
    image = renderer.render_cell(angle_block.part, angle_block, _cell(angle_block), SIZE)
    assert _error(image, _read("cell_angle_block")) > TOLERANCE
