"""Loading, validation and repair of user meshes into a :class:`~planner.part.Part`.

Every failure becomes a :class:`PartError` written for a designer, never a
traceback from trimesh or manifold3d. Repairs that do not change the solid
(merging an STL soup, dropping zero-area triangles) are silent; repairs that do
(turning an inside-out mesh, uniting overlapping shells) leave a note on the part.
"""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

# trimesh, scipy and manifold3d are imported in the functions that use them: a
# binary STL of one shell needs none of trimesh and manifold3d, and ``import
# planner`` none of the three.
from .part import Part, argsort_stable
from .types import UserError
from .tolerances import TOL, Tolerances
from .units import DEFAULT_UNITS

__all__ = ["PartError", "load_part", "make_part", "with_com", "MESH_FORMATS"]

MESH_FORMATS = (".stl", ".obj", ".ply", ".off", ".3mf", ".glb", ".gltf")
"""File suffixes :func:`load_part` reads (through trimesh)."""

_CAD_FORMATS = {".step": "STEP", ".stp": "STEP", ".iges": "IGES", ".igs": "IGES",
                ".sldprt": "SolidWorks", ".x_t": "Parasolid"}
# Files users pick by mistake, recognised by their first bytes to name them.
_SIGNATURES = ((b"ISO-10303-21", "a STEP file (STEP is not supported yet)"),
               (b"\x89PNG", "a PNG image"), (b"\xff\xd8\xff", "a JPEG image"),
               (b"%PDF", "a PDF document"), (b"GIF8", "a GIF image"))
_READER_NEEDS = {".3mf": "lxml"}  # optional packages of trimesh's readers
_EXPORT_STL = "Export the part from your CAD program as STL and load that file."
_REPAIR = ("PivotFeed needs one closed solid: repair the mesh (for example with your CAD "
           "program's mesh export, PrusaSlicer or Meshmixer) and export it again.")


class PartError(UserError):
    """A part that cannot be planned: what is wrong and what to do."""


def load_part(path, com=None, *, tol: Tolerances = TOL) -> Part:
    """Load a mesh file, validate and repair it, and build a :class:`Part`.

    Parameters
    ----------
    path : str or Path
        STL, OBJ, PLY, OFF, 3MF or GLB/GLTF; the meshes of a scene are placed
        by their transforms and joined.
    com : (3,) float, optional
        Centre of gravity in file coordinates; default: uniform density.
    tol : Tolerances

    Returns
    -------
    Part
        ``source`` is the file's base name.

    Raises
    ------
    PartError
        If the file cannot be read or does not hold exactly one closed solid.
    """
    path = Path(path)
    name, suffix = path.name, path.suffix.lower()
    if not path.is_file():
        what = "is a folder, not a file" if path.is_dir() else "does not exist"
        raise PartError(f"{path} {what}.", "Check the path and choose the part file again.")
    if suffix in _CAD_FORMATS:
        raise PartError(f"{_CAD_FORMATS[suffix]} files ({name}) are not supported yet.",
                        _EXPORT_STL)
    if suffix not in MESH_FORMATS:
        raise PartError(f"{name} is not a mesh file PivotFeed can read.",
                        "Use STL, OBJ, PLY, OFF, 3MF or GLB. " + _EXPORT_STL)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(512)
    except OSError as err:
        raise PartError(f"{name} could not be read ({err.strerror or err}).",
                        "Check that the file exists and that you may read it.") from None
    if size == 0:
        raise PartError(f"{name} is empty (0 bytes).", "Export the part again.")
    for signature, what in _SIGNATURES:
        if head.lstrip().startswith(signature):
            raise PartError(f"{name} is {what}, not a mesh.", _EXPORT_STL)
    try:
        vertices, triangles = _read(path, suffix, head, size, name)
    except Exception as err:  # any reader failure means a bad file, not a bug of ours
        if isinstance(err, PartError):
            raise
        # trimesh imports some readers lazily (3MF needs lxml), but random bytes
        # raise ModuleNotFoundError too, from its guess of a text encoding.
        needs = _READER_NEEDS.get(suffix)
        if isinstance(err, ImportError) and needs and needs in str(err):
            raise PartError(f"Reading {suffix[1:].upper()} files needs the Python package "
                            f"{needs}, which is not installed.", _EXPORT_STL) from err
        raise PartError(f"{name} could not be read: it is not a valid {suffix[1:].upper()} "
                        "file.", "The file may be damaged or in another format. "
                        + _EXPORT_STL) from err
    if len(triangles) == 0 and suffix == ".stl" and not _looks_like_stl(head, size):
        raise PartError(f"{name} is not an STL file (neither binary nor ASCII STL).",
                        _EXPORT_STL)
    return make_part(vertices, triangles, com, source=name, tol=tol)


