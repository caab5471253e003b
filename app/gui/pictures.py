"""Pose thumbnails and cell pictures: their cache, their requests to the render lane.

The pictures are drawn in the render lane (:mod:`app.gui.render_lane`)
through a :class:`~app.gui.jobs.PlannerClient`; the cell pictures are drawn
from the cells of the matrix on screen, sent with the request. This object
keeps what came back by part key (pose pictures) and by ``(part key,
options)`` (cell pictures), so that undo shows known pictures at once, and
says which ones belong on screen through its signals.
"""
from __future__ import annotations

import numpy as np
from PySide6.QtCore import QObject, QTimer, Signal
from PySide6.QtGui import QIcon, QImage, QPixmap

__all__ = ["Pictures", "qicon"]


def qicon(image: np.ndarray) -> QIcon:
    """A QIcon of an (h, w, 3 or 4) uint8 image."""
    image = np.ascontiguousarray(np.asarray(image, np.uint8)[..., :3])
    h, w, _ = image.shape
    qimage = QImage(image.data, w, h, 3 * w, QImage.Format_RGB888).copy()
    return QIcon(QPixmap.fromImage(qimage))


class Pictures(QObject):
    """Pictures of the current part, from the render lane, kept by what they show.

    Parameters
    ----------
    client : PlannerClient or None
        The render lane's client; None: no pictures (tests, ``--bare``).
    pose_size, cell_size : (int, int)
    poses : bool
        Pose thumbnails too (cell pictures are asked for only when shown).
    delay_ms : int
        Requests wait this long and go out together, unless cancelled
        meanwhile. The render lane and the planner both run at idle priority
        and share the CPU: a warm lane drawing the last part's pictures beside
        the next edit's boolean and plan made the first cell come twice as late
        (gui_bench: 130-160 ms against 70 without the delay, 91-96 with it; the
        bench's 300 ms between edits leaves the lane time to start). A designer
        who edits again at once never waits for pictures nobody looked at.
    """

    pose_picture_ready = Signal(str, int, object)  # part key, pose id, QIcon
    cell_picture_ready = Signal(object, object, object)  # (part key, options), (s, t), QIcon
    failed = Signal(str)  # a message for the status bar
    cancelled = Signal()  # pictures were stopped before they were complete

    def __init__(self, client, pose_size, cell_size, *, poses: bool = True,
                 delay_ms: int = 250, parent=None):
        super().__init__(parent)
        self.client = client
        self.poses_enabled = poses
        self.pose_size, self.cell_size = tuple(pose_size), tuple(cell_size)
        self._poses: dict[str, dict[int, QIcon]] = {}   # part key -> pose id -> icon
        self._cells: dict[tuple, dict] = {}            # (part key, options) -> (s, t) -> icon
        self._jobs: dict[int, tuple] = {}              # job -> ("poses", key) | ("cells", key)
        self._waiting: list[tuple] = []                # (what, send) until the delay is over
        self._delay = QTimer(self)
        self._delay.setSingleShot(True)
        self._delay.setInterval(delay_ms)
        self._delay.timeout.connect(self._on_delay_timeout)
        if client is not None:
            client.picture_ready.connect(self._on_client_picture_ready)
            client.pictures_done.connect(self._on_client_pictures_done)
            client.pictures_failed.connect(self._on_client_pictures_failed)

    def pending(self) -> bool:
        """Pictures asked for and not all there yet."""
        return bool(self._jobs or self._waiting)

    def pose_icons(self, part_key: str) -> dict[int, QIcon]:
        return dict(self._poses.get(part_key, {}))

    def cell_icons(self, matrix) -> dict:
        return dict(self._cells.get((matrix.part.key, matrix.options), {}))

    def request_poses(self, part, poses) -> None:
        """Pictures of ``poses`` of ``part``, unless known or on their way."""
        if self.client is None or not self.poses_enabled or part.key in self._poses:
            return
        self._poses[part.key] = {}  # known from now on: asked for once
        self._wait(("poses", part.key),
                   lambda: self.client.pose_pictures(part, poses, self.pose_size))

    def request_cells(self, matrix) -> None:
        """Pictures of the cells with a grasp of ``matrix``, drawn from its own cells."""
        key = (matrix.part.key, matrix.options)
        if self.client is None or key in self._cells:
            return
        self._cells[key] = {}
        self._wait(("cells", key), lambda: self.client.cell_pictures(matrix, self.cell_size))

    def cancel(self, keep_part_key: str | None = None) -> None:
        """Stop the pictures of every part but ``keep_part_key`` (None: all)."""
        def stale(what) -> bool:
            kind, key = what
            return keep_part_key is None or (key if kind == "poses" else key[0]) != keep_part_key

        for what, _send in [w for w in self._waiting if stale(w[0])]:
            self._forget(what)  # never sent: asked for again when it is needed
        self._waiting = [w for w in self._waiting if not stale(w[0])]
        stale_jobs = [job for job, what in self._jobs.items() if stale(what)]
        # Killed if they are all the lane has (no report): a Cancel would let the
        # picture underway, or a cold start, take CPU from the edit.
        if stale_jobs and not self.client.kill_for(stale_jobs):
            for job in stale_jobs:
                self.client.cancel(job)

    def _wait(self, what, send) -> None:
        self._waiting.append((what, send))
        self._delay.start()

    def _on_delay_timeout(self) -> None:
        waiting, self._waiting = self._waiting, []
        for what, send in waiting:
            self._jobs[send()] = what

    def _forget(self, what) -> None:
        kind, key = what
        (self._poses if kind == "poses" else self._cells).pop(key, None)

    def _on_client_picture_ready(self, reply) -> None:
        what = self._jobs.get(reply.job)
        if what is None:
            return
        kind, key = what
        icon = qicon(reply.image)
        if kind == "poses":
            self._poses.setdefault(key, {})[reply.ident] = icon
            self.pose_picture_ready.emit(key, reply.ident, icon)
        else:
            self._cells.setdefault(key, {})[tuple(reply.ident)] = icon
            self.cell_picture_ready.emit(key, tuple(reply.ident), icon)

    def _on_client_pictures_done(self, reply) -> None:
        self._jobs.pop(reply.job, None)

    def _on_client_pictures_failed(self, reply) -> None:
        what = self._jobs.pop(reply.job, None)
        if what is None:
            return
        self._forget(what)  # the partial set: asked for again when it is needed
        if reply.cancelled:
            self.cancelled.emit()
        else:
            self.failed.emit(reply.message)
