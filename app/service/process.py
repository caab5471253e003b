"""The planner's own process: booleans, poses and cells, out of the GUI's interpreter.

Why a process and not threads: the GUI thread shares its interpreter's GIL
with every thread of its process. With planner threads beside it, a frame of
the 3-D view on software GL took twice as long (each of VTK's Python
callbacks waits for the GIL, and the rasterizer's threads lose the CPU), and
so did every repaint of the grid. Here the computing runs in a child process
at the lowest CPU priority (SCHED_IDLE, else nice +10): it has the machine
whenever the GUI is idle, and yields it the moment the GUI paints.

Nothing here imports Qt; :class:`app.gui.jobs.PlannerClient` is the GUI's side.
Requests and replies are the dataclasses of :mod:`app.service.protocol`,
pickled over two pipes (``multiprocessing.connection``). :func:`serve` is the
loop of every worker: this module's handlers answer edits and plans; the
render lane (:mod:`app.gui.render_lane`) runs the same loop with handlers for
pictures and reports.
"""
from __future__ import annotations

import os
import queue
import sys
import threading
import time
import traceback


from planner.caching import LRU

from app.service import protocol as p

__all__ = ["main", "serve", "Service", "PLANNING_HANDLERS", "derived_data"]

_MAX_PARTS = 24
_MAX_BYTES = 768 * 2**20  # parts (and their cached planning data) kept by the service
NICE = 10


def derived_data(part) -> p.Prepared:
    """What the GUI would otherwise compute itself: face ids, volume, outline edges."""
    from planner.part import feature_edges
    return p.Prepared(part.key, part.face_ids, part.volume, feature_edges(part))


class _Parts(LRU):
    """Parts by key: :class:`planner.caching.LRU`, plus a byte budget.

    The LRU bounds a count only; a part of a million triangles (and the
    planning data cached on it) weighs as much as hundreds of small ones, so
    parts past :data:`_MAX_BYTES` are dropped too, oldest first, always
    keeping the newest.
    """

    def __init__(self):
        super().__init__(maxsize=_MAX_PARTS)

    def put(self, key, part) -> None:
        super().put(key, part)
        with self._lock:
            data = self._data
            while len(data) > 1 and sum(q.vertices.nbytes + 4 * q.triangles.nbytes
                                        for q in data.values()) > _MAX_BYTES:
                data.popitem(last=False)

    def add(self, part) -> None:
        self.put(part.key, part)


class _Token:
    """Cancel token of one job (:class:`planner.types.CancelToken`): set once it is cancelled."""

    def __init__(self, job: int, cancelled: set):
        self.job, self._cancelled = job, cancelled

    def is_set(self) -> bool:
        return self.job in self._cancelled


class Service:
    """What a request handler gets: the parts, a way to reply, cancel tokens.

    Handlers run one at a time on the worker's main thread (VTK's contexts
    belong to one thread: the render lane relies on it).
    """

    def __init__(self, outgoing, trace: bool = False):
        self.parts = _Parts()
        self._out = outgoing
        self._cancelled: set[int] = set()
        self.tasks: queue.Queue = queue.Queue()
        self.trace = trace
        self.state: dict = {}  # handlers' own per-process state (a renderer, prepared keys)

    def mark(self, what: str) -> None:
        # PIVOTFEED_TRACE=1: timestamps on stderr (perf_counter, comparable with the GUI's).
        if self.trace:
            print(f"TRACE {time.perf_counter():.4f} {what}", file=sys.stderr, flush=True)

    def send(self, reply) -> None:
        self.mark("send " + type(reply).__name__)
        self._out.send(reply)

    def cancel(self, job: int) -> None:
        self._cancelled.add(int(job))

    def token(self, job: int) -> _Token:
        return _Token(job, self._cancelled)

    def done(self, job: int) -> None:
        """Forget a finished job's cancel mark (the set stays small)."""
        self._cancelled.discard(job)

    def part(self, request):
        """The request's part, or None after answering :class:`Missing`."""
        part = self.parts.get(request.part_key)
        if part is None:
            self.send(p.Missing(request.part_key, p.job_of(request)))
        return part


