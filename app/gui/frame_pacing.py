"""Frame pacing: one long thing per event-loop turn while a new part comes on screen.

On a software-rendered window a 3-D frame takes ~35 ms, a grid repaint or a
panel relayout 10-30 ms; back to back in one turn of the event loop they are
one long stall. :class:`FramePacer` spaces them out:

- the new part goes on screen once the grid has painted its first answers
  (the first answer does not wait for a frame), or after 150 ms;
- the actors are set in one turn, the frame rendered in the next, and the
  window composite that shows it (updates of the GL widget held meanwhile)
  in a later one;
- cells that arrive while a frame is underway wait a turn (a grid repaint
  right after the frame would join the frame's window update);
- the panels of a finished matrix are filled in turns of their own.
"""
from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, QTimer, Signal

__all__ = ["FramePacer"]


class FramePacer(QObject):
    """Spaces the work of showing a new part over turns of the event loop.

    Parameters
    ----------
    document : PartDocument
        Its ``revision`` tells held cells and finishing steps that are stale.
    model : TransitionModel
        Receives the cells.
    grid_viewport : QWidget
        The grid's viewport: its paint is the cue to show the part.
    viewport : Viewport
        The 3-D view (``plotter.interactor``, ``render_if_needed``).
    """

    show_part = Signal(object)
    """Poses: put the new part's actors in the viewport now, without a frame (it follows)."""

    def __init__(self, document, model, grid_viewport, viewport, parent=None):
        super().__init__(parent)
        self.document, self.model, self.viewport = document, model, viewport
        self._grid_viewport = grid_viewport
        self._frame_underway = False
        self._held_cells: list = []   # (revision, cell) that arrived during a frame
        self._pending_show = None     # poses of a part not yet on screen
        self._show_after_paint = False
        self._finish_steps: list = []
        self._finish_revision = -1
        self._timer = QTimer(self)
        self._timer.setSingleShot(True)
        self._timer.setInterval(150)
        self._timer.timeout.connect(self._show_pending_part)
        grid_viewport.installEventFilter(self)

    @property
    def finishing(self) -> bool:
        """Steps of a finished matrix still to run."""
        return bool(self._finish_steps)

    def expect_part(self, poses) -> None:
        """A new part's poses arrived: show it after the grid's first answers, or in 150 ms.

        The steps of the previous matrix still to run are dropped: the new
        matrix brings its own.
        """
        self._finish_steps = []
        self._pending_show = poses
        self._timer.start()

    def drop_pending_show(self) -> None:
        """The caller shows the part itself (a complete matrix)."""
        self._pending_show = None
        self._timer.stop()

    def add_cells(self, revision: int, cells) -> None:
        """Cells into the model now, or in the turn after the frame underway."""
        if self._frame_underway:
            self._held_cells += [(revision, c) for c in cells]
            return
        self.model.set_cells(cells)
        if self._pending_show is not None and any(not c.parallel for c in cells):
            self._show_after_paint = True

    def finish_in_turns(self, revision: int, steps) -> None:
        """Run ``steps`` (callables) one per turn, unless ``revision`` is superseded."""
        self._finish_steps = list(steps)
        self._finish_revision = revision
        QTimer.singleShot(1, self._next_finish_step)

    def eventFilter(self, obj, event):
        if (event.type() == QEvent.Paint and self._show_after_paint
                and obj is self._grid_viewport):
            # Once this paint is on screen: the 3-D view of the new part.
            self._show_after_paint = False
            QTimer.singleShot(0, self._show_pending_part)
        return super().eventFilter(obj, event)

    def _show_pending_part(self) -> None:
        poses, self._pending_show = self._pending_show, None
        self._timer.stop()
        if poses is not None and self.document.part is not None:
            # The actors now, the frame as an event of its own: together they would
            # hold the event loop for one long stretch.
            self.show_part.emit(poses)
            QTimer.singleShot(0, self._render_new_part)

    def _render_new_part(self) -> None:
        self._frame_underway = True
        # The frame now, the window composite that shows it in a later turn: back
        # to back they are one long stretch of the event loop on software GL.
        gl = self.viewport.plotter.interactor
        gl.setUpdatesEnabled(False)
        try:
            self.viewport.render_if_needed()
        finally:
            QTimer.singleShot(1, lambda: self._show_frame(gl))

    def _show_frame(self, gl) -> None:
        gl.setUpdatesEnabled(True)  # schedules the paint that shows the rendered frame
        QTimer.singleShot(1, self._release_held_cells)

    def _release_held_cells(self) -> None:
        self._frame_underway = False
        held, self._held_cells = self._held_cells, []
        # Only cells of the revision on screen (pose ids repeat from part to part).
        cells = [c for rev, c in held if rev == self.document.revision]
        if cells:
            self.model.set_cells(cells)

    def _next_finish_step(self) -> None:
        if not self._finish_steps:
            return
        if self._finish_revision != self.document.revision:
            self._finish_steps = []  # superseded: the next result brings its own
            return
        self._finish_steps.pop(0)()
        if self._finish_steps:
            QTimer.singleShot(1, self._next_finish_step)