def make_part(vertices, triangles, com=None, *, source: str = "",
              tol: Tolerances = TOL, manifold_output: bool = False,
              units: str = DEFAULT_UNITS) -> Part:
    """Validate and repair an in-memory triangle mesh and build a :class:`Part`.

    Used by :func:`load_part` and after boolean edits: manifold3d's float32
    output is re-merged within ``tol.merge * scale``.

    Parameters
    ----------
    vertices : (n, 3) float
    triangles : (m, 3) int
        Vertex indices; a triangle soup is fine.
    com : (3,) float, optional
        User centre of gravity; it may lie outside the part (U-shapes).
    source : str
        Name shown to the user.
    tol : Tolerances
    manifold_output : bool
        The mesh is one body straight from manifold3d (``to_mesh64``): closed,
        oriented, vertices shared. Only degenerate triangles are dropped; the
        merge and shell analysis (~60% of the time at 20k triangles, on every
        edit) are skipped.
    units : str
        The label of the numbers (:mod:`planner.units`); nothing is rescaled.

    Raises
    ------
    PartError
    """
    given = _check_com(com)
    v, t = _as_arrays(vertices, triangles)
    try:
        if manifold_output:
            scale = float(np.linalg.norm(_span(v)))
            # A valid manifold has no repeated triangles: only slivers to check.
            t = _drop_degenerate(v, t, tol.merge * scale, repeats=False)[0] if scale > 0 else t[:0]
            v, t = _compact(v, t)
            notes, tets = [], None
        else:
            v, t, notes, tets = _repair(v, t, tol, unite=True, units=units)
    except PartError:
        raise
    except MemoryError as err:
        raise PartError("The mesh is too large to check in memory.",
                        "Export it with fewer triangles and load it again.") from err
    except Exception as err:  # a bug of ours must still reach the user as a message
        raise PartError("The mesh could not be checked (an internal error of PivotFeed).",
                        "Please report the file; meanwhile try repairing or re-exporting "
                        "it.") from err
    volume, centroid = _mass(v, t, tets)
    if manifold_output and not volume > 0:
        raise _flat()
    part = Part(v, t, given if given is not None else centroid, source=source,
                com_given=given is not None, notes=tuple(notes), tol=tol, units=units)
    part.prime_cache(volume=volume)
    if given is not None:
        _com_inside_hull(part)  # a uniform-density COG is inside the solid, so the hull
    return part


def with_com(part: Part, com=None) -> Part:
    """``part`` with another centre of gravity, checked as :func:`make_part` checks one.

    ``com=None``: uniform density (the solid's centroid). The mesh is not
    checked again (it passed when ``part`` was made); what was computed of it
    (faces, volume) is kept.

    Raises
    ------
    PartError
        If ``com`` is not three finite numbers, or lies on or outside the convex hull.
    """
    from dataclasses import replace

    given = _check_com(com)
    if given is None:
        com = _mass(np.asarray(part.vertices), np.asarray(part.triangles))[1]
    new = replace(part, com=given if given is not None else com, com_given=given is not None)
    new.prime_cache(**{k: part.cached(k) for k in Part._PRIMABLE if part.cached(k) is not None})
    if given is not None:
        _com_inside_hull(new)
    return new


def _com_inside_hull(part: Part) -> None:
    """Refuse a given COG on or outside the convex hull: no pose of such a part is stable.

    Resting on any hull face, its COG lies beyond the face's edge (or above it,
    for a COG on the hull's surface), so the part rolls on. A COG outside the
    material but inside the hull (a U-shape) is fine.
    """
    from .poses import hull_faces

    height = hull_faces(part)["distance"]  # COG height above each hull face's plane
    limit = part.tol.planar * part.scale
    if height.min() > limit:
        return
    where = ", ".join(f"{x:.6g}" for x in part.com)
    if height.min() < -limit:
        what = f"lies outside the part's convex hull, by {-height.min():.3g} {part.units}"
    else:
        what = "lies on the surface of the part's convex hull"
    raise PartError(f"The centre of gravity ({where}) {what}: the part has no stable pose "
                    f"(it would roll over whatever face it is set on).",
                    "Give the COG in the part file's frame and units. A COG outside the "
                    "material but inside the convex hull (a U-shape) is fine.")


def _looks_like_stl(head: bytes, size: int) -> bool:
    """Whether the start of a file reads as ASCII or binary STL."""
    return (head.lstrip()[:5].lower() == b"solid"
            or size >= 84 and 84 + 50 * int.from_bytes(head[80:84], "little") == size)


def _read(path: Path, suffix: str, head: bytes, size: int, name: str):
    """Vertices and triangles of a mesh file, as trimesh reads them (process=False)."""
    if suffix == ".stl" and _is_binary_stl(head, size):
        return _binary_stl(path)
    import trimesh

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # process=False: merging and cleaning are ours, with our tolerance.
        return _geometry(trimesh.load(str(path), process=False), name)


_STL_TRIANGLE = np.dtype([("normal", "<f4", 3), ("corners", "<f4", (3, 3)),
                          ("attributes", "<u2")])


def _is_binary_stl(head: bytes, size: int) -> bool:
    """Whether the triangle count in the header matches the file size, as trimesh tests.

    Empty files (no triangles) are left to trimesh and its messages.
    """
    count = int.from_bytes(head[80:84], "little") if len(head) >= 84 else 0
    return count > 0 and size == 84 + _STL_TRIANGLE.itemsize * count


def _binary_stl(path: Path):
    """A binary STL read with numpy: trimesh's soup, without importing trimesh.

    Each triangle gets three vertices of its own, in file order, widened from
    float32 exactly as trimesh does; merging them is :func:`_repair`'s job.
    """
    records = np.fromfile(path, dtype=_STL_TRIANGLE, offset=84)
    vertices = records["corners"].reshape(-1, 3).astype(np.float64)
    return vertices, np.arange(len(vertices), dtype=np.int64).reshape(-1, 3)


def _geometry(loaded, name: str):
    """Vertices and triangles of all meshes trimesh read, transforms applied."""
    import trimesh

    if isinstance(loaded, trimesh.Scene):
        geometries = loaded.dump(concatenate=False) if loaded.geometry else []
    else:
        geometries = [loaded]
    meshes = [g for g in geometries if isinstance(g, trimesh.Trimesh) and len(g.faces)]
    if not meshes:
        if {type(g).__name__ for g in geometries} & {"PointCloud", "Path2D", "Path3D"}:
            raise PartError(f"{name} holds only points or lines (a point cloud or a drawing), "
                            "no surface.", "Export the part as a closed triangle mesh of the "
                            "solid body, e.g. STL.")
        return np.empty((0, 3)), np.empty((0, 3), np.int64)
    offsets = np.cumsum([0] + [len(m.vertices) for m in meshes[:-1]])
    return (np.concatenate([np.asarray(m.vertices, float) for m in meshes]),
            np.concatenate([np.asarray(m.faces, np.int64) + o for m, o in zip(meshes, offsets)]))


