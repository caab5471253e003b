"""Project files: round trip, hostile files, atomic writes, mesh export."""
from __future__ import annotations

import hashlib
import json
import os
import zipfile

import numpy as np
import pytest
import trimesh

from planner import GripperOptions, load_part
from planner.types import DEFAULT_MU

from app.editing import apply_edit
from app.service.project import (FORMAT, Project, ProjectError, export_mesh, load_project,
                         save_project)

from .conftest import box_part

CUT = {"op": "difference", "tool": {"kind": "cylinder", "radius": 1, "height": 4,
                                    "center": [0, 0, 5]}}
ADD = {"op": "union", "tool": {"kind": "box", "size": [2, 2, 2], "center": [5, 5, 0]}}


def tool_bytes():
    return trimesh.creation.box((4, 4, 4)).export(file_type="stl")


def full_project(box):
    data = tool_bytes()
    sha = hashlib.sha256(data).hexdigest()
    mesh_edit = {"op": "difference", "tool": {"kind": "mesh", "name": "cutter.stl",
                                              "sha256": sha, "center": [-5, -5, -5]}}
    return Project(base=box, edits=[CUT, ADD, mesh_edit], undo_index=2,
                   options=GripperOptions(max_opening=30.0, edge_margin=0.5), mu=0.4,
                   meshes={sha: data})


def test_round_trip(box, tmp_path):
    project = full_project(box)
    path = tmp_path / "p.pivotfeed"
    save_project(path, project)
    loaded = load_project(path)
    assert loaded.base.key == box.key
    assert loaded.base.source == box.source == loaded.source
    assert loaded.edits == project.edits
    assert loaded.undo_index == 2
    assert loaded.options == project.options
    assert loaded.mu == 0.4
    assert loaded.meshes == project.meshes
    assert loaded.part().key == project.part().key
    # Half the pocket (a 64-gon prism), a quarter of the 2 mm box outside, a 2 mm corner.
    pocket = 0.5 * 64 * np.sin(2 * np.pi / 64) * 2
    assert loaded.part(3).volume == pytest.approx(1000 - pocket + 6 - 8, rel=1e-9)
    assert not list(tmp_path.glob(".*tmp"))  # no temporary left behind


def test_round_trip_user_com_and_no_edits(tmp_path):
    part = box_part(com=[1, 2, 3], source="bracket.stl")
    save_project(tmp_path / "a.pivotfeed", Project(base=part))
    loaded = load_project(tmp_path / "a.pivotfeed")
    assert loaded.base.key == part.key and loaded.base.com_given
    assert loaded.edits == [] and loaded.undo_index == 0
    assert loaded.mu == DEFAULT_MU  # a new project starts at the default friction
    assert loaded.options == GripperOptions()


def test_real_part_round_trip(tmp_path):
    from tests.conftest import sample_part_path
    part = load_part(sample_part_path("angle_block.STL"))
    save_project(tmp_path / "b.pivotfeed", Project(base=part))
    assert load_project(tmp_path / "b.pivotfeed").base.key == part.key


def test_save_rejects_missing_tool_mesh(box, tmp_path):
    project = full_project(box)
    project.meshes = {}
    with pytest.raises(ProjectError, match="missing"):
        save_project(tmp_path / "p.pivotfeed", project)
    assert not list(tmp_path.iterdir())


def _write_zip(path, members: dict, json_doc=None):
    with zipfile.ZipFile(path, "w") as zf:
        if json_doc is not None:
            zf.writestr("project.json", json_doc if isinstance(json_doc, (str, bytes))
                        else json.dumps(json_doc))
        for name, data in members.items():
            zf.writestr(name, data)
    return path


def _good(box, tmp_path):
    path = tmp_path / "good.pivotfeed"
    save_project(path, full_project(box))
    with zipfile.ZipFile(path) as zf:
        return {n: zf.read(n) for n in zf.namelist()}


def _doc(members):
    return json.loads(members["project.json"])


def expect_error(path, *words):
    with pytest.raises(ProjectError) as info:
        load_project(path)
    for word in words:
        assert word in info.value.message, info.value.message
    assert info.value.hint
    return info.value


def test_not_a_zip(tmp_path):
    path = tmp_path / "x.pivotfeed"
    path.write_bytes(b"solid cube\nendsolid\n")
    expect_error(path, "not a valid zip")
    (tmp_path / "empty.pivotfeed").write_bytes(b"")
    expect_error(tmp_path / "empty.pivotfeed", "not a valid zip")
    expect_error(tmp_path / "missing.pivotfeed", "does not exist")
    expect_error(tmp_path, "folder")


