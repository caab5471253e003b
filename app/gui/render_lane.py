"""The render lane: a second worker process for pictures and reports.

It runs :func:`app.service.process.serve`, the planner's own loop, with
handlers that draw with :mod:`app.render`: pose pictures, cell pictures (the
cells of the matrix the GUI shows, sent along, never planned again) and the
PDF report. Why a process of its own: VTK's OpenGL contexts belong to one
thread and the GUI thread owns the viewport's, so nothing renders in the
GUI's interpreter; and pictures take seconds, so in the planner's process an
edit would queue behind them. It runs at idle CPU priority like the planner.

This module imports no Qt: it lives in ``app.gui`` only because it is the
floor that may import both :mod:`app.service` and :mod:`app.render`.
"""
from __future__ import annotations

import sys

from app.service import protocol as p
from app.service.process import main as serve_main

__all__ = ["RENDER_HANDLERS", "main"]


def _renderer(service):
    # One off-screen renderer per process, made and used on the serve loop's thread.
    renderer = service.state.get("renderer")
    if renderer is None:
        from app.render.offscreen import Renderer
        renderer = service.state["renderer"] = Renderer()
    return renderer


def _pictures(service, request, items, draw) -> None:
    """Send ``draw(item)`` for each ``(ident, item)``, checking for a cancel between pictures."""
    import numpy as np

    token = service.token(request.job)
    try:
        for ident, item in items:
            if token.is_set():
                service.send(p.PicturesFailed(request.job, "cancelled", cancelled=True))
                return
            image = np.ascontiguousarray(np.asarray(draw(item), np.uint8)[..., :3])
            service.send(p.PictureReady(request.job, ident, image))
    except (BrokenPipeError, EOFError, OSError):
        raise
    except Exception as exc:  # shown in the status bar; the window carries on without
        service.send(p.PicturesFailed(request.job, f"{type(exc).__name__}: {exc}"))
    else:
        service.send(p.PicturesDone(request.job))
    finally:
        service.done(request.job)


def _pose_pictures(service, request: p.PosePicturesRequest) -> None:
    part = service.part(request)
    if part is None:
        return
    renderer = _renderer(service)
    size = tuple(request.size)
    _pictures(service, request, [(pose.id, pose) for pose in request.poses],
              lambda pose: renderer.render_pose(part, pose, size))


def _cell_pictures(service, request: p.CellPicturesRequest) -> None:
    part = service.part(request)
    if part is None:
        return
    renderer = _renderer(service)
    size, data = tuple(request.size), request.matrix
    cells = [(key, cell) for key, cell in sorted(data.cells.items()) if cell.grasp is not None]
    _pictures(service, request, cells,
              lambda cell: renderer.render_cell(part, data.poses, cell, size))


class _Stop(Exception):
    pass


def _report(service, request: p.ReportRequest) -> None:
    from pathlib import Path

    from app import plugins

    part = service.part(request)
    if part is None:
        return
    if request.units:
        part = part.with_units(request.units)
    token = service.token(request.job)

    def progress(done, total, text):
        service.send(p.ReportProgress(request.job, int(done), int(total), str(text)))
        if token.is_set():
            raise _Stop()  # build_report writes atomically: nothing is left behind

    try:
        if token.is_set():
            raise _Stop()
        # The report exporter of the suffix (the registry's, as on the command line).
        exporter = plugins.exporter_for(Path(request.path), "report")
        options = {"renderer": _renderer(service)} if exporter.id == "pdf" else {}
        if request.capturing is not None and exporter.id == "pdf":
            options["capturing"] = request.capturing
        info = exporter.export(request.matrix.matrix(part), Path(request.path), mu=request.mu,
                               paper=request.paper, part_name=request.part_name,
                               progress=progress, **options)
    except _Stop:
        service.send(p.ReportFailed(request.job, "cancelled", cancelled=True))
    except (BrokenPipeError, EOFError):
        raise
    except Exception as exc:  # OSError of the path included: the window says why
        service.send(p.ReportFailed(request.job, f"{type(exc).__name__}: {exc}"))
    else:
        service.send(p.ReportDone(request.job, request.path, dict(info or {})))
    finally:
        service.done(request.job)


RENDER_HANDLERS = {p.PosePicturesRequest: _pose_pictures,
                   p.CellPicturesRequest: _cell_pictures,
                   p.ReportRequest: _report}


def main(argv=None) -> int:
    """``READ_FD WRITE_FD``, as :func:`app.service.process.main` (started by the GUI)."""
    return serve_main(argv, RENDER_HANDLERS)


if __name__ == "__main__":
    sys.exit(main())
