"""Randomly generated test parts: closed, outward-wound, manifold triangle meshes.

Every generator takes an ``rng: np.random.Generator`` and returns
``(vertices (n, 3) float64, triangles (m, 3) int64)``. Solids are built with
manifold3d (exact booleans, float64 output) and re-indexed through trimesh so that
coincident vertices are shared. Nothing here imports ``planner``.

Parts come out axis-aligned (edges lying in the grasp planes of axis-aligned
pose pairs: the degenerate case of the paper's Fig. 4); ``rotated`` applies a
random rigid motion. :func:`degenerate_parts` adds parts with a given COG placed
on purpose under a roof ridge or in the planes of inner faces.
"""
from __future__ import annotations

import numpy as np
import trimesh
from manifold3d import CrossSection, Manifold
from scipy.spatial.transform import Rotation

__all__ = [
    "GENERATORS", "box_with_holes", "convex_polyhedron", "degenerate_parts",
    "generated_parts", "l_bracket", "snapped_com",
    "random_rotation", "roof_prism", "rotated", "star_polygon", "star_prism", "stepped_shaft",
    "to_arrays", "u_shape", "plate_with_holes",
    "fan_apex_block", "knurled_knob", "sliver_cam", "sliver_fan_prism", "float32_noise", "sliver_parts",
]


def to_arrays(solid: Manifold) -> tuple[np.ndarray, np.ndarray]:
    """Vertices and triangles of a manifold3d solid, vertices merged."""
    mesh = solid.to_mesh64()
    tm = trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3].astype(float),
                         np.asarray(mesh.tri_verts).astype(np.int64), process=True)
    tm.merge_vertices()
    if not (tm.is_watertight and tm.is_winding_consistent and tm.volume > 0):
        raise ValueError("generated solid is not a closed outward-wound manifold")
    return np.asarray(tm.vertices, float), np.asarray(tm.faces, np.int64)


def random_rotation(rng: np.random.Generator) -> np.ndarray:
    """A uniformly random 3x3 rotation matrix."""
    return Rotation.random(random_state=rng).as_matrix()


def rotated(part, rng: np.random.Generator, *, shift: float = 3.0):
    """``part`` (vertices, triangles[, com]) moved by a random rotation and a random
    translation, which keeps the file frame away from the COG, as in real files."""
    vertices, triangles, *com = part
    rot = random_rotation(rng)
    offset = rng.uniform(-shift, shift, 3)
    moved = (vertices @ rot.T + offset, triangles)
    return moved + tuple(np.asarray(c) @ rot.T + offset for c in com)


def star_polygon(rng: np.random.Generator, n: int = 9, *, r_min: float = 0.45,
                 r_max: float = 1.0) -> np.ndarray:
    """A random simple, non-convex, star-shaped polygon (counter-clockwise, (n, 2)).

    Angles are sorted random draws with a minimum gap, radii random; at least one
    vertex is pushed inward so the polygon is never convex.
    """
    while True:
        gaps = rng.uniform(0.5, 1.5, n)
        angles = np.cumsum(gaps) / gaps.sum() * 2 * np.pi + rng.uniform(0, 2 * np.pi)
        radii = rng.uniform(r_min, r_max, n)
        radii[rng.integers(n)] = r_min * 0.8
        pts = np.column_stack([radii * np.cos(angles), radii * np.sin(angles)])
        # Reflex vertex <=> negative turn (counter-clockwise polygon).
        e1 = pts - np.roll(pts, 1, axis=0)
        e2 = np.roll(pts, -1, axis=0) - pts
        turn = e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0]
        if (turn < -1e-3).any() and (np.abs(turn) > 1e-3).all():
            return pts


def star_prism(rng: np.random.Generator, n: int = 9):
    """Prism over a random star-shaped non-convex n-gon (the paper's Fig. 2 part for
    n = 9: 18 vertices, 11 faces, 27 edges)."""
    poly = star_polygon(rng, n)
    height = rng.uniform(0.4, 1.6)
    return to_arrays(CrossSection([poly]).extrude(height))


