"""Fixtures for the window tests (pytest-qt under Xvfb via pytest-xvfb).

The interactor needs a real GL context: never set QT_QPA_PLATFORM=offscreen.
"""
from __future__ import annotations

import gc

import pytest
from PySide6.QtCore import QSettings
from PySide6.QtWidgets import QApplication

from app.resources import sample_part


@pytest.fixture(scope="session", autouse=True)
def _temporary_qsettings(tmp_path_factory):
    """No test reads or writes the user's settings."""
    folder = tmp_path_factory.mktemp("qsettings")
    for fmt in (QSettings.NativeFormat, QSettings.IniFormat):
        QSettings.setPath(fmt, QSettings.UserScope, str(folder))
        QSettings.setPath(fmt, QSettings.SystemScope, str(folder))
    yield folder


@pytest.fixture(autouse=True)
def _quick_capturing(request, monkeypatch):
    """Windows ask for capturing cells once their exact grid is complete; in this
    process (the fake client) they come from the exact grasps
    (:func:`tests.capture_fixtures.fake_capturing_cells`), not the planner's
    seconds of work per part. ``@pytest.mark.real_capturing``: the real planner."""
    if request.node.get_closest_marker("real_capturing") is None:
        import planner.capturing
        from tests.capture_fixtures import fake_capturing_cells
        monkeypatch.setattr(planner.capturing, "capturing_cells", fake_capturing_cells())


@pytest.fixture
def settings(tmp_path):
    from app.gui.settings import Settings
    return Settings(QSettings(str(tmp_path / "settings.ini"), QSettings.IniFormat))


def _visible_top_levels():
    return {w for w in QApplication.topLevelWidgets() if w.isVisible()}


@pytest.fixture
def make_window(qtbot, settings, tmp_path):
    """Factory of main windows; all are closed after the test, and nothing may leak."""
    from app.gui.main_window import MainWindow

    before = _visible_top_levels()
    windows = []

    def make(**kwargs):
        kwargs.setdefault("settings", settings)
        kwargs.setdefault("autosave_dir", tmp_path / "autosave")
        kwargs.setdefault("debounce_ms", 0)
        kwargs.setdefault("thumbnails", False)
        window = MainWindow(**kwargs)
        window.resize(1500, 940)
        window.show()
        qtbot.waitExposed(window)
        windows.append(window)
        return window

    yield make
    for window in windows:
        window.close()
        window.deleteLater()
    qtbot.wait(10)
    QApplication.processEvents()
    gc.collect()
    leaked = _visible_top_levels() - before
    assert not leaked, f"top-level widgets left open: {leaked}"


@pytest.fixture
def main_window(make_window):
    return make_window()


@pytest.fixture
def fake_client(qtbot):
    """A synchronous in-process client (:mod:`tests.app.fake_client`): no process starts."""
    from .fake_client import FakeClient
    client = FakeClient()
    yield client
    client.close()


@pytest.fixture
def fake_window(qtbot, make_window, fake_client):
    """A window on the fake client for plans, edits, pictures and reports, sample opened."""
    window = make_window(client=fake_client, render_client=fake_client)
    return open_and_wait(qtbot, window)


def open_and_wait(qtbot, window, path=None, timeout=15000):
    """Open a part (default: the sample) and wait until its grid is complete."""
    with qtbot.waitSignal(window.grid_completed, timeout=timeout):
        assert window.open_part(path or sample_part())
    qtbot.waitUntil(window.is_idle, timeout=timeout)
    return window


@pytest.fixture
def sample_window(qtbot, main_window):
    return open_and_wait(qtbot, main_window)
