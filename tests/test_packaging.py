"""What an installed copy needs: every package listed, the sample parts as package data."""
from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_every_package_folder_is_listed():
    config = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    listed = set(config["packages"])
    found = set()
    for top in ("planner", "app", "plugins"):
        for init in (ROOT / top).rglob("__init__.py"):
            if "__pycache__" not in init.parts:
                found.add(".".join(init.parent.relative_to(ROOT).parts))
    assert found <= listed, f"packages missing from pyproject.toml: {sorted(found - listed)}"
    assert config["package-dir"]["pivotfeed_resources"] == "resources"


def test_sample_part_is_read_as_package_data():
    from app.resources import sample_part, sample_parts

    assert sample_part().is_file() and sample_part().name == "featuretype.STL"
    assert len(sample_parts()) >= 5
