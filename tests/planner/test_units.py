"""Units: what a file states, what its name says, what its size suggests; a label, never a scale."""
from __future__ import annotations

import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner import make_part
from planner.loading import PartError, load_part, with_com
from planner.types import UserError
from planner.units import (UNITS, detect_units, parse_units, suggest_units, units_from_name,
                           units_in_text)
from tests.generated import rotated, u_shape

PARTS = Path(__file__).resolve().parents[1] / "data" / "parts"


def _box(extents=(20.0, 10.0, 5.0)):
    mesh = trimesh.creation.box(extents=extents)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


def _binary_stl(path: Path, header: bytes, extents=(20.0, 10.0, 5.0)) -> Path:
    v, t = _box(extents)
    tri = v[t].astype("<f4")
    with open(path, "wb") as f:
        f.write(header.ljust(80, b" ")[:80])
        f.write(struct.pack("<I", len(tri)))
        for corners in tri:
            f.write(b"\0" * 12 + corners.tobytes() + b"\0\0")
    return path


def _threemf(path: Path, unit: str | None, scale: float = 1.0) -> Path:
    vertices = "".join(f'<vertex x="{x * scale}" y="{y * scale}" z="{z * scale}"/>'
                       for x, y, z in [(0, 0, 0), (10, 0, 0), (0, 10, 0), (0, 0, 10)])
    triangles = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}"/>'
                        for a, b, c in [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)])
    attr = f' unit="{unit}"' if unit else ""
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("_rels/.rels", '<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns='
                   '"http://schemas.openxmlformats.org/package/2006/relationships"><Relationship'
                   ' Target="/3D/part.model" Id="rel0" Type="http://schemas.microsoft.com/'
                   '3dmanufacturing/2013/01/3dmodel"/></Relationships>')
        z.writestr("3D/part.model", f'<?xml version="1.0" encoding="UTF-8"?><model{attr} '
                   'xml:lang="en-US" xmlns="http://schemas.microsoft.com/3dmanufacturing/core/'
                   f'2015/02"><resources><object id="1" type="model"><mesh><vertices>{vertices}'
                   f'</vertices><triangles>{triangles}</triangles></mesh></object></resources>'
                   '<build><item objectid="1"/></build></model>')
    return path


# --- what a user types --------------------------------------------------------------

@pytest.mark.parametrize("text, units", [("mm", "mm"), ("Millimetres", "mm"), (" cm ", "cm"),
                                         ("metre", "m"), ("M", "m"), ("in", "inch"),
                                         ("inches", "inch"), ('"', "inch")])
def test_parse_units(text, units):
    assert parse_units(text) == units


def test_unknown_units_are_refused_with_the_choices():
    with pytest.raises(UserError) as err:
        parse_units("furlong")
    assert "mm, cm, m or inch" in err.value.hint


# --- file names -----------------------------------------------------------------------

@pytest.mark.parametrize("name, units", [
    ("counter.unitsmm.STL", "mm"), ("bracket_mm.stl", "mm"), ("gear-inch.stl", "inch"),
    ("plate.units-m.stl", "m"), ("knob unit in.obj", "inch"), ("cam_CM.3mf", "cm"),
    ("flange.inches.stl", "inch"), ("housing millimeters.stl", "mm")])
def test_units_from_the_file_name(name, units):
    assert units_from_name(name)[0] == units


@pytest.mark.parametrize("name", ["bracket.stl", "mmx.stl", "built_in.stl", "m8_bolt.stl",
                                  "gear_m.stl", "summit.stl", "inlet.stl"])
def test_no_units_read_into_ordinary_names(name):
    """"m" and "in" alone are words of ordinary names; only after "units" are they units."""
    assert units_from_name(name) is None


def test_the_bundled_counter_states_mm_in_its_name():
    guess = detect_units(PARTS / "counter.unitsmm.STL")
    assert (guess.units, guess.source, guess.stated) == ("mm", "name", True)
    assert "unitsmm" in guess.reason


# --- file contents ----------------------------------------------------------------------

@pytest.mark.parametrize("unit, units", [("millimeter", "mm"), ("inch", "inch"),
                                         ("meter", "m"), ("centimeter", "cm")])
