"""A synchronous, in-process stand-in for :class:`app.gui.jobs.PlannerClient`.

Same requests, same typed signals, same protocol replies; no process. Each
request is answered in the next turn of the event loop (the caller has its id
first, as with the real client), or at once by :meth:`FakeClient.flush`.
Plans and edits are the planner's own; pictures are plain grey images of the
size asked for (nothing renders in the test's interpreter); reports are
written without pictures.
"""
from __future__ import annotations

from PySide6.QtCore import QObject, QTimer, Signal

import numpy as np

import planner
from app.gui.jobs import reply_signals
from app.service import protocol as p
from app.service.process import _criterion_arguments, derived_data

__all__ = ["FakeClient"]


class FakeClient(QObject):
    replied = Signal(object)
    edit_done = Signal(int, object, object, object)
    edit_failed = Signal(object)
    prepared = Signal(object)
    poses_ready = Signal(object)
    cells_ready = Signal(object)
    plan_finished = Signal(object)
    plan_cancelled = Signal(object)
    plan_failed = Signal(object)
    picture_ready = Signal(object)
    pictures_done = Signal(object)
    pictures_failed = Signal(object)
    report_progress = Signal(object)
    report_done = Signal(object)
    report_failed = Signal(object)
    lost = Signal(object)

    def __init__(self, parent=None):
        super().__init__(parent)
        self._next_id = 0
        self._queue: list = []  # (request, part) in order
        self._cancelled: set[int] = set()
        self.pending: dict[int, object] = {}
        self.requests: list = []  # every request, for tests to inspect
        self.alive = True
        self.starts = 0
        self._signals = reply_signals(self)

    # -- the client's interface ------------------------------------------------
    def plan(self, part, options, *, criterion=p.DEFAULT_CRITERION, mu=None) -> int:
        return self._request(part, lambda rid: p.PlanRequest(rid, part.key, options,
                                                             criterion, mu))

    def edit(self, part, edit, meshes=None) -> int:
        return self._request(part, lambda rid: p.EditRequest(rid, part.key, edit,
                                                             dict(meshes or {})))

    def pose_pictures(self, part, poses, size) -> int:
        return self._request(part, lambda rid: p.PosePicturesRequest(
            rid, part.key, tuple(poses), tuple(size)))

    def cell_pictures(self, matrix, size) -> int:
        return self._request(matrix.part, lambda rid: p.CellPicturesRequest(
            rid, matrix.part.key, p.MatrixData.of(matrix), tuple(size)))

    def report(self, matrix, mu, path, *, paper="a4", part_name=None, units=None) -> int:
        return self._request(matrix.part, lambda rid: p.ReportRequest(
            rid, matrix.part.key, p.MatrixData.of(matrix), mu, str(path), paper, part_name,
            units))

    def cancel(self, job: int) -> None:
        self._cancelled.add(job)

    def kill_for(self, jobs) -> bool:
        return False  # nothing to kill: jobs are cancelled by message

    def close(self) -> None:
        self._queue.clear()

    # -- answering ---------------------------------------------------------------
    def _request(self, part, make) -> int:
        self._next_id += 1
        request = make(self._next_id)
        self.requests.append(request)
        self.pending[self._next_id] = request
        self._queue.append((request, part))
        QTimer.singleShot(0, self.flush)
        return self._next_id

    def flush(self) -> None:
        """Answer every request asked so far, now."""
        while self._queue:
            request, part = self._queue.pop(0)
            for reply in self._answer(request, part):
                self._emit(request, part, reply)

    def _emit(self, request, part, reply) -> None:
        if isinstance(reply, p.FINAL_REPLIES):
            self.pending.pop(p.job_of(reply), None)
        if isinstance(reply, p.EditDone):
            self.edit_done.emit(reply.ticket, part, request.edit, reply.after.part())
        else:
            self._signals[type(reply)].emit(reply)
        self.replied.emit(reply)

    def _answer(self, request, part):
        job = p.job_of(request)
        if isinstance(request, p.EditRequest):
            from app.editing import apply_edit
            try:
                after = apply_edit(part, request.edit, request.meshes)
            except Exception as exc:
                yield p.EditFailed(job, getattr(exc, "message", None) or str(exc),
                                   getattr(exc, "hint", ""), type(exc).__name__)
                return
            yield p.EditDone(job, p.PartData.of(after), after.volume)
        elif isinstance(request, p.PlanRequest):
            if job in self._cancelled:
                yield p.PlanCancelled(job)
                return
            yield derived_data(part)
            from planner.transitions import planned_poses  # as the real process does
            poses, removed = planned_poses(part, request.options)
            yield p.PosesReady(job, tuple(poses), planner.marginal_poses(part), tuple(removed))
            chunks: list = []
            matrix = planner.transition_matrix(part, request.options,
                                               on_cells=lambda cells: chunks.append(cells),
                                               **_criterion_arguments(request))
            for cells in chunks:
                yield p.CellsReady(job, tuple(cells))
            yield p.PlanFinished(job, matrix.seconds, matrix.criterion_info)
        elif isinstance(request, (p.PosePicturesRequest, p.CellPicturesRequest)):
            w, h = request.size
            idents = ([q.id for q in request.poses] if isinstance(request, p.PosePicturesRequest)
                      else [k for k, c in sorted(request.matrix.cells.items())
                            if c.grasp is not None])
            for ident in idents:
                if job in self._cancelled:
                    yield p.PicturesFailed(job, "cancelled", cancelled=True)
                    return
                yield p.PictureReady(job, ident, np.full((h, w, 3), 200, np.uint8))
            yield p.PicturesDone(job)
        elif isinstance(request, p.ReportRequest):
            from pathlib import Path

            from app.render.report import build_report
            if job in self._cancelled:
                yield p.ReportFailed(job, "cancelled", cancelled=True)
                return
            try:
                if request.units:
                    part = part.with_units(request.units)
                info = build_report(request.matrix.matrix(part), request.mu, Path(request.path),
                                    paper=request.paper, part_name=request.part_name,
                                    pictures=False)
            except Exception as exc:
                yield p.ReportFailed(job, f"{type(exc).__name__}: {exc}")
                return
            yield p.ReportDone(job, request.path, dict(info or {}))
