"""Capturing pivots in the window: the grid's capturing cells, the basins, the feedability figure.

:class:`CapturingPresenter` takes the scheduler's capturing signals
(:class:`app.gui.jobs.PlanScheduler`: they follow each revision's exact
cells) into the transition model, the poses strip and the viewport's capture
view, and keeps the feedability figure in the status area
(:func:`app.service.feedability.feedability_summary`) current on every
matrix, friction change and capturing row. A failing capturing planner is
said in the status area and in the capturing cells' tooltips, never in a
dialog (it would come back at every edit).
"""
from __future__ import annotations

from PySide6.QtCore import QObject, QTimer, Signal
from PySide6.QtWidgets import QLabel

from app.service.feedability import feedability_summary
from planner.capturing import DEFAULT_MARGIN, DEFAULT_RESOLUTION, CapturingMatrix
from planner.types import CapturingCell

__all__ = ["CapturingPresenter"]


class CapturingPresenter(QObject):
    """The capturing side of one window.

    Parameters
    ----------
    window : MainWindow
        Its ``scheduler``, ``model``, ``grid``, ``poses``, ``viewport``, ``document``
        and ``labels`` are used; nothing else.
    """

    feedability_changed = Signal(object)  # Feedability or None
    failed = Signal(str)

    def __init__(self, window, parent=None):
        super().__init__(parent)
        self.window = window
        self.label = QLabel("", window)
        self.label.setToolTip("the best feeding target at the current μ: the pose every "
                              "dropped part is brought to with the fewest grasps on average")
        self.result = None           # CaptureResult of the matrix on screen, once complete
        self.error: str | None = None
        self.feedability = None
        self._said_error: str | None = None  # the failure last said in the status line
        self._rows: dict = {}        # (source, target) -> CapturingCell, while streaming
        self._poses: tuple = ()
        self._view = None            # the capture-region view's data of the part on screen
        self._timer = QTimer(self)   # feedability while rows stream: a few times a second
        self._timer.setSingleShot(True)
        self._timer.setInterval(250)
        self._timer.timeout.connect(self.update_feedability)
        s = window.scheduler
        s.started.connect(self._on_scheduler_started)
        s.capturing_started.connect(self._on_scheduler_capturing_started)
        s.capture_ready.connect(self._on_scheduler_capture_ready)
        s.capturing_rows.connect(self._on_scheduler_capturing_rows)
        s.capturing_finished.connect(self._on_scheduler_capturing_finished)
        s.capturing_failed.connect(self._on_scheduler_capturing_failed)

    # -- state ----------------------------------------------------------------
    @property
    def busy(self) -> bool:
        return self.window.scheduler.capturing_busy

    def complete_matrix(self):
        """The complete capturing matrix of the matrix on screen, or None (not all in yet).

        Of the matrix on screen only: an undo shows a cached matrix before its
        capturing result comes."""
        matrix, result = self.window.matrix, self.result
        if matrix is None or result is None:
            return None
        ok = (result.part_key, result.options) == (matrix.part.key, matrix.options)
        return result.matrix if ok else None

    def capturing_matrix(self):
        """The capturing cells known for the matrix on screen (complete, or the rows so far
        with the others as "no grasp": a lower bound of what capturing adds), or None."""
        matrix = self.window.matrix
        if matrix is None:
            return None
        if self.result is not None:
            return self.complete_matrix()
        if not self._rows or self._poses != tuple(matrix.poses):
            return None
        cells = {(s.id, t.id): self._rows.get((s.id, t.id)) or CapturingCell(s.id, t.id, None, None)
                 for s in self._poses for t in self._poses if s.id != t.id}
        return CapturingMatrix(self._poses, cells, DEFAULT_RESOLUTION, DEFAULT_MARGIN)

    def update_feedability(self) -> None:
        """The status area's figure for the matrix on screen at the current friction."""
        w = self.window
        matrix = w.matrix
        if matrix is None:
            self.label.setText("feedability: planning…")
            return
        capturing = self.capturing_matrix()
        summary = feedability_summary(matrix, capturing, w.mu)
        self.feedability = summary
        if summary is None:
            self.label.setText("")
        else:
            kind = ("exact and capturing pivots" if summary.capturing else "exact pivots")
            if capturing is not None and self.result is None:
                kind += ", capturing rows so far"
            elif not summary.capturing and self.error is None and self.busy:
                kind += "; capturing pivots: planning…"
            text = f"Feeding: {summary.text(w.labels.get(summary.target))}"
            n = len(w.model.capturing_only_ids())
            if n:
                text += f" · {n} cell(s) only by capturing"
            if self.error is not None:
                text += " · capturing unavailable"
                kind += f" (capturing pivots unavailable: {self.error})"
            self.label.setStyleSheet("color: #c92a2a;" if self.error is not None else "")
            self.label.setText(text)
            self.label.setToolTip(f"the best feeding target at μ = "
                                  f"{'∞' if w.mu is None else f'{w.mu:.2f}'} with {kind}: "
                                  f"the pose every dropped part (by basin probability) is "
                                  f"brought to with the fewest grasps on average")
        self.feedability_changed.emit(summary)

    # -- scheduler ----------------------------------------------------------------
    def _on_scheduler_started(self, _revision: int) -> None:
        # The figure stays until the new one is known: a label that changes width
        # relayouts the status bar, a repaint of the window on software GL.
        self.result, self._rows, self.error = None, {}, None

    def _on_scheduler_capturing_started(self, _revision: int) -> None:
        w = self.window
        self.result, self._rows, self.error = None, {}, None
        self._poses = tuple(w.matrix.poses) if w.matrix is not None else ()
        w.model.set_capturing_pending()

    def _on_scheduler_capture_ready(self, _revision: int, _probabilities, view) -> None:
        w = self.window
        self._view = view
        w.viewport.set_capture_view(view)

    def _on_scheduler_capturing_rows(self, _revision: int, _source: int, cells) -> None:
        for c in cells:
            self._rows[(c.source, c.target)] = c
        self.window.model.set_capturing_cells(cells)
        if not self._timer.isActive():
            self._timer.start()

    def _on_scheduler_capturing_finished(self, _revision: int, result) -> None:
        w = self.window
        self.result, self._rows = result, {}
        w.model.set_capturing_matrix(result.matrix)
        self._timer.stop()
        self.update_feedability()

    def _on_scheduler_capturing_failed(self, _revision: int, message: str) -> None:
        w = self.window
        self.error = message
        self._timer.stop()
        w.model.set_capturing_failed(message)
        self.update_feedability()
        if message != self._said_error:  # once, not at every edit
            self._said_error = message
            w.status(f"Capturing pivots unavailable: {message} (exact pivots are unaffected)",
                     error=True)
        self.failed.emit(message)
