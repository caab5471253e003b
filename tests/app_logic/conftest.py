"""Fixtures for the app-logic tests: small parts built in memory."""
from __future__ import annotations

import pytest
import trimesh

from planner import make_part


def box_part(size=(10.0, 10.0, 10.0), com=None, source="box.stl"):
    mesh = trimesh.creation.box(size)
    return make_part(mesh.vertices, mesh.faces, com, source=source)


@pytest.fixture
def box():
    """A 10 mm cube centred on the origin."""
    return box_part()
