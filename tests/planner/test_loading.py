"""Loading, validation and repair of part meshes (planner.loading)."""
from __future__ import annotations

import functools
import importlib.util
import zipfile
from pathlib import Path

import manifold3d
import numpy as np
import pytest
import trimesh

from planner.loading import MESH_FORMATS, PartError, load_part, make_part
from planner.part import Part
from planner.tolerances import TOL

REPO = Path(__file__).resolve().parents[2]

GOOD_SAMPLES = [
    "featuretype.STL", "angle_block.STL", "idler_riser.STL", "plate_holes.STL", "box.STL",
    "busted.STL", "1002_tray_bottom.STL", "octagonal_pocket.stl", "counter.unitsmm.STL",
    "torus.STL", "round.stl", "cylinder.stl", "20mm-xyz-cube.stl", "7_8ths_cube.stl",
    "origin_inside.STL", "dice/binom3.obj",
]
OPEN_SAMPLES = ["soup.stl", "teapot.stl"]


@pytest.fixture(scope="session")
def parts_dir() -> Path:
    return REPO / "tests" / "data" / "parts"


def sample(parts_dir: Path, name: str) -> Path:
    from tests.conftest import sample_part_path
    return sample_part_path(name)


@functools.cache
def load_sample(path: Path) -> Part:
    """Parts are immutable: load each sample once (counter takes ~1 s)."""
    return load_part(path)


def refused(call, *args, **kwargs) -> PartError:
    """Run a load that must fail and check the error is fit for a user."""
    with pytest.raises(PartError) as info:
        call(*args, **kwargs)
    err = info.value
    assert isinstance(err, ValueError)
    assert err.message and err.hint.strip()
    assert str(err) == f"{err.message} {err.hint}"
    assert "Traceback" not in str(err)
    return err


def cube(size=1.0, offset=(0.0, 0.0, 0.0)):
    box = trimesh.creation.box(extents=np.broadcast_to(size, 3))
    return box.vertices + offset, box.faces.copy()


def write_stl(path: Path, vertices, faces) -> Path:
    trimesh.Trimesh(vertices, faces, process=False, validate=False).export(path)
    return path


def check_part(part: Part):
    assert part.volume > 0
    lo, hi = part.vertices.min(axis=0), part.vertices.max(axis=0)
    slack = 1e-9 * part.scale
    assert np.all(part.com >= lo - slack) and np.all(part.com <= hi + slack)
    mesh = part.mesh
    assert mesh.is_watertight and mesh.is_winding_consistent
    assert not part.com_given


# --- sample parts -------------------------------------------------------------------

@pytest.mark.parametrize("name", OPEN_SAMPLES)
def test_open_samples_refused(parts_dir, name):
    err = refused(load_part, sample(parts_dir, name))
    assert "open edges" in err.message


@pytest.mark.parametrize("name", GOOD_SAMPLES)
def test_samples_load(parts_dir, name):
    path = sample(parts_dir, name)
    if path.suffix == ".obj" and not trimesh.load(path, force="mesh").is_watertight:
        pytest.skip(f"{name} is not a closed mesh")
    part = load_sample(path)
    check_part(part)
    assert part.source == path.name
    if name not in ("counter.unitsmm.STL", "box.STL"):  # those two are united
        assert part.notes == ()


@pytest.mark.parametrize("name, shells", [("counter.unitsmm.STL", 6), ("box.STL", 10)])
def test_overlapping_shells_united(parts_dir, name, shells):
    path = sample(parts_dir, name)
    parts = trimesh.load(path, force="mesh").split(only_watertight=False)
    part = load_sample(path)
    assert f"{shells} overlapping shells were united into one solid" in part.notes
    assert len(part.mesh.split(only_watertight=False)) == 1
    # Overlaps are counted once: less than the sum of the shells, more than the largest.
    total = sum(p.volume for p in parts)
    assert max(p.volume for p in parts) < part.volume < total


