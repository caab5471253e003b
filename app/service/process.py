"""The planner's own process: booleans, poses and cells, out of the GUI's interpreter.

Why a process and not threads: the GUI thread shares its interpreter's GIL
with every thread of its process. With planner threads beside it, a frame of
the 3-D view on software GL took twice as long (each of VTK's Python
callbacks waits for the GIL, and the rasterizer's threads lose the CPU), and
so did every repaint of the grid. Here the computing runs in a child process
at the lowest CPU priority (SCHED_IDLE, else nice +10): it has the machine
whenever the GUI is idle, and yields it the moment the GUI paints.

Nothing here imports Qt; :class:`app.gui.jobs.PlannerClient` is the GUI's side.

Protocol: pickled tuples over two pipes (``multiprocessing.connection``),
requests from the GUI in order, replies in the order they happen.

GUI to service:

- ``("part", fields)``: remember a part (:func:`part_fields`).
- ``("edit", ticket, key, edit, meshes)``: apply a boolean edit to the part
  with that key; then prepare the result for planning.
- ``("plan", job, key, options)``: the matrix of that part.
- ``("cancel", job)``: stop plan jobs up to ``job`` (between chunks).

Service to GUI:

- ``("ready", pid)`` once, when imports are done.
- ``("missing", key)`` for a request naming a part it does not hold (the GUI
  sends the part and the request again).
- ``("edited", ticket, fields, derived)`` or
  ``("edit_failed", ticket, type name, message, hint)``.
- ``("prepared", key, derived)``: face ids, volume and outline edges of a part.
- ``("poses", job, poses, marginal poses)``, ``("cells", job, cells)`` per chunk,
  ``("done", job, seconds)``, ``("cancelled", job)``, ``("failed", job, text)``.
"""
from __future__ import annotations

import os
import queue
import sys
import threading
import time
import traceback
from collections import OrderedDict

__all__ = ["main", "part_fields", "part_from_fields", "serve"]

_MAX_PARTS = 24
_MAX_BYTES = 768 * 2**20  # parts (and their cached planning data) kept by the service
NICE = 10


def part_fields(part) -> dict:
    """What rebuilds ``part`` exactly (its key included) in another process."""
    return {"vertices": part.vertices, "triangles": part.triangles, "com": part.com,
            "source": part.source, "com_given": part.com_given, "notes": part.notes,
            "tol": part.tol}


def part_from_fields(fields):
    from planner import Part
    return Part(**fields)


def derived_data(part) -> dict:
    """What the GUI would otherwise compute itself: face ids, volume, outline edges."""
    from planner.part import feature_edges
    return {"face_ids": part.face_ids, "volume": part.volume, "edges": feature_edges(part)}


class _Parts:
    """Parts by key, least recently used dropped past a count or byte budget."""

    def __init__(self):
        self._parts: OrderedDict = OrderedDict()
        self._lock = threading.Lock()

    def add(self, part) -> None:
        with self._lock:
            self._parts[part.key] = part
            self._parts.move_to_end(part.key)
            while len(self._parts) > 1 and (
                    len(self._parts) > _MAX_PARTS
                    or sum(p.vertices.nbytes + 4 * p.triangles.nbytes
                           for p in self._parts.values()) > _MAX_BYTES):
                self._parts.popitem(last=False)

    def get(self, key):
        with self._lock:
            part = self._parts.get(key)
            if part is not None:
                self._parts.move_to_end(key)
            return part


class _Token:
    """Cancel token of plan ``job``: set once the GUI cancels it or anything after."""

    def __init__(self, job: int, state: dict):
        self.job, self.state = job, state

    def is_set(self) -> bool:
        return self.job <= self.state["cancelled"]


def serve(incoming, outgoing) -> None:
    """Answer requests from ``incoming`` on ``outgoing``; exits when the GUI closes its end."""
    import planner

    from app.editing import apply_edit, warm_up  # with the installed edit tools

    parts = _Parts()
    state = {"cancelled": 0}
    tasks: queue.Queue = queue.Queue()
    prepared: set = set()

    trace = bool(os.environ.get("PIVOTFEED_TRACE"))

    def mark(what: str) -> None:
        # PIVOTFEED_TRACE=1: timestamps on stderr (perf_counter, comparable with the GUI's).
        if trace:
            print(f"TRACE {time.perf_counter():.4f} {what}", file=sys.stderr, flush=True)

    def send(*message) -> None:
        mark("send " + message[0])
        outgoing.send(message)

    def listen() -> None:
        # Cancels and parts take effect at once; work runs in order on the main thread.
        while True:
            try:
                message = incoming.recv()
            except (EOFError, OSError):
                # The GUI is gone (closed or crashed): nothing here is worth finishing.
                os._exit(0)
            kind = message[0]
            if kind == "cancel":
                state["cancelled"] = max(state["cancelled"], int(message[1]))
            elif kind == "part":
                parts.add(part_from_fields(message[1]))
            else:
                tasks.put(message)

    def prepare(part) -> None:
        planner.prepare(part)
        if part.key not in prepared:
            prepared.add(part.key)
            send("prepared", part.key, derived_data(part))

    def edit(ticket, key, spec, meshes) -> None:
        part = parts.get(key)
        if part is None:
            send("missing", key)
            return
        try:
            after = apply_edit(part, spec, meshes)
        except Exception as exc:  # EditError and PartError carry message and hint
            send("edit_failed", ticket, type(exc).__name__,
                 getattr(exc, "message", None) or str(exc), getattr(exc, "hint", ""))
            return
        mark("boolean done")
        parts.add(after)
        send("edited", ticket, part_fields(after), {"volume": after.volume})
        prepare(after)

    def plan(job, key, options) -> None:
        token = _Token(job, state)
        if token.is_set():
            send("cancelled", job)
            return
        part = parts.get(key)
        if part is None:
            send("missing", key)
            return
        # The poses (and the cells known without work) wait for the first computed
        # cells, so the GUI draws the new grid once, with answers in it.
        held = []

        def flush() -> None:
            while held:
                send(*held.pop(0))

        def on_cells(cells) -> None:
            held.append(("cells", job, cells))
            if any(not c.parallel for c in cells):
                flush()

        try:
            prepare(part)
            held.append(("poses", job, planner.stable_poses(part), planner.marginal_poses(part)))
            matrix = planner.transition_matrix(part, options, cancel=token, on_cells=on_cells)
            flush()
        except planner.Cancelled:
            send("cancelled", job)
        except Exception as exc:  # reported in the GUI's status bar
            traceback.print_exc()
            send("failed", job, f"{type(exc).__name__}: {exc}")
        else:
            send("done", job, matrix.seconds)
            if tasks.empty():
                # Idle: the solid the next edit starts from (a boolean's input costs
                # as much as the boolean).
                warm_up(part)

    threading.Thread(target=listen, name="pivotfeed-listen", daemon=True).start()
    send("ready", os.getpid())
    handlers = {"edit": edit, "plan": plan}
    while True:
        message = tasks.get()
        mark("start " + message[0])
        try:
            handlers[message[0]](*message[1:])
        except (BrokenPipeError, EOFError, OSError):
            return  # the GUI is gone


def _lower_priority() -> None:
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


def main(argv=None) -> int:
    """``python -m app.service.process READ_FD WRITE_FD`` (started by the GUI)."""
    from multiprocessing.connection import Connection

    argv = list(sys.argv[1:] if argv is None else argv)
    read_fd, write_fd = int(argv[0]), int(argv[1])
    _lower_priority()
    serve(Connection(read_fd, writable=False), Connection(write_fd, readable=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