def box_with_holes(rng: np.random.Generator):
    """A box with cylindrical through holes and rectangular pockets subtracted."""
    size = rng.uniform([2.0, 1.5, 0.6], [4.0, 3.0, 1.5])
    solid = Manifold.cube(size)
    for _ in range(rng.integers(1, 4)):
        r = rng.uniform(0.1, 0.3) * min(size[:2])
        x, y = rng.uniform(r + 0.1, size[:2] - r - 0.1)
        hole = Manifold.cylinder(size[2] + 2, r, circular_segments=int(rng.integers(8, 20)))
        solid = solid - hole.translate((x, y, -1))
    for _ in range(rng.integers(1, 3)):
        p = rng.uniform(0.2, 0.45) * size[:2]
        depth = rng.uniform(0.2, 0.6) * size[2]
        x, y = rng.uniform(0.05 * size[:2], size[:2] - p - 0.05 * size[:2])
        top = rng.random() < 0.5
        z = size[2] - depth if top else -0.01
        pocket = Manifold.cube((p[0], p[1], depth + 0.01))
        solid = solid - pocket.translate((x, y, z))
    return to_arrays(solid)


def convex_polyhedron(rng: np.random.Generator, n_points: int = 24):
    """Convex hull of random points (scaled anisotropically)."""
    pts = rng.normal(size=(n_points, 3)) * rng.uniform(0.6, 1.6, 3)
    hull = trimesh.convex.convex_hull(pts)
    hull.fix_normals()
    return np.asarray(hull.vertices, float), np.asarray(hull.faces, np.int64)


def u_shape(rng: np.random.Generator):
    """A U channel (box minus box) whose COG lies in the notch, outside the material."""
    w, d = rng.uniform(2.0, 3.0), rng.uniform(0.8, 2.0)
    height = rng.uniform(2.0, 3.0)
    wall, base = rng.uniform(0.15, 0.35), rng.uniform(0.15, 0.35)
    solid = Manifold.cube((w, d, height)) - Manifold.cube((w - 2 * wall, d + 2, height)).translate(
        (wall, -1, base))
    return to_arrays(solid)


def l_bracket(rng: np.random.Generator):
    """An L bracket: two plates at a right angle, optionally with a hole in each."""
    w = rng.uniform(1.0, 2.5)
    a, b = rng.uniform(1.5, 3.0, 2)
    t1, t2 = rng.uniform(0.2, 0.5, 2)
    solid = Manifold.cube((a, w, t1)) + Manifold.cube((t2, w, b))
    if rng.random() < 0.7:
        r = 0.2 * min(w, a - t2)
        solid = solid - Manifold.cylinder(t1 + 2, r, circular_segments=12).translate(
            ((a + t2) / 2, w / 2, -1))
    return to_arrays(solid)


def stepped_shaft(rng: np.random.Generator):
    """Coaxial polygonal cylinders of different radii stacked along z."""
    segments = int(rng.integers(8, 17))
    solid, z = None, 0.0
    for _ in range(rng.integers(2, 4)):
        r, h = rng.uniform(0.3, 1.0), rng.uniform(0.4, 1.2)
        piece = Manifold.cylinder(h, r, circular_segments=segments).translate((0, 0, z))
        solid = piece if solid is None else solid + piece
        z += h
    return to_arrays(solid)


def roof_prism(rng: np.random.Generator):
    """A prism under an asymmetric roof, with a *given* COG right below the ridge.

    Returns ``(vertices, triangles, com)``. The COG shares the ridge's x, so in the
    cells from the side walls (s = +-x) to the end caps the grasp plane x = x_ridge
    contains the ridge: an edge in the grasp plane over a positive length of lambda
    whose two faces need different friction (the contract: the finger takes the one
    that needs less).
    """
    width, depth = rng.uniform(2.0, 4.0), rng.uniform(1.0, 3.0)
    h_left, h_right = rng.uniform(0.6, 1.5, 2)
    ridge_x = float(rng.uniform(0.2, 0.8) * width)
    ridge_z = max(h_left, h_right) + rng.uniform(0.3, 1.5)
    section = [(0, 0), (width, 0), (width, h_right), (ridge_x, ridge_z), (0, h_left)]
    # CrossSection is in its own xy; extrude along +z, then map (x, y, z) -> (x, z, y).
    solid = CrossSection([np.array(section, float)]).extrude(depth)
    vertices, triangles = to_arrays(solid)
    vertices = vertices[:, [0, 2, 1]]
    triangles = triangles[:, [0, 2, 1]]           # the axis swap mirrors: rewind
    com = np.array([ridge_x, depth / 2, rng.uniform(0.2, 0.6) * min(h_left, h_right)])
    return vertices, triangles, com