def test_step_refused(parts_dir):
    err = refused(load_part, sample(parts_dir, "featuretype.STEP"))
    assert "STEP" in err.message and "not supported" in err.message
    assert "STL" in err.hint


# --- files that are not meshes ---------------------------------------------------------

@pytest.mark.parametrize("name, content", [
    ("text.stl", b"this is a shopping list\nmilk\neggs\n"),
    ("random.stl", np.random.default_rng(0).bytes(3000)),
    ("picture.stl", b"\x89PNG\r\n\x1a\n" + bytes(200)),
    ("picture.png", b"\x89PNG\r\n\x1a\n" + bytes(200)),
    ("empty.stl", b""),
    ("renamed_step.stl", b"ISO-10303-21;\nHEADER;\nENDSEC;\n"),
    ("part.step", b"ISO-10303-21;\nHEADER;\nENDSEC;\n"),
    ("notes.txt", b"hello"),
    ("random.obj", np.random.default_rng(1).bytes(3000)),
    ("random.ply", np.random.default_rng(2).bytes(3000)),
    ("random.glb", np.random.default_rng(3).bytes(3000)),
    ("random.3mf", np.random.default_rng(4).bytes(3000)),
    ("random.off", np.random.default_rng(5).bytes(3000)),
])
def test_not_a_mesh(tmp_path, name, content):
    path = tmp_path / name
    path.write_bytes(content)
    err = refused(load_part, path)
    if "step" in name:
        assert "STEP" in err.message
    if name == "empty.stl":
        assert "empty" in err.message


def test_ascii_stl_without_triangles(tmp_path):
    path = tmp_path / "none.stl"
    path.write_text("solid nothing\nendsolid nothing\n")
    assert "no triangles" in refused(load_part, path).message


def test_missing_file_and_folder(tmp_path):
    assert "does not exist" in refused(load_part, tmp_path / "nope.stl").message
    folder = tmp_path / "folder.stl"
    folder.mkdir()
    assert "folder" in refused(load_part, folder).message


def test_point_cloud_and_lines(tmp_path):
    cloud = tmp_path / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((20, 3))).export(cloud)
    assert "point" in refused(load_part, cloud).message
    lines = tmp_path / "lines.obj"
    lines.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nl 1 2 3\n")
    refused(load_part, lines)


# --- broken meshes ---------------------------------------------------------------------

def test_cube_with_hole(tmp_path):
    v, f = cube()
    err = refused(load_part, write_stl(tmp_path / "hole.stl", v, f[1:]))
    assert "3 open edges" in err.message


def test_inconsistent_winding(tmp_path):
    v, f = cube()
    f[0] = f[0][::-1]
    err = refused(load_part, write_stl(tmp_path / "flip.stl", v, f))
    assert "inconsistently wound" in err.message


def test_inverted_cube_fixed(tmp_path):
    v, f = cube(2.0)
    part = load_part(write_stl(tmp_path / "inverted.stl", v, f[:, ::-1]))
    assert part.volume == pytest.approx(8.0)
    assert "normals were inverted; fixed" in part.notes
    np.testing.assert_allclose(part.com, 0.0, atol=1e-12)


def test_flat_mesh_refused(tmp_path):
    v, f = cube()
    err = refused(load_part, write_stl(tmp_path / "flat.stl", v * [1, 1, 0], f))
    assert "no volume" in err.message
    refused(make_part, np.zeros((3, 3)), [[0, 1, 2]])  # every vertex the same point


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # trimesh's STL writer on NaN
def test_nan_coordinates(tmp_path):
    v, f = cube()
    v[3, 1] = np.nan
    assert "NaN" in refused(make_part, v, f).message
    v[3, 1] = np.inf
    assert "NaN or infinite" in refused(load_part, write_stl(tmp_path / "nan.stl", v, f)).message


