"""Background work: planning and edits in the planner's process, pictures, autosave.

:class:`PlannerClient` talks to :mod:`app.service.process` (a child process,
so the planner never competes with the GUI thread for the GIL).
:class:`PlanScheduler` debounces document changes, cancels superseded jobs and
drops results whose revision is no longer the document's. Jobs on thread pools
(autosave, pictures) talk back only through queued signals and never touch widgets.
"""
from __future__ import annotations

import threading
import time

from PySide6.QtCore import QObject, QRunnable, QTimer, Signal

import planner
from planner import GripperOptions, Part

__all__ = ["PlannerClient", "PlanScheduler", "ThumbnailJob", "AutosaveJob"]

CANCELLED = "cancelled"


class PlannerClient(QObject):
    """The GUI's side of :mod:`app.service.process`: one child process per application.

    Requests go down a pipe at once; replies come up on a reader thread and
    are re-emitted on the GUI thread as :attr:`message`. Parts are sent once
    (the service keeps recent ones by key; it says ``missing`` when it has
    dropped one, and the request is sent again with the part). If the process
    dies, every request it had is answered ``failed`` / ``edit_failed`` and the
    next request starts a new one: the window never waits for it and never
    goes down with it.
    """

    message = Signal(object)  # a reply tuple, on the GUI thread
    _received = Signal(int, object)  # generation, reply (from the reader thread)

    _instance = None

    @classmethod
    def instance(cls) -> "PlannerClient":
        """The application's client (created, and its process started, on first use)."""
        if cls._instance is None:
            from PySide6.QtCore import QCoreApplication
            cls._instance = cls(QCoreApplication.instance())
        return cls._instance

    def __init__(self, parent=None):
        super().__init__(parent)
        self._received.connect(self._on_received)
        self._proc = None
        self._out = None
        self._generation = 0
        self._known: set[str] = set()
        self._lock = threading.Lock()
        self._next_id = 0
        self.pending: dict[int, tuple] = {}  # request id -> the request, with its part
        self.starts = 0
        self.start()

    # -- process ------------------------------------------------------------
    @property
    def alive(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def start(self) -> None:
        """Start the service process unless it runs."""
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
                [sys.executable, "-c", "import sys; from app.service.process import main; "
                 "sys.exit(main())", str(down_r), str(up_w)],
                pass_fds=(down_r, up_w), stdin=subprocess.DEVNULL)
        except OSError as exc:
            for fd in (down_w, up_r):
                os.close(fd)
            self.start_error = f"The planner process could not start ({exc})."
            return
        finally:
            os.close(down_r)
            os.close(up_w)
        self.start_error = None
        self._generation += 1
        self.starts += 1
        self._proc = proc
        self._out = Connection(down_w, readable=False)
        self._known = set()
        incoming = Connection(up_r, writable=False)
        generation = self._generation
        threading.Thread(target=self._read, args=(incoming, generation, proc),
                         name="pivotfeed-planner-reader", daemon=True).start()

    def _read(self, incoming, generation, proc) -> None:
        try:
            while True:
                try:
                    reply = incoming.recv()
                except (EOFError, OSError):
                    break
                except Exception as exc:  # an unreadable reply: treat the process as lost
                    self._received.emit(generation,
                                        ("protocol_error", f"{type(exc).__name__}: {exc}"))
                    break
                self._received.emit(generation, reply)
            incoming.close()
            try:
                code = proc.wait(timeout=5)
            except Exception:
                code = None
            self._received.emit(generation, ("exited", code))
        except RuntimeError:
            pass  # the client was deleted (the application is quitting)

    def _on_received(self, generation: int, reply) -> None:
        if generation != self._generation:
            return  # from a process already given up
        kind = reply[0]
        if kind == "missing":
            self._known.discard(reply[1])
            for rid, request in list(self.pending.items()):
                if request[1].key == reply[1]:
                    self._send_request(rid, request, force_part=True)
            return
        if kind in ("exited", "protocol_error"):
            self._lost(reply)
            return
        if kind == "edited":
            from planner import Part
            fields, derived = reply[2], reply[3]
            after = Part(**fields)
            after.prime_cache(**derived)
            self._known.add(after.key)
            reply = ("edited", reply[1], after)
        if kind in ("edited", "edit_failed", "done", "cancelled", "failed"):
            self.pending.pop(reply[1], None)
        self.message.emit(reply)

    def _lost(self, reply) -> None:
        code = reply[1] if reply[0] == "exited" else None
        why = (f"The planner process stopped (exit code {code})." if reply[0] == "exited"
               else f"The planner process sent an unreadable reply ({reply[1]}).")
        proc, self._proc = self._proc, None
        if proc is not None and proc.poll() is None:
            proc.kill()
        self._generation += 1  # anything still coming from it is ignored
        pending, self.pending = self.pending, {}
        for rid, request in sorted(pending.items()):
            if request[0] == "edit":
                self.message.emit(("edit_failed", rid, "RuntimeError", why,
                                   "Apply the edit again; the part is unchanged."))
            else:
                self.message.emit(("failed", rid, why + " It restarts with the next change."))

    def close(self) -> None:
        proc, self._proc = self._proc, None
        self._generation += 1
        if self._out is not None:
            try:
                self._out.close()
            except OSError:
                pass
            self._out = None
        if proc is not None:
            try:
                proc.wait(timeout=3)
            except Exception:
                proc.kill()

    # -- requests -------------------------------------------------------------
    def plan(self, part: Part, options: GripperOptions) -> int:
        """Start planning ``part``; replies carry the returned job id."""
        return self._request(("plan", part, options))

    def edit(self, part: Part, edit: dict, meshes=None) -> int:
        """Apply ``edit`` to ``part`` in the service; replies carry the returned ticket."""
        return self._request(("edit", part, edit, dict(meshes or {})))

    def cancel(self, job: int) -> None:
        """Stop plan jobs up to ``job`` (the service checks between chunks)."""
        self._send(("cancel", job))

    def _request(self, request) -> int:
        self._next_id += 1
        rid = self._next_id
        self.pending[rid] = request
        self._send_request(rid, request)
        return rid

    start_error: str | None = None

    def _send_request(self, rid: int, request, force_part: bool = False) -> None:
        if not self.alive:
            self.start()
        if not self.alive:
            # Answered like any failure, after the caller has the id.
            self.pending.pop(rid, None)
            why = self.start_error or "The planner process is not running."
            reply = (("edit_failed", rid, "RuntimeError", why, "Check the installation.")
                     if request[0] == "edit" else ("failed", rid, why))
            QTimer.singleShot(0, lambda: self.message.emit(reply))
            return
        part = request[1]
        if force_part or part.key not in self._known:
            from app.service.process import part_fields
            if not self._send(("part", part_fields(part))):
                return
            self._known.add(part.key)
        if request[0] == "plan":
            self._send(("plan", rid, part.key, request[2]))
        else:
            self._send(("edit", rid, part.key, request[2], request[3]))

    def _send(self, message) -> bool:
        with self._lock:
            try:
                self._out.send(message)
                return True
            except (OSError, AttributeError, ValueError):
                # The reader thread reports the exit and fails what was pending.
                return False


