"""Help → Plugins: what the registry found, loaded, skipped and why; file-dialog filters."""
from __future__ import annotations

from PySide6.QtCore import Qt
from PySide6.QtGui import QColor
from PySide6.QtWidgets import (QDialog, QDialogButtonBox, QLabel, QTreeWidget, QTreeWidgetItem,
                               QVBoxLayout)

from app import plugins

__all__ = ["PluginsDialog", "mesh_filter", "export_filters"]

COLUMNS = ("Name", "Group", "Distribution", "Version", "Status", "Error")
_STATUS_COLORS = {"failed": "#c92a2a", "shadowed": "#868e96"}


def mesh_filter() -> str:
    """``"Meshes (*.stl *.obj ...)"``: every suffix an importer reads."""
    return "Meshes (" + " ".join(f"*{s}" for s in plugins.mesh_suffixes()) + ")"


def export_filters(subject: str) -> str:
    """One filter per exporter of ``subject``: ``"STL (*.stl);;3MF (*.3mf)"``."""
    by_exporter: dict[int, tuple] = {}
    for suffix, exporter in plugins.exporters(subject).items():
        name, suffixes = by_exporter.get(id(exporter), (exporter.name, []))
        suffixes.append(suffix)
        by_exporter[id(exporter)] = (name, suffixes)
    return ";;".join(f"{name} ({' '.join('*' + s for s in suffixes)})"
                     for name, suffixes in by_exporter.values())


class PluginsDialog(QDialog):
    """The plugin records (:func:`app.plugins.records`) in a table, failures in red."""

    def __init__(self, parent=None, records=None):
        super().__init__(parent)
        self.setWindowTitle("Plugins")
        self.resize(820, 420)
        records = plugins.records() if records is None else records
        self.tree = QTreeWidget(self)
        self.tree.setColumnCount(len(COLUMNS))
        self.tree.setHeaderLabels(COLUMNS)
        self.tree.setRootIsDecorated(False)
        self.tree.setSortingEnabled(True)
        for r in records:
            item = QTreeWidgetItem([r.name, r.group, r.distribution, r.version, r.status,
                                    r.error])
            item.setToolTip(5, r.error)
            item.setToolTip(0, r.value)
            color = _STATUS_COLORS.get(r.status)
            if color:
                for col in range(len(COLUMNS)):
                    item.setForeground(col, QColor(color))
            self.tree.addTopLevelItem(item)
        self.tree.sortByColumn(1, Qt.AscendingOrder)
        for col in range(len(COLUMNS) - 1):
            self.tree.resizeColumnToContents(col)
        failed = sum(r.status == "failed" for r in records)
        summary = QLabel(f"{len(records)} plugins, {failed} failed to load (skipped). "
                         "Built-ins come from the pivotfeed distribution.", self)
        buttons = QDialogButtonBox(QDialogButtonBox.Close, self)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addWidget(summary)
        layout.addWidget(self.tree)
        layout.addWidget(buttons)
