"""Plugins in the window: a plugin's format opens, its edit tool is offered, Help → Plugins."""
from __future__ import annotations

import pytest
import trimesh

from app.gui.plugins_dialog import COLUMNS, PluginsDialog, mesh_filter

from ..plugin_kit import write_madeup
from .conftest import open_and_wait


@pytest.fixture
def fresh_planner(installed_plugins, qapp):
    """The planner's process restarted, before and after, to see the plugins installed now.

    The process is shared by the application's windows and reads the entry
    points when it starts (as the window does: install plugins, then start).
    """
    from app.gui.jobs import PlannerClient
    PlannerClient.instance().close()  # the next request starts it again
    yield
    PlannerClient.instance().close()


def _rows(dialog):
    tree = dialog.tree
    return [{COLUMNS[c]: tree.topLevelItem(i).text(c) for c in range(len(COLUMNS))}
            for i in range(tree.topLevelItemCount())]


def test_window_opens_a_plugins_format_and_offers_its_tool(qtbot, fresh_planner,
                                                           make_window, tmp_path):
    w = make_window()  # opens although a plugin is broken
    assert "*.madeup" in mesh_filter()
    path = write_madeup(tmp_path / "brick.madeup", trimesh.creation.box(extents=(3, 2, 1)))
    open_and_wait(qtbot, w, path)
    assert w.document.part.source == "brick.madeup"
    panel = w.edit_panel
    assert panel.kind.findData("cube") >= 0
    panel.kind.setCurrentIndex(panel.kind.findData("cube"))
    assert panel.fields["edge"].isVisibleTo(panel)
    panel.fields["edge"].setValue(0.8)
    panel.set_center([1.5, 1.0, 0.5])  # a corner of the brick
    edit = panel.edit()
    assert edit["tool"] == {"kind": "cube", "edge": 0.8, "center": [1.5, 1.0, 0.5]}
    assert "tool" in w.viewport.actor_names  # the tool's own preview
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        panel.apply_button.click()  # the planner's process finds the plugin too
    qtbot.waitUntil(w.is_idle)
    assert w.document.part.volume == pytest.approx(6 - 0.4 ** 3)


def test_help_plugins_lists_the_broken_plugin(qtbot, installed_plugins, make_window):
    w = make_window()
    menus = {a.text(): a.menu() for a in w.menuBar().actions()}
    assert w.plugins_action in menus["&Help"].actions()
    w.plugins_action.trigger()
    dialog = next(d for d in w.findChildren(PluginsDialog) if d.isVisible())
    rows = {r["Name"]: r for r in _rows(dialog)}
    assert rows["broken"]["Status"] == "failed"
    assert "broken on purpose" in rows["broken"]["Error"]
    assert rows["madeup"]["Status"] == "loaded" and rows["madeup"]["Version"] == "1.0"
    assert rows["stl"]["Distribution"] == "pivotfeed"
    dialog.close()


def test_plugins_dialog_of_the_builtins(qtbot):
    dialog = PluginsDialog()
    qtbot.addWidget(dialog)
    rows = _rows(dialog)
    assert rows and {r["Status"] for r in rows} == {"loaded"}
    assert {r["Group"] for r in rows} >= {"importers", "exporters", "edit_tools"}
    assert dialog.tree.headerItem().text(0) == "Name"