# -- planning handlers -------------------------------------------------------
def _prepare(service: Service, part) -> None:
    import planner
    planner.prepare(part)
    prepared = service.state.setdefault("prepared", set())
    if part.key not in prepared:
        prepared.add(part.key)
        service.send(derived_data(part))


def _edit(service: Service, request: p.EditRequest) -> None:
    from app.editing import apply_edit  # with the installed edit tools

    part = service.part(request)
    if part is None:
        return
    try:
        after = apply_edit(part, request.edit, request.meshes)
    except Exception as exc:  # EditError and PartError carry message and hint
        service.send(p.EditFailed(request.ticket, getattr(exc, "message", None) or str(exc),
                                  getattr(exc, "hint", ""), type(exc).__name__))
        return
    service.mark("boolean done")
    service.parts.add(after)
    service.send(p.EditDone(request.ticket, p.PartData.of(after), after.volume))
    _prepare(service, after)


def _criterion_arguments(request: p.PlanRequest) -> dict:
    """The planner's ``criterion`` and ``mu`` for the criterion the request names.

    The id crosses the process boundary; the object is the installed plugin's
    (``app.plugins.grasp_criteria()``), resolved here in the service.
    """
    if request.criterion == p.DEFAULT_CRITERION:
        return {}  # the planner's own fast path
    from app import plugins

    criterion = plugins.grasp_criterion(request.criterion)
    return {"criterion": criterion, "mu": request.mu}


def _plan(service: Service, request: p.PlanRequest) -> None:
    import planner
    from app.editing import warm_up

    job = request.job
    token = service.token(job)
    try:
        if token.is_set():
            service.send(p.PlanCancelled(job))
            return
        part = service.part(request)
        if part is None:
            return
        # The poses (and the cells known without work) wait for the first computed
        # cells, so the GUI draws the new grid once, with answers in it.
        held: list = []

        def flush() -> None:
            while held:
                service.send(held.pop(0))

        def on_cells(cells) -> None:
            held.append(p.CellsReady(job, tuple(cells)))
            if any(not c.parallel for c in cells):
                flush()

        try:
            _prepare(service, part)
            # The planned poses (without those the tip-angle filter removes).
            from planner.transitions import planned_poses
            poses, removed = planned_poses(part, request.options)
            held.append(p.PosesReady(job, tuple(poses), planner.marginal_poses(part),
                                     tuple(removed)))
            matrix = planner.transition_matrix(part, request.options, cancel=token,
                                               on_cells=on_cells,
                                               **_criterion_arguments(request))
            flush()
        except planner.Cancelled:
            service.send(p.PlanCancelled(job))
        except Exception as exc:  # reported in the GUI's status bar
            traceback.print_exc()
            service.send(p.PlanFailed(job, f"{type(exc).__name__}: {exc}"))
        else:
            service.send(p.PlanFinished(job, matrix.seconds, matrix.criterion_info))
            if service.tasks.empty():
                # Idle: the solid the next edit starts from (a boolean's input costs
                # as much as the boolean).
                warm_up(part)
    finally:
        service.done(job)


class _Yielding:
    """A capturing job's cancel token: set when cancelled, or when other work is queued.

    Capturing cells take seconds to a minute; handlers run one at a time, so
    an edit queued behind them would wait that long. Instead the capturing
    job stops at its next check and is queued again behind that work.
    """

    def __init__(self, service: Service, job: int):
        self._service, self._token = service, service.token(job)
        self.preempted = False

    def is_set(self) -> bool:
        if self._token.is_set():
            return True
        if not self._service.tasks.empty():
            self.preempted = True
            return True
        return False


def capture_view_data(part, poses, regions):
    """The sphere view's data (:func:`planner.capture_view.capture_view`: plain arrays)."""
    from planner.capture_view import capture_view

    return capture_view(part, poses, regions)


def _check(token) -> None:
    from planner.types import Cancelled

    if token.is_set():
        raise Cancelled()


