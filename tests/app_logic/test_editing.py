"""Boolean edits: volumes against analytic values, failures, history text."""
from __future__ import annotations

import hashlib
import math

import numpy as np
import pytest
import trimesh

from app.editing import EditError, apply_edit, describe_edit, validate_edit

from .conftest import box_part


def polygon_area(k, r):
    """Area of a regular k-gon of circumradius r (what manifold3d tessellates)."""
    return 0.5 * k * r * r * math.sin(2 * math.pi / k)


def cyl(r=2.0, h=20.0, center=(0, 0, 0), n=64, rotation=(0, 0, 0)):
    return {"kind": "cylinder", "radius": r, "height": h, "center": list(center),
            "rotation": list(rotation), "segments": n}


# Tools inside or crossing the 10 mm cube centred on the origin, with the analytic
# volumes of the tool and of tool ∩ cube (of the tessellated tool where it is exact).
CASES = [
    ({"kind": "box", "size": [4, 4, 20], "center": [5, 5, 0]}, 320, 40, 1e-9),
    ({"kind": "box", "size": [2, 2, 2], "center": [0, 0, 0], "rotation": [0, 0, 45]}, 8, 8, 1e-9),
    (cyl(r=2, h=20, center=(0, 0, 0)), polygon_area(64, 2) * 20, polygon_area(64, 2) * 10, 1e-9),
    (cyl(r=2, h=20, center=(0, 0, 0), rotation=(90, 0, 0)), polygon_area(64, 2) * 20,
     polygon_area(64, 2) * 10, 1e-9),
    ({"kind": "sphere", "radius": 3, "center": [0, 0, 0], "segments": 96},
     4 / 3 * math.pi * 27, 4 / 3 * math.pi * 27, 0.01),
    ({"kind": "prism", "sides": 6, "radius": 2, "height": 4, "center": [0, 0, 5]},
     polygon_area(6, 2) * 4, polygon_area(6, 2) * 2, 1e-9),
]


@pytest.mark.parametrize("tool, tool_volume, inside, rel", CASES, ids=lambda c: str(c)[:30])
@pytest.mark.parametrize("op", ["difference", "union", "intersection"])
def test_boolean_volumes(box, op, tool, tool_volume, inside, rel):
    edit = {"op": op, "tool": tool}
    expected = {"difference": 1000 - inside, "intersection": inside,
                "union": 1000 + tool_volume - inside}[op]
    if op == "union" and tool_volume == inside:  # the tool lies inside: nothing to add
        with pytest.raises(EditError, match="does not change the part"):
            apply_edit(box, edit)
        return
    result = apply_edit(box, edit)
    assert result.volume == pytest.approx(expected, rel=rel)
    assert result.source == box.source
    assert box.volume == pytest.approx(1000)  # the input is untouched


def test_union_volume(box):
    # A 4x4x20 column through a 10 mm cube adds two 4x4x5 stubs.
    tool = {"kind": "box", "size": [4, 4, 20], "center": [0, 0, 0]}
    assert apply_edit(box, {"op": "union", "tool": tool}).volume == pytest.approx(1160)
    tool = cyl(r=2, h=20)
    assert apply_edit(box, {"op": "union", "tool": tool}).volume == pytest.approx(
        1000 + polygon_area(64, 2) * 10)


def test_com_recomputed_or_kept(box):
    cut = {"op": "difference", "tool": {"kind": "box", "size": [10, 10, 10],
                                        "center": [5, 0, 0]}}
    half = apply_edit(box, cut)
    np.testing.assert_allclose(half.com, [-2.5, 0, 0], atol=1e-9)
    assert not half.com_given
    given = box_part(com=[-1, 2, 3])
    kept = apply_edit(given, cut)
    np.testing.assert_allclose(kept.com, [-1, 2, 3])
    assert kept.com_given
    # Cutting away the side the given COG is in leaves it outside the part's hull.
    with pytest.raises(EditError) as err:
        apply_edit(box_part(com=[1, 2, 3]), cut)
    assert "convex hull" in err.value.message


