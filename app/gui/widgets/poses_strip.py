"""Poses strip: one thumbnail per stable pose; clicking one shows the part resting so.

Alike poses (``set_groups``) share one entry, "62 × on the rim", whose picture is
the first member's with a count badge; double-clicking it lists the members, and
double-clicking a member folds them up again.
"""
from __future__ import annotations

import math

from PySide6.QtCore import QRect, QSize, Qt, Signal
from PySide6.QtGui import QColor, QFont, QIcon, QPainter, QPixmap
from PySide6.QtWidgets import QListView, QListWidget, QListWidgetItem

from planner.naming import describe_pose

__all__ = ["MembersRole", "PosesStrip", "badge_icon"]

ICON = QSize(120, 90)
MembersRole = Qt.UserRole + 1  # pose ids an entry stands for


def badge_icon(icon: QIcon, count: int, size: QSize = ICON) -> QIcon:
    """``icon`` with "×count" in a dark badge at its top right corner."""
    pixmap = icon.pixmap(size) if icon is not None else QPixmap(size)
    if icon is None:
        pixmap.fill(Qt.white)
    pixmap = pixmap.copy()
    painter = QPainter(pixmap)
    painter.setRenderHint(QPainter.Antialiasing)
    font = QFont()
    font.setBold(True)
    font.setPixelSize(max(10, pixmap.height() // 6))
    painter.setFont(font)
    text = f"×{count}"
    fm = painter.fontMetrics()
    w, h = fm.horizontalAdvance(text) + 8, fm.height() + 2
    rect = QRect(pixmap.width() - w - 2, 2, w, h)
    painter.setPen(Qt.NoPen)
    painter.setBrush(QColor(33, 37, 41, 215))
    painter.drawRoundedRect(rect, h / 2, h / 2)
    painter.setPen(QColor("white"))
    painter.drawText(rect, Qt.AlignCenter, text)
    painter.end()
    return QIcon(pixmap)


class PosesStrip(QListWidget):
    """Emits ``pose_selected(pose_id)`` (planner id; a group's first member) and
    ``group_toggled(pose_id, expanded)`` when a group is opened or folded here."""

    pose_selected = Signal(int)
    group_toggled = Signal(int, bool)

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
        self._poses: tuple = ()
        self._labels: dict = {}
        self._placeholder: QIcon | None = None
        self._groups: dict[int, object] = {}   # first member id -> PoseGroup (2+ members)
        self._expanded: set[int] = set()        # first member ids of open groups
        self._icons: dict[int, QIcon] = {}
        self.currentItemChanged.connect(self._on_current_item_changed)
        self.itemDoubleClicked.connect(self._on_item_double_clicked)

    def set_poses(self, poses, labels: dict, placeholder: QIcon | None = None) -> None:
        """The poses of a new matrix; groups of other poses are dropped."""
        ids = {p.id for p in poses}
        if {p.id for p in self._poses} != ids:
            self._groups, self._expanded = {}, set()
        self._poses, self._labels, self._placeholder = tuple(poses), dict(labels), placeholder
        self._icons = {}
        self._rebuild()

    def _chances(self, pose) -> str:
        """Both estimators, for a tooltip."""
        parts = []
        if pose.probability is not None:
            parts.append(f"{100 * pose.probability:.1f} % by its gradient-flow basin "
                         f"(quasi-static roll)")
        if pose.probability_solid_angle is not None:
            parts.append(f"{100 * pose.probability_solid_angle:.1f} % by the solid angle of "
                         f"its contact face's cone")
        return ("\ndrop probability: " + "; ".join(parts)) if parts else ""

    def set_groups(self, groups) -> None:
        """Groups of alike poses (``planner.groups.PoseGroup``); all folded."""
        ids = {p.id for p in self._poses}
        new = {g.ids[0]: g for g in groups if len(g.ids) > 1 and set(g.ids) <= ids}
        if {k: g.ids for k, g in new.items()} == {k: g.ids for k, g in self._groups.items()}:
            return
        self._groups, self._expanded = new, set()
        self._rebuild()

    def set_expanded(self, pose_id: int, expanded: bool) -> None:
        """Open or fold the group of ``pose_id`` (no signal)."""
        group = self._group_of(pose_id)
        if group is None or (group.ids[0] in self._expanded) == bool(expanded):
            return
        (self._expanded.add if expanded else self._expanded.discard)(group.ids[0])
        current = self.currentItem()
        keep = None if current is None else int(current.data(Qt.UserRole))
        self._rebuild()
        if keep is not None:
            self.select_pose(keep)

    def _group_of(self, pose_id):
        for group in self._groups.values():
            if pose_id in group.ids:
                return group
        return None

    def _rebuild(self) -> None:
        self.blockSignals(True)
        self.clear()
        labels = self._labels
        folded = {k: g for k, g in self._groups.items() if k not in self._expanded}
        skip = {i for g in folded.values() for i in g.ids[1:]}
        for pose in sorted(self._poses, key=lambda p: labels.get(p.id, p.id)):
            if pose.id in skip:
                continue
            group = folded.get(pose.id)
            item = self._group_item(group) if group is not None else self._pose_item(pose)
            icon = self._icons.get(pose.id, self._placeholder)
            if icon is not None:
                item.setIcon(badge_icon(icon, len(group.ids)) if group is not None else icon)
            self.addItem(item)
        self.blockSignals(False)

    def _pose_item(self, pose) -> QListWidgetItem:
        labels = self._labels
        n = pose.normal
        number = labels.get(pose.id, pose.id)
        p = pose.probability
        chance = "" if p is None else f"  {100 * p:.0f}%"
        group = self._group_of(pose.id)
        mark = "▾ " if group is not None else ""
        # The name a person says ("base (-Z)", "+X side"; the view elides a long one),
        # the normal in the tooltip.
        said = (pose.name or "").removeprefix("on the ") or f"({n[0]:+.2f}, {n[1]:+.2f}, {n[2]:+.2f})"
        item = QListWidgetItem(f"{mark}pose {number}{chance}\n{said}")
        item.setData(Qt.UserRole, pose.id)
        item.setData(MembersRole, (pose.id,))
        tip = describe_pose(pose, number, self.units) + self._chances(pose)
        if group is not None:
            tip += f"\none of {len(group.ids)} alike poses: double-click to fold them up"
        item.setToolTip(tip)
        item.setTextAlignment(Qt.AlignHCenter | Qt.AlignTop)
        return item

    def _group_item(self, group) -> QListWidgetItem:
        by_id = {p.id: p for p in self._poses}
        first = by_id[group.ids[0]]
        total = sum(by_id[i].probability or 0.0 for i in group.ids)
        numbers = sorted(self._labels.get(i, i) for i in group.ids)
        item = QListWidgetItem(f"{group.label()}\ntip {math.degrees(first.tip_angle):.2f}°"
                               f"  {100 * total:.2g}%")
        item.setData(Qt.UserRole, first.id)
        item.setData(MembersRole, tuple(group.ids))
        shown = ", ".join(map(str, numbers[:12])) + (" …" if len(numbers) > 12 else "")
        item.setToolTip(f"{group.label()}: poses {shown}\n{group.describe()}\n"
                        f"COG height {first.distance:.4g} {self.units}; tips over at "
                        f"{math.degrees(first.tip_angle):.2f}°; together {100 * total:.2g} % "
                        f"of drops\nthe picture is pose {self._labels.get(first.id, first.id)}; "
                        f"double-click to list them all")
        item.setTextAlignment(Qt.AlignHCenter | Qt.AlignTop)
        return item

    def set_thumbnail(self, pose_id: int, icon: QIcon) -> None:
        self._icons[pose_id] = icon
        for k in range(self.count()):
            item = self.item(k)
            if item.data(Qt.UserRole) == pose_id:
                members = item.data(MembersRole) or (pose_id,)
                item.setIcon(badge_icon(icon, len(members)) if len(members) > 1 else icon)

    def select_pose(self, pose_id: int) -> None:
        self.blockSignals(True)
        for k in range(self.count()):
            if pose_id in (self.item(k).data(MembersRole) or ()):
                self.setCurrentRow(k)
        self.blockSignals(False)

    def _on_current_item_changed(self, current, _previous):
        if current is not None:
            self.pose_selected.emit(int(current.data(Qt.UserRole)))

    def _on_item_double_clicked(self, item) -> None:
        pose_id = int(item.data(Qt.UserRole))
        group = self._group_of(pose_id)
        if group is None:
            return
        expanded = group.ids[0] not in self._expanded
        self.set_expanded(pose_id, expanded)
        self.group_toggled.emit(pose_id, expanded)
