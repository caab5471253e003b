"""Background work: the worker processes' client, the plan scheduler, autosave.

:class:`PlannerClient` talks to a worker process through the dataclasses of
:mod:`app.service.protocol`: the planner's process (:mod:`app.service.process`:
edits and plans) and the render lane (:mod:`app.gui.render_lane`: pictures
and reports) are two instances of it, so the planner never competes with the
GUI thread for the GIL and an edit never queues behind a picture.
:class:`PlanScheduler` debounces document changes, cancels superseded jobs and
drops results whose revision is no longer the document's. The autosave runs on
a thread pool and talks back only through queued signals.
"""
from __future__ import annotations

import atexit
import queue
import threading
import time

from dataclasses import dataclass

from PySide6.QtCore import QObject, QRunnable, QThreadPool, QTimer, Signal

import planner
from planner import GripperOptions, Part

from app.service import protocol as p

__all__ = ["PlannerClient", "PlanScheduler", "AutosaveJob", "Autosaving", "PLANNER", "RENDER_LANE",
           "CAPTURE_LANE", "CaptureResult", "reply_signals"]

PLANNER = "app.service.process"
"""Entry module of the planner's process (edits and plans)."""
RENDER_LANE = "app.gui.render_lane"
"""Entry module of the render lane (pictures and reports)."""
CAPTURE_LANE = "app.service.capture_lane"
"""Entry module of the capture lane (capture regions, basins, capturing cells)."""


def reply_signals(client) -> dict:
    """Reply class -> the client's signal that carries it (the real client's and the fake's)."""
    return {
        p.EditFailed: client.edit_failed, p.Prepared: client.prepared,
        p.PosesReady: client.poses_ready, p.CellsReady: client.cells_ready,
        p.PlanFinished: client.plan_finished, p.PlanCancelled: client.plan_cancelled,
        p.PlanFailed: client.plan_failed, p.CaptureReady: client.capture_ready,
        p.CapturingRows: client.capturing_rows, p.CapturingFinished: client.capturing_finished,
        p.CapturingFailed: client.capturing_failed, p.PictureReady: client.picture_ready,
        p.PicturesDone: client.pictures_done, p.PicturesFailed: client.pictures_failed,
        p.ReportProgress: client.report_progress, p.ReportDone: client.report_done,
        p.ReportFailed: client.report_failed, p.ProcessLost: client.lost,
    }