def test_empty_mesh(tmp_path):
    refused(make_part, np.zeros((0, 3)), np.zeros((0, 3), int))
    refused(make_part, [[0, 0, 0]], [[0, 1, 2]])  # index out of range
    refused(make_part, [[0, 0]], [[0, 0, 0]])  # not 3D


def test_two_disjoint_cubes(tmp_path):
    (v1, f1), (v2, f2) = cube(), cube(offset=(3, 0, 0))
    path = write_stl(tmp_path / "two.stl", np.r_[v1, v2], np.r_[f1, f2 + len(v1)])
    err = refused(load_part, path)
    assert "2 separate bodies" in err.message and "one part at a time" in err.message


def test_two_overlapping_cubes(tmp_path):
    (v1, f1), (v2, f2) = cube(), cube(offset=(0.5, 0.5, 0.5))
    part = load_part(write_stl(tmp_path / "two.stl", np.r_[v1, v2], np.r_[f1, f2 + len(v1)]))
    assert part.volume == pytest.approx(2 - 0.125)
    assert "2 overlapping shells were united into one solid" in part.notes
    np.testing.assert_allclose(part.com, 0.25, atol=1e-9)  # symmetric about (.25,.25,.25)
    check_part(part)


def test_cubes_touching_on_a_face_are_joined():
    (v1, f1), (v2, f2) = cube(), cube(offset=(1, 0, 0))
    part = make_part(np.r_[v1, v2], np.r_[f1, f2 + len(v1)])
    assert part.volume == pytest.approx(2.0)
    check_part(part)


def test_cavity():
    (v1, f1), (v2, f2) = cube(3.0), cube(1.0, offset=(0.5, 0, 0))
    part = make_part(np.r_[v1, v2], np.r_[f1, f2[:, ::-1] + len(v1)])
    assert part.volume == pytest.approx(27 - 1)
    assert part.notes == ()
    np.testing.assert_allclose(part.com, [-0.5 / 26, 0, 0], atol=1e-12)
    # The same part written inside out is turned as a whole.
    flipped = make_part(np.r_[v1, v2], np.r_[f1[:, ::-1], f2 + len(v1)])
    assert flipped.volume == pytest.approx(26)


def test_cavity_with_overlapping_shell():
    # A block half sunk into a hollow cube from outside: the cavity stays.
    (v1, f1), (v2, f2), (v3, f3) = cube(3.0), cube(1.0), cube(1.0, offset=(1.5, 0, 0))
    part = make_part(np.r_[v1, v2, v3],
                     np.r_[f1, f2[:, ::-1] + len(v1), f3 + len(v1) + len(v2)])
    assert part.volume == pytest.approx(27 - 1 + 0.5)


def test_non_manifold_edge(tmp_path):
    v, f = cube()
    a, b = f[0][:2]
    fin = np.r_[f, [[a, b, len(v)]]]
    err = refused(load_part, write_stl(tmp_path / "fin.stl", np.r_[v, [[2, 2, 2]]], fin))
    assert "more than two triangles" in err.message


def test_soup_and_repeated_triangles_merged():
    v, f = cube()
    part = make_part(v[f].reshape(-1, 3), np.arange(3 * len(f)).reshape(-1, 3))
    assert len(part.vertices) == 8 and part.volume == pytest.approx(1.0)
    twice = make_part(v, np.r_[f, f])
    assert twice.n_triangles == 12


def test_degenerate_triangles_removed():
    v, f = cube()
    extra = np.r_[v, v[:1] + 1e-12]  # a near-duplicate vertex: merged
    row = np.flatnonzero((f == 0).any(axis=1))[0]
    f[row][f[row] == 0] = len(v)
    f = np.r_[f, [[0, 0, 1], [1, 2, 2]]]  # zero-area triangles
    part = make_part(extra, f)
    assert part.n_triangles == 12 and part.volume == pytest.approx(1.0)


