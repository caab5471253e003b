"""Qt item models over planner results."""
from .transition_model import (CellRole, ChangedRole, InfeasibleRole, MuRole, PictureRole,
                               PoseIdRole, StateRole, TransitionModel)

__all__ = ["TransitionModel", "CellRole", "MuRole", "InfeasibleRole", "ChangedRole",
           "StateRole", "PoseIdRole", "PictureRole"]