def _check_com(com):
    """The user's COG as a (3,) array, or None."""
    if com is None:
        return None
    try:
        value = np.asarray(com, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        value = np.empty(0)
    if value.shape != (3,) or not np.isfinite(value).all():
        raise PartError(f"The centre of gravity must be three finite numbers (x, y, z), "
                        f"not {repr(com)[:60]}.",
                        "Enter the COG in the part file's coordinates, or leave it empty "
                        "to assume uniform density.")
    return value


def _as_arrays(vertices, triangles):
    """Checked float vertices and int triangles, unused vertices dropped."""
    try:
        v = np.asarray(vertices, dtype=np.float64)
        t = np.asarray(triangles)
    except (TypeError, ValueError):
        v = t = np.empty(0)
    if v.ndim == 2 and t.size == 0:
        raise PartError("The mesh holds no triangles.", "The file may be empty or hold only "
                        "points or lines; export the part again as a solid body.")
    if not (v.ndim == t.ndim == 2 and v.shape[1] == t.shape[1] == 3 and t.dtype.kind in "ui"):
        raise PartError("The mesh data is not a list of 3D points and triangles.",
                        "Pass vertices as an (n, 3) float array and triangles as an (m, 3) "
                        "integer array of vertex indices.")
    t = t.astype(np.int64)
    if t.min() < 0 or t.max() >= len(v):
        raise PartError("Some triangles refer to vertices that do not exist.", _REPAIR)
    v, t = _compact(v, t)
    bad = 0 if np.isfinite(v).all() else int((~np.isfinite(v).all(axis=1)).sum())
    if bad:
        raise PartError(f"{_plural(bad, 'vertex', 'vertices')} of the mesh "
                        f"{'has' if bad == 1 else 'have'} NaN or infinite coordinates.",
                        "The export is broken; export the part again from your CAD program.")
    return v, t


def _bounds(v):
    """``(v.min(axis=0), v.max(axis=0))`` of an ``(n, 3)`` array, the same values.

    Reducing an (n, 3) array over its long axis is some ten times slower in
    numpy than a transposed copy reduced along its rows.
    """
    w = np.ascontiguousarray(v.T)
    return w.min(axis=1), w.max(axis=1)


def _span(v):
    """``np.ptp(v, axis=0)``, the same values, faster (see :func:`_bounds`)."""
    lo, hi = _bounds(v)
    return hi - lo


def _compact(v, t):
    """Drop vertices no triangle uses (a mask: cheaper than np.unique)."""
    used = np.zeros(len(v), bool)
    used[t.ravel()] = True
    if used.all():  # the same new arrays, without the mask's copy and the gather
        return np.array(v, order="C"), np.array(t, np.int64, order="C")
    return v[used], (np.cumsum(used) - 1)[t]


def _repair(v, t, tol: Tolerances, unite: bool, known=None, pieces=None, debris=True,
            units: str = DEFAULT_UNITS):
    """Merge, clean, check and orient a mesh, and unite overlapping shells.

    Returns the repaired ``(vertices, triangles, notes, tets)``: ``tets``,
    ``(origin, volumes)`` of the triangles' tetrahedra with ``origin`` (as
    :func:`_mass` computes them) where they are known, else None. ``known``: the first
    pass's merge (see :func:`_merge_vertices`), for the union's output;
    ``pieces``: its number of connected components, as manifold3d counts them.
    ``debris``: where the mesh is refused, look for debris (:func:`_debris`),
    drop it and try again; ``units`` label its note.
    """
    notes = []
    scale = float(np.linalg.norm(_span(v)))
    if not scale > 0:
        raise _flat()
    v, t, merged, known_here = _merge_vertices(v, t, tol.merge * scale, soup=unite,
                                               known=known)
    # manifold3d's output has no repeated triangles (each directed edge once):
    # while no vertex was fused, there are none to look for.
    # The union's output as manifold3d made it (no vertex fused): a closed,
    # consistently oriented 2-manifold, each edge between exactly two
    # triangles, no vertex pinched between two fans (manifold3d splits those;
    # the copies, at one position, would have been fused here).
    closed = pieces is not None and not merged
    size = len(t)
    t, runs, doubled = _drop_degenerate(v, t, tol.merge * scale, repeats=unite or merged,
                                        closed=closed)
    if not len(t):
        raise _flat()
    if closed and pieces == 1 and len(t) == size:
        # Then _shells's checks (open, shared and flipped edges) all pass, and its
        # shells, triangles joined across edges, are manifold3d's components,
        # joined at vertices: one, in one piece.
        labels, n_shells = np.zeros(len(t), np.int32), 1
    else:
        try:
            labels, n_shells = _shells(v, t, tol, runs)
        except PartError:
            # CAD exports glue zero-volume specks onto good solids (a flattened
            # tetrahedron on an edge): without them the solid may be fine.
            dropped = _debris(v, t, tol, scale, units) if debris and unite else None
            if dropped is None:
                raise
            v, t, more, tets = _repair(v, t[~dropped[0]], tol, unite, debris=False,
                                       units=units)
            return v, t, [dropped[1]] + more, tets

    lo, hi = _bounds(v)
    origin = 0.5 * (lo + hi)  # near the part: less cancellation
    tets = _tet_volumes(v - origin, t)
    volume = np.bincount(labels, tets, n_shells)
    inverted = volume.sum() < 0
    if inverted:  # inside out as a whole, as mirrored exports are
        t, volume = np.ascontiguousarray(t[:, ::-1]), -volume
        notes.append("normals were inverted; fixed")
    # Twice the areas came with the slivers' test, of t as it was before turning.
    area = np.bincount(labels, _areas(v, t) if inverted else 0.5 * doubled, n_shells)
    # A shell thinner than about planar * its size is a sheet, not a solid.
    flat = np.abs(volume) <= tol.planar * area ** 1.5
    if flat.all():
        raise _flat()
    if flat.any():
        notes.append(f"{_plural(int(flat.sum()), 'flat shell')} without volume removed")
    if n_shells - int(flat.sum()) > 1 and debris:
        # A speck thin at the part's scale, not its own, is debris too (a 0.07
        # mm fragment whose float noise is a volume for its size).
        specks = _debris_shells(volume, area, tol, scale) & ~flat
        if specks.any():
            flat |= specks
            notes.append(_debris_note(v, t, specks[labels], int(specks.sum()), units))

    cavities = {i: [] for i in np.flatnonzero((volume > 0) & ~flat)}
    positive, turned = list(cavities), 0
    for j in np.flatnonzero((volume < 0) & ~flat):
        point = v[t[np.argmax(labels == j), 0]]
        owners = [i for i in positive if _winding_number(point, v[t[labels == i]]) > 0.5]
        if owners:  # a cavity belongs to the smallest shell around it
            cavities[min(owners, key=lambda i: volume[i])].append(j)
        else:  # an inverted shell in the open is an inside-out body
            t[labels == j] = t[labels == j][:, ::-1]
            cavities[j], turned = [], turned + 1
    if turned:
        notes.append(f"{_plural(turned, 'inside-out shell')} turned right side out")
    keep = ~flat[labels]
    t, labels = t[keep], labels[keep]
    # Turned triangles' volumes would be summed in another order: not the same bits.
    tets = None if inverted or turned else (origin, tets[keep])
    if len(cavities) > 1:
        if not unite:  # manifold3d's output is one solid; this would be our bug
            raise PartError("Uniting the shells of the mesh did not give one solid.", _REPAIR)
        *united, pieces = _unite(v, t, labels, cavities)
        v, t, more, tets = _repair(*united, tol, unite=False, known=known_here,
                                   pieces=pieces, units=units)
        notes += [f"{len(cavities)} overlapping shells were united into one solid"] + more
        return v, t, notes, tets
    return (*_compact(v, t), notes, tets)


def _debris(v, t, tol: Tolerances, scale: float, units: str = DEFAULT_UNITS):
    """Triangles of debris in a mesh that was refused, and a note; None if none.

    Debris: pieces of surface (triangles joined across edges of exactly two
    triangles, so a speck glued onto an edge of the solid is a piece of its
    own) that enclose no volume at the part's tolerance (thinner than
    ``tol.planar * scale``, closed or not) and have less area than a square
    ``tol.debris * scale`` on a side. What is left is checked again as it would have been: a real
    defect of the solid (a hole, a fin, a second body with volume) is still
    refused.
    """
    order, start, counts, _ = _edge_runs(t)
    two = counts == 2
    pairs = np.c_[order[start[two]], order[start[two] + 1]] // 3
    n_pieces, labels = _components(pairs, len(t))
    if n_pieces < 2:
        return None
    corners = v[t]
    # Volumes about each piece's own corner: an open piece's "volume" is then
    # zero where it is flat.
    rel = corners - corners[np.unique(labels, return_index=True)[1][labels], 0][:, None, :]
    tet = np.einsum("ij,ij->i", rel[:, 0], np.cross(rel[:, 1], rel[:, 2])) / 6.0
    volume = np.abs(np.bincount(labels, weights=tet, minlength=n_pieces))
    area = np.bincount(labels, weights=_areas(v, t), minlength=n_pieces)
    specks = (area <= (tol.debris * scale) ** 2) & (volume <= tol.planar * scale * area)
    if not specks.any() or specks.all():
        return None
    dropped = specks[labels]
    return dropped, _debris_note(v, t, dropped, int(specks.sum()), units)


def _debris_shells(volume, area, tol: Tolerances, scale: float):
    """Which shells are debris (see :func:`_debris`): (n_shells,) bool."""
    specks = ((area <= (tol.debris * scale) ** 2)
              & (np.abs(volume) <= tol.planar * scale * area))
    return specks if not specks.all() else np.zeros(len(area), bool)


def _debris_note(v, t, dropped, n_pieces: int, units: str = DEFAULT_UNITS) -> str:
    """What was dropped as debris, for the part's notes."""
    corners = v[t[dropped]].reshape(-1, 3)
    size = float(np.linalg.norm(np.ptp(corners, axis=0)))
    area = float(_areas(v, t[dropped]).sum())
    return (f"{_plural(n_pieces, 'speck')} of debris without volume dropped "
            f"({_plural(int(dropped.sum()), 'triangle')}, {area:.2g} {units}² in all, "
            f"spanning {size:.2g} {units})")


def _merge_vertices(v, t, radius: float, soup: bool = True, known=None):
    """Fuse vertices closer than ``radius``, keeping one of their positions.

    Returns ``(vertices, triangles, merged, known)``: ``merged``, whether any
    vertex was fused with another; ``known``, ``(tree, first, vertices,
    radius)`` of this merge (the KD-tree of the distinct positions, which of
    them were kept, the kept ones) for :func:`_merge_new`. ``soup``: many exact
    duplicates are likely (a user's mesh); manifold3d's output has few, and a
    plain sort does. ``known``: that of an earlier merge whose vertices ``v``
    mostly are (the union's output keeps the shells' vertices).
    """
    # Exact duplicates first (all of an STL soup's): a sort is far cheaper than
    # a KD-tree over every corner.
    from scipy.spatial import cKDTree

    if soup:
        group, unique = _group_rows(v)
    else:
        order, new = _sorted_rows(v)
        group = np.empty(len(v), np.int64)
        group[order] = np.cumsum(new) - 1
        unique = v[order[new]]
    tree = first = None
    pairs = _merge_new(unique, radius, known) if known is not None and radius > 0 else None
    if pairs is None:
        tree = cKDTree(unique) if radius > 0 else None
        pairs = tree.query_pairs(radius, output_type="ndarray") if radius > 0 else []
    if len(pairs):
        _, cluster = _components(pairs, len(unique))
        _, first = np.unique(cluster, return_index=True)
        unique, group = unique[first], cluster[group]
    return unique, group[t], len(unique) < len(v), (tree, first, unique, radius)


def _merge_new(unique, radius: float, known):
    """The pairs of ``unique`` within ``radius`` (as ``query_pairs``), or None.

    ``known = (tree, first, kept, radius0)`` of an earlier merge: any two of its
    ``kept`` vertices are more than ``radius0`` apart (else they would have been
    fused), so where ``radius <= radius0`` no pair joins two rows of ``unique``
    that are ``kept`` vertices, bit for bit: only the others (on the union, the
    vertices it made where shells cross) need a query, each against the earlier
    tree (whose points include ``kept``) and against each other. A KD-tree
    answers with the same distance test whatever points it holds, so the pairs
    found are those ``query_pairs`` over all of ``unique`` finds. None (no
    shortcut) if there is no earlier tree, ``radius`` is larger, or hashes of
    ``kept`` collide.
    """
    from scipy.spatial import cKDTree

    tree, first, kept, radius0 = known
    if tree is None or not radius <= radius0 or not len(unique):
        return None
    h_kept, h = _row_hash(kept), _row_hash(unique)
    if h_kept is None or h is None:
        return None
    by_hash = argsort_stable(h_kept)
    sorted_hash = h_kept[by_hash]
    if (sorted_hash[1:] == sorted_hash[:-1]).any():
        return None
    # Searched in sorted order (each answer the same): a third of the time.
    by_h = np.argsort(h)
    at = np.empty(len(h), np.int64)
    at[by_h] = np.minimum(np.searchsorted(sorted_hash, h[by_h]), len(sorted_hash) - 1)
    match = by_hash[at]  # the kept vertex of the same hash, if any
    old = (sorted_hash[at] == h) & (kept[match] == unique).all(axis=1)
    fresh = np.flatnonzero(~old)
    # Index in ``unique`` of each of the earlier tree's points that is an old row.
    where = np.full(tree.n, -1, np.int64)
    where[match[old] if first is None else first[match[old]]] = np.flatnonzero(old)
    near = tree.query_ball_point(unique[fresh], radius)
    counts = np.fromiter(map(len, near), np.int64, len(fresh))
    other = where[np.fromiter((j for js in near for j in js), np.int64, int(counts.sum()))]
    with_old = np.c_[np.repeat(fresh, counts), other][other >= 0]
    among = fresh[cKDTree(unique[fresh]).query_pairs(radius, output_type="ndarray")
                  ] if len(fresh) > 1 else np.empty((0, 2), np.int64)
    return np.concatenate([with_old, among.reshape(-1, 2)])


def _group_rows(v):
    """Exact duplicate rows of float ``v``: ``(group, unique)``.

    ``unique`` holds the distinct rows in lexicographic order, each as its first
    occurrence, and ``unique[group]`` is ``v`` -- what :func:`_sorted_rows`
    gives. The rows are grouped by a hash of their bits first (one sort of
    one key, where ``np.lexsort`` sorts three float keys), and only the
    distinct rows are sorted lexicographically: an STL soup has six corners
    per vertex. A hash collision (rows with one hash that differ) falls back
    to :func:`_sorted_rows`.
    """
    h = _row_hash(v)
    order = argsort_stable(h) if h is not None else None
    if order is not None:
        hs, vs = h[order], v[order]
        new = np.r_[True, hs[1:] != hs[:-1]]
        differ = vs[1:] != vs[:-1]
        if (new[1:] == (differ[:, 0] | differ[:, 1] | differ[:, 2])).all():
            first = order[new]  # stable: the first occurrence of each row
            lex = _lexsort_rows(v[first])
            rank = np.empty(len(lex), np.int64)
            rank[lex] = np.arange(len(lex))
            group = np.empty(len(v), np.int64)
            group[order] = rank[np.cumsum(new) - 1]
            return group, v[first[lex]]
    order, new = _sorted_rows(v)
    group = np.empty(len(v), np.int64)
    group[order] = np.cumsum(new) - 1
    return group, v[order[new]]


_MIX = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xBF58476D1CE4E5B9))


