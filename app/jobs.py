"""Background planning: ``PlanJob`` runs the planner on the thread pool.

A job's inputs are immutable and captured on the GUI thread; it talks back
only through queued signals on a small ``QObject`` and never touches widgets.
:class:`PlanScheduler` debounces document changes, cancels superseded jobs and
drops results whose revision is no longer the document's.
"""
from __future__ import annotations

import threading
import time
import traceback

from PySide6.QtCore import QObject, QRunnable, QThreadPool, QTimer, Signal

import planner
from planner import Cancelled, GripperOptions, Part

__all__ = ["JobSignals", "PlanJob", "PlanScheduler", "EditJob", "ThumbnailJob",
           "AutosaveJob"]

CANCELLED = "cancelled"


class JobSignals(QObject):
    poses_ready = Signal(int, object)      # revision, tuple[Pose]
    row_ready = Signal(int, int, object)   # revision, row index (0-based), cells
    finished = Signal(int, object)         # revision, TransitionMatrix
    cancelled = Signal(int)
    failed = Signal(int, str)


class PlanJob(QRunnable):
    """``planner.transition_matrix`` for one revision of the document."""

    def __init__(self, revision: int, part: Part, options: GripperOptions,
                 token: threading.Event):
        super().__init__()
        self.setAutoDelete(False)  # the scheduler holds it until it reports
        self.revision = revision
        self.part = part
        self.options = options
        self.token = token
        self.signals = JobSignals()

    def run(self):
        rev, sig = self.revision, self.signals
        try:
            if self.token.is_set():
                raise Cancelled()
            matrix = self._plan_here()
        except Cancelled:
            sig.cancelled.emit(rev)
        except Exception as exc:  # reported in the status bar, never raised into Qt
            traceback.print_exc()
            sig.failed.emit(rev, f"{type(exc).__name__}: {exc}")
        else:
            sig.finished.emit(rev, matrix)

    def _plan_here(self):
        rev, sig = self.revision, self.signals
        return _plan(self.part, self.options, self.token,
                     lambda poses: sig.poses_ready.emit(rev, poses),
                     lambda i, cells: sig.row_ready.emit(rev, i, tuple(cells)))


def _plan(part, options, token, on_poses, on_row):
    """Poses, then rows as they complete, then the matrix."""
    poses = planner.stable_poses(part)
    on_poses(poses)
    # The planner computes its first row on its own and reports rows in order,
    # so the first answer comes after ~1/m of the work.
    return planner.transition_matrix(part, options, cancel=token, on_row=on_row)


class PlanScheduler(QObject):
    """Turns ``document.part_changed`` into planning results for the current revision.

    Signals carry only results of the document's current revision.
    """

    started = Signal(int)
    poses_ready = Signal(int, object)
    row_ready = Signal(int, int, object)
    finished = Signal(int, object, float)  # revision, matrix, seconds since the change
    failed = Signal(int, str)

    def __init__(self, document, *, debounce_ms: int = 100, pool: QThreadPool | None = None,
                 parent=None):
        super().__init__(parent)
        self.document = document
        self.debounce_ms = debounce_ms
        self.pool = pool or QThreadPool.globalInstance()
        self.jobs_started = 0
        self.cache_hits = 0
        self.last_was_cached = False
        self._jobs: dict[int, PlanJob] = {}
        self._token: threading.Event | None = None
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

    def cancel(self) -> None:
        self._timer.stop()
        if self._token is not None:
            self._token.set()
            self._token = None

    def _on_document_part_changed(self, revision: int) -> None:
        self.cancel()
        self._changed_at = time.perf_counter()
        if self.document.part is None:
            return
        cached = self.document.cached_matrix()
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
        token = threading.Event()
        self._token = token
        job = PlanJob(doc.revision, doc.part, doc.options, token)
        s = job.signals
        s.poses_ready.connect(self._on_job_poses_ready)
        s.row_ready.connect(self._on_job_row_ready)
        s.finished.connect(self._on_job_finished)
        s.cancelled.connect(self._on_job_done)
        s.failed.connect(self._on_job_failed)
        self._jobs[job.revision] = job
        self.jobs_started += 1
        self.started.emit(job.revision)
        self.pool.start(job)

    def _current(self, revision: int) -> bool:
        return revision == self.document.revision

    def _on_job_poses_ready(self, revision, poses):
        if self._current(revision):
            self.poses_ready.emit(revision, poses)

    def _on_job_row_ready(self, revision, i, cells):
        if self._current(revision):
            self.row_ready.emit(revision, i, cells)

    def _on_job_finished(self, revision, matrix):
        self._jobs.pop(revision, None)
        # Stale or not, the result is right for its own inputs: keep it for undo.
        self.document.store_matrix(matrix)
        if self._current(revision):
            self.finished.emit(revision, matrix, time.perf_counter() - self._changed_at)

    def _on_job_done(self, revision):
        self._jobs.pop(revision, None)

    def _on_job_failed(self, revision, message):
        self._jobs.pop(revision, None)
        if self._current(revision):
            self.failed.emit(revision, message)

    def wait(self, msecs: int = 5000) -> bool:
        """Block until the pool is idle (for shutdown and tests)."""
        self.cancel()
        return self.pool.waitForDone(msecs)


