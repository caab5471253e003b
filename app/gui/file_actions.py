"""File actions: open, save and export, their dialogs, and what the user hears when they fail.

A failure never changes the document: it is shown in the status bar and a
non-modal message box (through the window's ``show_error``), and the part and
its history stay as they were. Every export numbers the poses as the window
shows them (``window.numbering``, :func:`planner.identity.relabel`), and a
project keeps those numbers. The PDF report is written by the render lane
(:mod:`app.gui.render_lane`) from the matrix on screen; a non-blocking
progress dialog follows it and cancelling it writes nothing.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtWidgets import QFileDialog, QProgressDialog

import planner
from planner import PartError
from planner.units import UnitsGuess, detect_units

from app import plugins  # the registry behind open, export and edit tools
from app.editing import EditError, describe_edit
from app.gui.commands import BooleanCommand
from app.gui.plugins_dialog import export_filters, mesh_filter
from app.service.project import (SUFFIX, Project, ProjectError, export_mesh, load_project,
                                 save_project)

__all__ = ["FileActions", "PROJECT_FILTER"]

PROJECT_FILTER = f"PivotFeed projects (*{SUFFIX})"


class FileActions(QObject):
    """Open, save and export for one window.

    Parameters
    ----------
    window : MainWindow
        Parent of the dialogs; gives ``document``, ``settings``, ``mu``,
        ``matrix``, ``numbering``, ``show_error`` and ``status``.
    render_client : PlannerClient
        The render lane, which writes the report.
    recent_menu : QMenu
        Filled with the recent files.
    """

    opening = Signal()
    """A new part or project is about to replace the document (numbers start afresh)."""
    part_opened = Signal(object)  # path of a mesh just opened
    project_opened = Signal(object)  # the Project just opened (its options and friction)
    report_finished = Signal(str, bool)  # path, written

    def __init__(self, window, render_client, recent_menu, parent=None):
        super().__init__(parent)
        self.window = window
        self.document = window.document
        self.settings = window.settings
        self.render_client = render_client
        self.recent_menu = recent_menu
        self.meshes: dict[str, bytes] = {}  # sha256 -> bytes of the mesh tools of the project
        self.report_job: int | None = None
        self._report_path: Path | None = None
        self._dialog: QProgressDialog | None = None
        render_client.report_progress.connect(self._on_render_client_report_progress)
        render_client.report_done.connect(self._on_render_client_report_done)
        render_client.report_failed.connect(self._on_render_client_report_failed)
        self.update_recent_menu()

    # -- opening ---------------------------------------------------------------
    def open_part(self, path) -> bool:
        """Load a mesh file; on failure say why and keep the current part and history."""
        path = Path(path)
        if path.suffix.lower() == SUFFIX:
            return self.open_project(path)
        try:
            part = plugins.load_part(path)  # the importer of the suffix
        except planner.UserError as err:  # PartError, or a plugin importer's own kind
            self.window.show_error(f"Cannot open {path.name}", err.message, err.hint)
            return False
        except OSError as err:
            self.window.show_error(f"Cannot open {path.name}", f"{path} could not be read "
                                   f"({err.strerror or err}).", "Check the path and permissions.")
            return False
        except Exception as err:  # a plugin's bug must not take the window down
            self.window.show_error(f"Cannot open {path.name}", f"The importer failed: {err}",
                                   "Help → Plugins lists the importers; report the plugin's bug.")
            return False
        guess = detect_units(path, np.ptp(part.vertices, axis=0))
        self.opening.emit()
        self.meshes = {}
        self.document.load(part.with_units(guess.units), path, units=guess)
        self.settings.add_recent_file(path)
        self.settings.last_dir = str(path.parent)
        self.update_recent_menu()
        self.window.status(f"Opened {path.name}: {part.n_triangles:,} triangles")
        self.part_opened.emit(path)
        return True

    def open_project(self, path) -> bool:
        path = Path(path)
        try:
            project = load_project(path)
            parts = [project.base]
            for k in range(1, len(project.edits) + 1):
                parts.append(project.part(k))
        except (ProjectError, EditError, PartError) as err:
            self.window.show_error(f"Cannot open {path.name}", err.message, err.hint)
            return False
        self.opening.emit()
        self.window.numbering.restore(project.pose_numbers)  # before any pose is numbered
        doc = self.document
        doc.load(project.base, path, project.options, units=(
            UnitsGuess(project.units, "chosen", "remembered in the project") if project.units
            else detect_units(project.source, np.ptp(project.base.vertices, axis=0),
                              read_file=False)))
        self.meshes = dict(project.meshes)
        stack = doc.undo_stack
        for k, edit in enumerate(project.edits):
            stack.push(BooleanCommand(doc, edit, parts[k], parts[k + 1], describe_edit(edit)))
        stack.setIndex(project.undo_index)
        stack.setClean()
        self.project_opened.emit(project)
        self.settings.add_recent_file(path)
        self.update_recent_menu()
        self.window.status(f"Opened project {path.name}: {len(project.edits)} edit(s)")
        return True

    # -- saving ----------------------------------------------------------------
    def project(self) -> Project:
        doc = self.document
        stack = doc.undo_stack
        edits = [stack.command(k).edit for k in range(stack.count())]
        return Project(base=doc.base_part, edits=edits, undo_index=stack.index(),
                       options=doc.options, mu=self.window.mu, meshes=self.meshes,
                       units=doc.units if doc.units_guess.stated else None,
                       pose_numbers=self.window.numbering.numbers())

    def save_project(self, path) -> bool:
        path = Path(path)
        if path.suffix.lower() != SUFFIX:
            path = path.with_suffix(SUFFIX)
        try:
            save_project(path, self.project())
        except ProjectError as err:
            self.window.show_error("Cannot save the project", err.message, err.hint)
            return False
        self.document.set_path(path)
        self.document.undo_stack.setClean()
        self.settings.add_recent_file(path)
        self.update_recent_menu()
        self.window.status(f"Saved {path.name}")
        return True

    def export_mesh(self, path) -> bool:
        """Write the edited part (STL, 3MF, PLY or OBJ by suffix)."""
        try:
            export_mesh(self.document.relabelled(self.document.part), path)
        except planner.UserError as err:
            self.window.show_error("Cannot export the mesh", err.message, err.hint)
            return False
        except OSError as err:
            self.window.show_error("Cannot export the mesh", err.strerror or str(err),
                                   "Check that the folder exists and is writable.")
            return False
        except Exception as err:  # a plugin exporter's bug must not take the window down
            self.window.show_error("Cannot export the mesh", f"The exporter failed: {err}",
                                   "Help → Plugins lists the exporters; report the plugin's bug.")
            return False
        self.window.status(f"Exported {Path(path).name}")
        return True

    def export_data(self, path) -> bool:
        """The plan report (JSON contract) or the matrix (CSV), by suffix."""
        path = Path(path)
        if path.suffix.lower() not in plugins.exporters("plan"):
            path = path.with_suffix(".json")
        try:
            plugins.exporter_for(path, "plan").export(
                self.document.relabelled(self.numbered_matrix()), path, mu=self.window.mu)
        except planner.UserError as err:
            self.window.show_error("Cannot export the plan data", err.message, err.hint)
            return False
        except OSError as err:
            self.window.show_error("Cannot export the plan data", err.strerror or str(err),
                                   "Check that the folder exists and is writable.")
            return False
        self.window.status(f"Exported {path.name}")
        return True

    # -- the report ------------------------------------------------------------
    def export_report(self, path) -> bool:
        """Start writing the PDF report of the matrix on screen, in the render lane.

        Returns at once (False if there is no complete matrix or a report is
        being written); :attr:`report_finished` follows, and a progress dialog
        with a Cancel button meanwhile.
        """
        matrix = self.window.matrix
        if matrix is None or self.report_job is not None:
            return False
        path = Path(path)
        name = self.document.path.name if self.document.path else None
        self._report_path = path
        numbered = self.numbered_matrix()
        capturing = self.window.capturing.complete_matrix()  # None until all rows are in
        if capturing is not None:
            from planner.identity import relabel_capturing
            capturing = relabel_capturing(capturing, self.window.numbering.labels)
        self.report_job = self.render_client.report(numbered, self.window.mu, path,
                                                    paper="a4", part_name=name,
                                                    units=self.document.units,
                                                    capturing=capturing)
        dialog = QProgressDialog("Writing the report…", "Cancel", 0, 100, self.window)
        dialog.setWindowTitle("Export report")
        dialog.setWindowModality(Qt.NonModal)  # the window stays usable meanwhile
        dialog.setMinimumDuration(300)
        dialog.setAutoClose(False)
        dialog.setAutoReset(False)
        dialog.canceled.connect(self._on_dialog_canceled)
        self._dialog = dialog
        return True

    def numbered_matrix(self):
        """The matrix on screen with the window's pose numbers as ids: what exports write."""
        return self.window.numbering.relabel(self.window.matrix)

    def cancel_report(self) -> None:
        if self.report_job is not None:
            self.render_client.cancel(self.report_job)

    def _on_dialog_canceled(self) -> None:
        self.cancel_report()

    def _on_render_client_report_progress(self, reply) -> None:
        if reply.job != self.report_job or self._dialog is None:
            return
        self._dialog.setMaximum(max(reply.total, 1))
        self._dialog.setValue(min(reply.done, max(reply.total, 1)))
        self._dialog.setLabelText(f"Writing the report: {reply.text}")

    def _on_render_client_report_done(self, reply) -> None:
        if reply.job != self.report_job:
            return
        path = self._end_report()
        self.window.status(f"Report written to {path.name}")
        self.report_finished.emit(str(path), True)

    def _on_render_client_report_failed(self, reply) -> None:
        if reply.job != self.report_job:
            return
        path = self._end_report()
        if reply.cancelled:
            self.window.status("Report cancelled; nothing was written.")
        else:
            self.window.show_error("Cannot write the report", reply.message, "")
        self.report_finished.emit(str(path), False)

    def _end_report(self) -> Path:
        self.report_job = None
        dialog, self._dialog = self._dialog, None
        if dialog is not None:
            dialog.canceled.disconnect(self._on_dialog_canceled)
            dialog.reset()
            dialog.deleteLater()
        return self._report_path

    # -- dialogs ---------------------------------------------------------------
    def update_recent_menu(self) -> None:
        menu = self.recent_menu
        menu.clear()
        files = self.settings.recent_files
        for path in files:
            a = menu.addAction(path.name)
            a.setToolTip(str(path))
            a.triggered.connect(lambda _=False, p=path: self.open_part(p))
        menu.setEnabled(bool(files))

    def _start(self, suffix: str, default: str) -> str:
        path = self.document.path
        return str(path.with_suffix(suffix) if path else Path(default))

    def on_open(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self.window, "Open part", self.settings.last_dir,
                                              f"{mesh_filter()};;{PROJECT_FILTER};;All files (*)")
        if path:
            self.open_part(path)

    def on_open_project(self) -> None:
        path, _ = QFileDialog.getOpenFileName(self.window, "Open project",
                                              self.settings.last_dir, PROJECT_FILTER)
        if path:
            self.open_project(path)

    def on_save(self) -> None:
        path = self.document.path
        if path is not None and path.suffix.lower() == SUFFIX:
            self.save_project(path)
        else:
            self.on_save_as()

    def on_save_as(self) -> None:
        path, _ = QFileDialog.getSaveFileName(self.window, "Save project",
                                              self._start(SUFFIX, "part" + SUFFIX), PROJECT_FILTER)
        if path:
            self.save_project(path)

    def on_export_mesh(self) -> None:
        filters = export_filters("mesh")
        path, _ = QFileDialog.getSaveFileName(self.window, "Export mesh",
                                              self._start(".stl", "part.stl"), filters)
        if path:
            self.export_mesh(path)

    def on_export_report(self) -> None:
        if self.window.matrix is None:
            self.window.status("Wait until the grid is complete, then export the report.")
            return
        if self.report_job is not None:
            self.window.status("A report is being written; wait for it or cancel it.")
            return
        path, _ = QFileDialog.getSaveFileName(self.window, "Export report",
                                              self._start(".pdf", "report.pdf"),
                                              export_filters("report"))
        if path:
            self.export_report(path)

    def on_export_data(self) -> None:
        if self.window.matrix is None:
            self.window.status("Wait until the grid is complete, then export the plan data.")
            return
        path, _ = QFileDialog.getSaveFileName(
            self.window, "Export plan data", self._start(".json", "plan.json"),
            export_filters("plan"))
        if path:
            self.export_data(path)