def knurled_knob(rng: np.random.Generator, teeth: int | None = None):
    """A knurled knob: a hub under a rim whose side is a zigzag of ``teeth`` teeth,
    twisted (a helical knurl), with a pointer lug so that the COG is off the axis.

    The teeth's flanks are long thin facets (tens of microns wide on a ~30-unit part:
    aspect ratios of 1e2-1e3), the twist makes each flank's quads non-planar, so
    each triangle is a face of its own, and a grasp plane crossing the rim cuts a
    fan of hundreds of small faces whose normals differ by small angular steps.
    """
    teeth = int(rng.integers(150, 260)) if teeth is None else teeth
    radius = rng.uniform(12.0, 16.0)
    depth = rng.uniform(0.004, 0.02) * radius
    height = rng.uniform(6.0, 10.0)
    k = np.arange(2 * teeth)
    angle = np.pi * k / teeth + rng.uniform(0, 2 * np.pi)
    r = np.where(k % 2 == 0, radius, radius - depth)
    rim = CrossSection([np.column_stack([r * np.cos(angle), r * np.sin(angle)])])
    solid = rim.extrude(height, n_divisions=int(rng.integers(2, 5)),
                        twist_degrees=float(rng.uniform(5.0, 20.0)))
    hub = Manifold.cylinder(rng.uniform(3.0, 6.0), 0.5 * radius, circular_segments=48)
    # A pointer lug, heavy enough to move the COG off the axis: a handful of
    # stable poses on the rim instead of one per tooth.
    lug = Manifold.cube((1.3 * radius, 0.5 * radius, height)).translate(
        (0.3 * radius, -0.25 * radius, 0.0))
    return to_arrays(solid + hub.translate((0, 0, -hub.bounding_box()[5] + 0.01)) + lug)


def sliver_cam(rng: np.random.Generator, n: int | None = None):
    """A cam: a smooth, off-centre profile tessellated into ``n`` (thousands of) points,
    extruded, with an eccentric bore. The side facets are slivers (aspect ratios of
    1e3-1e4: ~0.01 wide, ~10 tall) whose normals turn by ~2e-3 rad from one to the
    next, and the caps are triangulated into fans of slivers."""
    n = int(rng.integers(2500, 4000)) if n is None else n
    theta = np.linspace(0, 2 * np.pi, n, endpoint=False)
    base, lobe = rng.uniform(8.0, 12.0), rng.uniform(2.0, 5.0)
    phase = rng.uniform(0, 2 * np.pi)
    r = base + lobe * np.exp(-2.0 * (1 - np.cos(theta - phase)))
    r += 0.3 * np.sin(3 * theta + rng.uniform(0, 2 * np.pi))
    profile = CrossSection([np.column_stack([r * np.cos(theta), r * np.sin(theta)])])
    height = rng.uniform(8.0, 14.0)
    bore = Manifold.cylinder(height + 2, rng.uniform(1.5, 3.0), circular_segments=400)
    solid = profile.extrude(height) - bore.translate((rng.uniform(-1, 1), rng.uniform(-1, 1), -1))
    return to_arrays(solid)


