"""The PivotFeed main window: viewport in the centre, grid, poses, edit, plan and part docks.

The window composes and wires: all signal wiring is in
:meth:`MainWindow._connect_signals`. The work lives in objects of its own:
:class:`~app.gui.jobs.PlanScheduler` (when to plan), :class:`~planner.identity.PoseNumbering`
(display numbers across edits), :class:`~app.gui.pictures.Pictures` (thumbnails
and cell pictures from the render lane), :class:`~app.gui.frame_pacing.FramePacer`
(one long thing per event-loop turn), :class:`~app.gui.selection.Selection` (the
pose or cell shown), :class:`~app.gui.file_actions.FileActions`
(open, save, export) and :class:`~app.gui.jobs.Autosaving`.

A finished matrix goes scheduler -> :meth:`MainWindow._on_scheduler_finished`
(model, numbers, highlight, selection) -> :meth:`FramePacer.finish_in_turns`
(the panels, the strip, the pictures, the autosave, ``grid_completed``), each
step a call into the object that owns it.
"""
from __future__ import annotations

import html

from PySide6.QtCore import QSize, Qt, QTimer, Signal
from PySide6.QtGui import QIcon, QKeySequence, QPixmap
from PySide6.QtWidgets import (QDockWidget, QLabel, QMainWindow, QMessageBox, QProgressBar,
                               QStyle, QUndoView)

from planner import GripperOptions
from app.editing import EditError, describe_edit
from planner.identity import PoseNumbering, cell_changes, match_poses

from app.gui.capturing import CapturingPresenter
from app.gui.commands import BooleanCommand
from app.gui.document import PartDocument
from app.gui.file_actions import PROJECT_FILTER, FileActions
from app.gui.frame_pacing import FramePacer
from app.gui.jobs import RENDER_LANE, Autosaving, PlannerClient, PlanScheduler
from app.gui.models.transition_model import CapturingRole, TransitionModel
from app.gui.pictures import Pictures
from app.gui.selection import Selection
from app import plugins  # the registry: importers, exporters, edit tools, criteria
from app.gui.plugins_dialog import PluginsDialog
from app.gui.settings import Settings
from app.gui.widgets.edit_panel import EditPanel
from app.gui.widgets.part_panel import PartPanel
from app.gui.widgets.grasp_panel import GraspPanel
from app.gui.widgets.plan_panel import PlanPanel
from app.gui.widgets.pose_filter import PoseFilter
from app.gui.widgets.poses_strip import ICON as POSE_ICON, PosesStrip
from app.gui.widgets.transition_grid import TransitionGrid
from app.gui.widgets.viewport import Viewport, part_meshes
from app.service.autosave import Autosaver
from app.service.project import Project

__all__ = ["MainWindow", "PROJECT_FILTER"]


