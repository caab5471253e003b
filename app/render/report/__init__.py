"""The PDF grasp report behind ``pivotfeed report`` and File -> Export report.

Real text (reportlab, DejaVu fonts embedded when installed), page numbers
"page i of n", A4 or Letter. Pictures come from :mod:`app.render` (off-screen
pyvista, works with no display). The PDF is written to a temporary file beside
the target and renamed, so a crash or a cancel never leaves half a report.

Contents, in order: title block and the friction note; a summary a manager can
read; three views of the part; one picture per stable pose; the transition
matrix as a coloured table; the paper's Fig. 6 as a matrix of pictures; per
feasible cell the grasp in numbers; the plans that need several grasps; the
capture regions on the sphere of orientations, the pose probabilities (basin
and solid angle), the capturing cells and the feeding plan; the assumptions.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
    # As in app.render.offscreen, and before app.render.scene imports pyvista/VTK:
    # with no display, VTK must open EGL windows, whoever creates the first one.
    os.environ.setdefault("VTK_DEFAULT_OPENGL_WINDOW", "vtkEGLRenderWindow")

from planner.fileio import atomic_path

from .builder import MM, Builder, numbered_canvas
from .fonts import Fonts

__all__ = ["build_report", "DEFAULT_MAX_PICTURES"]

DEFAULT_MAX_PICTURES = 400
"""Cap on the cell pictures of the Fig. 6 matrix (each ~0.07 s to render)."""


def build_report(matrix, mu, path, paper: str = "a4", progress=None, *,
                 pictures: bool = True, max_pictures: int | None = DEFAULT_MAX_PICTURES,
                 renderer=None, part_name: str | None = None, capturing=None) -> dict:
    """Write the PDF grasp report of ``matrix`` at finger friction ``mu``.

    Parameters
    ----------
    matrix : planner.TransitionMatrix
    mu : float or None
        Static friction coefficient of the fingers; None means infinite.
    path : str or os.PathLike
        Where to write the PDF (atomically: temporary file + rename).
    paper : {"a4", "letter"}
    progress : callable, optional
        ``progress(done, total, text)``, called on the calling thread between
        steps (pictures, sections). An exception raised from it (e.g.
        ``planner.Cancelled``) aborts the report and leaves no file.
    pictures : bool
        False: text and tables only (fast; no renderer needed).
    max_pictures : int or None
        Cap on the cell pictures of the Fig. 6 matrix; when the part has more
        accessible cells, the picture matrix covers the first poses only and
        the PDF says so. None: no cap.
    renderer : app.render.offscreen.Renderer, optional
        Reused if given; otherwise one is created and closed here. Rendering
        happens on the calling thread only.

    Notes
    -----
    Threads: the report may be built on a worker thread (the GUI's File ->
    Export report): it then creates its own off-screen Renderer (its own
    OpenGL context) and uses it only on that thread; this was checked with
    a main-thread plotter rendering at the same time, under X (Xvfb) and
    EGL. Do not pass a ``renderer`` created on another thread. ``progress``
    is called on the worker thread: emit a Qt signal from it, do not touch
    widgets.
    part_name : str, optional
        Shown in the title; default: the part's file name.
    capturing : planner.capturing.CapturingMatrix, optional
        The capturing cells of ``matrix``'s poses: with them the "Capture regions
        and feeding" section lists them and feeds with exact and capturing
        pivots; without, it says they were not computed and how to get them.

    Returns
    -------
    info : dict
        ``pages``, ``seconds``, ``pictures`` (images rendered), ``picture_poses``
        (poses covered by the Fig. 6 matrix) and ``path``.
    """
    from reportlab.lib.pagesizes import A4, letter
    from reportlab.platypus import SimpleDocTemplate

    start = time.perf_counter()
    paper = str(paper).lower()
    if paper not in ("a4", "letter"):
        raise ValueError(f"paper must be 'a4' or 'letter', got {paper!r}")
    pagesize = A4 if paper == "a4" else letter
    part = matrix.part
    name = part_name or (Path(part.source).name if part.source else "(unsaved part)")
    fonts = Fonts()
    builder = Builder(matrix, mu, name, fonts, pagesize, progress, pictures, max_pictures,
                       renderer, capturing)
    try:
        story = builder.story()
    finally:
        builder.close()

    with atomic_path(path, suffix=".pdf.tmp") as tmp:
        margin = 14 * MM
        doc = SimpleDocTemplate(
            tmp, pagesize=pagesize, leftMargin=margin, rightMargin=margin,
            topMargin=margin, bottomMargin=margin + 4 * MM,
            title=f"PivotFeed grasp report: {name}", author="PivotFeed",
            subject="Exact pivot grasps and transition plans", creator="PivotFeed")
        canvasmaker = numbered_canvas(fonts, f"PivotFeed grasp report {fonts.dash} {name}",
                                       builder.date)
        builder.step("laying out pages")
        doc.build(story, canvasmaker=canvasmaker)
    return {"pages": canvasmaker.pages, "seconds": time.perf_counter() - start,
            "pictures": builder.rendered, "picture_poses": builder.picture_poses,
            "path": str(path)}