class EditSignals(QObject):
    done = Signal(int, object, object, object)   # ticket, edit, before, after
    failed = Signal(int, object, object)         # ticket, edit, exception


class EditJob(QRunnable):
    """``app.editing.apply_edit`` off the GUI thread (a boolean on a big part takes a while)."""

    def __init__(self, ticket: int, part: Part, edit: dict, meshes=None):
        super().__init__()
        self.setAutoDelete(False)
        self.ticket, self.part, self.edit, self.meshes = ticket, part, edit, meshes
        self.signals = EditSignals()

    def run(self):
        from app.editing import apply_edit
        try:
            after = apply_edit(self.part, self.edit, self.meshes)
        except Exception as exc:  # EditError / PartError carry message and hint
            self.signals.failed.emit(self.ticket, self.edit, exc)
            return
        # The planner's per-part preparation (hull, poses, faces, plane index)
        # on a second thread, beside the viewport meshes below: both are needed
        # before the first cell, and numpy releases the GIL.
        prep = threading.Thread(target=_prepare_planning, args=(after,), daemon=True)
        prep.start()
        # Build what the GUI thread will ask for here (cached by part key): VTK
        # filters hold the GIL, so running them beside the planner would stall the GUI.
        from app.widgets.viewport import part_meshes
        part_meshes(after)
        after.volume  # noqa: B018 (cached on the part for the part panel)
        prep.join()
        self.signals.done.emit(self.ticket, self.edit, self.part, after)


def _prepare_planning(part) -> None:
    try:
        planner.stable_poses(part)
        from planner.pivot import geometry
        geometry(part)
    except Exception:  # the plan job reports any failure; this is only a head start
        pass


class AutosaveJob(QRunnable):
    """``Autosaver.save(project)`` off the GUI thread (zipping a big part takes a while)."""

    _lock = threading.Lock()  # one write at a time, in order

    def __init__(self, autosaver, project, on_error=None):
        super().__init__()
        self.autosaver, self.project = autosaver, project
        self.errors: list[str] = []

    def run(self):
        with AutosaveJob._lock:
            try:
                self.autosaver.save(self.project)
            except Exception as exc:  # ProjectError, OSError: the next edit tries again
                self.errors.append(getattr(exc, "message", str(exc)))


class ThumbnailSignals(QObject):
    picture_ready = Signal(str, object, object)   # part key, pose id or (source, target), image
    done = Signal(str)
    failed = Signal(str, str)