class PlannerClient(QObject):
    """The GUI's side of one worker process (:data:`PLANNER` or :data:`RENDER_LANE`).

    Requests go down a pipe at once; replies come up on a reader thread and
    are re-emitted on the GUI thread as one typed signal per reply class (and
    all of them as :attr:`replied`). Parts are sent once (the worker keeps
    recent ones by key; it answers :class:`~app.service.protocol.Missing` when
    it has dropped one, and that request is sent again with the part). If the
    process dies, every request it had gets its failure reply and the next
    request starts a new one: the window never waits for it and never goes
    down with it.

    Parameters
    ----------
    entry : str
        Module whose ``main(argv)`` serves (``READ_FD WRITE_FD``).
    start : bool
        Start the process now (the planner: its imports take a second);
        otherwise with the first request.
    """

    replied = Signal(object)          # every reply, after its own signal
    edit_done = Signal(int, object, object, object)  # ticket, part before, edit, part after
    edit_failed = Signal(object)      # EditFailed
    prepared = Signal(object)         # Prepared
    poses_ready = Signal(object)      # PosesReady
    cells_ready = Signal(object)      # CellsReady
    plan_finished = Signal(object)    # PlanFinished
    plan_cancelled = Signal(object)   # PlanCancelled
    plan_failed = Signal(object)      # PlanFailed
    capture_ready = Signal(object)    # CaptureReady
    capturing_rows = Signal(object)   # CapturingRows
    capturing_finished = Signal(object)  # CapturingFinished
    capturing_failed = Signal(object)    # CapturingFailed
    picture_ready = Signal(object)    # PictureReady
    pictures_done = Signal(object)    # PicturesDone
    pictures_failed = Signal(object)  # PicturesFailed
    report_progress = Signal(object)  # ReportProgress
    report_done = Signal(object)      # ReportDone
    report_failed = Signal(object)    # ReportFailed
    lost = Signal(object)             # ProcessLost
    _received = Signal(int, object)   # generation, reply (from the reader thread)

    _instances: dict = {}  # entry -> the application's client (class-wide on purpose)

    @classmethod
    def instance(cls, entry: str = PLANNER) -> "PlannerClient":
        """The application's client of ``entry`` (created on first use)."""
        client = cls._instances.get(entry)
        if client is None:
            from PySide6.QtCore import QCoreApplication
            client = cls._instances[entry] = cls(QCoreApplication.instance(), entry=entry,
                                                 start=entry == PLANNER)
            # Let the worker go before the interpreter (and a virtual display) does:
            # a render lane still connected to an X server that goes away prints
            # an X I/O error at exit.
            atexit.register(client._close_quietly)
        return client

    def _close_quietly(self) -> None:
        try:
            self.close()
        except RuntimeError:
            pass  # the Qt side is already gone

    def __init__(self, parent=None, *, entry: str = PLANNER, start: bool = True):
        super().__init__(parent)
        self.entry = entry
        self._received.connect(self._on_received)
        self._signals = reply_signals(self)
        self._proc = None
        self._outbox = None  # queue.Queue of the writer thread of the running process
        self._generation = 0
        self._known: set[str] = set()
        self._next_id = 0
        # request id -> (request, its part: sent again if the worker dropped it)
        self.pending: dict[int, tuple] = {}
        self.starts = 0
        self.start_error: str | None = None
        if start:
            self.start()

    # -- process ------------------------------------------------------------
    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def start(self) -> None:
        """Start the worker process unless it runs."""
        import os
        import subprocess
        import sys
        from multiprocessing.connection import Connection

        if self.alive:
            return
        down_r, down_w = os.pipe()
        up_r, up_w = os.pipe()
        try:
            proc = subprocess.Popen(
                [sys.executable, "-c", f"import sys; from {self.entry} import main; "
                 "sys.exit(main())", str(down_r), str(up_w)],
                pass_fds=(down_r, up_w), stdin=subprocess.DEVNULL)
        except OSError as exc:
            for fd in (down_w, up_r):
                os.close(fd)
            self.start_error = f"The {self._name} process could not start ({exc})."
            return
        finally:
            os.close(down_r)
            os.close(up_w)
        self.start_error = None
        self._generation += 1
        self.starts += 1
        self._proc = proc
        self._outbox = queue.SimpleQueue()
        self._known = set()
        incoming = Connection(up_r, writable=False)
        generation = self._generation
        threading.Thread(target=self._write, args=(Connection(down_w, readable=False),
                                                   self._outbox),
                         name=f"pivotfeed-{self._name}-writer", daemon=True).start()
        threading.Thread(target=self._read, args=(incoming, generation, proc),
                         name=f"pivotfeed-{self._name}-reader", daemon=True).start()

    @staticmethod
    def _write(out, outbox) -> None:
        # Writes block once the pipe's 64 KiB are full, until the worker reads, and
        # a worker at idle priority may not run for a while on a busy machine: a
        # part of 20k triangles (0.5 MB) written from the GUI thread stalled it.
        while True:
            message = outbox.get()
            if message is None:
                break
            try:
                out.send(message)
            except (OSError, ValueError):
                break  # the reader thread reports the exit and fails what was pending
        try:
            out.close()
        except OSError:
            pass

    @property
    def _name(self) -> str:
        return {PLANNER: "planner", CAPTURE_LANE: "capture"}.get(self.entry, "render")

    def _read(self, incoming, generation, proc) -> None:
        try:
            lost = None
            while True:
                try:
                    reply = incoming.recv()
                except (EOFError, OSError):
                    break
                except Exception as exc:  # an unreadable reply: treat the process as lost
                    lost = p.ProcessLost(f"The {self._name} process sent an unreadable reply "
                                         f"({type(exc).__name__}: {exc}).")
                    break
                self._received.emit(generation, reply)
            incoming.close()
            if lost is None:
                try:
                    code = proc.wait(timeout=5)
                except Exception:
                    code = None
                lost = p.ProcessLost(f"The {self._name} process stopped (exit code {code}).",
                                     code)
            self._received.emit(generation, lost)
        except RuntimeError:
            pass  # the client was deleted (the application is quitting)

    def _on_received(self, generation: int, reply) -> None:
        if generation != self._generation:
            return  # from a process already given up
        if isinstance(reply, p.Missing):
            self._known.discard(reply.part_key)
            if reply.job in self.pending:
                self._send_request(reply.job, force_part=True)
            return
        if isinstance(reply, p.ProcessLost):
            self._lost(reply)
            return
        if isinstance(reply, p.Ready):
            return
        self._dispatch(reply)

    def _dispatch(self, reply) -> None:
        job = p.job_of(reply)
        entry = self.pending.pop(job, None) if isinstance(reply, p.FINAL_REPLIES) else None
        if isinstance(reply, p.EditDone):
            after = reply.after.part()
            after.prime_cache(volume=reply.volume)
            self._known.add(after.key)
            if entry is not None:
                request, before = entry
                self.edit_done.emit(reply.ticket, before, request.edit, after)
        else:
            self._signals[type(reply)].emit(reply)
        self.replied.emit(reply)

    def _lost(self, lost: p.ProcessLost) -> None:
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.kill()
        self._generation += 1  # anything still coming from it is ignored
        if self._outbox is not None:
            self._outbox.put(None)
            self._outbox = None
        pending, self.pending = self.pending, {}
        self.lost.emit(lost)
        for rid, entry in sorted(pending.items()):
            self.pending[rid] = entry  # so that _dispatch finds it
            self._dispatch(p.failure_for(entry[0], lost.why))

    def close(self) -> None:
        proc, self._proc = self._proc, None
        self._generation += 1
        if self._outbox is not None:
            self._outbox.put(None)  # the writer sends what is queued, then closes the pipe
            self._outbox = None
        if proc is not None:
            try:
                proc.wait(timeout=3)
            except Exception:
                proc.kill()

    # -- requests -------------------------------------------------------------
    def plan(self, part: Part, options: GripperOptions, *,
             criterion: str = p.DEFAULT_CRITERION, mu: float | None = None) -> int:
        """Start planning ``part``; replies carry the returned job id."""
        return self._request(part, lambda rid: p.PlanRequest(rid, part.key, options,
                                                             criterion, mu))

    def capturing(self, part: Part, options: GripperOptions) -> int:
        """Capture regions, basin probabilities and capturing cells of ``part``."""
        return self._request(part, lambda rid: p.CapturingRequest(rid, part.key, options))

    def edit(self, part: Part, edit: dict, meshes=None) -> int:
        """Apply ``edit`` to ``part``; :attr:`edit_done` or :attr:`edit_failed` carries the ticket."""
        return self._request(part, lambda rid: p.EditRequest(rid, part.key, edit,
                                                             dict(meshes or {})))

    def pose_pictures(self, part: Part, poses, size) -> int:
        """One :class:`~app.service.protocol.PictureReady` per pose (render lane)."""
        return self._request(part, lambda rid: p.PosePicturesRequest(
            rid, part.key, tuple(poses), tuple(int(s) for s in size)))

    def cell_pictures(self, matrix, size) -> int:
        """One picture per cell with a grasp of ``matrix``, its cells sent along (render lane)."""
        data = p.MatrixData.of(matrix)
        return self._request(matrix.part, lambda rid: p.CellPicturesRequest(
            rid, matrix.part.key, data, tuple(int(s) for s in size)))

    def report(self, matrix, mu, path, *, paper: str = "a4", part_name=None,
               units=None, capturing=None) -> int:
        """Write the PDF report of ``matrix`` (render lane); progress replies, then done or failed.

        ``capturing``: the capturing cells of ``matrix``'s poses (same ids), or None."""
        data = p.MatrixData.of(matrix)
        return self._request(matrix.part, lambda rid: p.ReportRequest(
            rid, matrix.part.key, data, mu, str(path), paper, part_name, units, capturing))

    def cancel(self, job: int) -> None:
        """Stop job ``job`` (the worker checks between chunks or pictures)."""
        self._send(p.Cancel(job))

    def kill_for(self, jobs) -> bool:
        """Stop the worker now if ``jobs`` are all it has; True if it was stopped.

        For the render lane: a :class:`~app.service.protocol.Cancel` waits for
        the picture underway, and a lane that has just started is a second or
        two from its first picture (importing VTK, making a GL context), all of
        it CPU the planner wants for the edit that cancelled it. Its requests
        are answered as cancelled (in the next turn, as replies are), and the
        next request starts a new process.
        """
        proc = self._proc
        if proc is None or not self.pending or set(self.pending) - set(jobs):
            return False
        proc.kill()
        self._proc = None
        self._generation += 1  # the reader's news of the exit is ignored
        if self._outbox is not None:
            self._outbox.put(None)
            self._outbox = None
        pending, self.pending = self.pending, {}
        replies = [p.cancelled_for(request) for _, (request, _part) in sorted(pending.items())]
        QTimer.singleShot(0, lambda: [self._dispatch(r) for r in replies])
        return True

    def _request(self, part: Part, make) -> int:
        self._next_id += 1
        rid = self._next_id
        request = make(rid)
        self.pending[rid] = (request, part)
        self._send_request(rid)
        return rid

    def _send_request(self, rid: int, force_part: bool = False) -> None:
        request, part = self.pending[rid]
        if not self.alive:
            self.start()
        if not self.alive:
            # Answered like any failure, after the caller has the id.
            why = self.start_error or f"The {self._name} process is not running."
            reply = p.failure_for(request, why)
            if isinstance(reply, p.EditFailed):
                reply = p.EditFailed(reply.ticket, why, "Check the installation.")
            QTimer.singleShot(0, lambda: self._dispatch(reply))
            return
        if force_part or part.key not in self._known:
            if not self._send(p.PartData.of(part)):
                return
            self._known.add(part.key)
        self._send(request)

    def _send(self, message) -> bool:
        """Queue ``message`` for the writer thread (pickled there, in order)."""
        if self._outbox is None:
            return False
        self._outbox.put(message)
        return True


