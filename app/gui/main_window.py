"""The PivotFeed main window: viewport in the centre, grid, poses, edit, plan and part docks.

All signal wiring is in :meth:`MainWindow._connect_signals`.
"""
from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from PySide6.QtCore import QEvent, QSize, Qt, QThreadPool, QTimer, Signal
from PySide6.QtGui import QIcon, QImage, QKeySequence, QPixmap
from PySide6.QtWidgets import (QApplication, QDockWidget, QFileDialog, QLabel, QMainWindow,
                               QMessageBox, QProgressBar, QStyle, QUndoView)

import planner
from planner import GripperOptions, PartError

from app.service.autosave import Autosaver
from app.gui.commands import BooleanCommand
from app.gui.document import PartDocument
from app.editing import EditError, describe_edit
from planner.identity import changed_cells, match_poses, stable_order
from app.gui.jobs import CANCELLED, AutosaveJob, PlannerClient, PlanScheduler, ThumbnailJob
from app.gui.models.transition_model import TransitionModel
from app.service.project import (SUFFIX, Project, ProjectError, export_mesh,
                         load_project, save_project)
from app.gui.settings import Settings
from app.gui.widgets.edit_panel import EditPanel
from app.gui.widgets.part_panel import PartPanel
from app.gui.widgets.plan_panel import PlanPanel
from app.gui.widgets.poses_strip import ICON as POSE_ICON, PosesStrip
from app.gui.widgets.transition_grid import TransitionGrid
from app.gui.widgets.viewport import Viewport, part_meshes
from app import plugins  # plugins: the registry behind open, export and edit tools
from app.gui.plugins_dialog import PluginsDialog, export_filters, mesh_filter

__all__ = ["MainWindow"]

PROJECT_FILTER = f"PivotFeed projects (*{SUFFIX})"