class ThumbnailJob(QRunnable):
    """Pictures from :mod:`app.render`, rendered in a child process, streamed back.

    ``kind="poses"``: one ``render_pose`` per stable pose; ``kind="cells"``: one
    ``render_cell`` per accessible cell (the paper's Fig. 6 look). VTK's OpenGL
    contexts belong to one thread and the GUI thread owns the viewport's, so
    the off-screen renderer runs in its own process; this worker thread only
    reads its output, one picture per line, and emits each as it arrives.
    """

    def __init__(self, part: Part, size=(120, 90), kind: str = "poses",
                 options: GripperOptions = GripperOptions()):
        super().__init__()
        self.setAutoDelete(False)
        self.part, self.size, self.kind, self.options = part, size, kind, options
        self.signals = ThumbnailSignals()
        self.token = threading.Event()
        self.key = part.key

    def run(self):
        import subprocess
        import sys
        import tempfile
        from pathlib import Path

        import numpy as np
        key = self.key
        if self.token.is_set():  # superseded before it started
            self.signals.failed.emit(key, CANCELLED)
            return
        try:
            with tempfile.TemporaryDirectory(prefix="pivotfeed-pictures-") as tmp:
                src = Path(tmp) / "part.npz"
                opts = [np.nan if v is None else v for v in self.options.as_dict().values()]
                np.savez(src, vertices=self.part.vertices, triangles=self.part.triangles,
                         com=self.part.com, size=np.array(self.size), options=np.array(opts, float))
                proc = subprocess.Popen(
                    [sys.executable, "-c", "from app.jobs import thumbnail_main; thumbnail_main()",
                     str(src), tmp, self.kind], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                    text=True)
                try:
                    for line in proc.stdout:
                        if self.token.is_set():
                            proc.kill()
                            break
                        fields = line.split()
                        if len(fields) < 2:
                            continue
                        ident = int(fields[0]) if len(fields) == 2 else (int(fields[0]), int(fields[1]))
                        self.signals.picture_ready.emit(key, ident, np.load(fields[-1]))
                    err = proc.stderr.read()
                    code = proc.wait(timeout=60)
                finally:
                    if proc.poll() is None:
                        proc.kill()
                if code != 0 and not self.token.is_set():
                    raise RuntimeError(err.strip().splitlines()[-1] if err.strip() else
                                       f"exit code {code}")
        except Exception as exc:
            self.signals.failed.emit(key, f"{type(exc).__name__}: {exc}")
        else:
            if self.token.is_set():
                self.signals.failed.emit(key, CANCELLED)
            else:
                self.signals.done.emit(key)


def thumbnail_main(argv=None) -> int:
    """Child process of :class:`ThumbnailJob`: ``part.npz outdir poses|cells``.

    Writes one ``.npy`` per picture and prints ``id path`` (poses) or
    ``source target path`` (cells) as each is done.
    """
    import sys
    from pathlib import Path

    import numpy as np

    from app.render import Renderer
    from planner import GripperOptions as _Options, Part as _Part, stable_poses

    src, outdir, kind = (list(argv or sys.argv[1:]) + ["poses"])[:3]
    data = np.load(src)
    part = _Part(data["vertices"], data["triangles"], data["com"])
    size = tuple(int(x) for x in data["size"])
    renderer = Renderer(size)
    try:
        if kind == "cells":
            opts = [None if np.isnan(v) else float(v) for v in data["options"]]
            matrix = planner.transition_matrix(part, _Options(*opts))
            for (s, t), cell in sorted(matrix.cells.items()):
                if cell.grasp is None:
                    continue
                path = Path(outdir) / f"cell-{s}-{t}.npy"
                np.save(path, np.asarray(renderer.render_cell(part, matrix.poses, cell, size)))
                print(s, t, path, flush=True)
        else:
            for pose in stable_poses(part):
                path = Path(outdir) / f"pose-{pose.id}.npy"
                np.save(path, np.asarray(renderer.render_pose(part, pose, size)))
                print(pose.id, path, flush=True)
    finally:
        renderer.close()
    return 0
