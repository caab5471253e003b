"""Typed accessors over ``QSettings``: the only place that knows the keys.

Tests point QSettings at a temporary folder (``QSettings.setPath``) so that they
never touch the user's configuration.
"""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSettings

from planner.types import DEFAULT_MU

__all__ = ["Settings", "MAX_RECENT"]

MAX_RECENT = 8


class Settings:
    """``Settings().recent_files``, ``.mu`` ... with types and defaults."""

    def __init__(self, qsettings: QSettings | None = None):
        self._s = qsettings if qsettings is not None else QSettings("PivotFeed", "PivotFeed")

    # -- recent files -------------------------------------------------------
    @property
    def recent_files(self) -> list[Path]:
        value = self._s.value("files/recent", [])
        if isinstance(value, str):
            value = [value]
        return [Path(v) for v in (value or []) if v]

    def add_recent_file(self, path: Path) -> None:
        path = Path(path).resolve()
        files = [p for p in self.recent_files if p != path]
        self._s.setValue("files/recent", [str(p) for p in [path, *files][:MAX_RECENT]])

    @property
    def last_dir(self) -> str:
        return str(self._s.value("files/last_dir", "", type=str))

    @last_dir.setter
    def last_dir(self, value: str) -> None:
        self._s.setValue("files/last_dir", str(value))

    # -- friction -----------------------------------------------------------
    @property
    def mu(self) -> float | None:
        """Current friction; ``None`` is infinite. First run: :data:`planner.types.DEFAULT_MU`."""
        if self._s.value("plan/mu_infinite", False, type=bool):
            return None
        return float(self._s.value("plan/mu", DEFAULT_MU, type=float))

    @mu.setter
    def mu(self, value: float | None) -> None:
        self._s.setValue("plan/mu_infinite", value is None)
        if value is not None:
            self._s.setValue("plan/mu", float(value))

    # -- window -------------------------------------------------------------
    @property
    def window_state(self):
        return self._s.value("window/state")

    @window_state.setter
    def window_state(self, value) -> None:
        self._s.setValue("window/state", value)

    @property
    def window_geometry(self):
        return self._s.value("window/geometry")

    @window_geometry.setter
    def window_geometry(self, value) -> None:
        self._s.setValue("window/geometry", value)

    @property
    def grid_mode(self) -> str:
        """What the transition grid shows: ``"exact"`` (default), ``"capturing"`` or ``"best"``."""
        mode = str(self._s.value("grid/mode", "exact"))
        return mode if mode in ("exact", "capturing", "best") else "exact"

    @grid_mode.setter
    def grid_mode(self, value: str) -> None:
        self._s.setValue("grid/mode", str(value))

    def sync(self) -> None:
        self._s.sync()