def _qicon(image: np.ndarray) -> QIcon:
    image = np.ascontiguousarray(np.asarray(image, np.uint8)[..., :3])
    h, w, _ = image.shape
    qimage = QImage(image.data, w, h, 3 * w, QImage.Format_RGB888).copy()
    return QIcon(QPixmap.fromImage(qimage))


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
        Render pose pictures (in a child process).
    """

    grid_completed = Signal(int)
    """The grid shows every cell of this revision."""
    error_shown = Signal(str)

    def __init__(self, *, settings: Settings | None = None, autosave_dir=None,
                 debounce_ms: int = 100, thumbnails: bool = True, parent=None):
        super().__init__(parent)
        self.setWindowTitle("PivotFeed")
        self.setAcceptDrops(True)
        self.settings = settings or Settings()
        self.document = PartDocument(self)
        self.pool = QThreadPool(self)
        self.pool.setMaxThreadCount(4)
        # Pictures wait on a child process for seconds: their own lane, so that
        # planning and edits never queue behind them.
        self.picture_pool = QThreadPool(self)
        self.picture_pool.setMaxThreadCount(1)
        self.planner = PlannerClient.instance()
        self.scheduler = PlanScheduler(self.document, debounce_ms=debounce_ms,
                                       client=self.planner, parent=self)
        self.model = TransitionModel(self)
        mu = self.settings.mu
        self.model.set_mu(mu)
        self.matrix = None                  # the complete matrix on screen, if any
        self.labels: dict[int, int] = {}    # planner pose id -> display number
        self._numbers: dict[int, np.ndarray] = {}  # every display number given -> normal
        self._shown_pose: int | None = None  # display number in the viewport
        self._shown_cell: tuple[int, int] | None = None  # display numbers
        self._edit_jobs: dict[int, tuple] = {}  # ticket -> (part before, edit)
        self._thumb_jobs: dict[str, ThumbnailJob] = {}
        self._thumbs: dict[str, dict[int, QIcon]] = {}
        self._cell_pictures: dict = {}
        self._thumbnails = thumbnails
        self._plan_started = time.perf_counter()
        self.last_error: tuple[str, str] | None = None
        self.message_boxes: list[QMessageBox] = []
        self._closed = False
        self.autosaver = None
        if autosave_dir is not False:
            try:
                self.autosaver = Autosaver(autosave_dir)
            except OSError:
                self.autosaver = None

        self.viewport = Viewport(self)
        self.setCentralWidget(self.viewport)
        self.grid = TransitionGrid(self.model, mu, self)
        self.poses = PosesStrip(self)
        self.edit_panel = EditPanel(self)
        self.plan_panel = PlanPanel(self)
        self.part_panel = PartPanel(self)
        self.history = QUndoView(self.document.undo_stack, self)
        self.history.setEmptyLabel("<opened part>")
        self._placeholder = self._placeholder_icon()
        self.docks = {}
        for key, title, widget, area in (
                ("grid", "Transition grid", self.grid, Qt.RightDockWidgetArea),
                ("plan", "Plan", self.plan_panel, Qt.RightDockWidgetArea),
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
        self.docks["part"].raise_()
        self.setCorner(Qt.BottomRightCorner, Qt.RightDockWidgetArea)
        self.setCorner(Qt.BottomLeftCorner, Qt.LeftDockWidgetArea)
        self.resizeDocks([self.docks["grid"], self.docks["plan"]], [620, 260], Qt.Vertical)
        self.resizeDocks([self.docks["grid"]], [470], Qt.Horizontal)
        self.resizeDocks([self.docks["edit"]], [300], Qt.Horizontal)
        self.resizeDocks([self.docks["edit"], self.docks["part"]], [300, 420], Qt.Vertical)

        self.status_label = QLabel("", self)
        self.progress = QProgressBar(self)
        self.progress.setMaximumWidth(220)
        self.progress.setTextVisible(True)
        self.progress.setFormat("planning %v/%m rows")
        self.progress.hide()
        self._progress_timer = QTimer(self)
        self._progress_timer.setSingleShot(True)
        self._progress_timer.setInterval(250)
        self._progress_timer.timeout.connect(self._on_progress_timer_timeout)
        self._viewport_timer = QTimer(self)
        self._viewport_timer.setSingleShot(True)
        self._viewport_timer.setInterval(150)
        self._viewport_timer.timeout.connect(self._show_pending_part)
        self._autosave_timer = QTimer(self)
        self._autosave_timer.setSingleShot(True)
        self._autosave_timer.setInterval(2000)
        self._autosave_timer.timeout.connect(self._autosave)
        self.timing_label = QLabel("", self)
        self.statusBar().addWidget(self.status_label, 1)
        self.statusBar().addPermanentWidget(self.progress)
        self.statusBar().addPermanentWidget(self.timing_label)
        self._create_actions()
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
        for key in ("iso", "top", "front", "fit"):
            a = v.addAction(self.viewport.buttons[key].toolTip().capitalize())
            a.triggered.connect(lambda _=False, k=key: self.viewport.set_view(k))
        v.addSeparator()
        for dock in self.docks.values():
            v.addAction(dock.toggleViewAction())
        h = self.menuBar().addMenu("&Help")  # Help → Plugins
        self.plugins_action = h.addAction("&Plugins…")
        tb = self.addToolBar("Main")
        tb.setObjectName("toolbar_main")
        tb.setIconSize(QSize(18, 18))
        for a in (self.open_action, self.save_action, self.undo_action, self.redo_action):
            tb.addAction(a)
        self._update_recent_menu()

    def _connect_signals(self) -> None:
        doc, sch = self.document, self.scheduler
        self.grid.view.viewport().installEventFilter(self)
        doc.part_changed.connect(self._on_document_part_changed)
        sch.started.connect(self._on_scheduler_started)
        sch.poses_ready.connect(self._on_scheduler_poses_ready)
        sch.cells_ready.connect(self._on_scheduler_cells_ready)
        sch.row_ready.connect(self._on_scheduler_row_ready)
        sch.prepared.connect(self._on_scheduler_prepared)
        self.planner.message.connect(self._on_planner_message)
        sch.finished.connect(self._on_scheduler_finished)
        sch.failed.connect(self._on_scheduler_failed)
        self.grid.friction.mu_changed.connect(self._on_friction_mu_changed)
        self.grid.cell_selected.connect(self._on_grid_cell_selected)
        self.grid.pictures.toggled.connect(self._on_grid_pictures_toggled)
        self.poses.pose_selected.connect(self._on_poses_pose_selected)
        self.edit_panel.edit_requested.connect(self.apply_edit)
        self.edit_panel.edit_changed.connect(self.viewport.show_tool)
        self.viewport.tool_moved.connect(self.edit_panel.set_center)
        self.viewport.tool_meshes = self.edit_panel.meshes  # the preview of mesh tools
        self.plan_panel.step_selected.connect(self._on_plan_step_selected)
        self.part_panel.options_changed.connect(self._on_part_panel_options_changed)
        doc.undo_stack.indexChanged.connect(self._on_undo_stack_index_changed)
        self.open_action.triggered.connect(self._on_open_action_triggered)
        self.open_project_action.triggered.connect(self._on_open_project_action_triggered)
        self.save_action.triggered.connect(self._on_save_action_triggered)
        self.save_as_action.triggered.connect(self._on_save_as_action_triggered)
        self.export_mesh_action.triggered.connect(self._on_export_mesh_action_triggered)
        self.export_report_action.triggered.connect(self._on_export_report_action_triggered)
        self.export_data_action.triggered.connect(self._on_export_data_action_triggered)
        self.quit_action.triggered.connect(self.close)
        self.plugins_action.triggered.connect(self.show_plugins)

    # ------------------------------------------------------------------ public API
    @property
    def plotter(self):
        return self.viewport.plotter

    @property
    def mu(self) -> float | None:
        return self.grid.friction.mu

    def is_idle(self) -> bool:
        """Nothing planning or editing, and the grid shows the current revision."""
        return (not self.scheduler.busy and not self._edit_jobs and self.matrix is not None
                and self._matrix_revision == self.document.revision and not self._finish_steps)

    _matrix_revision = -1

    def open_part(self, path) -> bool:
        """Load a mesh file; on failure say why and keep the current part and history."""
        path = Path(path)
        if path.suffix.lower() == SUFFIX:
            return self.open_project(path)
        try:
            part = plugins.load_part(path)  # the importer of the suffix
        except planner.UserError as err:  # PartError, or a plugin importer's own kind
            self.show_error(f"Cannot open {path.name}", err.message, err.hint)
            return False
        except OSError as err:
            self.show_error(f"Cannot open {path.name}", f"{path} could not be read "
                            f"({err.strerror or err}).", "Check the path and permissions.")
            return False
        except Exception as err:  # a plugin's bug must not take the window down
            self.show_error(f"Cannot open {path.name}", f"The importer failed: {err}",
                            "Help → Plugins lists the importers; report the plugin's bug.")
            return False
        self._numbers = {}
        self._project_meshes = {}
        self._reset_camera = True
        self.document.load(part, path)
        self.settings.add_recent_file(path)
        self.settings.last_dir = str(path.parent)
        self._update_recent_menu()
        self._status(f"Opened {path.name}: {part.n_triangles:,} triangles")
        self._autosave()
        return True

    def open_project(self, path) -> bool:
        path = Path(path)
        try:
            project = load_project(path)
            parts = [project.base]
            for k in range(1, len(project.edits) + 1):
                parts.append(project.part(k))
        except (ProjectError, EditError, PartError) as err:
            self.show_error(f"Cannot open {path.name}", err.message, err.hint)
            return False
        self._numbers = {}
        self._reset_camera = True
        doc = self.document
        doc.load(project.base, path, project.options)
        self._project_meshes = dict(project.meshes)
        stack = doc.undo_stack
        for k, edit in enumerate(project.edits):
            stack.push(BooleanCommand(doc, edit, parts[k], parts[k + 1], describe_edit(edit)))
        stack.setIndex(project.undo_index)
        stack.setClean()
        self.part_panel.set_options(project.options)
        self.grid.friction.set_mu(project.mu)
        self._on_friction_mu_changed(project.mu)
        self.settings.add_recent_file(path)
        self._update_recent_menu()
        self._status(f"Opened project {path.name}: {len(project.edits)} edit(s)")
        return True

    def project(self) -> Project:
        doc = self.document
        stack = doc.undo_stack
        edits = [stack.command(k).edit for k in range(stack.count())]
        return Project(base=doc.base_part, edits=edits, undo_index=stack.index(),
                       options=doc.options, mu=self.mu,
                       meshes=getattr(self, "_project_meshes", {}))

    def save_project(self, path) -> bool:
        path = Path(path)
        if path.suffix.lower() != SUFFIX:
            path = path.with_suffix(SUFFIX)
        try:
            save_project(path, self.project())
        except ProjectError as err:
            self.show_error("Cannot save the project", err.message, err.hint)
            return False
        self.document.set_path(path)
        self.document.undo_stack.setClean()
        self.settings.add_recent_file(path)
        self._update_recent_menu()
        self._status(f"Saved {path.name}")
        return True

    def apply_edit(self, edit: dict) -> None:
        """Run a boolean edit in the background; it lands on the undo stack when done."""
        part = self.document.part
        if part is None:
            return
        meshes = {**getattr(self, "_project_meshes", {}), **self.edit_panel.meshes}
        # Pictures of the part as it is would compete with the boolean and the
        # first answers for the CPU: stopped now, redone if the edit fails.
        for job in list(self._thumb_jobs.values()):
            job.cancel()
        ticket = self.planner.edit(part, edit, meshes)
        self._edit_jobs[ticket] = (part, edit)
        self._status(f"Applying: {describe_edit(edit)}…")

    def select_cell(self, source_number: int, target_number: int) -> None:
        """Select cell (i, j) by display numbers (as shown in the headers)."""
        ids = {v: k for k, v in self.labels.items()}
        self.grid.select(self.model.row_of(ids[source_number]),
                         self.model.row_of(ids[target_number]))

    def show_error(self, title: str, message: str, hint: str = "") -> None:
        """Status bar + a non-modal message box; nothing changes."""
        self.last_error = (message, hint)
        self._status(f"{message} {hint}".strip(), error=True)
        box = QMessageBox(QMessageBox.Warning, title, message, QMessageBox.Ok, self)
        box.setInformativeText(hint)
        box.setAttribute(Qt.WA_DeleteOnClose)
        box.setModal(False)
        box.destroyed.connect(lambda *_: self.message_boxes.remove(box)
                              if box in self.message_boxes else None)
        self.message_boxes.append(box)
        box.show()
        self.error_shown.emit(message)

    # ------------------------------------------------------------------ document
    def _on_document_part_changed(self, revision: int) -> None:
        part = self.document.part
        self._cancel_stale_pictures()
        self.part_panel.set_part(part, self.document.path)
        if part is self.document.base_part and part is not self._edit_panel_part:
            # A newly opened part: size and place the tool for it (edits keep the fields).
            self._edit_panel_part = part
            self.edit_panel.set_part(part)
        name = self.document.path.name if self.document.path else (part.source or "untitled")
        self.setWindowTitle(f"{name} – PivotFeed")
        self._plan_started = time.perf_counter()

    def _on_scheduler_started(self, revision: int) -> None:
        self.progress.setRange(0, 0)
        self.progress.show()
        self.timing_label.setText("planning…")

    def _on_scheduler_poses_ready(self, revision: int, poses) -> None:
        self.matrix = None
        self.labels = self._number_poses(poses)
        self.model.set_poses(poses, self.labels)
        self.progress.setRange(0, len(poses))
        self._rows_done = 0
        self.plan_panel.clear()
        self.part_panel.set_n_poses(len(poses))
        self._refresh_poses_strip(poses)
        self._strip_key = (self.document.part.key, tuple(sorted(self.labels.items())))
        # The new part goes on screen once the grid has painted the first answers
        # (a frame of software GL takes ~35 ms; the first answer does not wait for
        # it), or after 150 ms if they take longer.
        self._pending_show = poses
        self._viewport_timer.start()

    def _on_scheduler_cells_ready(self, revision: int, cells) -> None:
        if self._frame_underway:
            # A grid repaint right after the 3-D frame would join the frame's
            # window update into one long stretch: these cells wait one turn.
            self._held_cells += [(revision, c) for c in cells]
            return
        self.model.set_cells(cells)
        if self._pending_show is not None and any(not c.parallel for c in cells):
            self._show_after_paint = True

    _frame_underway = False
    _held_cells: list = []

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

    _pending_show = None
    _show_after_paint = False

    def eventFilter(self, obj, event):
        if (event.type() == QEvent.Paint and self._show_after_paint
                and obj is self.grid.view.viewport()):
            # Once this paint is on screen: the 3-D view of the new part.
            self._show_after_paint = False
            QTimer.singleShot(0, self._show_pending_part)
        return super().eventFilter(obj, event)

    def _show_pending_part(self) -> None:
        poses, self._pending_show = self._pending_show, None
        self._viewport_timer.stop()
        if poses is not None and self.document.part is not None:
            # The actors now, the frame as an event of its own: together they would
            # hold the event loop for one long stretch.
            self._show_current_pose(poses, render=False)
            QTimer.singleShot(0, self._render_new_part)

    def _on_scheduler_prepared(self, key: str, derived) -> None:
        """Face ids, volume and outline computed by the planner's process."""
        for part in self._known_parts():
            if part.key == key:
                part.prime_cache(face_ids=derived["face_ids"], volume=derived["volume"])
                if part is self.document.part:
                    # The viewport's meshes now, while the service computes the first
                    # cells: later they would add to the event that shows the part.
                    part_meshes(part, derived["edges"])

    def _known_parts(self):
        doc = self.document
        parts = [doc.part, doc.base_part] + [p for p, _ in self._edit_jobs.values()]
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

    _rows_done = 0

    def _on_progress_timer_timeout(self) -> None:
        if self.progress.isVisible():
            self.progress.setValue(self._rows_done)

    def _on_scheduler_finished(self, revision: int, matrix, seconds: float) -> None:
        previous = self._previous_matrix
        self.labels = self._number_poses(matrix.poses)
        self.model.set_matrix(matrix, self.labels)
        self.matrix = matrix
        self._matrix_revision = revision
        self.progress.hide()
        cached = self.scheduler.last_was_cached
        self.timing_label.setText(f"{matrix.n_poses} poses · " + (
            "from the cache (no replanning)" if cached else f"planned in {matrix.seconds:.2f} s"))
        self.timing_label.setToolTip(f"{seconds:.3f} s from the change to the complete grid")
        if previous is not None and previous.part.key != matrix.part.key and \
                previous.part.key in self._edited_keys(matrix.part.key):
            self._highlight_changes(previous, matrix)
        self._previous_matrix = matrix
        self._restore_selection(matrix)
        # The panels in turns of their own: each relayout and repaint costs
        # 10-30 ms on a software-rendered window, and together they would
        # hold the event loop for one long stretch.
        self._finish_steps = [
            lambda: (self.part_panel.set_part(self.document.part, self.document.path,
                                              compute=True),
                     self.part_panel.set_n_poses(matrix.n_poses)),
            lambda: self.plan_panel.set_matrix(matrix, self.labels, self.mu),
            lambda: self._finish_strip(matrix),
            lambda: (self._request_thumbnails(matrix.part), self._request_cell_pictures(),
                     self._autosave_if_due(), self.grid_completed.emit(revision)),
        ]
        self._finish_revision = revision
        QTimer.singleShot(1, self._next_finish_step)

    _finish_steps: list = []
    _finish_revision = -1

    def _next_finish_step(self) -> None:
        if not self._finish_steps:
            return
        if self._finish_revision != self.document.revision or self.matrix is None:
            self._finish_steps = []  # superseded: the next result brings its own
            return
        self._finish_steps.pop(0)()
        if self._finish_steps:
            QTimer.singleShot(1, self._next_finish_step)

    def _finish_strip(self, matrix) -> None:
        strip_key = (matrix.part.key, tuple(sorted(self.labels.items())))
        if strip_key != getattr(self, "_strip_key", None):
            self._strip_key = strip_key
            self._refresh_poses_strip(matrix.poses)

    def _edited_keys(self, key: str) -> set:
        """Keys of the parts one edit away from ``key`` (highlight only real edits)."""
        stack = self.document.undo_stack
        out = set()
        for k in range(stack.count()):
            c = stack.command(k)
            if c.after.key == key:
                out.add(c.before.key)
            if c.before.key == key:
                out.add(c.after.key)
        return out

    _previous_matrix = None
    _reset_camera = False
    _edit_panel_part = None

    def _on_scheduler_failed(self, revision: int, message: str) -> None:
        self.progress.hide()
        self.timing_label.setText("planning failed")
        self.show_error("Planning failed", message, "Try another edit, or undo this one.")

    def _number_poses(self, poses) -> dict[int, int]:
        """Display numbers: a pose keeps its number while its normal survives."""
        numbers = stable_order(list(self._numbers.items()), list(poses))
        for pose, n in zip(poses, numbers):
            self._numbers.setdefault(n, np.asarray(pose.normal))
        return {p.id: n for p, n in zip(poses, numbers)}

    def _highlight_changes(self, old, new) -> None:
        mapping = match_poses(old.poses, new.poses)
        changed = changed_cells(old, new, mapping)
        rows = [(self.model.row_of(s), self.model.row_of(t)) for s, t in changed]
        self.model.mark_changed(rows)
        if changed:
            self._status(f"{len(changed)} cell(s) changed by the edit (outlined in orange)")

    # ------------------------------------------------------------------ viewport
    def _pose_by_number(self, poses, number):
        for p in poses:
            if self.labels.get(p.id) == number:
                return p
        return None

    def _show_current_pose(self, poses, render: bool = True) -> None:
        part = self.document.part
        if not poses:
            self.viewport.show_part(part, None, render=render)
            return
        pose = self._pose_by_number(poses, self._shown_pose) if self._shown_pose else None
        if pose is None:
            pose = min(poses, key=lambda p: self.labels.get(p.id, p.id))
        self._shown_pose = self.labels.get(pose.id)
        reset, self._reset_camera = self._reset_camera, False
        self.viewport.show_part(part, pose, render=render or reset, reset_camera=reset)
        self.poses.select_pose(pose.id)

    def _restore_selection(self, matrix) -> None:
        self._pending_show = None  # shown here
        self._viewport_timer.stop()
        if self._shown_cell is not None:
            s = self._pose_by_number(matrix.poses, self._shown_cell[0])
            t = self._pose_by_number(matrix.poses, self._shown_cell[1])
            if s is not None and t is not None:
                self._show_cell(matrix.cell(s.id, t.id))
                self.grid.view.blockSignals(True)
                self.grid.view.selectionModel().blockSignals(True)
                self.grid.select(self.model.row_of(s.id), self.model.row_of(t.id))
                self.grid.view.selectionModel().blockSignals(False)
                self.grid.view.blockSignals(False)
                return
            self._shown_cell = None
        self._show_current_pose(matrix.poses)

    def _show_cell(self, cell) -> None:
        poses = self.matrix.poses if self.matrix is not None else self.model.poses
        a, b = self.labels.get(cell.source), self.labels.get(cell.target)
        self._shown_cell = (a, b)
        self._shown_pose = a
        self.viewport.show_cell(self.document.part, poses, cell, f"pose {a} to pose {b}")
        self.poses.select_pose(cell.source)

    def _on_grid_cell_selected(self, row: int, col: int) -> None:
        cell = self.model.index(row, col).data(Qt.UserRole + 1)
        if cell is None:
            return
        self._show_cell(cell)

    def _on_poses_pose_selected(self, pose_id: int) -> None:
        poses = self.model.poses
        pose = next((p for p in poses if p.id == pose_id), None)
        if pose is None:
            return
        self._shown_cell = None
        self._shown_pose = self.labels.get(pose_id)
        self.grid.view.selectionModel().clearSelection()
        self.viewport.show_part(self.document.part, pose)

    def _on_plan_step_selected(self, source: int, target: int) -> None:
        if self.matrix is not None:
            self.grid.select(self.model.row_of(source), self.model.row_of(target))

    # ------------------------------------------------------------------ thumbnails
    def _refresh_poses_strip(self, poses) -> None:
        key = self.document.part.key if self.document.part is not None else None
        self.poses.set_poses(poses, self.labels, self._placeholder)
        thumbs = self._thumbs.get(key, {})
        for pose_id, icon in thumbs.items():
            self.poses.set_thumbnail(pose_id, icon)
            self.model.set_thumbnail(pose_id, icon)
        current = self._pose_by_number(poses, self._shown_pose)
        if current is not None:
            self.poses.select_pose(current.id)

    def _request_thumbnails(self, part) -> None:
        key = ("poses", part.key)
        if not self._thumbnails or part.key in self._thumbs or key in self._thumb_jobs:
            return
        self._thumbs[part.key] = {}
        self._start_picture_job(key, ThumbnailJob(part, (POSE_ICON.width(), POSE_ICON.height())))

    def _request_cell_pictures(self) -> None:
        matrix = self.matrix
        if matrix is None or not self.grid.pictures.isChecked():
            return
        key = ("cells", matrix.part.key, matrix.options)
        if key in self._cell_pictures or key in self._thumb_jobs:
            self._apply_cell_pictures()
            return
        self._cell_pictures[key] = {}
        size = self.grid.PICTURE_SIZE
        self._start_picture_job(key, ThumbnailJob(matrix.part, (size.width(), size.height()),
                                                  "cells", matrix.options))

    def _start_picture_job(self, key, job) -> None:
        s = job.signals
        s.picture_ready.connect(lambda _k, ident, image, key=key: self._on_picture(key, ident, image))
        s.done.connect(lambda _k, key=key: self._thumb_jobs.pop(key, None))
        s.failed.connect(lambda _k, message, key=key: self._on_picture_job_failed(key, message))
        self._thumb_jobs[key] = job
        self.picture_pool.start(job)

    def thumbnails_pending(self) -> bool:
        return bool(self._thumb_jobs)

    def _on_picture(self, key, ident, image) -> None:
        icon = _qicon(image)
        part = self.document.part
        if key[0] == "poses":
            self._thumbs.setdefault(key[1], {})[ident] = icon
            if part is not None and part.key == key[1]:
                self.poses.set_thumbnail(ident, icon)
                self.model.set_thumbnail(ident, icon)
        else:
            self._cell_pictures.setdefault(key, {})[ident] = icon
            if self.matrix is not None and key == ("cells", self.matrix.part.key,
                                                   self.matrix.options):
                self.model.set_cell_picture(ident[0], ident[1], icon)

    def _apply_cell_pictures(self) -> None:
        if self.matrix is None:
            return
        pictures = self._cell_pictures.get(("cells", self.matrix.part.key, self.matrix.options), {})
        for (s, t), icon in pictures.items():
            self.model.set_cell_picture(s, t, icon)

    def _on_picture_job_failed(self, key, message: str) -> None:
        self._thumb_jobs.pop(key, None)
        if message == CANCELLED:
            # Superseded by an edit: forget the partial set, so it is redone if needed.
            if key[0] == "poses":
                self._thumbs.pop(key[1], None)
            else:
                self._cell_pictures.pop(key, None)
            if not self._edit_jobs:  # the edit failed meanwhile: the part is still this one
                self._resume_pictures()
            return
        self._status(f"Pictures unavailable: {message}")

    def _resume_pictures(self) -> None:
        """Pictures of the current part, if its grid is on screen (after a failed edit)."""
        if self.matrix is not None and self.matrix.part is self.document.part:
            self._request_thumbnails(self.matrix.part)
            self._request_cell_pictures()

    def _cancel_stale_pictures(self) -> None:
        part = self.document.part
        for key, job in list(self._thumb_jobs.items()):
            if part is None or key[1] != part.key:
                job.cancel()

    def _on_grid_pictures_toggled(self, checked: bool) -> None:
        self.model.set_pictures_mode(checked)
        self.grid.set_pictures_mode(checked)
        if checked:
            self._request_cell_pictures()

    # ------------------------------------------------------------------ editing
    def _on_planner_message(self, reply) -> None:
        kind = reply[0]
        if kind not in ("edited", "edit_failed") or reply[1] not in self._edit_jobs:
            return
        before, edit = self._edit_jobs.pop(reply[1])
        if kind == "edited":
            self._on_edit_done(edit, before, reply[2])
        else:  # reply: kind, ticket, error type, message, hint
            self.show_error("The edit failed", reply[3], reply[4])
            self._resume_pictures()

    def _on_edit_done(self, edit: dict, before, after) -> None:
        if before is not self.document.part:
            # The part changed meanwhile (undo, open): this edit no longer applies.
            self._status(f"{describe_edit(edit)}: dropped, the part changed while it ran")
            return
        if edit["tool"].get("kind") == "mesh":
            sha = edit["tool"]["sha256"]
            self._project_meshes = {**getattr(self, "_project_meshes", {}),
                                    sha: self.edit_panel.meshes[sha]}
        self.document.undo_stack.push(
            BooleanCommand(self.document, edit, before, after, describe_edit(edit)))
        # Show the result; the next change of a field shows the tool again.
        self.viewport.show_tool(None, render=False)
        self._status(f"{describe_edit(edit)}: {after.n_triangles:,} triangles")

    def _on_undo_stack_index_changed(self, _index: int) -> None:
        # Once the grid is complete (or after 2 s): zipping the project beside the
        # planner would slow the first answers. A crash still loses at most this edit.
        self._autosave_timer.start()

    def _autosave_if_due(self) -> None:
        if self._autosave_timer.isActive():
            self._autosave_timer.stop()
            self._autosave()

    def _on_part_panel_options_changed(self, options: GripperOptions) -> None:
        if options != self.document.options:
            self.document.set_options(options)

    def _on_friction_mu_changed(self, mu) -> None:
        self.model.set_mu(mu)
        self.settings.mu = mu
        self.plan_panel.set_mu(mu)

    def _autosave(self) -> None:
        """Write the autosave in the background (parts are immutable: safe to share)."""
        if self.autosaver is None or self.document.base_part is None:
            return
        self.pool.start(AutosaveJob(self.autosaver, self.project()))

    # ------------------------------------------------------------------ files
    def _update_recent_menu(self) -> None:
        self.recent_menu.clear()
        files = self.settings.recent_files
        for path in files:
            a = self.recent_menu.addAction(path.name)
            a.setToolTip(str(path))
            a.triggered.connect(lambda _=False, p=path: self.open_part(p))
        self.recent_menu.setEnabled(bool(files))

    def _on_open_action_triggered(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open part", self.settings.last_dir,
                                              f"{mesh_filter()};;{PROJECT_FILTER};;All files (*)")
        if path:
            self.open_part(path)

    def _on_open_project_action_triggered(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self, "Open project", self.settings.last_dir,
                                              PROJECT_FILTER)
        if path:
            self.open_project(path)

    def _on_save_action_triggered(self) -> None:
        path = self.document.path
        if path is not None and path.suffix.lower() == SUFFIX:
            self.save_project(path)
        else:
            self._on_save_as_action_triggered()

    def _on_save_as_action_triggered(self) -> None:
        start = self.document.path.with_suffix(SUFFIX) if self.document.path else Path("part" + SUFFIX)
        path, _ = QFileDialog.getSaveFileName(self, "Save project", str(start), PROJECT_FILTER)
        if path:
            self.save_project(path)

    def _on_export_mesh_action_triggered(self) -> None:
        start = self.document.path.with_suffix(".stl") if self.document.path else Path("part.stl")
        filters = export_filters("mesh")
        path, _ = QFileDialog.getSaveFileName(self, "Export mesh", str(start), filters)
        if path:
            self.export_mesh(path)

    def show_plugins(self) -> PluginsDialog:
        """Help → Plugins: every plugin found, its version, and why a failed one failed."""
        dialog = PluginsDialog(self)
        dialog.setAttribute(Qt.WA_DeleteOnClose)
        dialog.show()
        return dialog

    def export_mesh(self, path) -> bool:
        """Write the edited part (STL, 3MF, PLY or OBJ by suffix)."""
        try:
            export_mesh(self.document.part, path)
        except ProjectError as err:
            self.show_error("Cannot export the mesh", err.message, err.hint)
            return False
        self._status(f"Exported {Path(path).name}")
        return True

    def _on_export_report_action_triggered(self) -> None:
        if self.matrix is None:
            self._status("Wait until the grid is complete, then export the report.")
            return
        start = self.document.path.with_suffix(".pdf") if self.document.path else Path("report.pdf")
        path, _ = QFileDialog.getSaveFileName(self, "Export report", str(start),
                                              export_filters("report"))
        if path:
            self.export_report(path)

    def _on_export_data_action_triggered(self) -> None:
        if self.matrix is None:
            self._status("Wait until the grid is complete, then export the plan data.")
            return
        start = self.document.path.with_suffix(".json") if self.document.path else Path("plan.json")
        path, _ = QFileDialog.getSaveFileName(
            self, "Export plan data", str(start),
            export_filters("plan"))
        if path:
            self.export_data(path)

    def export_data(self, path) -> bool:
        """The plan report (JSON contract) or the matrix (CSV), by suffix."""
        path = Path(path)
        if path.suffix.lower() not in plugins.exporters("plan"):
            path = path.with_suffix(".json")
        try:
            plugins.exporter_for(path, "plan").export(self.matrix, path, mu=self.mu)
        except planner.UserError as err:
            self.show_error("Cannot export the plan data", err.message, err.hint)
            return False
        except OSError as err:
            self.show_error("Cannot export the plan data", err.strerror or str(err),
                            "Check that the folder exists and is writable.")
            return False
        self._status(f"Exported {path.name}")
        return True

    def export_report(self, path) -> bool:
        """Write the PDF report, with a cancellable progress dialog.

        The pictures are rendered with VTK on this thread (one renderer per
        thread), so the dialog pumps events between pictures instead.
        """
        from PySide6.QtWidgets import QProgressDialog

        try:
            exporter = plugins.exporter_for(path, "report")
        except planner.UserError as err:
            self.show_error("Cannot write the report", err.message, err.hint)
            return False
        dialog = QProgressDialog("Writing the report…", "Cancel", 0, 100, self)
        dialog.setWindowTitle("Export report")
        dialog.setWindowModality(Qt.WindowModal)
        dialog.setMinimumDuration(300)

        class _Stop(Exception):
            pass

        def progress(done, total, text):
            dialog.setMaximum(max(total, 1))
            dialog.setValue(done)
            dialog.setLabelText(f"Writing the report: {text}")
            QApplication.processEvents()
            if dialog.wasCanceled():
                raise _Stop()

        try:
            name = self.document.path.name if self.document.path else None
            exporter.export(self.matrix, Path(path), mu=self.mu, paper="a4", part_name=name,
                            progress=progress)
        except _Stop:
            self._status("Report cancelled; nothing was written.")
            return False
        except Exception as err:  # report errors must not take the window down
            self.show_error("Cannot write the report", str(err), "")
            return False
        finally:
            dialog.reset()
            dialog.deleteLater()
        self._status(f"Report written to {Path(path).name}")
        return True

    def restore_layout(self) -> None:
        """Window size and dock layout of the last session (not used for screenshots)."""
        if self.settings.window_geometry is not None:
            self.restoreGeometry(self.settings.window_geometry)
        if self.settings.window_state is not None:
            self.restoreState(self.settings.window_state)
        self._save_layout = True

    _save_layout = False

    def offer_recovery(self) -> bool:
        """If a crash left an autosave, ask whether to reopen it (start-up only)."""
        pending = self.autosaver.pending() if self.autosaver is not None else None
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
        self.autosaver.discard_pending()
        return ok

    # drag and drop
    def dragEnterEvent(self, event):
        if event.mimeData().hasUrls() and any(u.isLocalFile() for u in event.mimeData().urls()):
            event.acceptProposedAction()

    def dropEvent(self, event):
        for url in event.mimeData().urls():
            if url.isLocalFile():
                self.open_part(url.toLocalFile())
                event.acceptProposedAction()
                break

    # ------------------------------------------------------------------ misc
    def _status(self, text: str, error: bool = False) -> None:
        self.status_label.setStyleSheet("color: #c92a2a;" if error else "")
        self.status_label.setText(text)

    def closeEvent(self, event):
        if not self._closed:
            self._closed = True
            self.scheduler.cancel()
            for job in list(self._thumb_jobs.values()):
                job.cancel()
            self.pool.waitForDone(10000)
            self.picture_pool.waitForDone(10000)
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