@dataclass(frozen=True)
class CaptureResult:
    """What the capturing job of one part found: basin probabilities ({pose id: p}),
    the sphere view's data, and the :class:`planner.capturing.CapturingMatrix`."""

    part_key: str
    options: GripperOptions
    probabilities: dict
    view: object
    matrix: object


class PlanScheduler(QObject):
    """Turns ``document.part_changed`` into planning results for the current revision.

    Planning runs in :class:`PlannerClient`'s process. Signals carry only
    results of the document's current revision: ``cells_ready`` each chunk as
    it is computed, ``row_ready`` each row once complete, in order.

    Once a revision's exact matrix is on screen, :meth:`start_capturing`
    starts its capturing job (:class:`~app.service.protocol.CapturingRequest`):
    ``capture_ready`` (basin probabilities, sphere view), ``capturing_rows``
    per source pose, then ``capturing_finished`` (a :class:`CaptureResult`)
    or ``capturing_failed``. The next change cancels it like a plan.
    """

    started = Signal(int)
    poses_ready = Signal(int, object)
    cells_ready = Signal(int, object)
    row_ready = Signal(int, int, object)
    prepared = Signal(object)  # Prepared: face ids, volume and edges of a part
    finished = Signal(int, object, float)  # revision, matrix, seconds since the change
    failed = Signal(int, str)
    capturing_started = Signal(int)
    capture_ready = Signal(int, object, object)  # revision, {pose id: basin p}, view data
    capturing_rows = Signal(int, int, object)    # revision, source pose id, cells
    capturing_finished = Signal(int, object)     # revision, CaptureResult
    capturing_failed = Signal(int, str)          # revision, message

    def __init__(self, document, *, debounce_ms: int = 100, client: PlannerClient | None = None,
                 criterion: str = p.DEFAULT_CRITERION, capture_client=None, parent=None):
        super().__init__(parent)
        self.document = document
        self.debounce_ms = debounce_ms
        self.criterion = criterion
        self.criterion_uses_mu = False
        self.mu: float | None = None
        self.client = client or PlannerClient.instance()
        c = self.client
        c.prepared.connect(self.prepared)
        c.poses_ready.connect(self._on_client_poses_ready)
        c.cells_ready.connect(self._on_client_cells_ready)
        c.plan_finished.connect(self._on_client_plan_finished)
        c.plan_cancelled.connect(self._on_client_plan_cancelled)
        c.plan_failed.connect(self._on_client_plan_failed)
        # Capturing runs in a lane of its own (default: the capture lane, started
        # with the first request), killed when the part changes.
        self.capture_client = capture_client or PlannerClient.instance(CAPTURE_LANE)
        c = self.capture_client
        c.capture_ready.connect(self._on_client_capture_ready)
        c.capturing_rows.connect(self._on_client_capturing_rows)
        c.capturing_finished.connect(self._on_client_capturing_finished)
        c.capturing_failed.connect(self._on_client_capturing_failed)
        self.capturing = True  # ask for capturing cells after each matrix
        self._capture_jobs: dict[int, dict] = {}
        self._current_capture: int | None = None
        self.jobs_started = 0
        self.cache_hits = 0
        self.last_was_cached = False
        self._jobs: dict[int, dict] = {}
        self._current_job: int | None = None
        self._changed_at = time.perf_counter()
        self._first = True
        self._last_change = 0.0
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.timeout.connect(self._launch)
        document.part_changed.connect(self._on_document_part_changed)

    @property
    def busy(self) -> bool:
        return bool(self._jobs) or self._timer.isActive()

    @property
    def capturing_busy(self) -> bool:
        return bool(self._capture_jobs)

    def cancel(self) -> None:
        self._timer.stop()
        if self._current_job is not None:
            self.client.cancel(self._current_job)
            self._current_job = None
        self._cancel_capturing()

    def pause_capturing(self) -> None:
        """Stop capturing work now (an edit is on its way: the boolean wants the CPU);
        :meth:`resume_capturing` asks again if the part stays."""
        self._cancel_capturing()

    def start_capturing(self, revision: int, matrix) -> None:
        """Capturing cells of ``matrix``, the current revision's (the window asks once its
        grid is complete: a process start or a part sent beside the last exact cells
        would delay them)."""
        if matrix is not None:
            self._launch_capturing(revision, matrix)

    def resume_capturing(self, matrix) -> None:
        """Capturing cells of ``matrix`` (the document's current one) again, after a pause."""
        if matrix is not None and self._current_capture is None:
            self._launch_capturing(self.document.revision, matrix)

    def _cancel_capturing(self) -> None:
        # Kill the lane if this job is all it has: its regions and basins cannot stop
        # inside, and the new part's exact cells want the CPU now.
        job, self._current_capture = self._current_capture, None
        if job is not None and not self.capture_client.kill_for([job]):
            self.capture_client.cancel(job)

    def set_criterion(self, criterion: str, uses_mu: bool, mu: float | None) -> None:
        """Plan with grasp criterion ``criterion`` (an id) at friction ``mu`` from now on.

        Replans the current part when the choice changes it (the service keeps
        the cells, so only the grasps are picked again).
        """
        before = self._criterion_key()
        self.criterion, self.criterion_uses_mu, self.mu = criterion, bool(uses_mu), mu
        if self._criterion_key() != before and self.document.part is not None:
            self._on_document_part_changed(self.document.revision)

    def set_mu(self, mu: float | None) -> None:
        """The friction changed: replans only when the criterion's choice depends on it."""
        self.set_criterion(self.criterion, self.criterion_uses_mu, mu)

    def _criterion_key(self) -> tuple:
        # What a matrix's grasps depend on beyond the part and the gripper limits.
        if self.criterion == p.DEFAULT_CRITERION:
            return ()
        return (self.criterion, self.mu if self.criterion_uses_mu else None)

    def _on_document_part_changed(self, revision: int) -> None:
        self.cancel()
        self._changed_at = time.perf_counter()
        if self.document.part is None:
            return
        cached = self.document.cached_matrix(self._criterion_key())
        self.last_was_cached = cached is not None
        if cached is not None:
            self.cache_hits += 1
            self.finished.emit(revision, cached, time.perf_counter() - self._changed_at)
            return
        # Leading-edge debounce: a lone change (an Apply, an undo) plans at once;
        # a burst of changes (spin box dragging) plans once it pauses.
        now = time.perf_counter()
        burst = not self._first and (now - self._last_change) * 1000.0 < self.debounce_ms
        self._first = False
        self._last_change = now
        if burst:
            self._timer.start(self.debounce_ms)
        else:
            self._launch()

    def _launch(self) -> None:
        doc = self.document
        if doc.part is None:
            return
        job = self.client.plan(doc.part, doc.options, criterion=self.criterion, mu=self.mu)
        self._jobs[job] = {"revision": doc.revision, "part": doc.part, "options": doc.options,
                           "criterion": self._criterion_key(),
                           "poses": None, "marginal": None, "removed": (), "cells": {},
                           "rows": 0}
        self._current_job = job
        self.jobs_started += 1
        self.started.emit(doc.revision)

    def _current(self, revision: int) -> bool:
        return revision == self.document.revision

    def _on_client_poses_ready(self, reply: p.PosesReady) -> None:
        job = self._jobs.get(reply.job)
        if job is None:
            return
        job["poses"], job["marginal"], job["removed"] = reply.poses, reply.marginal, reply.removed
        if self._current(job["revision"]):
            self.poses_ready.emit(job["revision"], reply.poses)

    def _on_client_cells_ready(self, reply: p.CellsReady) -> None:
        job = self._jobs.get(reply.job)
        if job is None:
            return
        rev, cells = job["revision"], reply.cells
        for c in cells:
            job["cells"][(c.source, c.target)] = c
        if self._current(rev):
            self.cells_ready.emit(rev, cells)
        poses, known = job["poses"], job["cells"]
        while job["rows"] < len(poses):
            src = poses[job["rows"]]
            row = [known.get((src.id, d.id)) for d in poses if d is not src]
            if any(c is None for c in row):
                break
            if self._current(rev):
                self.row_ready.emit(rev, job["rows"], tuple(row))
            job["rows"] += 1

    def _on_client_plan_finished(self, reply: p.PlanFinished) -> None:
        job = self._jobs.pop(reply.job, None)
        if job is None:
            return
        info = reply.criterion
        matrix = planner.assemble_matrix(job["part"], job["poses"], job["options"],
                                         job["cells"], reply.seconds, job["marginal"],
                                         criterion=info, mu=getattr(info, "mu", None),
                                         removed=job["removed"])
        # Stale or not, the result is right for its own inputs: keep it for undo.
        self.document.store_matrix(matrix, job["criterion"])
        if self._current(job["revision"]):
            self.finished.emit(job["revision"], matrix, time.perf_counter() - self._changed_at)

    # -- capturing ------------------------------------------------------------
    def _launch_capturing(self, revision: int, matrix) -> None:
        """The capturing job of ``matrix``'s part (after its exact cells, never before)."""
        doc = self.document
        if not self.capturing or not self._current(revision) or matrix.part is not doc.part:
            return
        self._cancel_capturing()
        self.capturing_started.emit(revision)
        cached = doc.cached_capture()
        if cached is not None:
            self.capture_ready.emit(revision, cached.probabilities, cached.view)
            self.capturing_finished.emit(revision, cached)
            return
        job = self.capture_client.capturing(doc.part, doc.options)
        self._capture_jobs[job] = {"revision": revision, "part": doc.part,
                                   "options": doc.options, "poses": tuple(matrix.poses),
                                   "cells": {}, "probabilities": {}, "view": None}
        self._current_capture = job

    def _on_client_capture_ready(self, reply: p.CaptureReady) -> None:
        job = self._capture_jobs.get(reply.job)
        if job is None:
            return
        job["probabilities"], job["view"] = dict(reply.probabilities), reply.view
        if self._current(job["revision"]):
            self.capture_ready.emit(job["revision"], job["probabilities"], reply.view)

    def _on_client_capturing_rows(self, reply: p.CapturingRows) -> None:
        job = self._capture_jobs.get(reply.job)
        if job is None:
            return
        for c in reply.cells:
            job["cells"][(c.source, c.target)] = c
        if self._current(job["revision"]):
            self.capturing_rows.emit(job["revision"], reply.source, reply.cells)

    def _on_client_capturing_finished(self, reply: p.CapturingFinished) -> None:
        from planner.capturing import CapturingMatrix

        job = self._capture_jobs.pop(reply.job, None)
        if job is None:
            return
        if self._current_capture == reply.job:
            self._current_capture = None
        result = CaptureResult(job["part"].key, job["options"], job["probabilities"],
                               job["view"], CapturingMatrix(job["poses"], dict(job["cells"]),
                                                            reply.resolution, reply.margin))
        self.document.store_capture(job["part"], job["options"], result)
        if self._current(job["revision"]):
            self.capturing_finished.emit(job["revision"], result)

    def _on_client_capturing_failed(self, reply: p.CapturingFailed) -> None:
        job = self._capture_jobs.pop(reply.job, None)
        if job is None:
            return
        if self._current_capture == reply.job:
            self._current_capture = None
        if not reply.cancelled and self._current(job["revision"]):
            self.capturing_failed.emit(job["revision"], reply.message)

    def _on_client_plan_cancelled(self, reply: p.PlanCancelled) -> None:
        self._jobs.pop(reply.job, None)

    def _on_client_plan_failed(self, reply: p.PlanFailed) -> None:
        job = self._jobs.pop(reply.job, None)
        if job is not None and self._current(job["revision"]):
            self.failed.emit(job["revision"], reply.message)