def test_manifold_float32_output():
    solid = manifold3d.Manifold.cube([2, 2, 2], True) - manifold3d.Manifold.cylinder(
        3, 0.5, 0.5, 32).translate([0, 0, -1.5])
    mesh = solid.to_mesh()
    assert mesh.vert_properties.dtype == np.float32
    part = make_part(mesh.vert_properties[:, :3], mesh.tri_verts, source="edit")
    assert part.volume == pytest.approx(solid.volume(), rel=1e-6)
    assert part.source == "edit" and part.notes == ()


@pytest.mark.parametrize("suffix", MESH_FORMATS)
def test_format_round_trip(tmp_path, suffix):
    box = trimesh.creation.box(extents=(1, 2, 3))
    box.apply_translation((10, 20, 30))
    path = tmp_path / f"box{suffix}"
    try:
        box.export(path)
    except Exception as err:  # noqa: BLE001 - a missing optional writer here
        pytest.skip(f"trimesh cannot export {suffix} here: {err!r}")
    part = load_part(path)
    assert part.volume == pytest.approx(6.0)
    np.testing.assert_allclose(part.com, (10, 20, 30), atol=1e-6)
    assert part.source == path.name


def test_3mf(tmp_path):
    # Written by hand: trimesh's 3MF writer and reader need lxml.
    vertices = "".join(f'<vertex x="{x}" y="{y}" z="{z}"/>'
                       for x, y, z in [(0, 0, 0), (1, 0, 0), (0, 1, 0), (0, 0, 1)])
    triangles = "".join(f'<triangle v1="{a}" v2="{b}" v3="{c}"/>'
                        for a, b, c in [(0, 2, 1), (0, 1, 3), (0, 3, 2), (1, 2, 3)])
    path = tmp_path / "tet.3mf"
    with zipfile.ZipFile(path, "w") as z:
        z.writestr("[Content_Types].xml", '<?xml version="1.0" encoding="UTF-8"?><Types xmlns='
                   '"http://schemas.openxmlformats.org/package/2006/content-types"><Default '
                   'Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing'
                   '-3dmodel+xml"/></Types>')
        z.writestr("_rels/.rels", '<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns='
                   '"http://schemas.openxmlformats.org/package/2006/relationships"><Relationship'
                   ' Target="/3D/3dmodel.model" Id="rel0" Type="http://schemas.microsoft.com/'
                   '3dmanufacturing/2013/01/3dmodel"/></Relationships>')
        z.writestr("3D/3dmodel.model", '<?xml version="1.0" encoding="UTF-8"?><model unit='
                   '"millimeter" xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/'
                   f'02"><resources><object id="1" type="model"><mesh><vertices>{vertices}'
                   f'</vertices><triangles>{triangles}</triangles></mesh></object></resources>'
                   '<build><item objectid="1"/></build></model>')
    if importlib.util.find_spec("lxml") is None:
        assert "lxml" in refused(load_part, path).message
    else:
        assert load_part(path).volume == pytest.approx(1 / 6)


def test_scene_transforms_applied(tmp_path):
    scene = trimesh.Scene()
    scene.add_geometry(trimesh.creation.box(), transform=trimesh.transformations
                       .translation_matrix((5, 0, 0)))
    path = tmp_path / "scene.glb"
    scene.export(path)
    np.testing.assert_allclose(load_part(path).com, (5, 0, 0), atol=1e-6)


# --- centre of gravity ---------------------------------------------------------------

def test_user_com(tmp_path):
    v, f = cube()
    path = write_stl(tmp_path / "cube.stl", v, f)
    part = load_part(path, com=(0.1, -0.2, 0.3))
    np.testing.assert_array_equal(part.com, (0.1, -0.2, 0.3))
    assert part.com_given
    # Outside the cube is outside its hull: no stable pose (a U-shape's notch is fine,
    # test_cog_outside_the_material_inside_the_hull_plans).
    assert "convex hull" in refused(make_part, v, f, com=[5.0, 5.0, 5.0]).message


