"""Plain immutable result types and the small protocols the planner accepts.

Nothing here imports Qt: the GUI passes its own objects that satisfy
:class:`CancelToken` and :class:`RowCallback`.
"""
from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

__all__ = [
    "DEFAULT_MU",
    "CancelToken",
    "Cancelled",
    "CaptureGrasp",
    "CapturingCell",
    "Cell",
    "Grasp",
    "GripperOptions",
    "Interval",
    "Pose",
    "RowCallback",
    "UserError",
    "readonly",
]


class CancelToken(Protocol):
    """Anything with ``is_set()``; ``threading.Event`` is one."""

    def is_set(self) -> bool: ...


RowCallback = Callable[[int, Sequence["Cell"]], None]
"""``on_row(done_rows, cells_of_that_row)``, called as rows complete."""


class UserError(ValueError):
    """Something the user can fix: what is wrong and what to do about it.

    The base of the planner's and the app's errors that reach a person
    (:class:`planner.PartError`, ``planner.editing.EditError``,
    ``app.service.project.ProjectError``); they are shown as message and hint, never as
    a traceback.

    Attributes
    ----------
    message : str
        What is wrong, one sentence.
    hint : str
        What the user can do about it.
    """

    def __init__(self, message: str, hint: str = ""):
        super().__init__(f"{message} {hint}".strip())
        self.message = message
        self.hint = hint


class Cancelled(Exception):
    """Raised by a long computation whose cancel token was set."""


def readonly(array, dtype=None) -> np.ndarray:
    """A C-contiguous copy that cannot be written, safe to share between threads."""
    out = np.array(array, dtype=dtype, copy=True, order="C")
    out.setflags(write=False)
    return out


def _setstate_readonly(self, state) -> None:
    """Unpickling (results from another process): arrays come back read-only."""
    for name, value in state.items():
        if isinstance(value, np.ndarray):
            value.setflags(write=False)
        object.__setattr__(self, name, value)


DEFAULT_MU = 0.5
"""The finger friction the window, the CLI and the reports start at, unless told otherwise.

A static coefficient a real pad reaches: rubber or polyurethane pads on machined
aluminium, steel or ABS measure about 0.5 to 1 dry, less when oily or dusty, so 0.5
is a fair floor rather than a best case. Infinite friction (``mu=None``, the paper's
accessibility) counts grasps that need pads no material has (a few cells need
mu > 10); a designer's report must not claim them, so infinity is something to ask
for (``--mu inf``, the window's "∞"), never the default. The report's pad advice
(:data:`planner.summary.MARGIN`) multiplies the friction a plan needs, whatever
friction was asked for.
"""


@dataclass(frozen=True)
class GripperOptions:
    """Planning options: the gripper's practical limits and the tip-angle filter.

    All off by default (the paper's semantics: every stable pose, ideal fingers).

    Attributes
    ----------
    max_opening : float or None
        Widest jaw opening; grasps with the contacts further apart are dropped.
    min_height : float or None
        Lowest contact height above the table in the start pose (finger clearance).
    edge_margin : float or None
        Contacts closer than this to an edge of their face are dropped (the
        paper's epsilon: faces shrunk by the margin).
    min_tip_angle : float or None
        Degrees, in [0, 90). Stable poses whose tip angle is below it are removed
        from planning (:func:`planner.transitions.planned_poses`): a part set down on
        such a face rolls off it under the smallest error (a disc on its rim, a gear
        on a tooth tip). They are listed as removed, never silently dropped. Not a
        gripper limit: it changes which poses are planned, not any cell's grasps.
    """

    max_opening: float | None = None
    min_height: float | None = None
    edge_margin: float | None = None
    min_tip_angle: float | None = None

    def __post_init__(self):
        for name in ("max_opening", "min_height", "edge_margin"):
            value = getattr(self, name)
            if value is not None and not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a non-negative number, got {value!r}")
        angle = self.min_tip_angle
        if angle is not None and not (math.isfinite(angle) and 0 <= angle < 90):
            raise ValueError(f"min_tip_angle must be a number of degrees from 0 to under 90, "
                             f"got {angle!r}")

    @property
    def active(self) -> bool:
        """A gripper limit is set (the tip-angle filter is not one: see :attr:`limits`)."""
        return any(v is not None for v in (self.max_opening, self.min_height, self.edge_margin))

    @property
    def limits(self) -> GripperOptions:
        """The gripper limits alone, without the tip-angle filter: what a cell depends on."""
        if self.min_tip_angle is None:
            return self
        return GripperOptions(self.max_opening, self.min_height, self.edge_margin)

    def removes(self, pose: Pose) -> bool:
        """Whether the tip-angle filter removes ``pose`` from planning."""
        return (self.min_tip_angle is not None
                and math.degrees(pose.tip_angle) < self.min_tip_angle)

    def as_dict(self) -> dict:
        return {"max_opening": self.max_opening, "min_height": self.min_height,
                "edge_margin": self.edge_margin, "min_tip_angle": self.min_tip_angle}