def _capturing(service: Service, request: p.CapturingRequest) -> None:
    import planner
    from planner import capture, capturing
    from planner.transitions import planned_poses

    job = request.job
    token = _Yielding(service, job)
    finished = True
    try:
        if service.token(job).is_set():
            service.send(p.CapturingFailed(job, "cancelled", cancelled=True))
            return
        part = service.part(request)
        if part is None:
            finished = False  # sent again with its part
            return
        start = time.perf_counter()
        try:
            poses, _removed = planned_poses(part, request.options)
            if not service.state.get(("capture", job)):
                # Between steps too: regions and basins take seconds on a big part and
                # cannot stop inside; they are cached, so a step done is never redone.
                _check(token)
                regions = capture.capture_regions(part)
                _check(token)
                probabilities = capture.basin_probabilities(part)
                _check(token)
                service.send(p.CaptureReady(job, dict(probabilities),
                                            capture_view_data(part, poses, regions)))
                service.state[("capture", job)] = True
            result = capturing.capturing_cells(
                part, request.options, poses=tuple(poses), cancel=token,
                on_row=lambda source, cells: service.send(
                    p.CapturingRows(job, int(source), tuple(cells))))
        except planner.Cancelled:
            if token.preempted and not service.token(job).is_set():
                # Other work came in: run again behind it (from the start).
                service.tasks.put(request)
                finished = False
                return
            service.send(p.CapturingFailed(job, "cancelled", cancelled=True))
        except Exception as exc:  # noqa: BLE001 - said in the window, never fatal
            traceback.print_exc()
            service.send(p.CapturingFailed(job, f"{type(exc).__name__}: {exc}"))
        else:
            service.send(p.CapturingFinished(job, time.perf_counter() - start,
                                             float(result.resolution), float(result.margin)))
    finally:
        if finished:
            service.state.pop(("capture", job), None)
            service.done(job)


PLANNING_HANDLERS = {p.EditRequest: _edit, p.PlanRequest: _plan,
                     p.CapturingRequest: _capturing}
"""Request class -> ``handler(service, request)`` of the planner's process."""


def serve(incoming, outgoing, handlers=None) -> None:
    """Answer requests from ``incoming`` on ``outgoing``; exits when the GUI closes its end.

    Parameters
    ----------
    incoming, outgoing : multiprocessing.connection.Connection
    handlers : dict, optional
        ``{request class: handler(service, request)}``; default
        :data:`PLANNING_HANDLERS`.
    """
    handlers = PLANNING_HANDLERS if handlers is None else handlers
    service = Service(outgoing, trace=bool(os.environ.get("PIVOTFEED_TRACE")))

    def listen() -> None:
        # Cancels and parts take effect at once; work runs in order on the main thread.
        while True:
            try:
                message = incoming.recv()
            except (EOFError, OSError):
                # The GUI is gone (closed or crashed): nothing here is worth finishing.
                os._exit(0)
            if isinstance(message, p.Cancel):
                service.cancel(message.job)
            elif isinstance(message, p.PartData):
                service.parts.add(message.part())
            else:
                service.tasks.put(message)

    threading.Thread(target=listen, name="pivotfeed-listen", daemon=True).start()
    service.send(p.Ready(os.getpid()))
    while True:
        request = service.tasks.get()
        service.mark("start " + type(request).__name__)
        handler = handlers.get(type(request))
        try:
            if handler is None:
                service.send(p.failure_for(request, f"This worker does not answer "
                                                    f"{type(request).__name__}."))
            else:
                handler(service, request)
        except (BrokenPipeError, EOFError, OSError):
            return  # the GUI is gone


def lower_priority() -> None:
    """Run only on CPU time the GUI leaves: SCHED_IDLE where Linux has it, else nice.

    Set before any thread starts, so all of this process's threads inherit it.
    With nice +10 alone a software-GL frame still took up to 60% longer while
    the matrix was being computed.
    """
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
        return
    except (AttributeError, OSError):
        pass
    try:
        os.nice(NICE)
    except OSError:
        pass


_lower_priority = lower_priority  # the old name


def main(argv=None, handlers=None) -> int:
    """``python -m app.service.process READ_FD WRITE_FD`` (started by the GUI)."""
    from multiprocessing.connection import Connection

    argv = list(sys.argv[1:] if argv is None else argv)
    read_fd, write_fd = int(argv[0]), int(argv[1])
    lower_priority()
    serve(Connection(read_fd, writable=False), Connection(write_fd, readable=False), handlers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