class _AutosaveSignals(QObject):
    failed = Signal(str)
    saved = Signal()


class AutosaveJob(QRunnable):
    """``Autosaver.save(project)`` off the GUI thread (zipping a big part takes a while).

    ``signals`` (an :class:`_AutosaveSignals` living on the GUI thread) hears
    ``saved`` or ``failed(message)``.
    """

    _lock = threading.Lock()  # one write at a time, in order (class-wide on purpose)

    def __init__(self, autosaver, project, signals=None):
        super().__init__()
        self.autosaver, self.project = autosaver, project
        self.signals = signals

    def run(self):
        with AutosaveJob._lock:
            try:
                self.autosaver.save(self.project)
            except Exception as exc:  # ProjectError, OSError: the next edit tries again
                if self.signals is not None:
                    self.signals.failed.emit(getattr(exc, "message", None) or str(exc))
            else:
                if self.signals is not None:
                    self.signals.saved.emit()


class Autosaving(QObject):
    """When and how the autosave is written, and what the window hears of it.

    An edit starts :attr:`timer` (2 s; the window saves earlier, once the grid
    is complete, with :meth:`save_if_due`): zipping the project beside the
    planner would slow the first answers. A failure is reported once through
    :attr:`failed` (a full disk would otherwise repeat it at every edit), and
    again only after an autosave has succeeded.

    Parameters
    ----------
    autosaver : app.service.autosave.Autosaver or None
    project : callable
        The project as it is now, or None when there is nothing to save.
    """

    failed = Signal(str)

    def __init__(self, autosaver, project, parent=None):
        super().__init__(parent)
        self.autosaver = autosaver
        self._project = project
        self.pool = QThreadPool(self)
        self.pool.setMaxThreadCount(1)
        self.timer = QTimer(self)
        self.timer.setSingleShot(True)
        self.timer.setInterval(2000)
        self.timer.timeout.connect(self.save)
        self._signals = _AutosaveSignals(self)  # on the GUI thread: jobs' replies are queued
        self._signals.failed.connect(self._on_job_failed)
        self._signals.saved.connect(self._on_job_saved)
        self._failing = False

    def schedule(self) -> None:
        self.timer.start()

    def save_if_due(self) -> None:
        if self.timer.isActive():
            self.timer.stop()
            self.save()

    def save(self) -> None:
        """Write the autosave in the background (parts are immutable: safe to share)."""
        if self.autosaver is None:
            return
        project = self._project()
        if project is not None:
            self.pool.start(AutosaveJob(self.autosaver, project, self._signals))

    def wait(self, msecs: int = 10000) -> bool:
        return self.pool.waitForDone(msecs)

    def _on_job_failed(self, message: str) -> None:
        if not self._failing:
            self._failing = True
            self.failed.emit(message)

    def _on_job_saved(self) -> None:
        self._failing = False
