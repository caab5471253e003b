"""What the 3-D view shows: a pose or a cell, remembered by display number across edits.

Pose ids are renumbered by every plan; display numbers
(:class:`planner.identity.PoseNumbering`) survive edits, so the selection is
kept as numbers and found again in each new matrix.
"""
from __future__ import annotations

from PySide6.QtCore import QObject, QSignalBlocker, Qt, Signal

__all__ = ["Selection"]


class Selection(QObject):
    """The shown pose or cell, in the viewport, the grid and the poses strip.

    Parameters
    ----------
    document : PartDocument
    numbering : planner.identity.PoseNumbering
    model : TransitionModel
    grid : TransitionGrid
    poses : PosesStrip
    viewport : Viewport
    """

    cell_shown = Signal(object, object)  # the cell on screen, the poses it refers to
    cell_hidden = Signal()  # a pose (no cell) on screen


    def __init__(self, document, numbering, model, grid, poses, viewport, parent=None):
        super().__init__(parent)
        self.document, self.numbering, self.model = document, numbering, model
        self.grid, self.strip, self.viewport = grid, poses, viewport
        self.pose: int | None = None                # display number of the pose shown
        self.cell: tuple[int, int] | None = None    # display numbers of the cell shown
        self.reset_camera = False                   # a newly opened part: fit the camera once

    def reset(self) -> None:
        """A new part: fit the camera when it is first shown."""
        self.reset_camera = True

    def current_pose(self, poses):
        return self.numbering.pose(poses, self.pose)

    def show_pose(self, poses, render: bool = True) -> None:
        """The pose shown before (by number), else the lowest number."""
        part = self.document.part
        labels = self.numbering.labels
        if not poses:
            self.viewport.show_part(part, None, render=render)
            return
        pose = self.numbering.pose(poses, self.pose) if self.pose else None
        if pose is None:
            pose = min(poses, key=lambda p: labels.get(p.id, p.id))
        self.pose = labels.get(pose.id)
        reset, self.reset_camera = self.reset_camera, False
        self.viewport.show_part(part, pose, render=render or reset, reset_camera=reset)
        self.strip.select_pose(pose.id)

    def restore(self, matrix) -> None:
        """Show in ``matrix`` the cell (or else the pose) shown before it."""
        if self.cell is not None:
            s = self.numbering.pose(matrix.poses, self.cell[0])
            t = self.numbering.pose(matrix.poses, self.cell[1])
            if s is not None and t is not None:
                self.show_cell(matrix.cell(s.id, t.id), matrix.poses)
                view = self.grid.view
                with QSignalBlocker(view), QSignalBlocker(view.selectionModel()):
                    self.grid.select(self.model.row_of(s.id), self.model.row_of(t.id))
                return
            self.cell = None
        self.show_pose(matrix.poses)

    def show_cell(self, cell, poses) -> None:
        labels = self.numbering.labels
        a, b = labels.get(cell.source), labels.get(cell.target)
        self.cell = (a, b)
        self.pose = a
        by_id = {p.id: p for p in poses}
        self.viewport.show_cell(self.document.part, poses, cell,
                                f"pose {_said(a, by_id.get(cell.source))} to pose "
                                f"{_said(b, by_id.get(cell.target))}")
        self.strip.select_pose(cell.source)
        self.cell_shown.emit(cell, tuple(poses))

    def on_grid_cell_selected(self, row: int, col: int) -> None:
        cell = self.model.index(row, col).data(Qt.UserRole + 1)
        if cell is not None:
            self.show_cell(cell, self.model.poses)

    def on_viewport_animation_finished(self) -> None:
        """After Play the part rests in the target pose: say so in the caption and the strip."""
        if self.cell is None:
            return
        a, b = self.cell
        target = self.numbering.pose(self.model.poses, b)
        if target is None:
            return
        self.pose = b
        name = f", {target.name}" if target.name else ""
        self.viewport.set_caption(f"pose {b}: set down after the pivot from pose {a}{name} "
                                  f"(Play replays it)")
        with QSignalBlocker(self.strip):
            self.strip.select_pose(target.id)

    def on_poses_pose_selected(self, pose_id: int) -> None:
        pose = next((p for p in self.model.poses if p.id == pose_id), None)
        if pose is None:
            return
        self.cell = None
        self.cell_hidden.emit()
        self.pose = self.numbering.labels.get(pose_id)
        self.grid.view.selectionModel().clearSelection()
        self.viewport.show_part(self.document.part, pose)


def _said(number, pose) -> str:
    """``4 on the +X side``: a pose's number and, where it has one, its name."""
    name = pose.name
    return f"{number} {name}" if name else f"{number}"
