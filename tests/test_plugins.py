"""The plugin registry: built-ins, a third-party plugin, a broken one, duplicates; the CLI."""
from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
import trimesh

from app import plugins
from app.editing import apply_edit, describe_edit, validate_edit
from planner import PartError
from planner.plugin_api import GROUPS, EditTool, Exporter, GraspCriterion, Importer

from .plugin_kit import write_madeup

ROOT = Path(__file__).resolve().parents[1]


def _run(*args):
    return subprocess.run([sys.executable, "-m", "app.cli", *map(str, args)],
                          capture_output=True, text=True, cwd=ROOT)


def test_builtins_are_registered_through_entry_points():
    records = plugins.records()
    assert records and all(r.status == "loaded" and r.builtin for r in records)
    assert set(plugins.mesh_suffixes()) >= {".stl", ".obj", ".ply", ".off", ".3mf", ".glb"}
    assert set(plugins.exporters("mesh")) == {".stl", ".3mf", ".ply", ".obj"}
    assert set(plugins.exporters("plan")) == {".json", ".csv"}
    assert set(plugins.exporters("report")) == {".pdf"}
    assert set(plugins.edit_tools()) == {"box", "cylinder", "sphere", "prism", "mesh"}
    for tool in plugins.edit_tools().values():
        assert isinstance(tool, EditTool) and tool.fields
    assert all(isinstance(i, Importer) for i in plugins.importers().values())
    assert all(isinstance(e, Exporter) for e in plugins.exporters().values())


def test_unknown_suffix_lists_the_formats(tmp_path):
    path = tmp_path / "part.xyz"
    path.write_text("1 2 3")
    with pytest.raises(PartError) as info:
        plugins.load_part(path)
    assert "part.xyz is not a mesh file" in info.value.message
    assert ".stl" in info.value.hint and "plugin" in info.value.hint
    with pytest.raises(PartError, match="does not exist"):
        plugins.load_part(tmp_path / "missing.stl")


def test_a_plugin_adds_an_importer_an_exporter_a_tool_and_a_criterion(installed_plugins,
                                                                      tmp_path):
    by_name = {r.name: r for r in plugins.records()}
    assert by_name["madeup"].status == "loaded" and by_name["madeup"].version == "1.0"
    assert by_name["madeup"].distribution == "madeup-plugin" and not by_name["madeup"].builtin
    broken = by_name["broken"]
    assert broken.status == "failed" and "broken on purpose" in broken.error
    assert ".madeup" in plugins.mesh_suffixes()
    part = plugins.load_part(write_madeup(tmp_path / "box.madeup", trimesh.creation.box()))
    assert part.volume == pytest.approx(1.0)
    out = tmp_path / "box.madeupout"
    plugins.exporter_for(out, "mesh").export(part, out)
    assert len(json.loads(out.read_text())["triangles"]) == part.n_triangles

    assert "cube" in plugins.edit_tools()
    edit = {"op": "difference", "tool": {"kind": "cube", "edge": 0.5, "center": [0.5, 0.5, 0.5]}}
    assert validate_edit(edit)["tool"] == {"kind": "cube", "edge": 0.5,
                                           "center": [0.5, 0.5, 0.5]}
    assert apply_edit(part, edit).volume == pytest.approx(1 - 0.25 ** 3)  # a corner off
    assert describe_edit(edit) == "Cut cube 0.5"

    criterion = plugins.grasp_criteria()["test_min_mu"]
    assert isinstance(criterion, GraspCriterion)
    cell = SimpleNamespace(grasp="the grasp", min_mu=0.25)
    assert criterion.choose(part, cell, None) == "the grasp"
    assert criterion.value(part, cell, "the grasp") == 0.25


def test_the_cache_forgets_an_uninstalled_plugin(installed_plugins, monkeypatch):
    assert ".madeup" in plugins.mesh_suffixes()
    monkeypatch.undo()
    plugins.clear_cache()
    assert ".madeup" not in plugins.mesh_suffixes()


def _ep(name, value, dist, group="pivotfeed.importers"):
    return SimpleNamespace(name=name, value=value, group=group,
                           dist=SimpleNamespace(metadata={"Name": dist}, version="9"),
                           load=lambda: _OBJECTS[value])


class _Stl:
    def __init__(self, id, suffixes=(".stl",)):
        self.id, self.name, self.suffixes = id, id, suffixes

    def load(self, path, *, com=None):
        return self.id


_OBJECTS = {"a:Theirs": _Stl("theirs", (".stl", ".foo")), "b:Ours": _Stl("ours"),
            "c:Incomplete": object(), "d:Other": _Stl("other", (".foo",))}


def test_duplicates_the_builtin_wins_then_the_first_plugin():
    eps = [_ep("theirs", "a:Theirs", "aaa-plugin"), _ep("ours", "b:Ours", "pivotfeed"),
           _ep("bad", "c:Incomplete", "zzz-plugin"), _ep("other", "d:Other", "bbb-plugin")]
    registry = plugins.Registry(lambda group: eps if group == GROUPS["importers"] else [])
    assert registry.importers()[".stl"].id == "ours"  # the built-in, though listed later
    assert registry.importers()[".foo"].id == "theirs"  # the first plugin by distribution
    status = {r.name: r for r in registry.records()}
    assert status["ours"].status == "loaded"
    assert status["theirs"].status == "loaded" and "shadowed for .stl" in status["theirs"].error
    assert status["other"].status == "shadowed" and "theirs" in status["other"].error
    assert status["bad"].status == "failed" and "has no id" in status["bad"].error


def test_cli_plans_and_exports_a_plugins_format(installed_plugins, tmp_path):
    part = write_madeup(tmp_path / "box.madeup", trimesh.creation.box(extents=(3, 2, 1)))
    proc = _run("plan", part)
    assert proc.returncode == 0, proc.stderr
    assert "box.madeup" in proc.stdout and "stable poses" in proc.stdout
    out = tmp_path / "copy.madeupout"
    proc = _run("export", part, "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert len(json.loads(out.read_text())["triangles"]) == 12
    proc = _run("export", ROOT / "resources" / "parts" / "featuretype.STL", "-o",
                tmp_path / "plan.csv")  # a built-in beside a broken plugin
    assert proc.returncode == 0, proc.stderr


def test_cli_unknown_suffix_says_a_plugin_can_add_more(tmp_path):
    path = tmp_path / "part.xyz"
    path.write_text("1 2 3")
    proc = _run("plan", path)
    assert proc.returncode == 2
    assert "not a mesh file" in proc.stderr and "plugin" in proc.stderr
    proc = _run("export", ROOT / "resources" / "parts" / "featuretype.STL", "-o",
                tmp_path / "out.xyz")
    assert proc.returncode == 2 and "cannot export" in proc.stderr


def test_cli_survives_an_importer_that_raises(installed_plugins, tmp_path):
    """A plugin importer's own exception (here a JSON error) is a message and exit 2."""
    path = tmp_path / "broken.madeup"
    path.write_text("not json at all")
    proc = _run("plan", path)
    assert proc.returncode == 2
    assert "importer of .madeup failed" in proc.stderr and "Traceback" not in proc.stderr