def test_truncated_zip(box, tmp_path):
    save_project(tmp_path / "p.pivotfeed", full_project(box))
    data = (tmp_path / "p.pivotfeed").read_bytes()
    (tmp_path / "cut.pivotfeed").write_bytes(data[: len(data) // 2])
    expect_error(tmp_path / "cut.pivotfeed")


@pytest.mark.parametrize("evil", ["../evil", "meshes/../../evil", "/etc/passwd",
                                  "C:/evil", "..\\evil"])
def test_unsafe_member_name(box, tmp_path, evil):
    members = _good(box, tmp_path)
    members[evil] = b"x"
    expect_error(_write_zip(tmp_path / "e.pivotfeed", members), "unsafe name")


def test_missing_project_json(box, tmp_path):
    members = _good(box, tmp_path)
    del members["project.json"]
    expect_error(_write_zip(tmp_path / "m.pivotfeed", members), "no project.json")


def test_missing_base_mesh(box, tmp_path):
    members = _good(box, tmp_path)
    del members["meshes/base.ply"]
    expect_error(_write_zip(tmp_path / "m.pivotfeed", members), "no meshes/base.ply")


@pytest.mark.parametrize("fmt, words", [("pivotfeed.project/2", ["newer format"]),
                                        ("something/1", ["not a PivotFeed project"]),
                                        (None, ["not a PivotFeed project"])])
def test_wrong_format(box, tmp_path, fmt, words):
    members = _good(box, tmp_path)
    doc = _doc(members)
    doc["format"] = fmt
    members["project.json"] = json.dumps(doc)
    expect_error(_write_zip(tmp_path / "f.pivotfeed", members), *words)


@pytest.mark.parametrize("text", ["{not json", "[1, 2]", '{"format": NaN}', b"\xff\xfe{}"])
def test_bad_json(box, tmp_path, text):
    members = _good(box, tmp_path)
    members["project.json"] = text
    expect_error(_write_zip(tmp_path / "j.pivotfeed", members), "project.json")


@pytest.mark.parametrize("key, value, word", [
    ("undo_index", 7, "undo index"), ("undo_index", -1, "undo index"),
    ("undo_index", True, "undo index"), ("mu", -0.5, "friction"), ("mu", "high", "friction"),
    ("com", [1, 2], "centre of gravity"), ("options", {"max_opening": -1}, "gripper options"),
    ("options", {"jaw": 1}, "unknown field"), ("edits", {"a": 1}, "'edits'"),
    ("edits", [{"op": "xor", "tool": {}}], "Edit 1"), ("extra", 1, "unknown field"),
    ("base_mesh", "../x.ply", "base mesh"),
])
def test_bad_fields(box, tmp_path, key, value, word):
    members = _good(box, tmp_path)
    doc = _doc(members)
    doc[key] = value
    members["project.json"] = json.dumps(doc)
    expect_error(_write_zip(tmp_path / "b.pivotfeed", members), word)


def test_tool_mesh_sha_mismatch(box, tmp_path):
    members = _good(box, tmp_path)
    (name,) = [n for n in members if n.startswith("meshes/") and n != "meshes/base.ply"]
    members[name] = members[name] + b"tampered"
    expect_error(_write_zip(tmp_path / "s.pivotfeed", members), "checksum")
    del members[name]
    expect_error(_write_zip(tmp_path / "s2.pivotfeed", members), "has no meshes/")


def test_bad_base_mesh(box, tmp_path):
    members = _good(box, tmp_path)
    members["meshes/base.ply"] = b"garbage"
    expect_error(_write_zip(tmp_path / "g.pivotfeed", members), "could not be read")
    open_box = trimesh.creation.box((1, 1, 1))
    open_box.faces = open_box.faces[:-1]
    members["meshes/base.ply"] = open_box.export(file_type="ply")
    err = expect_error(_write_zip(tmp_path / "o.pivotfeed", members), "not a valid part",
                       "open edge")
    assert "repair" in err.hint


def _patch_sizes(path, size):
    """Rewrite every central-directory entry's uncompressed size (a lying zip)."""
    data = bytearray(path.read_bytes())
    pos = 0
    while (pos := data.find(b"PK\x01\x02", pos)) >= 0:
        data[pos + 24:pos + 28] = size.to_bytes(4, "little")
        pos += 4
    path.write_bytes(bytes(data))


def test_huge_member_declared(box, tmp_path):
    members = _good(box, tmp_path)
    path = _write_zip(tmp_path / "h.pivotfeed", members)
    _patch_sizes(path, 0xFFFF0000)
    expect_error(path, "would unpack to")


def test_too_many_members(box, tmp_path):
    members = _good(box, tmp_path)
    members.update({f"junk/{i}": b"" for i in range(1001)})
    expect_error(_write_zip(tmp_path / "n.pivotfeed", members), "files")


def test_zip_bomb_member_is_capped(box, tmp_path, monkeypatch):
    import app.service.project as project_module
    monkeypatch.setattr(project_module, "MAX_TOTAL_BYTES", 1024 ** 2)
    members = _good(box, tmp_path)
    path = tmp_path / "bomb.pivotfeed"
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as zf:
        for name, data in members.items():
            zf.writestr(name, data)
        zf.writestr("meshes/zeros", b"\0" * (2 * 1024 ** 2))  # compresses to ~2 kB
    assert path.stat().st_size < 100_000
    expect_error(path, "would unpack to")


def test_atomic_save_survives_crash(box, tmp_path, monkeypatch):
    path = tmp_path / "p.pivotfeed"
    save_project(path, Project(base=box, edits=[CUT]))
    before = path.read_bytes()

    def crash(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(os, "replace", crash)
    with pytest.raises(ProjectError, match="could not be saved"):
        save_project(path, Project(base=apply_edit(box, CUT), edits=[CUT, ADD]))
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["p.pivotfeed"]  # temp file removed
    assert load_project(path).edits == [load_project(path).edits[0]]


def test_atomic_save_interrupted_write(box, tmp_path, monkeypatch):
    path = tmp_path / "p.pivotfeed"
    save_project(path, Project(base=box))
    before = path.read_bytes()

    def die(fd):
        raise KeyboardInterrupt  # killed mid-save

    monkeypatch.setattr(os, "fsync", die)
    with pytest.raises(KeyboardInterrupt):
        save_project(path, Project(base=box, edits=[CUT]))
    monkeypatch.undo()
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["p.pivotfeed"]


@pytest.mark.parametrize("suffix", [".stl", ".3mf", ".ply", ".obj", ".STL"])
def test_export_mesh(box, tmp_path, suffix):
    part = apply_edit(box, CUT)
    path = tmp_path / f"out{suffix}"
    export_mesh(part, path)
    again = load_part(path)
    assert again.volume == pytest.approx(part.volume, rel=1e-6)
    assert again.n_triangles == part.n_triangles


def test_export_mesh_bad_suffix(box, tmp_path):
    with pytest.raises(ProjectError, match="cannot export"):
        export_mesh(box, tmp_path / "out.step")
    assert not list(tmp_path.iterdir())


def test_project_json_is_plain(box, tmp_path):
    save_project(tmp_path / "p.pivotfeed", full_project(box))
    with zipfile.ZipFile(tmp_path / "p.pivotfeed") as zf:
        doc = json.loads(zf.read("project.json"))
        assert doc["format"] == FORMAT
        assert doc["com"] is None and doc["undo_index"] == 2 and len(doc["edits"]) == 3
        assert doc["base_mesh"] == "meshes/base.ply" and doc["source"] == "box.stl"
        assert zf.read("meshes/base.ply").startswith(b"ply\nformat binary_little_endian")


def test_part_chain_replays_each_edit_once(box, monkeypatch):
    import app.service.project as project_module
    calls = []
    real = project_module.apply_edit
    monkeypatch.setattr(project_module, "apply_edit",
                        lambda *a: calls.append(1) or real(*a))
    project = full_project(box)
    parts = project.parts()
    assert len(parts) == 4 and parts[0] is box and len(calls) == 3
    assert project.part() is parts[2] and project.part(3) is parts[3] and len(calls) == 3
    project.edits[1] = {"op": "union", "tool": {"kind": "sphere", "radius": 1,
                                                "center": [5, 5, 5]}}
    assert project.part(3).volume != parts[3].volume and len(calls) == 5
    assert project.part(1) is parts[1]
    with pytest.raises(IndexError):
        project.part(4)
