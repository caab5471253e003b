"""Shared helpers for the tests, and the ``--update-baselines`` option of tests/render."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# The bundled samples (shipped with the app), then the parts only tests need.
PART_DIRS = (ROOT / "resources" / "parts", ROOT / "tests" / "data" / "parts")


def pytest_addoption(parser):
    parser.addoption(
        "--update-baselines", action="store_true", default=False,
        help="rewrite the pictures in tests/render/baseline/ from the current renderer "
             "(after an intended visual change; review the diff before committing)")


def planner_function(name):
    """``planner.<name>`` (a missing one fails the test)."""
    import planner

    return getattr(planner, name)


def sample_part_path(name) -> Path:
    """Path of a sample part file of the project (a missing one fails the test)."""
    for folder in PART_DIRS:
        if (folder / name).is_file():
            return folder / name
    raise FileNotFoundError(f"sample part {name} not found in {', '.join(map(str, PART_DIRS))}")


@pytest.fixture
def installed_plugins(tmp_path, monkeypatch):
    """The throw-away plugins of ``tests/plugin_kit.py``, installed for one test.

    The registry's cache is cleared before and after, so other tests see only
    the built-ins.
    """
    from app import plugins

    from .plugin_kit import install

    folder = install(tmp_path / "site", monkeypatch)
    plugins.clear_cache()
    yield folder
    monkeypatch.undo()
    plugins.clear_cache()