class MainWindow(QMainWindow):
    """One document, one window.

    Parameters
    ----------
    settings : Settings, optional
    autosave_dir : path, optional
        Where :class:`app.service.autosave.Autosaver` keeps its slot; ``False`` disables autosave.
    debounce_ms : int
        Delay between an edit and the start of planning (the first load plans at once).
    thumbnails : bool
        Render pose pictures (in the render lane).
    client : PlannerClient, optional
        Edits and plans (default: the application's planner process). Widget
        tests pass a synchronous fake.
    render_client : PlannerClient, optional
        Pictures and reports (default: the application's render lane).
        Capturing cells go to ``client`` when one is given, else to the
        application's capture lane (:data:`app.gui.jobs.CAPTURE_LANE`).
    """

    grid_completed = Signal(int)
    """The grid shows every cell of this revision."""
    error_shown = Signal(str)

    def __init__(self, *, settings: Settings | None = None, autosave_dir=None,
                 debounce_ms: int = 100, thumbnails: bool = True, client=None,
                 render_client=None, parent=None):
        super().__init__(parent)
        self.setWindowTitle("PivotFeed")
        self.setAcceptDrops(True)
        self.settings = settings or Settings()
        self.document = PartDocument(self)
        self.planner = client or PlannerClient.instance()
        self.render_client = render_client or PlannerClient.instance(RENDER_LANE)
        # A test's fake client answers capturing too; else the capture lane does.
        self.scheduler = PlanScheduler(self.document, debounce_ms=debounce_ms,
                                       client=self.planner, capture_client=client,
                                       parent=self)
        self.numbering = PoseNumbering()
        self.model = TransitionModel(self)
        mu = self.settings.mu
        self.model.set_mu(mu)
        autosaver = None
        if autosave_dir is not False:
            try:
                autosaver = Autosaver(autosave_dir)
            except OSError:
                autosaver = None
        self.autosaving = Autosaving(autosaver, self._project_to_autosave, self)

        self.matrix = None                  # the complete matrix on screen, if any
        self._matrix_revision = -1
        self._previous_matrix = None        # the last complete matrix (for highlights)
        self._edit_panel_part = None        # the part the edit panel's fields were sized for
        self._strip_key = None              # (part key, labels) the poses strip shows
        self._rows_done = 0
        self._edits: dict[int, object] = {}  # ticket -> part before, of this window's edits
        self.last_error: tuple[str, str] | None = None
        self.message_boxes: list[QMessageBox] = []
        self._closed = False
        self._save_layout = False

        self.viewport = Viewport(self)
        self.setCentralWidget(self.viewport)
        self.grid = TransitionGrid(self.model, mu, self,
                                   criteria=list(plugins.grasp_criteria().values()))
        self.poses = PosesStrip(self)
        self.edit_panel = EditPanel(self)
        self.plan_panel = PlanPanel(self)
        self.grasp_panel = GraspPanel(self)
        self.part_panel = PartPanel(self)
        self.pose_filter = PoseFilter(self)  # the min tip angle, under the gripper limits
        self.part_panel.add_section(self.pose_filter)
        self.history = QUndoView(self.document.undo_stack, self)
        self.history.setEmptyLabel("<opened part>")
        self._placeholder = self._placeholder_icon()
        self.docks = {}
        for key, title, widget, area in (
                ("grid", "Transition grid", self.grid, Qt.RightDockWidgetArea),
                ("plan", "Plan", self.plan_panel, Qt.RightDockWidgetArea),
                ("grasp", "Grasp", self.grasp_panel, Qt.RightDockWidgetArea),
                ("edit", "Boolean edit", self.edit_panel, Qt.LeftDockWidgetArea),
                ("part", "Part", self.part_panel, Qt.LeftDockWidgetArea),
                ("history", "History", self.history, Qt.LeftDockWidgetArea),
                ("poses", "Stable poses", self.poses, Qt.BottomDockWidgetArea)):
            dock = QDockWidget(title, self)
            dock.setObjectName(f"dock_{key}")
            dock.setWidget(widget)
            dock.setFeatures(QDockWidget.DockWidgetMovable | QDockWidget.DockWidgetFloatable |
                             QDockWidget.DockWidgetClosable)
            self.addDockWidget(area, dock)
            self.docks[key] = dock
        self.splitDockWidget(self.docks["grid"], self.docks["plan"], Qt.Vertical)
        self.splitDockWidget(self.docks["edit"], self.docks["part"], Qt.Vertical)
        self.tabifyDockWidget(self.docks["part"], self.docks["history"])
        self.tabifyDockWidget(self.docks["plan"], self.docks["grasp"])
        self.docks["part"].raise_()
        self.setCorner(Qt.BottomRightCorner, Qt.RightDockWidgetArea)
        self.setCorner(Qt.BottomLeftCorner, Qt.LeftDockWidgetArea)
        self.resizeDocks([self.docks["grid"], self.docks["plan"]], [620, 260], Qt.Vertical)
        self.resizeDocks([self.docks["grid"]], [470], Qt.Horizontal)
        self.resizeDocks([self.docks["edit"]], [300], Qt.Horizontal)
        self.resizeDocks([self.docks["edit"], self.docks["part"]], [300, 420], Qt.Vertical)

        self.selection = Selection(self.document, self.numbering, self.model, self.grid,
                                   self.poses, self.viewport, self)
        self.pacer = FramePacer(self.document, self.model, self.grid.view.viewport(),
                                self.viewport, self)
        size = self.grid.PICTURE_SIZE
        self.pictures = Pictures(self.render_client, (POSE_ICON.width(), POSE_ICON.height()),
                                 (size.width(), size.height()), poses=thumbnails, parent=self)

        self.status_label = QLabel("", self)
        self.progress = QProgressBar(self)
        self.progress.setMaximumWidth(220)
        self.progress.setTextVisible(True)
        self.progress.setFormat("planning %v/%m rows")
        self.progress.hide()
        self._progress_timer = QTimer(self)
        self._progress_timer.setSingleShot(True)
        self._progress_timer.setInterval(250)
        self.timing_label = QLabel("", self)
        self.capturing = CapturingPresenter(self, self)  # capturing cells, feedability
        self.grid.set_mode(self.settings.grid_mode)
        self.statusBar().addWidget(self.status_label, 1)
        self.statusBar().addPermanentWidget(self.capturing.label)
        self.statusBar().addPermanentWidget(self.progress)
        self.statusBar().addPermanentWidget(self.timing_label)
        self._create_actions()
        self.files = FileActions(self, self.render_client, self.recent_menu, self)
        self._connect_signals()
        self.resize(1500, 940)

    # ------------------------------------------------------------------ setup
    def _placeholder_icon(self) -> QIcon:
        pix = QPixmap(POSE_ICON)
        pix.fill(Qt.white)
        return QIcon(pix)

    def _create_actions(self) -> None:
        style = self.style()
        stack = self.document.undo_stack
        m = self.menuBar().addMenu("&File")
        self.open_action = m.addAction(style.standardIcon(QStyle.SP_DialogOpenButton), "&Open part…")
        self.open_action.setShortcut(QKeySequence.Open)
        self.open_project_action = m.addAction("Open &project…")
        self.recent_menu = m.addMenu("Open &recent")
        m.addSeparator()
        self.save_action = m.addAction(style.standardIcon(QStyle.SP_DialogSaveButton), "&Save project")
        self.save_action.setShortcut(QKeySequence.Save)
        self.save_as_action = m.addAction("Save project &as…")
        self.save_as_action.setShortcut(QKeySequence.SaveAs)
        self.export_mesh_action = m.addAction("&Export mesh…")
        self.export_report_action = m.addAction("Export &report (PDF)…")
        self.export_data_action = m.addAction("Export plan &data (JSON, CSV)…")
        m.addSeparator()
        self.quit_action = m.addAction("&Quit")
        self.quit_action.setShortcut(QKeySequence.Quit)
        e = self.menuBar().addMenu("&Edit")
        self.undo_action = stack.createUndoAction(self, "&Undo")
        self.undo_action.setShortcut(QKeySequence.Undo)
        self.undo_action.setIcon(style.standardIcon(QStyle.SP_ArrowBack))
        self.redo_action = stack.createRedoAction(self, "&Redo")
        self.redo_action.setShortcut(QKeySequence.Redo)
        self.redo_action.setIcon(style.standardIcon(QStyle.SP_ArrowForward))
        e.addAction(self.undo_action)
        e.addAction(self.redo_action)
        v = self.menuBar().addMenu("&View")
        v.addActions(list(self.viewport.view_actions.values()))  # Front ... Iso, Fit
        v.addAction(self.viewport.perspective_action)
        v.addAction(self.viewport.gizmo_action)
        v.addAction(self.viewport.sphere_action)
        v.addSeparator()
        for dock in self.docks.values():
            v.addAction(dock.toggleViewAction())
        h = self.menuBar().addMenu("&Help")
        self.assumptions_action = h.addAction("What the &numbers assume…")
        self.plugins_action = h.addAction("&Plugins…")
        tb = self.addToolBar("Main")
        tb.setObjectName("toolbar_main")
        tb.setIconSize(QSize(18, 18))
        for a in (self.open_action, self.save_action, self.undo_action, self.redo_action):
            tb.addAction(a)

    def _connect_signals(self) -> None:
        doc, sch, files, pics = self.document, self.scheduler, self.files, self.pictures
        doc.part_changed.connect(self._on_document_part_changed)
        doc.undo_stack.indexChanged.connect(self._on_undo_stack_index_changed)
        sch.started.connect(self._on_scheduler_started)
        sch.poses_ready.connect(self._on_scheduler_poses_ready)
        sch.cells_ready.connect(self.pacer.add_cells)
        sch.row_ready.connect(self._on_scheduler_row_ready)
        sch.prepared.connect(self._on_scheduler_prepared)
        sch.finished.connect(self._on_scheduler_finished)
        sch.failed.connect(self._on_scheduler_failed)
        self.planner.edit_done.connect(self._on_planner_edit_done)
        self.planner.edit_failed.connect(self._on_planner_edit_failed)
        self.pacer.show_part.connect(self._on_pacer_show_part)
        pics.pose_picture_ready.connect(self._on_pictures_pose_picture_ready)
        pics.cell_picture_ready.connect(self._on_pictures_cell_picture_ready)
        pics.cancelled.connect(self._on_pictures_cancelled)
        pics.failed.connect(self._on_pictures_failed)
        self.autosaving.failed.connect(self._on_autosaving_failed)
        self._progress_timer.timeout.connect(self._on_progress_timer_timeout)
        self.grid.friction.mu_changed.connect(self._on_friction_mu_changed)
        self.grid.cell_selected.connect(self.selection.on_grid_cell_selected)
        self.grid.cell_selected.connect(self._on_grid_cell_selected)
        self.grid.mode_changed.connect(self._on_grid_mode_changed)
        self.grid.pictures.toggled.connect(self._on_grid_pictures_toggled)
        self.grid.criterion_changed.connect(self._on_grid_criterion_changed)
        self.poses.pose_selected.connect(self.selection.on_poses_pose_selected)
        self.poses.group_toggled.connect(self.grid.set_expanded)
        self.grid.group_toggled.connect(self.poses.set_expanded)
        self.grid.groups_ready.connect(self.poses.set_groups)
        self.pose_filter.changed.connect(self._on_pose_filter_changed)
        self.grid.banner.filter_requested.connect(
            lambda degrees: self.pose_filter.set_value(degrees, emit=True))
        self.grid.banner.show_all_requested.connect(
            lambda: self.pose_filter.set_value(None, emit=True))
        self.viewport.animation_finished.connect(self.selection.on_viewport_animation_finished)
        self.selection.cell_shown.connect(self._on_selection_cell_shown)
        self.selection.cell_hidden.connect(self.grasp_panel.clear)
        self.edit_panel.edit_requested.connect(self.apply_edit)
        self.edit_panel.edit_changed.connect(self.viewport.show_tool)
        self.viewport.tool_moved.connect(self.edit_panel.set_center)
        self.viewport.tool_meshes = self.edit_panel.meshes  # the preview of mesh tools
        self.plan_panel.step_selected.connect(self._on_plan_step_selected)
        self.part_panel.options_changed.connect(self._on_part_panel_options_changed)
        self.part_panel.units_chosen.connect(self.document.set_units)
        self.part_panel.com_requested.connect(self._on_part_panel_com_requested)
        doc.units_changed.connect(self._on_document_units_changed)
        files.opening.connect(self._on_files_opening)
        files.part_opened.connect(self._on_files_part_opened)
        files.project_opened.connect(self._on_files_project_opened)
        self.open_action.triggered.connect(files.on_open)
        self.open_project_action.triggered.connect(files.on_open_project)
        self.save_action.triggered.connect(files.on_save)
        self.save_as_action.triggered.connect(files.on_save_as)
        self.export_mesh_action.triggered.connect(files.on_export_mesh)
        self.export_report_action.triggered.connect(files.on_export_report)
        self.export_data_action.triggered.connect(files.on_export_data)
        self.quit_action.triggered.connect(self.close)
        self.plugins_action.triggered.connect(self.show_plugins)
        self.assumptions_action.triggered.connect(self.show_assumptions)

    # ------------------------------------------------------------------ public API
    @property
    def plotter(self):
        return self.viewport.plotter

    @property
    def mu(self) -> float | None:
        return self.grid.friction.mu

    @property
    def labels(self) -> dict[int, int]:
        """``{pose id: display number}`` of the poses on screen."""
        return self.numbering.labels

    @property
    def autosaver(self):
        return self.autosaving.autosaver

    @autosaver.setter
    def autosaver(self, autosaver) -> None:
        self.autosaving.autosaver = autosaver

    @property
    def pool(self):
        """The autosave's thread pool (tests wait on it)."""
        return self.autosaving.pool

    def is_idle(self) -> bool:
        """Nothing planning or editing, and the grid shows the current revision."""
        return (not self.scheduler.busy and not self._edits and self.matrix is not None
                and self._matrix_revision == self.document.revision
                and not self.pacer.finishing and not self.grid.groups_pending())

    def thumbnails_pending(self) -> bool:
        return self.pictures.pending()

    def open_part(self, path) -> bool:
        """Load a mesh file (or a project); on failure say why and keep the part and history."""
        return self.files.open_part(path)

    def open_project(self, path) -> bool:
        return self.files.open_project(path)

    def project(self) -> Project:
        return self.files.project()

    def save_project(self, path) -> bool:
        return self.files.save_project(path)

    def export_mesh(self, path) -> bool:
        """Write the edited part (STL, 3MF, PLY or OBJ by suffix)."""
        return self.files.export_mesh(path)

    def export_data(self, path) -> bool:
        """The plan report (JSON contract) or the matrix (CSV), by suffix."""
        return self.files.export_data(path)

    def export_report(self, path) -> bool:
        """Start writing the PDF report in the render lane (``files.report_finished`` follows)."""
        return self.files.export_report(path)

    def apply_edit(self, edit: dict) -> None:
        """Run a boolean edit in the background; it lands on the undo stack when done."""
        part = self.document.part
        if part is None:
            return
        meshes = {**self.files.meshes, **self.edit_panel.meshes}
        # Pictures of the part as it is would compete with the boolean and the
        # first answers for the CPU: stopped now, redone if the edit fails.
        self.pictures.cancel()
        self.scheduler.pause_capturing()  # likewise the capture lane
        ticket = self.planner.edit(part, edit, meshes)
        self._edits[ticket] = part
        self.status(f"Applying: {describe_edit(edit)}…")

    def select_cell(self, source_number: int, target_number: int) -> None:
        """Select cell (i, j) by display numbers (as shown in the headers)."""
        ids = self.numbering.ids()
        self.grid.select_pose_cell(ids[source_number], ids[target_number])

    def show_error(self, title: str, message: str, hint: str = "") -> None:
        """Status bar + a non-modal message box; nothing changes."""
        self.last_error = (message, hint)
        self.status(f"{message} {hint}".strip(), error=True)
        box = QMessageBox(QMessageBox.Warning, title, message, QMessageBox.Ok, self)
        box.setInformativeText(hint)
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.setModal(False)
        box.destroyed.connect(lambda *_: self.message_boxes.remove(box)
                              if box in self.message_boxes else None)
        self.message_boxes.append(box)
        box.show()
        self.error_shown.emit(message)

    def status(self, text: str, error: bool = False) -> None:
        """A line in the status bar (red for an error)."""
        self.status_label.setStyleSheet("color: #c92a2a;" if error else "")
        self.status_label.setText(text)


    def show_assumptions(self) -> QMessageBox:
        """Help → What the numbers assume: planner.assumptions for the current limits,
        the words the PDF's last section and the JSON's ``assumptions`` use."""
        from planner.assumptions import assumptions
        items = "".join(f"<li>{html.escape(a['text'])}</li>"
                        for a in assumptions(self.document.options))
        box = QMessageBox(QMessageBox.Information, "What the numbers assume",
                          "Every friction number and grasp rests on the paper's quasi-static "
                          "model:", QMessageBox.Close, self)
        box.setInformativeText(f"<ul>{items}</ul>")
        box.setTextFormat(Qt.RichText)
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.setModal(False)
        box.show()
        return box

    def show_plugins(self) -> PluginsDialog:
        """Help → Plugins: every plugin found, its version, and why a failed one failed."""
        dialog = PluginsDialog(self)
        dialog.setAttribute(Qt.WA_DeleteOnClose)
        dialog.show()
        return dialog

    def restore_layout(self) -> None:
        """Window size and dock layout of the last session (not used for screenshots)."""
        if self.settings.window_geometry is not None:
            self.restoreGeometry(self.settings.window_geometry)
        if self.settings.window_state is not None:
            self.restoreState(self.settings.window_state)
        self._save_layout = True

    def offer_recovery(self) -> bool:
        """If a crash left an autosave, ask whether to reopen it (start-up only)."""
        autosaver = self.autosaver
        pending = autosaver.pending() if autosaver is not None else None
        if pending is None:
            return False
        answer = QMessageBox.question(
            self, "Recover unsaved work?",
            f"PivotFeed did not close cleanly last time. Reopen the autosaved work "
            f"({pending.name})?", QMessageBox.Yes | QMessageBox.No, QMessageBox.Yes)
        ok = False
        if answer == QMessageBox.Yes:
            ok = self.open_project(pending)
            if ok:
                self.document.set_path(None)
        autosaver.discard_pending()
        return ok

    # ------------------------------------------------------------------ files
    def _on_files_opening(self) -> None:
        self.numbering.reset()
        self.selection.reset()

    def _on_files_part_opened(self, _path) -> None:
        self.autosaving.save()

    def _on_files_project_opened(self, project) -> None:
        self.part_panel.set_options(project.options)
        self.pose_filter.set_options(project.options)
        self.grid.friction.set_mu(project.mu)
        self._on_friction_mu_changed(project.mu)

    def _project_to_autosave(self):
        return self.project() if self.document.base_part is not None else None

    def _on_autosaving_failed(self, message: str) -> None:
        self.status(f"Autosave failed: {message} (edits are not protected against a crash "
                    "until it works again)", error=True)

    def _on_undo_stack_index_changed(self, _index: int) -> None:
        # Once the grid is complete (or after 2 s): zipping the project beside the
        # planner would slow the first answers. A crash still loses at most this edit.
        self.autosaving.schedule()

    # ------------------------------------------------------------------ editing
    def _on_planner_edit_done(self, ticket: int, before, edit: dict, after) -> None:
        if self._edits.pop(ticket, None) is None:
            return  # another window's edit
        if before is not self.document.part:
            # The part changed meanwhile (undo, open): this edit no longer applies.
            self.status(f"{describe_edit(edit)}: dropped, the part changed while it ran")
            return
        if edit["tool"].get("kind") == "mesh":
            sha = edit["tool"]["sha256"]
            self.files.meshes = {**self.files.meshes, sha: self.edit_panel.meshes[sha]}
        self.document.undo_stack.push(
            BooleanCommand(self.document, edit, before, after, describe_edit(edit)))
        # Show the result; the next change of a field shows the tool again.
        self.viewport.show_tool(None, render=False)
        self.status(f"{describe_edit(edit)}: {after.n_triangles:,} triangles")

    def _on_planner_edit_failed(self, reply) -> None:
        if self._edits.pop(reply.ticket, None) is None:
            return
        self.show_error("The edit failed", reply.message, reply.hint)
        self._resume_pictures()
        if self.matrix is not None and self.matrix.part is self.document.part:
            self.scheduler.resume_capturing(self.matrix)

    def _on_pose_filter_changed(self, _degrees) -> None:
        self._on_part_panel_options_changed(self.part_panel.options())

    def _on_part_panel_options_changed(self, options: GripperOptions) -> None:
        options = self.pose_filter.apply(options)
        if options != self.document.options:
            self.document.set_options(options)

    def _on_part_panel_com_requested(self, com) -> None:
        try:
            self.document.set_com(com)  # an undoable edit; replans
        except EditError as err:  # outside the hull: said beside the field, nothing changes
            self.part_panel.show_com_error(err.message, err.hint)

    def _on_document_units_changed(self, units: str) -> None:
        self.part_panel.set_units(self.document.units_guess)
        self.edit_panel.set_units(units)
        self.grasp_panel.set_units(units)
        self.model.units = self.poses.units = units  # tooltips
        self.grid.legend.set_units(units)
        if self.matrix is not None:
            self._refresh_poses_strip(self.matrix.poses)
        self.autosaving.schedule()

    def _on_friction_mu_changed(self, mu) -> None:
        self.model.set_mu(mu)
        self.settings.mu = mu
        self.plan_panel.set_mu(mu)
        self.capturing.update_feedability()
        self.scheduler.set_mu(mu)  # replans only for a criterion that depends on mu

    def _on_grid_mode_changed(self, mode: str) -> None:
        self.settings.grid_mode = mode
        index = self.grid.view.currentIndex()
        if index.isValid() and self.grid.view.selectionModel().isSelected(index):
            self.selection.on_grid_cell_selected(index.row(), index.column())
            self._on_grid_cell_selected(index.row(), index.column())

    def _on_grid_cell_selected(self, row: int, col: int) -> None:
        """A cell showing a capturing pivot: the viewport draws that grasp (after the
        exact cell, which :class:`Selection` showed) and the orientation after the swing."""
        cell = self.model.index(row, col).data(CapturingRole)
        if cell is None or cell.min_mu is None:
            return
        a, b = self.labels.get(cell.source), self.labels.get(cell.target)
        caption = (f"pose {a} to pose {b}: capturing pivot (swings into the capture region "
                   f"of pose {b}, then settles), needs μ ≥ {cell.min_mu:.3f}")
        if cell.grasp is not None:
            self.viewport.show_capturing_grasp(self.document.part, self.model.poses, cell,
                                               f"pose {a} to pose {b}")
            self.grasp_panel.set_capturing_cell(self.document.part, self.model.poses, cell,
                                                self.labels)
        else:
            self.viewport.set_caption(caption)  # the exact cell's drawing stays

    def _on_grid_criterion_changed(self, criterion_id: str) -> None:
        criterion = plugins.grasp_criteria().get(criterion_id)
        self.scheduler.set_criterion(criterion_id, getattr(criterion, "uses_mu", False), self.mu)

    # ------------------------------------------------------------------ document
    def _on_document_part_changed(self, revision: int) -> None:
        part = self.document.part
        self.model.clear_changed()  # the outlines were of the previous change
        self.pictures.cancel(keep_part_key=part.key if part is not None else None)
        self.part_panel.set_part(part, self.document.path)
        if part is self.document.base_part and part is not self._edit_panel_part:
            # A newly opened part: size and place the tool for it (edits keep the fields).
            self._edit_panel_part = part
            self.edit_panel.set_part(part)
        name = self.document.path.name if self.document.path else (part.source or "untitled")
        self.setWindowTitle(f"{name} – PivotFeed")

    def _on_scheduler_started(self, revision: int) -> None:
        self.progress.setRange(0, 0)
        self.progress.show()
        self.timing_label.setText("planning…")

    def _on_scheduler_poses_ready(self, revision: int, poses) -> None:
        self.matrix = None
        labels = self.numbering.number(poses)
        self.model.set_poses(poses, labels)
        self.grid.set_part_poses(self.document.part, poses)
        self.progress.setRange(0, len(poses))
        self._rows_done = 0
        self.plan_panel.clear()
        self.part_panel.set_n_poses(len(poses))
        self._refresh_poses_strip(poses)
        self._strip_key = (self.document.part.key, tuple(sorted(labels.items())))
        self.pacer.expect_part(poses)

    def _on_pacer_show_part(self, poses) -> None:
        self.selection.show_pose(poses, render=False)

    def _on_scheduler_prepared(self, prepared) -> None:
        """Face ids, volume and outline computed by the planner's process."""
        for part in self._known_parts():
            if part.key == prepared.part_key:
                part.prime_cache(face_ids=prepared.face_ids, volume=prepared.volume)
                if part is self.document.part:
                    # The viewport's meshes now, while the service computes the first
                    # cells: later they would add to the event that shows the part.
                    part_meshes(part, prepared.edges)

    def _known_parts(self):
        doc = self.document
        parts = [doc.part, doc.base_part] + list(self._edits.values())
        stack = doc.undo_stack
        for k in range(stack.count()):
            parts += [stack.command(k).before, stack.command(k).after]
        return [p for p in parts if p is not None]

    def _on_scheduler_row_ready(self, revision: int, i: int, cells) -> None:
        self._rows_done = max(self._rows_done, i + 1)
        if not self._progress_timer.isActive():
            # QProgressBar.setValue repaints synchronously (a full GL composite of
            # the window): at most a few times a second.
            self._progress_timer.start()

    def _on_progress_timer_timeout(self) -> None:
        if self.progress.isVisible():
            self.progress.setValue(self._rows_done)

    def _on_scheduler_finished(self, revision: int, matrix, seconds: float) -> None:
        previous = self._previous_matrix
        labels = self.numbering.number(matrix.poses)
        self.model.set_criterion(matrix.criterion_info)
        self.model.set_matrix(matrix, labels)
        self.grid.set_part_poses(matrix.part, matrix.poses)
        self.grid.set_removed(matrix.poses, matrix.removed_poses,
                              matrix.options.min_tip_angle)
        self.matrix = matrix
        self._matrix_revision = revision
        self.progress.hide()
        cached = self.scheduler.last_was_cached
        self.timing_label.setText(f"{matrix.n_poses} poses · " + (
            "from the cache (no replanning)" if cached else f"planned in {matrix.seconds:.2f} s"))
        self.timing_label.setToolTip(f"{seconds:.3f} s from the change to the complete grid")
        step = None if previous is None else self._step(previous.part.key, matrix.part.key)
        if step is not None:
            self._highlight_changes(previous, matrix, undone=step == "undo")
        self._previous_matrix = matrix
        self.pacer.drop_pending_show()  # shown here
        self.selection.restore(matrix)
        # The panels in turns of their own: each relayout and repaint costs
        # 10-30 ms on a software-rendered window, and together they would
        # hold the event loop for one long stretch.
        doc = self.document
        self.pacer.finish_in_turns(revision, [
            lambda: (self.part_panel.set_part(doc.part, doc.path, compute=True),
                     self.part_panel.set_n_poses(matrix.n_poses),
                     self.capturing.update_feedability()),
            lambda: self.plan_panel.set_matrix(matrix, self.labels, self.mu),
            lambda: self._finish_strip(matrix),
            lambda: (self._request_pictures(matrix), self.autosaving.save_if_due(),
                     self.scheduler.start_capturing(revision, matrix),
                     self.grid_completed.emit(revision)),
        ])

    def _finish_strip(self, matrix) -> None:
        strip_key = (matrix.part.key, tuple(sorted(self.labels.items())))
        if strip_key != self._strip_key:
            self._strip_key = strip_key
            self._refresh_poses_strip(matrix.poses)

    def _step(self, old_key: str, new_key: str) -> str | None:
        """``"edit"`` (or redo), ``"undo"``, or None when one edit does not lead from old to new.

        Highlights are only for real edits (not for opening another part).
        """
        if old_key == new_key:
            return None
        stack = self.document.undo_stack
        for k in range(stack.count()):
            c = stack.command(k)
            if (c.before.key, c.after.key) == (old_key, new_key):
                return "edit"
            if (c.after.key, c.before.key) == (old_key, new_key):
                return "undo"
        return None

    def _on_scheduler_failed(self, revision: int, message: str) -> None:
        self.progress.hide()
        self.timing_label.setText("planning failed")
        self.show_error("Planning failed", message, "Try another edit, or undo this one.")

    def _highlight_changes(self, old, new, *, undone: bool = False) -> None:
        """Outline what the change did (until the next change), at the precision shown."""
        mapping = match_poses(old.poses, new.poses)
        changes = cell_changes(old, new, mapping)
        self.model.mark_changed_ids(changes)
        what = "Undone" if undone else "The edit"
        if changes:
            self.status(f"{what}: {len(changes)} cell(s) changed (outlined in orange; "
                        f"the tooltip says before → after)")
        else:
            self.status(f"{what}: no cell changed visibly")

    # ------------------------------------------------------------------ viewport
    def _on_selection_cell_shown(self, cell, poses) -> None:
        self.grasp_panel.set_cell(self.document.part, poses, cell, self.labels)

    def _on_plan_step_selected(self, source: int, target: int) -> None:
        if self.matrix is not None:
            self.grid.select_pose_cell(source, target)

    # ------------------------------------------------------------------ pictures
    def _refresh_poses_strip(self, poses) -> None:
        part = self.document.part
        self.poses.set_poses(poses, self.labels, self._placeholder)
        self.poses.set_groups(self.grid.groups)
        for pose_id, icon in (self.pictures.pose_icons(part.key) if part is not None
                              else {}).items():
            self.poses.set_thumbnail(pose_id, icon)
            self.model.set_thumbnail(pose_id, icon)
        current = self.selection.current_pose(poses)
        if current is not None:
            self.poses.select_pose(current.id)

    def _request_pictures(self, matrix) -> None:
        self.pictures.request_poses(matrix.part, matrix.poses)
        if self.grid.pictures.isChecked():
            self._show_cell_pictures(matrix)

    def _show_cell_pictures(self, matrix) -> None:
        for (s, t), icon in self.pictures.cell_icons(matrix).items():
            self.model.set_cell_picture(s, t, icon)
        self.pictures.request_cells(matrix)

    def _resume_pictures(self) -> None:
        """Pictures of the current part, if its grid is on screen (after a failed edit)."""
        if self.matrix is not None and self.matrix.part is self.document.part:
            self._request_pictures(self.matrix)

    def _on_pictures_pose_picture_ready(self, part_key: str, pose_id: int, icon) -> None:
        part = self.document.part
        if part is not None and part.key == part_key:
            self.poses.set_thumbnail(pose_id, icon)
            self.model.set_thumbnail(pose_id, icon)

    def _on_pictures_cell_picture_ready(self, key, ident, icon) -> None:
        if self.matrix is not None and key == (self.matrix.part.key, self.matrix.options):
            self.model.set_cell_picture(ident[0], ident[1], icon)

    def _on_pictures_cancelled(self) -> None:
        if not self._edits:  # the edit failed meanwhile: the part is still this one
            self._resume_pictures()

    def _on_pictures_failed(self, message: str) -> None:
        self.status(f"Pictures unavailable: {message}")

    def _on_grid_pictures_toggled(self, checked: bool) -> None:
        self.model.set_pictures_mode(checked)
        self.grid.set_pictures_mode(checked)
        if checked and self.matrix is not None:
            self._show_cell_pictures(self.matrix)

    # ------------------------------------------------------------------ misc
    def dragEnterEvent(self, event):
        if event.mimeData().hasUrls() and any(u.isLocalFile() for u in event.mimeData().urls()):
            event.acceptProposedAction()

    def dropEvent(self, event):
        for url in event.mimeData().urls():
            if url.isLocalFile():
                self.open_part(url.toLocalFile())
                event.acceptProposedAction()
                break

    def closeEvent(self, event):
        if not self._closed:
            self._closed = True
            self.scheduler.cancel()
            self.pictures.cancel()
            self.files.cancel_report()
            self.grid.wait_for_groups(10000)
            self.autosaving.wait(10000)
            for box in list(self.message_boxes):
                box.close()
            if self._save_layout:
                self.settings.window_geometry = self.saveGeometry()
                self.settings.window_state = self.saveState()
                self.settings.sync()
            self.viewport.close_plotter()
            if self.autosaver is not None:
                self.autosaver.discard()
                self.autosaver.close()
        super().closeEvent(event)