@pytest.mark.parametrize("com", [(0, np.nan, 0), (np.inf, 0, 0), (1, 2), (1, 2, 3, 4), "abc",
                                 ("x", 1, 2)])
def test_bad_user_com(com):
    v, f = cube()
    assert "centre of gravity" in refused(make_part, v, f, com=com).message


def test_uniform_com_of_l_shape():
    (v1, f1), (v2, f2) = cube(), cube(offset=(1, 0, 0))
    (v3, f3) = cube(offset=(0, 1, 0))
    part = make_part(np.r_[v1, v2, v3], np.r_[f1, f2 + 8, f3 + 16])
    assert part.volume == pytest.approx(3.0)
    np.testing.assert_allclose(part.com, (1 / 3, 1 / 3, 0), atol=1e-9)


@pytest.mark.parametrize("high", [3, 10**6, 2**62])
def test_fast_stable_sorts_keep_numpys_order(high):
    """The loader's sorts give numpy's stable order exactly: vertex and triangle order are the part's."""
    from planner.loading import _sorted_rows
    from planner.part import argsort_stable

    rng = np.random.default_rng(high % 1000)
    keys = rng.integers(0, high, 5000)
    assert (argsort_stable(keys) == np.argsort(keys, kind="stable")).all()
    rows = rng.integers(0, 7, (5000, 3))
    assert (_sorted_rows(rows)[0] == np.lexsort(rows.T[::-1])).all()
    floats = rng.choice([-1.5, -0.0, 0.0, 2.25], (5000, 3))
    order, new = _sorted_rows(floats)
    assert (order == np.lexsort(floats.T[::-1])).all() and new.sum() == 27  # -0.0 == 0.0


def test_binary_stl_reads_as_trimesh_does(tmp_path):
    """The numpy reader gives trimesh's soup (process=False), vertex for vertex."""
    from planner.loading import _binary_stl

    mesh = trimesh.creation.icosphere(subdivisions=2)
    path = tmp_path / "sphere.stl"
    mesh.export(path)
    loaded = trimesh.load(path, process=False)
    vertices, triangles = _binary_stl(path)
    assert vertices.dtype == np.float64 and triangles.dtype == np.int64
    assert np.array_equal(vertices, np.asarray(loaded.vertices, float))
    assert np.array_equal(triangles, np.asarray(loaded.faces))


# --- the centre of gravity ------------------------------------------------------------

def _cube_arrays():
    mesh = trimesh.creation.box(extents=(2.0, 2.0, 2.0))
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)


@pytest.mark.parametrize("com, what", [((100.0, 100.0, 100.0), "outside"),
                                       ((1.3, 0.2, 0.1), "outside"),
                                       ((1.0, 0.2, 0.1), "on the surface")])
def test_cog_on_or_outside_the_hull_is_refused(com, what):
    """Such a COG has no stable pose: a message, not a traceback or a pose with 2.5 %."""
    v, t = _cube_arrays()
    err = refused(make_part, v, t, com)
    assert what in err.message and "convex hull" in err.message
    assert "U-shape" in err.hint


def test_cog_outside_the_material_inside_the_hull_plans():
    """A U channel's COG in its notch is valid; the poses' probabilities sum to one."""
    from planner import stable_poses
    from tests.generated import u_shape

    v, t = u_shape(np.random.default_rng(3))
    part = make_part(v, t)
    mesh = trimesh.Trimesh(v, t)
    assert not mesh.contains([part.com])[0]  # outside the material
    given = make_part(v, t, part.com + 0.01 * part.scale * np.array([1.0, 0.0, 0.0]))
    for p in (part, given):
        assert sum(q.probability for q in stable_poses(p)) == pytest.approx(1.0, abs=1e-9)


