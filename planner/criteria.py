"""Grasp criteria: what the planner needs of them, and helpers the built-ins share.

A criterion (:class:`planner.plugin_api.GraspCriterion`) re-picks the
recommended grasp of a cell from its intervals. The planner never imports the
built-ins (``plugins/criteria``) nor the registry (``app.plugins``) that turns an
id into an object: it takes the object. ``criterion=None`` is the paper's
choice, least friction, which :mod:`planner.pivot` computes vectorised with the
cells (no extra cost); :func:`is_default` tells a criterion that is the same
choice by its id, so the planner keeps that fast path for it too.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from .types import Cell

__all__ = ["LEAST_FRICTION", "CriterionInfo", "DEFAULT_INFO", "info_of", "is_default",
           "feasible_intervals", "inset", "pick", "EDGE_INSET"]

LEAST_FRICTION = "least-friction"
"""Id of the default criterion (the paper's): the planner's own fast path."""

EDGE_INSET = 0.05
"""Share of an interval's width a grasp at "an end" of it keeps away from that end.

At an interval's end the contact lies on an edge of a face (the pair of faces
changes there), where a small height error moves it off the face. A share of the
width, not an absolute length, keeps the grasp inside every interval however
narrow, and is unit-free; 5% gives up 5% of the criterion's ideal (for largest
lambda, 0.05 x width of lambda) for a margin of 5% of the interval each side.
"""


@dataclass(frozen=True)
class CriterionInfo:
    """What a result records of the criterion that chose its grasps (plain, picklable).

    ``mu`` is the friction the choice was made at (None: infinite, or a
    criterion that does not use it); ``unit`` is ``"length"`` for values in the
    part's units, ``""`` for a pure number.
    """

    id: str
    name: str
    value_label: str
    unit: str = ""
    higher_is_better: bool = False
    uses_mu: bool = False
    mu: float | None = None

    def as_dict(self) -> dict:
        return {"id": self.id, "name": self.name, "value_label": self.value_label,
                "unit": self.unit, "higher_is_better": self.higher_is_better,
                "mu": self.mu if self.uses_mu else None}


DEFAULT_INFO = CriterionInfo(LEAST_FRICTION, "Least friction", "friction μ")


def is_default(criterion) -> bool:
    """True for None and for a criterion with the default's id (least friction)."""
    return criterion is None or getattr(criterion, "id", None) == LEAST_FRICTION


def info_of(criterion, mu: float | None = None) -> CriterionInfo:
    """The :class:`CriterionInfo` of a criterion object (None: the default)."""
    if criterion is None:
        return DEFAULT_INFO
    if isinstance(criterion, CriterionInfo):
        return criterion
    uses_mu = bool(getattr(criterion, "uses_mu", False))
    return CriterionInfo(criterion.id, getattr(criterion, "name", criterion.id),
                         getattr(criterion, "value_label", ""), getattr(criterion, "unit", ""),
                         bool(getattr(criterion, "higher_is_better", False)), uses_mu,
                         mu if uses_mu else None)


def feasible_intervals(cell: Cell, mu: float | None) -> list[int]:
    """Indices of ``cell.intervals`` whose friction is at most ``mu`` (None: all)."""
    return [k for k, iv in enumerate(cell.intervals) if mu is None or iv.mu <= mu]


def inset(lo: float, hi: float, end: str, share: float = EDGE_INSET) -> float:
    """A height near end ``"lo"`` or ``"hi"`` of ``[lo, hi]``, ``share`` of the width inside."""
    if end == "hi":
        return hi - share * (hi - lo)
    if end == "lo":
        return lo + share * (hi - lo)
    raise ValueError(f"end must be 'lo' or 'hi', got {end!r}")


def pick(part, cell: Cell, criterion, mu: float | None) -> Cell:
    """``cell`` with the grasp and value ``criterion`` chooses at friction ``mu``.

    Parallel and inaccessible cells come back unchanged (no grasp to choose).
    """
    if not cell.intervals:
        return cell
    grasp = criterion.choose(part, cell, mu)
    value = None if grasp is None else float(criterion.value(part, cell, grasp))
    if value is not None and not np.isfinite(value):
        value = None
    return dataclasses.replace(cell, grasp=grasp, value=value)
