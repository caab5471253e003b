"""PivotFeed planner: stable poses, exact pivot grasps and transition plans.

Pure numpy/scipy/trimesh/manifold3d; never imports Qt or a renderer.
"""
from .tolerances import TOL, Tolerances
from .types import (Cancelled, CancelToken, Cell, Grasp, GripperOptions, Interval, Pose,
                    RowCallback, UserError)
from .part import Part
from .loading import MESH_FORMATS, PartError, load_part, make_part
from .poses import marginal_poses, stable_poses
from .pivot import contact_points, envelope_segments, pivot_cell, pivot_cells, prepare
from .transitions import Plan, TransitionMatrix, assemble_matrix, transition_matrix

__all__ = [
    "TOL", "Tolerances", "Cancelled", "CancelToken", "Cell", "Grasp", "GripperOptions",
    "Interval", "Pose", "RowCallback", "UserError", "Part", "MESH_FORMATS", "PartError", "load_part", "make_part", "stable_poses", "marginal_poses",
    "pivot_cell", "pivot_cells", "prepare", "contact_points", "envelope_segments", "Plan", "TransitionMatrix", "transition_matrix", "assemble_matrix",
]