def _row_hash(v):
    """A non-negative 44-bit int64 hash of each row's bits, equal for equal rows.

    ``+ 0.0`` turns -0.0 into 0.0, which compares equal to it. None for an
    empty or non-float64 array.
    """
    if v.dtype != np.float64 or v.ndim != 2 or v.shape[1] != 3 or not len(v):
        return None
    b = (v + 0.0).view(np.uint64)
    p, q = _MIX
    h = b[:, 0] * p
    h ^= h >> np.uint64(31)
    h = (h ^ b[:, 1]) * q
    h ^= h >> np.uint64(31)
    h = (h ^ b[:, 2]) * p
    h ^= h >> np.uint64(29)
    return (h * q >> np.uint64(20)).astype(np.int64)


def _sorted_rows(a):
    """Lexicographic order of the rows of ``a``, and which differ from the one before.

    Equal rows keep their order (as ``np.lexsort``, which floats still use).
    """
    key = _row_key(a)
    order = _lexsort_rows(a) if key is None else argsort_stable(key)
    if key is not None:  # equal keys: equal rows
        sorted_key = key[order]
        return order, np.r_[True, sorted_key[1:] != sorted_key[:-1]]
    ordered = a[order]
    differ = ordered[1:] != ordered[:-1]
    return order, np.r_[True, differ[:, 0] | differ[:, 1] | differ[:, 2]]


