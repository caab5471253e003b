"""Files that ship with PivotFeed (``resources/``, installed as ``pivotfeed_resources``).

Read through :mod:`importlib.resources`, so an installed copy (a wheel, a bundle)
finds them as well as a source checkout.
"""
from __future__ import annotations

from importlib.resources import as_file, files
from pathlib import Path

__all__ = ["sample_part", "sample_parts", "resource_path"]

SAMPLE = "featuretype.STL"


def resource_path(*names: str) -> Path:
    """A file of ``resources/`` as a path on disk (packages installed from wheels are)."""
    node = files("pivotfeed_resources").joinpath(*names)
    with as_file(node) as path:  # a real path for a plain install; a temporary copy in a zip
        return Path(path)


def sample_part() -> Path:
    """The bundled sample part (a machined block with pockets, holes and slots)."""
    return resource_path("parts", SAMPLE)


def sample_parts() -> list[Path]:
    """Every bundled sample mesh, sorted by name."""
    folder = files("pivotfeed_resources").joinpath("parts")
    return sorted(resource_path("parts", p.name) for p in folder.iterdir()
                  if p.name.lower().endswith((".stl", ".obj", ".ply", ".3mf")))
