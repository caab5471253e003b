"""PivotFeed planner: stable poses, exact pivot grasps and transition plans.

Pure numpy/scipy/trimesh/manifold3d; never imports Qt or a renderer.

The names of ``__all__`` are resolved on first use (PEP 562): ``import planner``
imports no submodule, and each one, with numpy and whatever scipy, trimesh or
manifold3d it needs, loads when one of its names is first asked for. That
keeps the command line's start short; ``from planner import X`` and
``dir(planner)`` work as before. Submodules are attributes once imported
(``import planner.report``), as for any package.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

# Public name -> the submodule that defines it.
_SOURCES = {
    "TOL": "tolerances", "Tolerances": "tolerances",
    "Cancelled": "types", "CancelToken": "types", "Cell": "types", "Grasp": "types",
    "GripperOptions": "types", "Interval": "types", "Pose": "types",
    "RowCallback": "types", "UserError": "types",
    "Part": "part",
    "MESH_FORMATS": "loading", "PartError": "loading", "load_part": "loading",
    "make_part": "loading",
    "stable_poses": "poses", "marginal_poses": "poses",
    "pivot_cell": "pivot", "pivot_cells": "pivot", "prepare": "pivot",
    "contact_points": "pivot", "envelope_segments": "pivot",
    "Plan": "transitions", "TransitionMatrix": "transitions",
    "transition_matrix": "transitions", "assemble_matrix": "transitions",
}

__all__ = list(_SOURCES)

if TYPE_CHECKING:  # what static tools and IDEs see; nothing runs
    from .loading import MESH_FORMATS, PartError, load_part, make_part
    from .part import Part
    from .pivot import contact_points, envelope_segments, pivot_cell, pivot_cells, prepare
    from .poses import marginal_poses, stable_poses
    from .tolerances import TOL, Tolerances
    from .transitions import Plan, TransitionMatrix, assemble_matrix, transition_matrix
    from .types import (Cancelled, CancelToken, Cell, Grasp, GripperOptions, Interval, Pose,
                        RowCallback, UserError)


def __getattr__(name: str):
    """Import the submodule behind a public name on first use, and keep the name.

    Parameters
    ----------
    name : str

    Raises
    ------
    AttributeError
        If ``name`` is neither public nor a submodule already imported.
    """
    source = _SOURCES.get(name)
    if source is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{source}", __name__), name)
    globals()[name] = value  # the next look-up is a plain attribute
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