class PlanScheduler(QObject):
    """Turns ``document.part_changed`` into planning results for the current revision.

    Planning runs in :class:`PlannerClient`'s process. Signals carry only
    results of the document's current revision: ``cells_ready`` each chunk as
    it is computed, ``row_ready`` each row once complete, in order.
    """

    started = Signal(int)
    poses_ready = Signal(int, object)
    cells_ready = Signal(int, object)
    row_ready = Signal(int, int, object)
    prepared = Signal(str, object)  # part key, derived data (face ids, volume, edges)
    finished = Signal(int, object, float)  # revision, matrix, seconds since the change
    failed = Signal(int, str)

    def __init__(self, document, *, debounce_ms: int = 100, client: PlannerClient | None = None,
                 parent=None):
        super().__init__(parent)
        self.document = document
        self.debounce_ms = debounce_ms
        self.client = client or PlannerClient.instance()
        self.client.message.connect(self._on_client_message)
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

    def cancel(self) -> None:
        self._timer.stop()
        if self._current_job is not None:
            self.client.cancel(self._current_job)
            self._current_job = None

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
        job = self.client.plan(doc.part, doc.options)
        self._jobs[job] = {"revision": doc.revision, "part": doc.part, "options": doc.options,
                           "poses": None, "cells": {}, "rows": 0}
        self._current_job = job
        self.jobs_started += 1
        self.started.emit(doc.revision)

    def _current(self, revision: int) -> bool:
        return revision == self.document.revision

    def _on_client_message(self, reply) -> None:
        kind = reply[0]
        if kind == "prepared":
            self.prepared.emit(reply[1], reply[2])
            return
        job = self._jobs.get(reply[1]) if kind in ("poses", "cells", "done", "cancelled",
                                                     "failed") else None
        if job is None:
            return
        rev = job["revision"]
        if kind == "poses":
            job["poses"], job["marginal"] = reply[2], reply[3]
            if self._current(rev):
                self.poses_ready.emit(rev, reply[2])
        elif kind == "cells":
            cells = reply[2]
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
        elif kind == "done":
            del self._jobs[reply[1]]
            matrix = planner.assemble_matrix(job["part"], job["poses"], job["options"],
                                             job["cells"], reply[2], job["marginal"])
            # Stale or not, the result is right for its own inputs: keep it for undo.
            self.document.store_matrix(matrix)
            if self._current(rev):
                self.finished.emit(rev, matrix, time.perf_counter() - self._changed_at)
        elif kind == "cancelled":
            del self._jobs[reply[1]]
        elif kind == "failed":
            del self._jobs[reply[1]]
            if self._current(rev):
                self.failed.emit(rev, reply[2])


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
        self._proc = None

    def cancel(self) -> None:
        """Stop now: the child is killed at once (it may be seconds from its next picture)."""
        self.token.set()
        proc = self._proc
        if proc is not None and proc.poll() is None:
            proc.kill()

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
                    [sys.executable, "-c", "from app.gui.jobs import thumbnail_main; thumbnail_main()",
                     str(src), tmp, self.kind], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                    text=True, preexec_fn=_lower_priority)
                self._proc = proc
                if self.token.is_set():
                    proc.kill()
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


def _lower_priority() -> None:
    """In a child before exec: pictures yield the CPU to the GUI (and its GL rasterizer)."""
    from app.service.process import _lower_priority as lower
    lower()


def thumbnail_main(argv=None) -> int:
    """Child process of :class:`ThumbnailJob`: ``part.npz outdir poses|cells``.

    Writes one ``.npy`` per picture and prints ``id path`` (poses) or
    ``source target path`` (cells) as each is done.
    """
    import sys
    from pathlib import Path

    import numpy as np

    from app.render.offscreen import Renderer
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
