"""Plan panel: the shortest grasp sequence between two poses at the current friction."""
from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtWidgets import QComboBox, QFormLayout, QLabel, QListWidget, QListWidgetItem, QVBoxLayout, QWidget

from app.gui.models.transition_model import limit_names

__all__ = ["PlanPanel"]


class PlanPanel(QWidget):
    """Emits ``step_selected(source_id, target_id)`` (planner pose ids)."""

    step_selected = Signal(int, int)

    def __init__(self, parent=None):
        super().__init__(parent)
        self.start = QComboBox(self)
        self.goal = QComboBox(self)
        self.summary = QLabel("", self)
        self.summary.setWordWrap(True)
        self.steps = QListWidget(self)
        self.steps.setToolTip("click a step to see its grasp")
        form = QFormLayout()
        form.addRow("Start pose", self.start)
        form.addRow("Goal pose", self.goal)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(self.summary)
        layout.addWidget(self.steps, 1)
        self._matrix = None
        self._labels: dict = {}
        self._mu = None
        self.start.currentIndexChanged.connect(self.refresh)
        self.goal.currentIndexChanged.connect(self.refresh)
        self.steps.currentItemChanged.connect(self._on_steps_current_item_changed)

    def set_matrix(self, matrix, labels: dict, mu) -> None:
        same = self._matrix is not None and [p.id for p in self._matrix.poses] == [
            p.id for p in matrix.poses] and labels == self._labels
        self._matrix, self._labels, self._mu = matrix, dict(labels), mu
        if not same:
            old_start, old_goal = self.start.currentData(), self.goal.currentData()
            for combo in (self.start, self.goal):
                combo.blockSignals(True)
                combo.clear()
                for pose in sorted(matrix.poses, key=lambda p: labels.get(p.id, p.id)):
                    combo.addItem(f"pose {labels.get(pose.id, pose.id)}", pose.id)
                    combo.setItemData(combo.count() - 1, pose.name, Qt.ToolTipRole)
                combo.blockSignals(False)
            ids = [p.id for p in matrix.poses]
            self.start.setCurrentIndex(max(0, self.start.findData(old_start)))
            goal = self.goal.findData(old_goal)
            self.goal.setCurrentIndex(goal if goal >= 0 else min(1, len(ids) - 1))
        self.refresh()

    def set_mu(self, mu) -> None:
        self._mu = mu
        self.refresh()

    def clear(self) -> None:
        self._matrix = None
        self.steps.clear()
        self.summary.setText("planning…")

    def refresh(self, *_):
        self.steps.blockSignals(True)
        self.steps.clear()
        self.steps.blockSignals(False)
        m = self._matrix
        if m is None or self.start.count() == 0:
            return
        a, b = self.start.currentData(), self.goal.currentData()
        names = {p.id: p.name for p in m.poses}
        lab = lambda i: self._labels.get(i, i)  # noqa: E731
        said = lambda i: f"{lab(i)} {names[i]}" if names.get(i) else f"{lab(i)}"
        mu_text = "∞" if self._mu is None else f"{self._mu:.2f}"
        if a == b:
            self.summary.setText("Start and goal are the same pose.")
            return
        plan = m.plans(self._mu).get((a, b))
        if plan is None:
            self.summary.setText(f"<b>No plan</b> from pose {lab(a)} to pose {lab(b)} at "
                                 f"μ = {mu_text}. {self._advice(m, a, b)}")
            return
        self.summary.setText(f"<b>{len(plan.steps)} grasp(s)</b> from pose {said(a)} to pose "
                             f"{said(b)}, needs μ ≥ {plan.mu:.2f} (current μ = {mu_text})")
        for k, cell in enumerate(plan.steps, 1):
            item = QListWidgetItem(f"{k}. pose {lab(cell.source)} → pose {lab(cell.target)}"
                                   f"   μ ≥ {cell.min_mu:.2f}")
            item.setData(Qt.UserRole, (cell.source, cell.target))
            item.setToolTip(f"pose {said(cell.source)} → pose {said(cell.target)}")
            self.steps.addItem(item)

    def _advice(self, m, a, b) -> str:
        """Why there is no plan from ``a`` to ``b``, and what would give one."""
        cell = m.cells.get((a, b))
        if cell is None or cell.parallel:
            direct = "The two poses rest on opposite faces: no single pivot turns one into the other."
        elif cell.excluded_by:
            direct = (f"The direct grasp is excluded by {limit_names(cell.excluded_by)} "
                      f"(it exists without the limits).")
        elif cell.min_mu is None:
            direct = "No exact pivot grasp joins them directly."
        else:
            direct = f"The direct grasp needs μ ≥ {cell.min_mu:.2f}."
        if self._mu is not None:
            anyhow = m.plans(None).get((a, b))
            if anyhow is not None:
                return (f"{direct} With more friction: {len(anyhow.steps)} grasp(s), "
                        f"μ ≥ {anyhow.mu:.2f}.")
        if m.options.active:
            return f"{direct} Loosen the gripper limits or edit the part."
        return f"{direct} No friction connects them: edit the part."

    def _on_steps_current_item_changed(self, current, _previous):
        if current is not None:
            s, t = current.data(Qt.UserRole)
            self.step_selected.emit(int(s), int(t))
