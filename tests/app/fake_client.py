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
    capture_ready = Signal(object)
    capturing_rows = Signal(object)
    capturing_finished = Signal(object)
    capturing_failed = Signal(object)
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
        # Capturing replies wait here, one sent per event-loop turn (or per
        # step_capturing() while paused), so that tests can cancel between rows.
        self._capturing: list = []  # [request, part, [replies...]]
        self.capturing_paused = False

    # -- the client's interface ------------------------------------------------
    def plan(self, part, options, *, criterion=p.DEFAULT_CRITERION, mu=None) -> int:
        return self._request(part, lambda rid: p.PlanRequest(rid, part.key, options,
                                                             criterion, mu))

    def capturing(self, part, options) -> int:
        return self._request(part, lambda rid: p.CapturingRequest(rid, part.key, options))

    def edit(self, part, edit, meshes=None) -> int:
        return self._request(part, lambda rid: p.EditRequest(rid, part.key, edit,
                                                             dict(meshes or {})))

    def pose_pictures(self, part, poses, size) -> int:
        return self._request(part, lambda rid: p.PosePicturesRequest(
            rid, part.key, tuple(poses), tuple(size)))

    def cell_pictures(self, matrix, size) -> int:
        return self._request(matrix.part, lambda rid: p.CellPicturesRequest(
            rid, matrix.part.key, p.MatrixData.of(matrix), tuple(size)))

    def report(self, matrix, mu, path, *, paper="a4", part_name=None, units=None,
               capturing=None) -> int:
        return self._request(matrix.part, lambda rid: p.ReportRequest(
            rid, matrix.part.key, p.MatrixData.of(matrix), mu, str(path), paper, part_name,
            units, capturing))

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
        """Answer every request asked so far, now (capturing rows: see :meth:`step_capturing`)."""
        while self._queue:
            request, part = self._queue.pop(0)
            if isinstance(request, p.CapturingRequest):
                self._capturing.append([request, part, list(self._answer(request, part))])
                QTimer.singleShot(0, self._next_capturing)
                continue
            for reply in self._answer(request, part):
                self._emit(request, part, reply)

    def _next_capturing(self) -> None:
        if not self.capturing_paused and self.step_capturing():
            QTimer.singleShot(0, self._next_capturing)

    def step_capturing(self, n: int = 1) -> bool:
        """Send the next ``n`` capturing replies (a cancelled job ends with its next one);
        True while more wait."""
        for _ in range(n):
            if not self._capturing:
                return False
            request, part, replies = self._capturing[0]
            if request.job in self._cancelled:
                self._capturing.pop(0)
                self._emit(request, part, p.CapturingFailed(request.job, "cancelled",
                                                            cancelled=True))
                continue
            reply = replies.pop(0)
            if not replies:
                self._capturing.pop(0)
            self._emit(request, part, reply)
        return bool(self._capturing)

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
        elif isinstance(request, p.CapturingRequest):
            yield from self._answer_capturing(request, part)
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
                                    pictures=False, capturing=request.capturing)
            except Exception as exc:
                yield p.ReportFailed(job, f"{type(exc).__name__}: {exc}")
                return
            yield p.ReportDone(job, request.path, dict(info or {}))

    def _answer_capturing(self, request, part):
        """As :func:`app.service.process._capturing`, through the same module attributes
        (tests monkeypatch ``planner.capturing.capturing_cells``)."""
        import time

        from app.service.process import capture_view_data
        from planner import capture, capturing
        from planner.transitions import planned_poses

        job = request.job
        start = time.perf_counter()
        poses, _removed = planned_poses(part, request.options)
        regions = capture.capture_regions(part)
        yield p.CaptureReady(job, dict(capture.basin_probabilities(part)),
                             capture_view_data(part, poses, regions))
        rows: list = []
        try:
            result = capturing.capturing_cells(
                part, request.options, poses=tuple(poses),
                on_row=lambda source, cells: rows.append(
                    p.CapturingRows(job, int(source), tuple(cells))))
        except Exception as exc:  # noqa: BLE001 - as the process does
            yield from rows
            yield p.CapturingFailed(job, f"{type(exc).__name__}: {exc}")
            return
        yield from rows
        yield p.CapturingFinished(job, time.perf_counter() - start, result.resolution,
                                  result.margin)
