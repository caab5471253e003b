"""Requests and replies between the GUI and its worker processes, as frozen dataclasses.

Both sides import this module; messages go over ``multiprocessing.connection``
pipes pickled, and each side dispatches on the message's class, never on a
position in a tuple. The same protocol drives two processes started by
:class:`app.gui.jobs.PlannerClient`: the planner's (:mod:`app.service.process`:
edits and plans) and the render lane (:mod:`app.gui.render_lane`: pictures
and reports), so an edit never queues behind a picture.

Requests (GUI to worker), in order; a :class:`Cancel` and a :class:`PartData`
take effect at once:

- :class:`PartData`: remember a part (sent once per process; a request that
  names a part the worker dropped is answered :class:`Missing`, and the client
  sends the part and the request again).
- :class:`EditRequest`, :class:`PlanRequest`, :class:`CapturingRequest` (planner's
  process; the window asks for capturing cells once a plan's exact cells are in).
- :class:`PosePicturesRequest`, :class:`CellPicturesRequest`,
  :class:`ReportRequest` (render lane).
- :class:`Cancel`.

Replies (worker to GUI), in the order they happen: :class:`Ready`,
:class:`Missing`, :class:`EditDone`, :class:`EditFailed`, :class:`Prepared`,
:class:`PosesReady`, :class:`CellsReady`, :class:`PlanFinished`,
:class:`PlanCancelled`, :class:`PlanFailed`, :class:`CaptureReady`,
:class:`CapturingRows`, :class:`CapturingFinished`, :class:`CapturingFailed`,
:class:`PictureReady`,
:class:`PicturesDone`, :class:`PicturesFailed`, :class:`ReportProgress`,
:class:`ReportDone`, :class:`ReportFailed`; and :class:`ProcessLost`, made by
the client itself when a worker dies or sends something unreadable.

Nothing here imports Qt or a renderer.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = [
    "PartData", "MatrixData", "PlanRequest", "EditRequest", "CapturingRequest", "Cancel",
    "PosePicturesRequest", "CellPicturesRequest", "ReportRequest",
    "Ready", "Missing", "EditDone", "EditFailed", "Prepared", "PosesReady", "CellsReady",
    "PlanFinished", "PlanCancelled", "PlanFailed", "CaptureReady", "CapturingRows",
    "CapturingFinished", "CapturingFailed", "PictureReady", "PicturesDone",
    "PicturesFailed", "ReportProgress", "ReportDone", "ReportFailed", "ProcessLost",
    "Request", "JOB_REPLIES", "FINAL_REPLIES", "job_of", "failure_for", "cancelled_for",
]

DEFAULT_CRITERION = "least-friction"


# -- data ------------------------------------------------------------------
@dataclass(frozen=True)
class PartData:
    """What rebuilds a :class:`planner.Part` exactly (its key included) in another process."""

    vertices: np.ndarray
    triangles: np.ndarray
    com: np.ndarray
    source: str | None
    com_given: bool
    notes: tuple
    tol: Any
    units: str = "mm"

    @classmethod
    def of(cls, part) -> "PartData":
        return cls(part.vertices, part.triangles, part.com, part.source, part.com_given,
                   part.notes, part.tol, part.units)

    def part(self):
        from planner import Part
        return Part(vertices=self.vertices, triangles=self.triangles, com=self.com,
                    source=self.source, com_given=self.com_given, notes=self.notes,
                    tol=self.tol, units=self.units)


@dataclass(frozen=True)
class MatrixData:
    """A finished matrix without its part (the worker holds the part by key).

    Sent with picture and report requests so that the render lane draws the
    cells the GUI shows and never plans them again.
    """

    part_key: str
    poses: tuple
    options: Any
    cells: dict  # (source id, target id) -> Cell
    seconds: float
    marginal: Any
    criterion: Any = None  # planner.criteria.CriterionInfo of the cells' grasps
    removed: tuple = ()  # poses the tip-angle filter left out

    @classmethod
    def of(cls, matrix) -> "MatrixData":
        return cls(matrix.part.key, tuple(matrix.poses), matrix.options, dict(matrix.cells),
                   float(matrix.seconds), getattr(matrix, "marginal", None),
                   matrix.criterion_info, tuple(matrix.removed_poses))

    def matrix(self, part):
        import planner
        info = self.criterion
        return planner.assemble_matrix(part, self.poses, self.options, self.cells,
                                       self.seconds, self.marginal, criterion=info,
                                       mu=getattr(info, "mu", None), removed=self.removed)


# -- requests --------------------------------------------------------------
@dataclass(frozen=True)
class PlanRequest:
    """The matrix of the part with ``part_key``.

    ``criterion`` names the grasp criterion; the service resolves it (the
    planner's own least-friction rule by default). ``mu`` is the finger
    friction a criterion may use.
    """

    job: int
    part_key: str
    options: Any
    criterion: str = DEFAULT_CRITERION
    mu: float | None = None


@dataclass(frozen=True)
class EditRequest:
    """Apply the boolean ``edit`` to the part with ``part_key``, then prepare the result."""

    ticket: int
    part_key: str
    edit: dict
    meshes: dict = field(default_factory=dict)  # sha256 -> bytes of mesh tools

    @property
    def job(self) -> int:
        return self.ticket


@dataclass(frozen=True)
class CapturingRequest:
    """Capture regions, basin probabilities and capturing cells of ``part_key``.

    Answered :class:`CaptureReady` (regions and probabilities, fast), then one
    :class:`CapturingRows` per source pose, then :class:`CapturingFinished` or
    :class:`CapturingFailed`. It yields to any request queued behind it (an edit
    never waits for it): it stops between batches and runs again, from its
    start, once the queue is empty, unless it was cancelled meanwhile.
    """

    job: int
    part_key: str
    options: Any


@dataclass(frozen=True)
class Cancel:
    """Stop job ``job`` (plans between chunks, pictures between pictures, reports between steps)."""

    job: int


@dataclass(frozen=True)
class PosePicturesRequest:
    """One picture per pose of ``poses`` (the poses the GUI shows)."""

    job: int
    part_key: str
    poses: tuple
    size: tuple[int, int]


@dataclass(frozen=True)
class CellPicturesRequest:
    """One picture per cell with a grasp of ``matrix`` (the paper's Fig. 6 look)."""

    job: int
    part_key: str
    matrix: MatrixData
    size: tuple[int, int]


@dataclass(frozen=True)
class ReportRequest:
    """Write the PDF report of ``matrix`` to ``path`` (nothing is written if cancelled)."""

    job: int
    part_key: str
    matrix: MatrixData
    mu: float | None
    path: str
    paper: str = "a4"
    part_name: str | None = None
    units: str | None = None  # the window's label of the part's numbers (not in the key)
    capturing: object | None = None  # planner.capturing.CapturingMatrix of matrix's poses, if any


Request = PlanRequest | EditRequest | CapturingRequest | PosePicturesRequest | CellPicturesRequest | ReportRequest


# -- replies ---------------------------------------------------------------
@dataclass(frozen=True)
class Ready:
    pid: int


@dataclass(frozen=True)
class Missing:
    """Request ``job`` named a part this worker does not hold (dropped, or a new process).

    The client sends the part and that request again.
    """

    part_key: str
    job: int


@dataclass(frozen=True)
class EditDone:
    ticket: int
    after: PartData
    volume: float


@dataclass(frozen=True)
class EditFailed:
    ticket: int
    message: str
    hint: str = ""
    kind: str = "RuntimeError"  # the exception's type name


@dataclass(frozen=True)
class Prepared:
    """Face ids, volume and outline edges of a part, computed by the planner's process."""

    part_key: str
    face_ids: np.ndarray
    volume: float
    edges: Any


@dataclass(frozen=True)
class PosesReady:
    job: int
    poses: tuple
    marginal: Any
    removed: tuple = ()  # the poses GripperOptions.min_tip_angle left out of planning


@dataclass(frozen=True)
class CellsReady:
    job: int
    cells: tuple


@dataclass(frozen=True)
class PlanFinished:
    job: int
    seconds: float
    criterion: Any = None  # planner.criteria.CriterionInfo of the grasps chosen


@dataclass(frozen=True)
class PlanCancelled:
    job: int


@dataclass(frozen=True)
class PlanFailed:
    job: int
    message: str


@dataclass(frozen=True)
class CaptureReady:
    """Capture regions and basin probabilities of a :class:`CapturingRequest`'s part.

    ``probabilities``: {pose id: basin probability}; ``view``: the sphere
    view's data, ``planner.capture_view.capture_view(part, poses, regions)``
    where it exists, else ``{"regions": [{"pose", "level", "area", "arcs":
    [(k, 3) float points]}]}`` (plain, picklable, no planner objects).
    """

    job: int
    probabilities: dict
    view: Any


@dataclass(frozen=True)
class CapturingRows:
    """The capturing cells (:class:`planner.types.CapturingCell`) of source pose ``source``."""

    job: int
    source: int
    cells: tuple


@dataclass(frozen=True)
class CapturingFinished:
    job: int
    seconds: float
    resolution: float
    margin: float


@dataclass(frozen=True)
class CapturingFailed:
    """The capturing planner failed (``message``) or was cancelled."""

    job: int
    message: str
    cancelled: bool = False


@dataclass(frozen=True)
class PictureReady:
    """``ident``: a pose id (pose pictures) or ``(source, target)`` (cell pictures)."""

    job: int
    ident: Any
    image: np.ndarray  # (h, w, 3) uint8


@dataclass(frozen=True)
class PicturesDone:
    job: int


@dataclass(frozen=True)
class PicturesFailed:
    job: int
    message: str
    cancelled: bool = False


@dataclass(frozen=True)
class ReportProgress:
    job: int
    done: int
    total: int
    text: str


@dataclass(frozen=True)
class ReportDone:
    job: int
    path: str
    info: dict


@dataclass(frozen=True)
class ReportFailed:
    job: int
    message: str
    cancelled: bool = False


@dataclass(frozen=True)
class ProcessLost:
    """Made by the client: the worker exited (``code``) or sent an unreadable reply."""

    why: str
    code: int | None = None


JOB_REPLIES = (EditDone, EditFailed, PosesReady, CellsReady, PlanFinished, PlanCancelled,
               PlanFailed, CaptureReady, CapturingRows, CapturingFinished, CapturingFailed,
               PictureReady, PicturesDone, PicturesFailed, ReportProgress,
               ReportDone, ReportFailed)
"""Replies that answer one request (``job``, or ``ticket`` for edits)."""

FINAL_REPLIES = (EditDone, EditFailed, PlanFinished, PlanCancelled, PlanFailed,
                 CapturingFinished, CapturingFailed, PicturesDone,
                 PicturesFailed, ReportDone, ReportFailed)
"""The last reply a request gets."""


def job_of(reply) -> int | None:
    """The request a reply answers, or None."""
    if isinstance(reply, (EditDone, EditFailed, EditRequest)):
        return reply.ticket
    return getattr(reply, "job", None)


def failure_for(request, why: str):
    """The final reply of ``request`` when its worker is gone or never started."""
    if isinstance(request, EditRequest):
        return EditFailed(request.ticket, why, "Apply the edit again; the part is unchanged.")
    if isinstance(request, PlanRequest):
        return PlanFailed(request.job, why + " It restarts with the next change.")
    if isinstance(request, ReportRequest):
        return ReportFailed(request.job, why)
    if isinstance(request, CapturingRequest):
        return CapturingFailed(request.job, why)
    return PicturesFailed(request.job, why)


def cancelled_for(request):
    """The final reply of ``request`` when it was stopped before it was done."""
    if isinstance(request, EditRequest):
        return EditFailed(request.ticket, "The edit was stopped.", "Apply it again.")
    if isinstance(request, PlanRequest):
        return PlanCancelled(request.job)
    if isinstance(request, ReportRequest):
        return ReportFailed(request.job, "cancelled", cancelled=True)
    if isinstance(request, CapturingRequest):
        return CapturingFailed(request.job, "cancelled", cancelled=True)
    return PicturesFailed(request.job, "cancelled", cancelled=True)