def test_3mf_states_its_unit(tmp_path, unit, units):
    """Read from the model's XML (the root model of _rels/.rels), not trimesh's metadata."""
    guess = detect_units(_threemf(tmp_path / "part_mm.3mf", unit))
    assert (guess.units, guess.source) == (units, "file")  # the file wins over the name
    assert unit in guess.reason


def test_3mf_without_a_unit_is_millimetres_by_the_specification(tmp_path):
    guess = detect_units(_threemf(tmp_path / "part.3mf", None))
    assert (guess.units, guess.source) == ("mm", "file")
    assert "specification" in guess.reason


def test_3mf_in_a_unit_we_do_not_label_is_not_stated(tmp_path):
    guess = detect_units(_threemf(tmp_path / "part.3mf", "micron"))
    assert not guess.stated and "micron" in guess.reason


def test_a_damaged_3mf_is_not_stated(tmp_path):
    path = tmp_path / "bad.3mf"
    path.write_bytes(b"PK\x03\x04 not really a zip")
    assert not detect_units(path).stated


def test_binary_stl_header_may_state_units(tmp_path):
    guess = detect_units(_binary_stl(tmp_path / "a.stl", b"solid part UNITS=in exported"))
    assert (guess.units, guess.source) == ("inch", "file")
    assert not detect_units(_binary_stl(tmp_path / "b.stl", b"solid Part1")).stated


def test_ascii_stl_and_obj_comments(tmp_path):
    stl = tmp_path / "a.stl"
    stl.write_text("solid bracket units: millimeters\nendsolid bracket\n")
    assert detect_units(stl).units == "mm" and detect_units(stl).source == "file"
    obj = tmp_path / "a.obj"
    obj.write_text("# Exported by Something\n# Units: centimeters\nv 0 0 0\n")
    assert (detect_units(obj).units, detect_units(obj).source) == ("cm", "file")
    # Only comment lines count: a vertex line is not a statement.
    obj.write_text("v 0 0 0\no inch_part\n")
    assert not detect_units(obj).stated


def test_gltf_is_metres(tmp_path):
    path = tmp_path / "part.glb"
    trimesh.creation.box(extents=(0.02, 0.01, 0.005)).export(path)
    guess = detect_units(path, np.array([0.02, 0.01, 0.005]))
    assert (guess.units, guess.source, guess.suggestion) == ("m", "file", None)


def test_units_in_text_needs_a_unit_word():
    assert units_in_text("parameters and diameters") is None
    assert units_in_text("UNIT=MM")[0] == "mm"


# --- the size suggests; it never converts ----------------------------------------------

def test_a_part_in_metres_is_suggested_and_not_converted():
    """octagonal_pocket.stl is 0.23 units across: 0.23 mm is no part a SCARA feeds."""
    part = load_part(PARTS / "octagonal_pocket.stl")
    extent = np.ptp(part.vertices, axis=0)
    guess = detect_units(PARTS / "octagonal_pocket.stl", extent)
    assert (guess.units, guess.stated, guess.suggestion) == ("mm", False, "m")
    assert "looks like metres" in guess.suggestion_reason
    assert "--units m" in guess.note()
    # Loading never rescales: the numbers are the file's.
    v = np.fromfile(PARTS / "octagonal_pocket.stl", dtype=[("n", "<f4", 3), ("c", "<f4", (3, 3)),
                                                             ("a", "<u2")], offset=84)["c"]
    np.testing.assert_allclose(extent, np.ptp(v.reshape(-1, 3), axis=0), rtol=1e-6)


@pytest.mark.parametrize("size, units, suggestion", [
    (0.1, "mm", "m"), (40.0, "mm", None), (1500.0, "mm", None), (0.9, "mm", "inch"),
    (3.0, "inch", None), (0.05, "m", None), (150.0, "m", "mm"), (0.5, "mm", "inch")])
def test_suggestions_make_the_size_plausible(size, units, suggestion):
    got, why = suggest_units([size, size / 2, size / 3], units)
    assert got == suggestion
    assert bool(why) == (suggestion is not None)
    if got is not None:  # the suggested size is the plausible one, not just another one
        from planner.units import MM_PER_UNIT, PLAUSIBLE_MM
        assert PLAUSIBLE_MM[0] <= size * MM_PER_UNIT[got] <= PLAUSIBLE_MM[1]


def test_a_choice_wins_without_a_suggestion():
    guess = detect_units(PARTS / "octagonal_pocket.stl", [0.23, 0.16, 0.016], chosen="metres")
    assert (guess.units, guess.source, guess.suggestion, guess.note()) == ("m", "chosen", None, "")