@dataclass(frozen=True)
class Pose:
    """A stable resting pose: a stable face of the convex hull.

    ``normal`` is the face's outward unit normal, i.e. the direction of gravity
    in the part frame while resting on it; ``distance`` is the COG's height above
    the table; ``tip_angle`` (radians) is how far the part must tilt before it
    tips off the face (small: fragile set-down).
    """

    id: int
    normal: np.ndarray
    distance: float
    tip_angle: float
    area: float
    marginal: bool = False
    probability: float | None = None
    """Quasi-static estimate of how often a dropped part lands here: the area of
    the pose's gradient-flow basin / 4 pi (:func:`planner.capture.basin_probabilities`)."""
    name: str = ""
    probability_solid_angle: float | None = None
    """The simpler estimate: hull faces' solid angles seen from the COG, each
    unstable face's share given to the pose its steepest descent reaches."""

    def as_dict(self) -> dict:
        out = {"id": self.id, **({"name": self.name} if self.name else {}),
               "normal": _floats(self.normal),
               "distance": float(self.distance), "probability": self.probability,
               "probability_solid_angle": self.probability_solid_angle,
               "tip_angle_deg": math.degrees(self.tip_angle), "area": float(self.area)}
        if self.marginal:
            out["marginal"] = True
        return out


class Interval(NamedTuple):
    """A maximal lambda interval with one pair of contact faces.

    ``face_p1`` is touched by the finger coming from +inf along the axis,
    ``face_p2`` by the one from -inf; ``mu`` is the friction the pair needs.
    (A named tuple: a big part has tens of thousands of these.)
    """

    lo: float
    hi: float
    mu: float
    face_p1: int
    face_p2: int

    @property
    def width(self) -> float:
        return self.hi - self.lo

    def as_dict(self) -> dict:
        return {"lambda": [self.lo, self.hi], "mu_required": self.mu,
                "faces": [self.face_p1, self.face_p2]}


@dataclass(frozen=True)
class Grasp:
    """A concrete exact pivot grasp, in the part file's frame."""

    axis: np.ndarray
    lam: float
    p1: np.ndarray
    p2: np.ndarray
    mu: float

    @property
    def opening(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p2))

    def as_dict(self) -> dict:
        # tolist() makes the same Python floats as float() per element, in one call
        # (a plan report has a grasp per cell: thousands).
        return {"axis": _floats(self.axis), "lambda": float(self.lam),
                "p1": _floats(self.p1), "p2": _floats(self.p2),
                "mu_required": float(self.mu), "opening": self.opening}


