"""Pictures of the window and the viewport, checked for content."""
from __future__ import annotations

import argparse
import math

import numpy as np
import pytest
from PySide6.QtCore import QMimeData, QPoint, QPointF, Qt, QUrl
from PySide6.QtGui import QColor, QDropEvent
from PySide6.QtWidgets import QApplication

from app.gui.models.transition_model import MuRole, StateRole
from app.render.scene import NO_GRASP_COLOR, PALETTE, friction_color

from .conftest import open_and_wait


def _close(a: QColor, rgb, tol=None) -> bool:
    # pytest-xvfb's default screen is 16 bits deep (5/6/5 bits a channel).
    if tol is None:
        tol = 4 if QApplication.primaryScreen().depth() >= 24 else 9
    b = QColor.fromRgbF(*rgb)
    return max(abs(a.red() - b.red()), abs(a.green() - b.green()), abs(a.blue() - b.blue())) <= tol


def test_window_grab_shows_grid_colours(qtbot, sample_window):
    from .test_main_window import SLOPE, apply_and_wait
    w = sample_window
    apply_and_wait(qtbot, w, SLOPE)  # cells of several colours
    w.grid.friction.infinite.setChecked(True)
    w.model.clear_changed()
    qtbot.wait(50)
    image = w.grab().toImage()
    assert image.width() > 800 and image.height() > 600
    # Not blank: many distinct colours.
    colours = {image.pixel(x, y) for x in range(0, image.width(), 17) for y in range(0, image.height(), 17)}
    assert len(colours) > 50
    m, view = w.model, w.grid.view
    checked = 0
    for r in range(m.rowCount()):
        for c in range(m.rowCount()):
            state = m.index(r, c).data(StateRole)
            if state not in ("ok", "none"):
                continue
            rect = view.visualRect(m.index(r, c))
            at = view.viewport().mapTo(w, rect.topLeft() + QPoint(6, 6))
            got = image.pixelColor(at)
            mu = m.index(r, c).data(MuRole)
            want = NO_GRASP_COLOR if not math.isfinite(mu) else friction_color(mu)
            assert _close(got, want), (r, c, state, got.name(), QColor.fromRgbF(*want).name())
            checked += 1
    assert checked == m.rowCount() * (m.rowCount() - 1)
    assert len({round(m.index(r, c).data(MuRole) or 0, 2) for r in range(m.rowCount())
                for c in range(m.rowCount()) if m.index(r, c).data(StateRole) == "ok"}) >= 3