def sliver_fan_prism(rng: np.random.Generator, n: int | None = None):
    """A prism whose section has a convex arc of ``n`` edges turning by tiny
    angular steps (2e-3 to 2e-2 rad, random) between straight sides: a fan of sliver
    facets beside large faces, which the grasp planes cut at every angle."""
    n = int(rng.integers(60, 200)) if n is None else n
    steps = rng.uniform(2e-3, 2e-2, n)
    start = rng.uniform(0.2, 0.8)
    angles = start + np.concatenate([[0.0], np.cumsum(steps)])
    radius = rng.uniform(2.0, 4.0)
    arc = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    far = radius * 1.5
    poly = np.vstack([[[far * np.cos(start - 1.4), far * np.sin(start - 1.4)]], arc,
                      [[far * np.cos(angles[-1] + 1.4), far * np.sin(angles[-1] + 1.4)]],
                      [[-0.6 * far, -0.3 * far]]])
    return to_arrays(CrossSection([poly]).extrude(rng.uniform(1.0, 3.0)))


def fan_apex_block(rng: np.random.Generator, n: int | None = None):
    """A block, mirror-symmetric about x = 0, with a cone on its +y end whose apex
    is moved off the mirror plane by a small ``d`` (1e-4 to 1e-3 of the part's size).

    The cone's side is a fan of ``n`` slivers from the apex (1e3-1e4 long per unit
    of width near it). The COG stays within ~1e-6 of the size of the mirror plane,
    so the grasp plane of the cells from the +-x poses to the +-z poses (axis along
    y, the fingers pressing on the apex) passes at ~``d`` from the apex and crosses
    hundreds of the slivers over lambda widths of 1e-7 to 1e-5 of the size: the
    fans of small faces of a fillet's corner in a CAD export. Returns ``(vertices,
    triangles)``.
    """
    n = int(rng.integers(800, 1600)) if n is None else n
    width, length, thick = rng.uniform(6.0, 10.0), rng.uniform(10.0, 16.0), rng.uniform(5.0, 8.0)
    block = Manifold.cube((width, length, thick)).translate((-width / 2, 0.0, 0.0))
    radius = rng.uniform(0.25, 0.4) * thick
    phi = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(0, 2 * np.pi)
    scale = np.linalg.norm([width, length, thick])
    d = rng.uniform(1e-4, 1e-3) * scale
    centre_z = thick / 2 + rng.uniform(-0.1, 0.1) * thick
    base = np.column_stack([radius * np.cos(phi), np.full(n, length - 0.5),
                            centre_z + radius * np.sin(phi)])
    apex = [d, length + rng.uniform(0.3, 0.6) * thick, centre_z + rng.uniform(-0.2, 0.2) * radius]
    cone = Manifold.hull_points(np.vstack([base, [apex]]))
    return to_arrays(block + cone)


def float32_noise(part, rng: np.random.Generator | None = None):
    """``part`` (vertices, triangles[, com]) with its vertices rounded to float32, the
    way an STL stores them (relative noise ~6e-8 of the coordinates; far from the
    origin, that is much more of the part's size). ``rng`` is unused (kept for a
    common signature with the other moves)."""
    vertices, triangles, *com = part
    return (np.asarray(vertices, np.float32).astype(float), triangles, *com)


SLIVER_GENERATORS = {
    "knurled_knob": knurled_knob,
    "sliver_cam": sliver_cam,
    "sliver_fan_prism": sliver_fan_prism,
    "fan_apex_block": fan_apex_block,
}


def sliver_parts(seeds_per_kind: dict[str, int], *, base_seed: int = 909):
    """Parts with fans of sliver faces: ``(id, vertices, triangles)``, each rotated
    far from the origin and rounded to float32 (``-rot32``), and, for the small ones,
    also as built (``-s0``)."""
    out = []
    for kind, count in seeds_per_kind.items():
        for seed in range(count):
            rng = np.random.default_rng([base_seed, seed, sum(map(ord, kind))])
            part = SLIVER_GENERATORS[kind](rng)
            out.append((f"{kind}-s{seed}", *part))
            out.append((f"{kind}-s{seed}-rot32",
                        *float32_noise(rotated(part, rng, shift=40.0))))
    return out