def _lexsort_rows(a):
    """``np.lexsort(a.T[::-1])`` of a float ``(n, 3)`` array: the same order, faster.

    Each column becomes its rank among the column's distinct values (equal
    floats, -0.0 and 0.0 too, get one rank), and the three ranks one int64
    key, sorted stably: about 2.5 times faster than lexsort's three float
    sorts. lexsort itself where the key could overflow or a value is not
    finite.
    """
    if len(a) and a.ndim == 2 and a.shape[1] == 3 and np.isfinite(a).all():
        key, size = None, 1
        for column in np.ascontiguousarray(a.T):
            _, rank = np.unique(column, return_inverse=True)
            n = int(rank.max()) + 1
            size *= n
            if size >= 2 ** 62:
                break
            key = rank.astype(np.int64) if key is None else key * n + rank
        else:
            return argsort_stable(key)
    return np.lexsort(a.T[::-1])


def _row_key(a):
    """One int64 per row of an integer ``(n, 3)`` array, in the rows' lexicographic order.

    None for floats, or where the key would overflow: a sort of one key is
    about twice as fast as ``np.lexsort`` of three.
    """
    if a.dtype.kind not in "iu" or not len(a):
        return None
    low = int(a.min())
    n = int(a.max()) - low + 1
    if n ** 3 >= 2 ** 63:
        return None
    b = a.astype(np.int64) - low
    return (b[:, 0] * n + b[:, 1]) * n + b[:, 2]