# --- a label on the part -----------------------------------------------------------------

def test_relabelling_keeps_numbers_key_and_caches():
    rng = np.random.default_rng(5)
    v, t = rotated(_box(), rng, shift=400.0)  # far from the origin, as real files are
    part = make_part(v, t)
    faces = part.face_ids
    inch = part.with_units("inch")
    assert (part.units, inch.units) == ("mm", "inch")
    assert inch.key == part.key and inch.face_ids is faces
    np.testing.assert_array_equal(inch.vertices, part.vertices)
    np.testing.assert_array_equal(inch.com, part.com)
    assert inch.summary()["units"] == "inch" and part.summary()["units"] == "mm"
    with pytest.raises(ValueError):
        part.with_units("furlong")


def test_a_boolean_edit_keeps_the_units():
    from app.editing import apply_edit

    part = make_part(*_box()).with_units("inch")
    after = apply_edit(part, {"op": "difference", "tool": {
        "kind": "box", "size": [4.0, 4.0, 20.0], "center": [0.0, 0.0, 0.0]}})
    assert after.units == "inch" and after.volume < part.volume


def test_load_input_labels_and_notes(tmp_path):
    from app.service.project import load_input

    part, _ = load_input(PARTS / "octagonal_pocket.stl")
    assert part.units == "mm" and any("looks like metres" in n for n in part.notes)
    part, _ = load_input(PARTS / "octagonal_pocket.stl", units="m")
    assert part.units == "m" and not any("Units" in n for n in part.notes)
    part, _ = load_input(PARTS / "counter.unitsmm.STL")
    assert part.units == "mm" and not any("Units" in n for n in part.notes)


# --- the COG, checked as --com is -------------------------------------------------------

def _inside_hull(vertices, point) -> bool:
    """Independent of the planner: a Delaunay tetrahedralisation of the vertices."""
    from scipy.spatial import Delaunay
    return bool(Delaunay(vertices).find_simplex(np.asarray(point)[None])[0] >= 0)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_with_com_refuses_outside_the_hull_and_keeps_u_shapes(seed):
    rng = np.random.default_rng(seed)
    v, t = rotated(u_shape(rng), rng, shift=50.0)
    v = (v.astype(np.float32) + rng.normal(0, 1e-6, v.shape).astype(np.float32)).astype(float)
    part = make_part(v, t, units="cm")
    lo, hi = part.vertices.min(axis=0), part.vertices.max(axis=0)
    tried = {True: 0, False: 0}
    # Points of the bounding box (around the hull, mostly outside it) and mixtures of
    # vertices (mostly inside); each classified by the independent check.
    mixed = rng.dirichlet(np.ones(4), 30) @ part.vertices[rng.integers(len(v), size=4)]
    for point in np.vstack([rng.uniform(lo - 0.3 * (hi - lo), hi + 0.3 * (hi - lo), (30, 3)),
                            mixed]):
        inside = _inside_hull(part.vertices, point)
        # Points within 1e-3 of the hull's size of its surface are left out: either
        # answer is right there.
        from scipy.spatial import ConvexHull
        eq = ConvexHull(part.vertices).equations
        if np.abs(eq[:, :3] @ point + eq[:, 3]).min() < 1e-3 * part.scale:
            continue
        tried[inside] += 1
        if inside:
            moved = with_com(part, point)
            np.testing.assert_array_equal(moved.com, point)
            assert moved.com_given and moved.units == "cm" and moved.key != part.key
        else:
            with pytest.raises(PartError) as err:
                with_com(part, point)
            assert "outside the part's convex hull" in err.value.message
            assert " cm" in err.value.message  # the distance in the part's units
    assert tried[True] >= 3 and tried[False] >= 3
    # The U's notch: outside the material, inside the hull; then back to uniform density.
    notch = with_com(part, part.com)
    assert not trimesh.Trimesh(part.vertices, part.triangles).contains([part.com])[0]
    uniform = with_com(notch, None)
    assert not uniform.com_given
    np.testing.assert_allclose(uniform.com, part.com, atol=1e-9 * part.scale)
    assert uniform.key == part.key


def test_units_are_one_of_the_labels():
    assert UNITS == ("mm", "cm", "m", "inch")
