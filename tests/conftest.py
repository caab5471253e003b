"""Shared helpers for the planner tests."""
from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# The bundled samples, then the full set in shared/ beside the checkout (CI lays
# a copy of shared/ next to its clone).
PART_DIRS = (ROOT / "resources" / "parts", ROOT.parent / "shared" / "parts")


def planner_function(name):
    """``planner.<name>``, or skip the test while the planner does not have it yet."""
    import planner

    fn = getattr(planner, name, None)
    if fn is None:
        pytest.skip(f"planner.{name} is not implemented yet")
    return fn


def sample_part_path(name) -> Path:
    """Path of a sample part file, or skip when it is not on this machine."""
    for folder in PART_DIRS:
        if (folder / name).is_file():
            return folder / name
    pytest.skip(f"sample part {name} not found in {', '.join(map(str, PART_DIRS))}")