GENERATORS = {
    "star_prism": star_prism,
    "box_holes": box_with_holes,
    "convex": convex_polyhedron,
    "u_shape": u_shape,
    "l_bracket": l_bracket,
    "stepped_shaft": stepped_shaft,
}


def snapped_com(vertices, triangles):
    """The COG moved onto the nearest inner coordinate plane of the vertices along
    each axis: for axis-aligned parts it then lies in the planes of inner faces
    (a U channel's floor and wall, an L bracket's inner faces), so that faces, not
    only edges, lie in grasp planes."""
    com = trimesh.Trimesh(vertices, triangles, process=False).center_mass.copy()
    for axis in range(3):
        values = np.unique(vertices[:, axis])[1:-1]
        if len(values):
            com[axis] = values[np.argmin(np.abs(values - com[axis]))]
    return com


def degenerate_parts(seeds: int = 2, *, base_seed: int = 7):
    """Parts with a given COG on purpose in degenerate places: ``(id, vertices,
    triangles, com)``, axis-aligned and rotated. Roof prisms (COG under the ridge)
    and U channels, L brackets and pocketed boxes with :func:`snapped_com`."""
    out = []
    for seed in range(seeds + 1):
        rng = np.random.default_rng([base_seed, seed])
        part = roof_prism(rng)
        out += [(f"roof-s{seed}", *part), (f"roof-s{seed}-rot", *rotated(part, rng))]
    for kind in ("u_shape", "l_bracket", "box_holes"):
        for seed in range(seeds):
            rng = np.random.default_rng([base_seed, seed, sum(map(ord, kind))])
            vertices, triangles = GENERATORS[kind](rng)
            part = (vertices, triangles, snapped_com(vertices, triangles))
            out += [(f"{kind}-snapped-s{seed}", *part),
                    (f"{kind}-snapped-s{seed}-rot", *rotated(part, rng))]
    return out


def generated_parts(seeds_per_kind: dict[str, int], *, base_seed: int = 20240):
    """Deterministic list of ``(id, vertices, triangles)``, each part axis-aligned and
    randomly rotated: ids like ``"star_prism-s3-rot"``."""
    out = []
    for kind, count in seeds_per_kind.items():
        for seed in range(count):
            rng = np.random.default_rng([base_seed, seed, sum(map(ord, kind))])
            part = GENERATORS[kind](rng)
            out.append((f"{kind}-s{seed}", *part))
            out.append((f"{kind}-s{seed}-rot", *rotated(part, rng)))
    return out


def plate_with_holes(n_triangles: int):
    """A 16-sided plate with 16 round holes, meshed to about ``n_triangles``.

    Up to ~8k triangles the holes get more sides; beyond, every triangle is
    subdivided (``Manifold.refine``), the way a fine CAD export meshes flat
    faces. The 18 stable poses (306 cells) are the same at every size, so the
    cost per cell can be read against n. Built with manifold3d.
    """
    import manifold3d as m3d

    n_holes = 16
    plate = m3d.Manifold.cylinder(10.0, 60.0, 60.0, 16).translate((0, 0, -5.0))
    holes = []
    rng = np.random.default_rng(7)
    # Small sizes: the holes' sides set the count; big ones: subdivide k x k.
    split = max(1, int(np.sqrt(n_triangles / 4000)))
    segments = max(6, int((n_triangles / split**2 - 100) / (4 * n_holes)))
    for k in range(n_holes):
        angle = 2 * np.pi * k / n_holes + 0.1
        radius = 22.0 + 12.0 * (k % 3)
        holes.append(m3d.Manifold.cylinder(30.0, 3.0 + rng.random() * 2, 3.0 + rng.random() * 2,
                                           segments).translate(
            (radius * np.cos(angle), radius * np.sin(angle), -15.0)))
    solid = plate - m3d.Manifold.batch_boolean(holes, m3d.OpType.Add)
    if split > 1:
        solid = solid.refine(split)
    mesh = solid.to_mesh64()
    return np.asarray(mesh.vert_properties[:, :3], float), np.asarray(mesh.tri_verts, np.int64)