def test_internal_cavity_is_one_body(box):
    result = apply_edit(box, {"op": "difference", "tool": {"kind": "sphere", "radius": 2,
                                                            "center": [0, 0, 0]}})
    assert result.volume < 1000


@pytest.mark.parametrize("op, tool, message", [
    ("difference", {"kind": "box", "size": [20, 20, 20], "center": [0, 0, 0]},
     "The difference removed the whole part"),
    ("difference", {"kind": "box", "size": [20, 20, 1], "center": [0, 0, 0]},
     "The cut splits the part into 2 pieces; PivotFeed plans one part at a time"),
    ("intersection", {"kind": "sphere", "radius": 1, "center": [50, 0, 0]},
     "The intersection is empty"),
    ("union", {"kind": "sphere", "radius": 1, "center": [50, 0, 0]},
     "The union gives 2 separate bodies"),
    ("difference", {"kind": "sphere", "radius": 1, "center": [50, 0, 0]},
     "does not change the part"),
    ("union", {"kind": "sphere", "radius": 1, "center": [0, 0, 0]},
     "does not change the part"),
])
def test_failures_raise_and_keep_part(box, op, tool, message):
    key, vertices = box.key, box.vertices.copy()
    with pytest.raises(EditError) as info:
        apply_edit(box, {"op": op, "tool": tool})
    assert message in info.value.message
    assert info.value.hint
    assert box.key == key
    np.testing.assert_array_equal(box.vertices, vertices)


@pytest.mark.parametrize("edit, message", [
    ({"op": "xor", "tool": {"kind": "box", "size": [1, 1, 1], "center": [0, 0, 0]}},
     "Unknown edit operation"),
    ({"op": "union", "tool": {"kind": "torus"}}, "Unknown tool kind"),
    ({"op": "union"}, "no tool"),
    ({"op": "union", "tool": {"kind": "box", "center": [0, 0, 0]}}, "no 'size'"),
    ({"op": "union", "tool": {"kind": "box", "size": [1, 0, 1], "center": [0, 0, 0]}},
     "must be positive"),
    ({"op": "union", "tool": {"kind": "box", "size": [1, 1, 1], "center": [0, float("nan"), 0]}},
     "not finite"),
    ({"op": "union", "tool": {"kind": "sphere", "radius": float("inf"), "center": [0, 0, 0]}},
     "not finite"),
    ({"op": "union", "tool": {"kind": "sphere", "radius": -1, "center": [0, 0, 0]}},
     "must be positive"),
    ({"op": "union", "tool": {"kind": "sphere", "radius": "2", "center": [0, 0, 0]}},
     "must be a number"),
    ({"op": "union", "tool": {"kind": "sphere", "radius": True, "center": [0, 0, 0]}},
     "must be a number"),
    ({"op": "union", "tool": {"kind": "sphere", "radius": 1, "center": [0, 0]}},
     "three numbers"),
    ({"op": "union", "tool": {"kind": "cylinder", "radius": 1, "height": 1,
                              "center": [0, 0, 0], "segments": 2}}, "between 3"),
    ({"op": "union", "tool": {"kind": "prism", "sides": 4.5, "radius": 1, "height": 1,
                              "center": [0, 0, 0]}}, "whole number"),
    ({"op": "union", "tool": {"kind": "sphere", "radius": 1, "center": [0, 0, 0], "raduis": 1}},
     "Unknown field"),
    ({"op": "union", "tool": {"kind": "mesh", "name": "../x.stl", "sha256": "0" * 64}},
     "file name"),
    ({"op": "union", "tool": {"kind": "mesh", "name": "x.stl", "sha256": "xyz"}}, "SHA-256"),
    ("difference", "must be a dictionary"),
])
def test_validate_rejects(box, edit, message):
    with pytest.raises(EditError) as info:
        validate_edit(edit)
    assert message in info.value.message
    with pytest.raises(EditError):
        apply_edit(box, edit)