def _drop_degenerate(v, t, radius: float, repeats: bool = True, closed: bool = False):
    """Remove zero-area and repeated triangles; slivers only if the mesh stays as closed.

    Returns
    -------
    t : (k, 3) int
    runs : tuple or None
        ``_edge_runs(t)`` of the returned triangles, where it was computed on
        the way (for :func:`_shells`, so it is not computed twice).
    doubled : (k,) float
        Twice the area of each returned triangle (``2 * _areas(v, t)``, the
        same bits), for the shells' areas.

    ``closed``: ``t`` is a closed 2-manifold (each edge between exactly two
    triangles); it stays one unless the index test below drops a triangle.
    """
    size = len(t)
    t = t[(t[:, 0] != t[:, 1]) & (t[:, 1] != t[:, 2]) & (t[:, 2] != t[:, 0])]
    if repeats:
        # A triangle listed twice the same way round (a body exported twice) goes;
        # rotating the lowest index first keeps each triangle's winding.
        if _has_repeats(t):
            rotated = t[np.arange(len(t))[:, None],
                        (np.argmin(t, axis=1)[:, None] + [0, 1, 2]) % 3]
            order, new = _sorted_rows(rotated)
            t = t[np.sort(order[new])]
    longest, doubled = _sliver_geometry(v, t)
    # Height below the merge radius: a vertex on the line of the opposite side,
    # e.g. a sliver that fills a T-junction; removing that one would open a gap.
    thin = doubled <= radius * longest
    if not thin.any():
        return t, None, doubled
    if closed and len(t) == size:
        # Every edge has two triangles (no counts != 2): the slivers go where
        # none of their edges is left with one, i.e. where each edge of a sliver
        # is an edge of two slivers -- the test below, on the slivers' edges only.
        e = t[thin][:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64)
        key = np.minimum(e[:, 0], e[:, 1]) * (int(t.max()) + 1) + np.maximum(e[:, 0], e[:, 1])
        if (np.unique(key, return_counts=True)[1] == 2).all():
            return t[~thin], None, doubled[~thin]
        return t, None, doubled
    runs = _edge_runs(t)
    order, start, counts, _ = runs
    # Triangles per edge once the slivers are gone, from the same runs: edges
    # left with none are gone too. Not closed: an edge without two triangles.
    left = counts - np.add.reduceat(thin[order // 3].astype(np.int64), start)
    if int(((left != 2) & (left > 0)).sum()) <= int((counts != 2).sum()):
        return t[~thin], None, doubled[~thin]
    return t, runs, doubled


def _sliver_geometry(v, t):
    """Each triangle's longest side and twice its area, for the slivers' test.

    What ``c = v[t]`` gave as ``sqrt(max(einsum("ij,ij->i", e, e)))`` over the
    sides ``e = c1 - c0, c2 - c1, c0 - c2`` and ``_norms(_cross(c1 - c0, c2 -
    c0))``, the same bits, on contiguous coordinate columns (about 2.5 times
    faster than on the strided (m, 3) views). numpy's einsum adds a row of
    three squares as (x*x + z*z) + y*y; the same order here (checked bit for
    bit on every part).
    """
    xyz = np.ascontiguousarray(v.T)
    a, b, c = ([column[i] for column in xyz] for i in np.ascontiguousarray(t.T))

    def side(p, q):
        return [qk - pk for pk, qk in zip(p, q)]

    def squared(e):
        return (e[0] * e[0] + e[2] * e[2]) + e[1] * e[1]

    e01, e02 = side(a, b), side(a, c)
    longest = np.sqrt(np.maximum(np.maximum(squared(e01), squared(side(b, c))),
                                 squared(side(c, a))))
    n0 = e01[1] * e02[2] - e01[2] * e02[1]
    n1 = e01[2] * e02[0] - e01[0] * e02[2]
    n2 = e01[0] * e02[1] - e01[1] * e02[0]
    return longest, np.sqrt((n0 * n0 + n1 * n1) + n2 * n2)


def _has_repeats(t):
    """Whether a triangle of ``t`` (three distinct indices each) is listed twice the
    same way round; True where unsure (the key would overflow).

    One key per triangle rotated lowest index first (column-wise: the minimum is
    unique), sorted without its order: the usual mesh has none, and then the
    triangles stay as they are without the full sort and gather.
    """
    if not len(t):
        return False
    n = int(t.max()) + 1
    if int(t.min()) < 0 or n ** 3 >= 2 ** 63:
        return True
    a, b, c = (np.ascontiguousarray(x, np.int64) for x in t.T)
    lo = np.minimum(np.minimum(a, b), c)
    at_a, at_b = a == lo, b == lo
    second = np.where(at_a, b, np.where(at_b, c, a))
    third = np.where(at_a, c, np.where(at_b, a, b))
    key = np.sort((lo * n + second) * n + third)
    return bool((key[1:] == key[:-1]).any())


def _edge_runs(t):
    """Directed edges grouped by undirected edge.

    Returns ``(order, start, counts, balance)``: the order that sorts the
    ``3 m`` edges (edge ``k`` is side ``k % 3`` of triangle ``k // 3``), where
    each undirected edge's run starts, its number of triangles and the sum of
    their directions (0 when consistently wound).
    """
    # int64: scipy's clusters make int32 indices, whose key would overflow.
    e = t[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2).astype(np.int64, copy=False)
    key = np.minimum(e[:, 0], e[:, 1]) * (int(t.max()) + 1) + np.maximum(e[:, 0], e[:, 1])
    order = argsort_stable(key)
    sorted_key = key[order]
    start = np.flatnonzero(np.r_[True, sorted_key[1:] != sorted_key[:-1]])
    counts = np.diff(np.r_[start, len(order)])
    balance = np.add.reduceat(np.where(e[:, 0] < e[:, 1], 1, -1)[order], start)
    return order, start, counts, balance


def _shells(v, t, tol: Tolerances, runs=None):
    """Check that the mesh is closed and consistently wound; label its shells.

    Where shells touch along an edge (2k triangles on it), its triangles are
    paired by angle around the edge: one running b->a opens a wedge of solid,
    the next one round closes it. ``runs``: ``_edge_runs(t)`` if known.
    """
    order, start, counts, balance = _edge_runs(t) if runs is None else runs
    two = counts == 2
    pairs = [np.c_[order[start[two]], order[start[two] + 1]] // 3]
    n_shared = 0
    for s, c in zip(start[counts > 2], counts[counts > 2]):
        paired = _pair_around_edge(v, t, order[s:s + c], tol)
        n_shared += paired is None
        pairs.append(paired if paired is not None else np.empty((0, 2), np.int64))
    n_open = int((counts == 1).sum())
    problems = [_plural(n_open, "open edge") + " (holes in its surface)"] if n_open else []
    if n_shared:
        problems.append(f"{_plural(n_shared, 'edge')} shared by more than two triangles")
    if problems:
        raise PartError("The mesh has " + " and ".join(problems) + ".", _REPAIR)
    n_flipped = int((two & (balance != 0)).sum())
    if n_flipped:
        raise PartError(f"The mesh is inconsistently wound: {_plural(n_flipped, 'edge')} "
                        "join triangles that face opposite ways.", _REPAIR)
    n_shells, labels = _components(np.concatenate(pairs), len(t))
    for s, c in zip(start[counts > 2], counts[counts > 2]):
        if len(set(labels[order[s:s + c] // 3])) < c // 2:  # a shell pinched onto itself
            raise PartError("The mesh has edges shared by more than two triangles of one "
                            "shell.", _REPAIR)
    return labels, n_shells


def _components(pairs, n: int):
    """``(count, labels)`` of the connected components of ``n`` nodes joined by ``pairs``."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(pairs)), pairs.T), shape=(n, n))
    return connected_components(graph, directed=False)


def _pair_around_edge(v, t, edges, tol: Tolerances):
    """Pairs of triangles bounding the solid wedges at one edge, or None."""
    tri, side = edges // 3, edges % 3
    a, b = t[tri[0], side[0]], t[tri[0], (side[0] + 1) % 3]
    forward = t[tri, side] == a  # runs a->b: its solid lies just before it (right hand)
    axis = (v[b] - v[a]) / np.linalg.norm(v[b] - v[a])
    w = v[t[tri, (side + 2) % 3]] - v[a]
    w -= np.outer(w @ axis, axis)
    u = w[0] / np.linalg.norm(w[0])
    angle = np.arctan2(w @ np.cross(axis, u), w @ u)
    # Wrap into [-tol.angle, 2 pi - tol.angle) so the first triangle's twins stay near
    # 0, and put a closing triangle before an opening one in the same plane (faces
    # that touch).
    angle = np.mod(angle + tol.angle, 2 * np.pi) - tol.angle - np.where(forward, tol.angle, 0)
    o = np.argsort(angle, kind="stable")
    fwd = forward[o]
    if len(o) % 2 or (fwd == np.roll(fwd, -1)).any():
        return None
    opening = np.flatnonzero(~fwd)
    return np.c_[tri[o[opening]], tri[o[(opening + 1) % len(o)]]]


def _cross(a, b):
    """``np.cross`` of (n, 3) arrays: the same products and differences, so the
    same bits, without its axis bookkeeping and temporaries."""
    a0, a1, a2 = a[:, 0], a[:, 1], a[:, 2]
    b0, b1, b2 = b[:, 0], b[:, 1], b[:, 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=1)


def _norms(x):
    """``np.linalg.norm(x, axis=1)`` of an (n, 3) array: the same sum, in the same order."""
    return np.sqrt((x[:, 0] * x[:, 0] + x[:, 1] * x[:, 1]) + x[:, 2] * x[:, 2])


def _areas(v, t):
    return 0.5 * _norms(_cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]]))


def _tet_volumes(v, t):
    """Signed volume of each triangle's tetrahedron with the origin.

    ``einsum("ij,ij->i", v[t0], _cross(v[t1], v[t2])) / 6``, the same bits, on
    contiguous coordinate columns (twice as fast): numpy's einsum adds a row
    of three products as (x + z) + y, from an accumulator of 0.0 (so -0.0
    becomes 0.0: the ``+ 0.0``); checked bit for bit on every part.
    """
    xyz = np.ascontiguousarray(v.T)
    a, b, c = ([column[i] for column in xyz] for i in np.ascontiguousarray(t.T))
    n0 = b[1] * c[2] - b[2] * c[1]
    n1 = b[2] * c[0] - b[0] * c[2]
    n2 = b[0] * c[1] - b[1] * c[0]
    return (((a[0] * n0 + a[2] * n2) + a[1] * n1) + 0.0) / 6.0


def _mass(v, t, tets=None):
    """Volume and centroid (uniform density) of the enclosed solid.

    ``tets``: ``(origin, volumes)`` from :func:`_repair`, used where ``origin``
    is this one (the vertices' bounds did not change): ``_tet_volumes(v -
    origin, t)`` are the products below, the same bits.
    """
    lo, hi = _bounds(v)
    origin = 0.5 * (lo + hi)
    # The fourth corner is the origin. The three corners added in order, as
    # c.sum(axis=1) adds them (a reduction of 3 is no pairwise sum): the same
    # bits, without the strided reduction (a third of the time).
    if tets is not None and len(tets[1]) == len(t) and np.array_equal(tets[0], origin):
        volumes = tets[1]
        # No (m, 3, 3) gather needed: the sums on coordinate columns, the same
        # bits, stacked into the same (m, 3) array.
        w, corners = np.ascontiguousarray((v - origin).T), np.ascontiguousarray(t.T)
        centroids = np.stack([((x[corners[0]] + x[corners[1]]) + x[corners[2]]) / 4.0
                              for x in w], axis=1)
    else:
        c = (v - origin)[t]  # one gather
        volumes = np.einsum("ij,ij->i", c[:, 0], _cross(c[:, 1], c[:, 2])) / 6.0
        centroids = ((c[:, 0] + c[:, 1]) + c[:, 2]) / 4.0
    volume = float(volumes.sum())
    return volume, origin + volumes @ centroids / (volume if volume else 1.0)


def _winding_number(point, corners):
    """Generalised winding number of a closed surface around ``point``."""
    a, b, c = (corners - point).transpose(1, 0, 2)
    la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    det = np.einsum("ij,ij->i", a, np.cross(b, c))
    dot = (la * lb * lc + np.einsum("ij,ij->i", a, b) * lc
           + np.einsum("ij,ij->i", b, c) * la + np.einsum("ij,ij->i", c, a) * lb)
    return float(np.arctan2(det, dot).sum() / (2 * np.pi))


def _unite(v, t, labels, cavities):
    """Union of the solids (each shell minus its cavities), with manifold3d.

    Returns its ``(vertices, triangles, pieces)``: ``pieces``, its number of
    connected components (bodies and cavities), None if manifold3d reports an
    error on it.
    """
    import manifold3d

    try:
        solids = []
        for shell, holes in cavities.items():
            solid = _manifold(v, t[labels == shell])
            if holes:  # batch Subtract: the first minus all the others
                solid = manifold3d.Manifold.batch_boolean(
                    [solid] + [_manifold(v, t[labels == j][:, ::-1]) for j in holes],
                    manifold3d.OpType.Subtract)
            solids.append(solid)
        union = manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add)
        # Each cavity is a component of its own, with negative volume.
        components = union.decompose()
        bodies = sum(1 for piece in components if piece.volume() > 0)
        valid = union.status() == manifold3d.Error.NoError
        out = union.to_mesh64()
    except PartError:
        raise
    except Exception as err:
        raise PartError("The overlapping shells of the mesh could not be united.",
                        _REPAIR) from err
    if bodies > 1:
        raise PartError(f"The file holds {bodies} separate bodies, and PivotFeed plans one "
                        "part at a time.", "Export one body, or join the bodies in your CAD "
                        "program, and load the file again.")
    if bodies == 0:
        raise _flat()
    return (np.asarray(out.vert_properties, float)[:, :3], np.asarray(out.tri_verts, np.int64),
            len(components) if valid else None)


def _manifold(v, tris):
    """A manifold3d solid of one closed shell (Mesh64: no float32 rounding)."""
    import manifold3d

    v, tris = _compact(v, tris)
    solid = manifold3d.Manifold(manifold3d.Mesh64(
        vert_properties=np.ascontiguousarray(v, np.float64),
        tri_verts=np.ascontiguousarray(tris, np.uint64)))
    if solid.status() != manifold3d.Error.NoError:
        raise PartError(f"A shell of the mesh is not a valid solid ({solid.status().name}).",
                        _REPAIR)
    return solid


def _flat() -> PartError:
    return PartError("The mesh encloses no volume: it is flat or degenerate.",
                     "PivotFeed needs a solid part; export the 3D body, not a surface "
                     "or a sketch.")


def _plural(n: int, word: str, plural: str | None = None) -> str:
    return f"{n} {word if n == 1 else plural or word + 's'}"
