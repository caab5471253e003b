"""Poses strip: one thumbnail per stable pose; clicking one shows the part resting so."""
from __future__ import annotations

from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QIcon
from PySide6.QtWidgets import QListView, QListWidget, QListWidgetItem

__all__ = ["PosesStrip"]

ICON = QSize(120, 90)


class PosesStrip(QListWidget):
    """Emits ``pose_selected(pose_id)`` (planner id)."""

    pose_selected = Signal(int)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.units = "mm"  # the label of lengths in tooltips (the document's units)
        self.setViewMode(QListView.IconMode)
        self.setFlow(QListView.LeftToRight)
        self.setWrapping(False)
        self.setMovement(QListView.Static)
        self.setResizeMode(QListView.Adjust)
        self.setIconSize(ICON)
        self.setGridSize(QSize(ICON.width() + 24, ICON.height() + 40))
        self.setUniformItemSizes(True)
        self.setFixedHeight(ICON.height() + 62)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarAsNeeded)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarAlwaysOff)
        self.currentItemChanged.connect(self._on_current_item_changed)

    def set_poses(self, poses, labels: dict, placeholder: QIcon | None = None) -> None:
        self.blockSignals(True)
        self.clear()
        for pose in sorted(poses, key=lambda p: labels.get(p.id, p.id)):
            n = pose.normal
            chance = "" if pose.probability is None else f"  {100 * pose.probability:.0f}%"
            item = QListWidgetItem(f"pose {labels.get(pose.id, pose.id)}{chance}\n"
                                   f"({n[0]:+.2f}, {n[1]:+.2f}, {n[2]:+.2f})")
            if placeholder is not None:
                item.setIcon(placeholder)
            item.setData(Qt.UserRole, pose.id)
            item.setToolTip(f"pose {labels.get(pose.id, pose.id)}"
                            + (f" {pose.name}" if getattr(pose, "name", "") else "")
                            + ": resting on the face with outward "
                            f"normal ({n[0]:+.3f}, {n[1]:+.3f}, {n[2]:+.3f}); COG height "
                            f"{pose.distance:.4g} {self.units}; tips over at {pose.tip_angle * 57.2958:.1f}°")
            item.setTextAlignment(Qt.AlignHCenter | Qt.AlignTop)
            self.addItem(item)
        self.blockSignals(False)

    def set_thumbnail(self, pose_id: int, icon: QIcon) -> None:
        for k in range(self.count()):
            item = self.item(k)
            if item.data(Qt.UserRole) == pose_id:
                item.setIcon(icon)

    def select_pose(self, pose_id: int) -> None:
        self.blockSignals(True)
        for k in range(self.count()):
            if self.item(k).data(Qt.UserRole) == pose_id:
                self.setCurrentRow(k)
        self.blockSignals(False)

    def _on_current_item_changed(self, current, _previous):
        if current is not None:
            self.pose_selected.emit(int(current.data(Qt.UserRole)))