@pytest.mark.parametrize("name", GOOD_SAMPLES)
def test_pose_probabilities_sum_to_one(parts_dir, name):
    from planner import stable_poses

    path = sample(parts_dir, name)
    if path.suffix == ".obj" and not trimesh.load(path, force="mesh").is_watertight:
        pytest.skip(f"{name} is not a closed mesh")
    poses = stable_poses(load_sample(path))
    assert sum(q.probability for q in poses) == pytest.approx(1.0, abs=1e-9)


# --- debris (issue 9): zero-volume specks of a CAD export ------------------------------
# A flattened 4-triangle tetrahedron of 5.6e-4 mm^2 on an edge, a 2-triangle sheet of
# 2.4e-7 mm^2 on an edge, a 0.07 mm fragment whose float noise gave it a volume for its
# size: each refused before (non-manifold, two bodies). They are dropped with a note, and
# the part plans as it does without them.


def _shortest_edge(v, f):
    """``(a, b, c)``: the shortest edge a -> b of the mesh and the third corner of its triangle."""
    sides = np.stack([f[:, [0, 1, 2]], f[:, [1, 2, 0]], f[:, [2, 0, 1]]], axis=1).reshape(-1, 3)
    length = np.linalg.norm(v[sides[:, 1]] - v[sides[:, 0]], axis=1)
    return sides[np.argmin(length)]


def _into(v, a, b, c, height):
    """A point ``height`` from the middle of edge a-b, in the plane of triangle (a, b, c),
    towards c (on the surface of the part)."""
    mid = 0.5 * (v[a] + v[b])
    along = (v[b] - v[a]) / np.linalg.norm(v[b] - v[a])
    towards = v[c] - mid
    towards -= (towards @ along) * along
    return mid + height * towards / np.linalg.norm(towards)


def flat_tetrahedron(v, f, area=5.6e-4):
    """A tetrahedron flattened into the surface, sharing the part's shortest edge."""
    a, b, c = _shortest_edge(v, f)
    length = np.linalg.norm(v[b] - v[a])
    h = area / (2 * length)  # two of its four triangles cover the outline
    p, q = _into(v, a, b, c, h), _into(v, a, b, c, 0.4 * h) + 0.2 * (v[b] - v[a])
    k = len(v)
    tet = [[a, b, k], [a, k, k + 1], [a, k + 1, b], [b, k + 1, k]]
    return np.r_[v, [p, q]], np.r_[f, tet]


def sheet(v, f, area=2.4e-7):
    """Two triangles back to back on the part's shortest edge: a sheet without volume."""
    a, b, c = _shortest_edge(v, f)
    h = 2 * (area / 2) / np.linalg.norm(v[b] - v[a])
    k = len(v)
    return np.r_[v, [_into(v, a, b, c, h)]], np.r_[f, [[a, b, k], [b, a, k]]]