def test_validate_normalises():
    edit = validate_edit({"op": "difference", "tool": {"kind": "cylinder", "radius": 2,
                                                       "height": np.float32(10),
                                                       "center": (1, 2, 3)}})
    assert edit == {"op": "difference", "tool": {
        "kind": "cylinder", "radius": 2.0, "height": 10.0, "segments": 64,
        "center": [1.0, 2.0, 3.0], "rotation": [0.0, 0.0, 0.0]}}
    assert validate_edit(edit) == edit
    import json
    assert json.loads(json.dumps(edit)) == edit


def test_describe_edit():
    edit = {"op": "difference", "tool": cyl(r=2, h=10, center=(1, 2, 3))}
    assert describe_edit(edit) == "Cut cylinder r=2 h=10 at (1, 2, 3)"
    assert describe_edit({"op": "union", "tool": {"kind": "box", "size": [1, 2, 3.5],
                                                  "center": [0, 0, 0], "rotation": [0, 90, 0]}}
                         ) == "Add box 1×2×3.5 at (0, 0, 0) rotated (0, 90, 0)"
    assert describe_edit({"op": "intersection", "tool": {"kind": "sphere", "radius": 1.25,
                                                         "center": [0, 0, 0]}}
                         ) == "Intersect with sphere r=1.25 at (0, 0, 0)"
    assert describe_edit({"op": "nope"}) == "Invalid edit"


def _tool_bytes(size=(4, 4, 4), offset=(0, 0, 0)):
    mesh = trimesh.creation.box(size)
    mesh.apply_translation(offset)
    return mesh.export(file_type="stl")


def test_mesh_tool(box):
    data = _tool_bytes()
    sha = hashlib.sha256(data).hexdigest()
    at_corner = {"op": "difference", "tool": {"kind": "mesh", "name": "cutter.stl",
                                              "sha256": sha, "center": [5, 5, 5]}}
    assert apply_edit(box, at_corner, {sha: data}).volume == pytest.approx(1000 - 8)
    # No centre: the tool stays where its file puts it (centred on the origin).
    in_place = {"op": "intersection", "tool": {"kind": "mesh", "name": "cutter.stl",
                                               "sha256": sha}}
    assert apply_edit(box, in_place, {sha: data}).volume == pytest.approx(64)
    rotated = {"op": "intersection", "tool": {"kind": "mesh", "name": "cutter.stl", "sha256": sha,
                                              "center": [0, 0, 0], "rotation": [0, 0, 45]}}
    assert apply_edit(box, rotated, {sha: data}).volume == pytest.approx(64)
    with pytest.raises(EditError, match="missing"):
        apply_edit(box, at_corner)
    with pytest.raises(EditError, match="checksum"):
        apply_edit(box, at_corner, {sha: data + b"x"})
    bad = b"not a mesh at all"
    bad_sha = hashlib.sha256(bad).hexdigest()
    with pytest.raises(EditError, match="cannot be used"):
        apply_edit(box, {"op": "union", "tool": {"kind": "mesh", "name": "bad.stl",
                                                 "sha256": bad_sha}}, {bad_sha: bad})


def test_intersection_split(box):
    # A U: the cube minus a slot through its top half; a slab across the arms' tops
    # keeps the two arms' tips apart.
    u = apply_edit(box, {"op": "difference", "tool": {"kind": "box", "size": [4, 20, 6],
                                                      "center": [0, 0, 3]}})
    slab = {"op": "intersection", "tool": {"kind": "box", "size": [20, 20, 2],
                                           "center": [0, 0, 4]}}
    with pytest.raises(EditError, match="The intersection splits the part into 2 pieces"):
        apply_edit(u, slab)


def test_twenty_thousand_triangles_is_interactive():
    import time

    import manifold3d

    from planner import make_part

    mesh = manifold3d.Manifold.sphere(20, 200).to_mesh64()
    part = make_part(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts))
    assert part.n_triangles == 20000
    start = time.perf_counter()
    result = apply_edit(part, {"op": "difference", "tool": cyl(r=4, h=60, rotation=(0, 90, 0))})
    # ~90 ms on a 2-core CI box (boolean ~20 ms, the rest is make_part's checks);
    # the bound only catches an accidental quadratic path.
    assert time.perf_counter() - start < 3.0
    assert result.volume < part.volume