@dataclass(frozen=True)
class Cell:
    """Exact pivot grasps from pose ``source`` to pose ``target`` (1-based ids)."""

    source: int
    target: int
    parallel: bool
    intervals: tuple[Interval, ...] = ()
    grasp: Grasp | None = None
    axis: np.ndarray | None = None
    value: float | None = None
    """The grid's number for ``grasp`` under the matrix's grasp criterion (for the
    default, least friction, the friction it needs); None where no grasp is recommended."""
    excluded_by: tuple[str, ...] = ()
    """For a cell with no grasp that has one without the gripper limits: the limits
    (``max_opening``, ``min_height``, ``edge_margin``) that each alone rule it out, or
    all the active ones when only together they do. Empty otherwise."""

    @property
    def accessible(self) -> bool:
        return bool(self.intervals)

    @property
    def min_mu(self) -> float | None:
        return min(iv.mu for iv in self.intervals) if self.intervals else None

    def feasible(self, mu: float | None) -> bool:
        """``mu=None`` means infinite friction."""
        if not self.intervals:
            return False
        return mu is None or self.min_mu <= mu

    def as_dict(self, mu: float | None, *, intervals: bool = True) -> dict:
        """The cell of the plan report; ``intervals=False``: without its last field,
        ``intervals`` (:func:`planner.report.write_json` writes them itself)."""
        min_mu = self.min_mu  # once: feasible() would search the intervals again
        out = {"from": self.source, "to": self.target,
               "accessible": self.accessible, "min_mu": min_mu,
               "feasible": min_mu is not None and (mu is None or min_mu <= mu),
               "grasp": self.grasp.as_dict() if self.grasp else None,
               "value": self.value,
               "excluded_by": list(self.excluded_by)}
        if intervals:
            out["intervals"] = [iv.as_dict() for iv in self.intervals]
        return out


@dataclass(frozen=True)
class CaptureGrasp:
    """A capturing pivot grasp (paper, Sec. 6) for a cell s -> f, file frame.

    After the swing the part hangs with gravity along ``q`` (unit, part frame),
    a configuration inside the capture region C(f), so once set down it settles
    on f by itself. The axis is ``axis`` = s x q / |s x q| through
    ``com - lam * q``; ``p1`` is touched by the finger from +inf along the axis,
    ``p2`` by the one from -inf; ``faces`` are their merged-face ids; ``mu`` the
    friction this grasp needs (the contract's ``mu_required``).
    """

    q: np.ndarray
    axis: np.ndarray
    lam: float
    p1: np.ndarray
    p2: np.ndarray
    faces: tuple[int, int]
    mu: float

    @property
    def opening(self) -> float:
        return float(np.linalg.norm(self.p1 - self.p2))

    def as_dict(self) -> dict:
        return {"q": _floats(self.q), "axis": _floats(self.axis), "lambda": float(self.lam),
                "p1": _floats(self.p1), "p2": _floats(self.p2),
                "faces": [int(self.faces[0]), int(self.faces[1])],
                "mu_required": float(self.mu), "opening": self.opening}


@dataclass(frozen=True)
class CapturingCell:
    """The best capturing pivot grasp from pose ``source`` to pose ``target`` (ids).

    ``min_mu`` is the infimum of the friction over all capturing grasps of the
    cell (None: no capturing grasp is accessible), complete up to the planner's
    angular resolution; ``grasp`` the recommended one, inside C(f) by the
    planner's margin, which may need slightly more (its own ``mu``).
    """

    source: int
    target: int
    min_mu: float | None = None
    grasp: CaptureGrasp | None = None

    @property
    def accessible(self) -> bool:
        return self.min_mu is not None

    def feasible(self, mu: float | None) -> bool:
        """``mu=None`` means infinite friction."""
        return self.min_mu is not None and (mu is None or self.min_mu <= mu)

    def as_dict(self, mu: float | None) -> dict:
        """The contract's ``capturing_cells`` entry."""
        return {"from": self.source, "to": self.target, "accessible": self.accessible,
                "min_mu": self.min_mu, "feasible": self.feasible(mu),
                "grasp": self.grasp.as_dict() if self.grasp else None}


def _floats(values) -> list:
    """A vector as a list of Python floats."""
    return np.asarray(values, dtype=float).tolist()


for _cls in (Pose, Grasp, Cell, CaptureGrasp, CapturingCell):
    _cls.__setstate__ = _setstate_readonly
del _cls