def fragment(v, f, size=0.07, thickness=1e-5, gap=1.0):
    """A flattened octahedron ``size`` across, ``thickness`` thick, ``gap`` beside the part."""
    corner = v.max(axis=0) + gap
    s = size / 2
    oct_v = np.array([[s, 0, 0], [-s, 0, 0], [0, s, 0], [0, -s, 0],
                      [0, 0, thickness / 2], [0, 0, -thickness / 2]]) + corner
    oct_f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4],
                      [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    return np.r_[v, oct_v], np.r_[f, oct_f + len(v)]


def _debris_parts():
    """Real and generated parts in mm: a CAD sample, and a star prism rotated, moved and
    rounded to float32 as an STL stores it."""
    from tests import generated

    part = load_part(REPO / "resources" / "parts" / "angle_block.STL")
    yield "angle_block", part.vertices * 25.4, part.triangles  # inches to mm
    rng = np.random.default_rng(5)
    v, f = generated.rotated(generated.star_prism(rng), rng, shift=200.0)
    yield "star_prism-rot-f32", (v * 20).astype(np.float32).astype(float), f


DEBRIS = [(name, kind) for name in ("angle_block", "star_prism-rot-f32")
          for kind in ("tetrahedron", "sheet", "fragment")]


@pytest.mark.parametrize("name, kind", DEBRIS)
def test_debris_dropped_with_a_note(name, kind):
    from planner.poses import stable_poses

    v, f = next((v, f) for n, v, f in _debris_parts() if n == name)
    clean = make_part(v, f)
    glue = {"tetrahedron": flat_tetrahedron, "sheet": sheet, "fragment": fragment}[kind]
    dirty_v, dirty_f = glue(v, f)
    part = make_part(dirty_v, dirty_f)
    notes = [n for n in part.notes if "debris" in n]
    added = dirty_f[len(f):]
    corners = dirty_v[added]
    height = (np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]),
                             axis=1) / np.linalg.norm(corners[:, 1] - corners[:, 0], axis=1))
    if kind == "sheet" and height.max() <= TOL.merge * clean.scale:
        assert not notes  # slivers thinner than the merge radius: dropped as ever, silently
    else:
        assert len(notes) == 1 and "dropped" in notes[0], part.notes
    assert part.n_triangles == clean.n_triangles
    assert part.volume == pytest.approx(clean.volume, rel=1e-9)
    np.testing.assert_allclose(part.com, clean.com, atol=1e-9 * clean.scale)
    mine, theirs = stable_poses(part), stable_poses(clean)
    assert len(mine) == len(theirs)
    for p, q in zip(mine, theirs):
        np.testing.assert_allclose(p.normal, q.normal, atol=1e-9)
        assert p.probability == pytest.approx(q.probability, abs=1e-9)
    check_part(part)


def test_debris_note_reaches_the_cli_text_and_report(tmp_path):
    from planner import transition_matrix
    from planner.report import format_table, plan_report

    v, f = next((v, f) for n, v, f in _debris_parts() if n == "angle_block")
    part = load_part(write_stl(tmp_path / "specked.stl", *flat_tetrahedron(v, f)))
    assert any("debris" in n for n in part.notes)
    matrix = transition_matrix(part)
    assert "note      1 speck of debris without volume dropped" in format_table(matrix, None)
    assert any("debris" in n for n in plan_report(matrix, None)["part"]["notes"])


def test_real_defects_beside_debris_still_refused():
    v, f = next((v, f) for n, v, f in _debris_parts() if n == "angle_block")
    scale = float(np.linalg.norm(np.ptp(v, axis=0)))
    # A second body of 0.07 mm with volume: not debris.
    box = trimesh.creation.box(extents=(0.07, 0.07, 0.07))
    far = v.max(axis=0) + 1.0
    two_v, two_f = np.r_[v, box.vertices + far], np.r_[f, box.faces + len(v)]
    assert "2 separate bodies" in refused(make_part, two_v, two_f).message
    # A small tetrahedron with volume on an edge: a real non-manifold edge.
    a, b, c = _shortest_edge(v, f)
    tip = _into(v, a, b, c, 0.3 * np.linalg.norm(v[b] - v[a]))
    lifted = tip + 0.2 * np.linalg.norm(v[b] - v[a]) * np.cross(v[b] - v[a], v[c] - v[a]) \
        / np.linalg.norm(np.cross(v[b] - v[a], v[c] - v[a]))
    k = len(v)
    tet = [[a, b, k], [a, k, k + 1], [a, k + 1, b], [b, k + 1, k]]
    err = refused(make_part, np.r_[v, [tip, lifted]], np.r_[f, tet])
    assert "more than two triangles" in err.message
    # A hole in the part, with debris on it: still a hole.
    holed_v, holed_f = flat_tetrahedron(v, f[1:])
    assert "open edge" in refused(make_part, holed_v, holed_f).message
    # A flat fin as large as the part: a defect, not debris.
    fin_v = np.r_[v, [v[a] + 0.2 * scale * np.array([1.0, 1.0, 1.0])]]
    err = refused(make_part, fin_v, np.r_[f, [[a, b, len(v)]]])
    assert "more than two triangles" in err.message