def test_viewport_screenshot_has_part_and_overlay(qtbot, sample_window):
    w = sample_window
    m = w.model
    r, c = next((r, c) for r in range(m.rowCount()) for c in range(m.rowCount())
                if m.index(r, c).data(StateRole) == "ok")
    w.grid.select(r, c)
    img = np.asarray(w.plotter.screenshot(return_img=True))
    assert img.ndim == 3 and img.shape[0] > 200
    assert len(np.unique(img.reshape(-1, img.shape[2]), axis=0)) > 100
    h, wd = img.shape[:2]
    corner = img[5, 5].astype(int)
    centre = img[h // 2 - 20:h // 2 + 20, wd // 2 - 20:wd // 2 + 20].reshape(-1, img.shape[2])
    assert np.abs(centre.astype(int) - corner).max() > 30, "nothing drawn in the middle"
    # The envelopes (tubes in the palette's finger colours) are visible somewhere.
    near = np.zeros((h, wd), bool)
    for name in ("envelope_p1", "envelope_p2"):
        want = np.round(np.asarray(PALETTE[name]) * 255).astype(int)
        near |= (np.abs(img[..., :3].astype(int) - want) < 40).all(axis=-1)
    assert near.sum() > 20


def test_drop_and_recent_files(qtbot, sample_window, tmp_path):
    import shutil
    from app.resources import sample_part
    w = sample_window
    copy = tmp_path / "dropped.stl"
    shutil.copy(sample_part(), copy)
    data = QMimeData()
    data.setUrls([QUrl.fromLocalFile(str(copy))])
    event = QDropEvent(QPointF(100, 100), Qt.CopyAction, data, Qt.LeftButton, Qt.NoModifier)
    with qtbot.waitSignal(w.grid_completed, timeout=10000):
        w.dropEvent(event)
    assert w.document.path == copy
    assert w.settings.recent_files[0] == copy.resolve()
    assert w.recent_menu.actions()[0].text() == "dropped.stl"


def test_run_gui_screenshot(qtbot, tmp_path):
    from app.gui.main import run_gui
    out = tmp_path / "win.png"
    before = {x for x in QApplication.topLevelWidgets() if x.isVisible()}
    assert run_gui(argparse.Namespace(part=None, screenshot=out)) == 0
    assert out.is_file() and out.stat().st_size > 20_000
    qtbot.wait(10)
    assert not ({x for x in QApplication.topLevelWidgets() if x.isVisible()} - before)


def test_pose_and_cell_pictures_stream_in(qtbot, make_window):
    from app.gui.models.transition_model import PictureRole
    w = open_and_wait(qtbot, make_window(thumbnails=True))
    w.grid.pictures.setChecked(True)
    qtbot.waitUntil(lambda: not w.thumbnails_pending(), timeout=30000)
    m = w.model
    assert all(m.headerData(r, Qt.Horizontal, Qt.DecorationRole) is not None
               for r in range(m.rowCount()))
    with_grasp = [(r, c) for r in range(m.rowCount()) for c in range(m.rowCount())
                  if m.index(r, c).data(StateRole) in ("ok", "infeasible")
                  and m.index(r, c).data(Qt.UserRole + 1).grasp is not None]
    assert with_grasp and all(m.index(r, c).data(PictureRole) is not None for r, c in with_grasp)
    assert all(w.poses.item(k).icon().availableSizes() for k in range(w.poses.count()))


def test_stale_pictures_are_cancelled(qtbot, make_window):
    from .test_main_window import EDIT, apply_and_wait
    w = open_and_wait(qtbot, make_window(thumbnails=True))
    first_key = w.document.part.key
    apply_and_wait(qtbot, w, EDIT)  # the first part's pictures are superseded
    qtbot.waitUntil(lambda: not w.thumbnails_pending(), timeout=30000)
    key = w.document.part.key
    assert len(w.pictures.pose_icons(key)) == w.model.rowCount()
    # Undo: the first part's pictures are there or are made again.
    with qtbot.waitSignal(w.grid_completed, timeout=5000):
        w.undo_action.trigger()
    qtbot.waitUntil(lambda: not w.thumbnails_pending(), timeout=30000)
    assert len(w.pictures.pose_icons(first_key)) == w.model.rowCount()


def test_screenshot_of_a_bad_part_fails_without_a_picture(tmp_path):
    """A script asking for a picture of BAD.stl gets exit 2 and the reason, not the sample."""
    import subprocess
    import sys
    from pathlib import Path

    bad = tmp_path / "bad.stl"
    bad.write_text("this is not a mesh\n")
    out = tmp_path / "shot.png"
    root = Path(__file__).resolve().parents[2]
    proc = subprocess.run([sys.executable, "-m", "app.cli", "gui", str(bad), "--screenshot",
                           str(out)], capture_output=True, text=True, cwd=root, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "bad.stl" in proc.stderr and not out.exists()


_RAISING_SLOT = """
import argparse, sys
from PySide6.QtCore import QTimer
from app.gui import main
from app.gui.main_window import MainWindow

def fail():
    raise RuntimeError("a slot failed")

show = MainWindow.show
MainWindow.show = lambda self: (show(self), QTimer.singleShot(0, fail))
sys.exit(main.run_gui(argparse.Namespace(part=None, screenshot=sys.argv[1])))
"""


def test_screenshot_fails_when_the_window_raised(tmp_path):
    """A slot raises while the screenshot is made (Qt prints its traceback and goes
    on): exit 1, not a picture and 0. In a process of its own, as a script runs it."""
    import subprocess
    import sys
    from pathlib import Path

    out = tmp_path / "win.png"
    proc = subprocess.run([sys.executable, "-c", _RAISING_SLOT, str(out)], capture_output=True,
                          text=True, cwd=Path(__file__).resolve().parents[2], timeout=120)
    assert proc.returncode == 1, proc.stderr
    assert "a slot failed" in proc.stderr and "raised 1 error" in proc.stderr
