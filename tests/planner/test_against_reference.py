"""The planner's exact pivot cells against the brute-force ray-casting reference.

For every cell of many generated parts (axis-aligned, where edges and even faces lie
in grasp planes, and randomly rotated) and of the real sample parts,
:func:`check_cell` checks that the planner never misses a grasp the reference finds,
never reports one the rays do not confirm, needs no more friction than the
reference, and that its recommended grasp verifies by ray casting; the stable poses
are checked against qhull. Cells come from ``transition_matrix`` (the batched path);
``pivot_cell`` must agree with it. The checker itself is tested too: it accepts an
oracle built from the reference alone and rejects broken planners.
"""
from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest
import trimesh

from planner import Cell, GripperOptions, Grasp, Interval, Part
from tests import generated
from tests.conftest import planner_function, sample_part_path
from tests.reference import (RefPart, check_cell, check_stable_poses, friction,
                             reference_cell, reference_intervals, reference_stable_poses)

SEEDS_PER_KIND = {"star_prism": 4, "box_holes": 4, "convex": 3, "u_shape": 3,
                  "l_bracket": 2, "stepped_shaft": 2}
GENERATED = generated.generated_parts(SEEDS_PER_KIND)
DEGENERATE = generated.degenerate_parts()
REAL_PARTS = ["featuretype.STL", "angle_block.STL", "idler_riser.STL", "plate_holes.STL",
              "octagonal_pocket.stl", "1002_tray_bottom.STL"]
MAX_CELLS = 100   # above this, a deterministic subset of a part's cells is checked


def _part(vertices, triangles, com=None):
    if com is None:
        com = trimesh.Trimesh(vertices, triangles, process=False).center_mass
    return Part(vertices, triangles, com)


def _ref(part):
    return RefPart(part.vertices, part.triangles, part.com, part.face_ids)


def _check_all(part, label):
    """Problems of all (or a subset of) the part's cells and of its poses."""
    matrix = planner_function("transition_matrix")(part)
    poses = matrix.poses
    problems = check_stable_poses(part.vertices, part.com, poses)
    pairs = list(itertools.permutations(poses, 2))
    if len(matrix.cells) != len(pairs):
        problems.append(f"{label}: {len(matrix.cells)} cells for {len(poses)} poses")
    if len(pairs) > MAX_CELLS:
        pick = np.random.default_rng(len(pairs)).choice(len(pairs), MAX_CELLS, replace=False)
        pairs = [pairs[k] for k in sorted(pick)]
    ref = _ref(part)
    for src, dst in pairs:
        cell = matrix.cells[(src.id, dst.id)]
        if (cell.source, cell.target) != (src.id, dst.id):
            problems.append(f"{label}: cell {(src.id, dst.id)} is labelled "
                            f"{(cell.source, cell.target)}")
        problems += check_cell(ref, src.normal, dst.normal, cell, label=label)
    return problems


# --------------------------------------------------------------------------------------
# Generated parts


def test_generated_parts_are_valid():
    kinds = set()
    for name, vertices, triangles, *_ in GENERATED + DEGENERATE:
        mesh = trimesh.Trimesh(vertices, triangles, process=False)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, name
        kinds.add(name.split("-")[0])
    assert set(generated.GENERATORS) < kinds
    # The paper's Fig. 2 part: 18 vertices, 11 faces, 27 edges.
    v, t = generated.star_prism(np.random.default_rng(0))
    part = _part(v, t)
    assert (len(v), part.n_faces) == (18, 11)
    assert len(v) - 27 + part.n_faces == 2
    # The U shape's COG lies in the notch.
    v, t = generated.u_shape(np.random.default_rng(1))
    mesh = trimesh.Trimesh(v, t)
    assert not mesh.contains([mesh.center_mass])[0]


@pytest.mark.parametrize("name,vertices,triangles", GENERATED, ids=[g[0] for g in GENERATED])
def test_generated_part_against_reference(name, vertices, triangles):
    problems = _check_all(_part(vertices, triangles), name)
    assert not problems, "\n".join(problems[:30])


@pytest.mark.parametrize("name,vertices,triangles,com", DEGENERATE,
                         ids=[g[0] for g in DEGENERATE])
def test_degenerate_part_against_reference(name, vertices, triangles, com):
    """COG under a roof ridge (edges in grasp planes whose faces need different
    friction) or on inner face planes (faces lying in grasp planes)."""
    problems = _check_all(_part(vertices, triangles, com), name)
    assert not problems, "\n".join(problems[:30])


def test_pivot_cell_agrees_with_transition_matrix():
    pivot_cell = planner_function("pivot_cell")
    transition_matrix = planner_function("transition_matrix")
    for name in ("star_prism-s1-rot", "box_holes-s2", "convex-s2-rot"):
        vertices, triangles = next((v, t) for n, v, t in GENERATED if n == name)
        part = _part(vertices, triangles)
        matrix = transition_matrix(part)
        for src, dst in itertools.permutations(matrix.poses, 2):
            one = pivot_cell(part, src, dst, GripperOptions())
            batched = matrix.cells[(src.id, dst.id)]
            where = (name, src.id, dst.id)
            assert len(one.intervals) == len(batched.intervals), where
            for x, y in zip(one.intervals, batched.intervals):   # equal up to rounding
                assert (x.face_p1, x.face_p2) == (y.face_p1, y.face_p2), where
                np.testing.assert_allclose((x.lo, x.hi, x.mu), (y.lo, y.hi, y.mu),
                                           rtol=1e-12, atol=1e-12 * part.scale)
            assert (one.grasp is None) == (batched.grasp is None)
            if one.grasp is not None:
                np.testing.assert_allclose(one.grasp.lam, batched.grasp.lam,
                                           atol=1e-12 * part.scale)
                np.testing.assert_allclose(one.grasp.p1, batched.grasp.p1,
                                           atol=1e-12 * part.scale)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cells_do_not_flip_under_sub_tolerance_cog_shifts(seed):
    """A U channel's COG on the planes of its floor and of its right wall's inner face,
    then shifted across the wall plane by 1e-9 of the part's size (the planner takes
    1e-6 as "on the plane"): the cells' accessibility and contact faces must not
    change."""
    transition_matrix = planner_function("transition_matrix")
    vertices, triangles = generated.u_shape(np.random.default_rng(seed))
    com = trimesh.Trimesh(vertices, triangles).center_mass
    com[0] = np.unique(vertices[:, 0])[2]           # x of the right wall's inner face
    com[2] = np.unique(vertices[:, 2])[1]           # z of the floor
    scale = np.linalg.norm(np.ptp(vertices, axis=0))
    summaries = []
    for dx in (-1e-9, 0.0, 1e-9):
        part = _part(vertices, triangles, com + [dx * scale, 0, 0])
        matrix = transition_matrix(part)
        summaries.append({(tuple(np.round(matrix.poses[i - 1].normal, 9)),
                           tuple(np.round(matrix.poses[j - 1].normal, 9))):
                          tuple((iv.face_p1, iv.face_p2) for iv in cell.intervals)
                          for (i, j), cell in matrix.cells.items()})
    for other in summaries[::2]:
        diff = {k: (summaries[1][k], other.get(k)) for k in summaries[1]
                if summaries[1][k] != other.get(k)}
        assert not diff, diff


# --------------------------------------------------------------------------------------
# Real parts


def _load(name):
    import planner

    return planner.load_part(sample_part_path(name))


@pytest.mark.parametrize("name", REAL_PARTS)
def test_real_part_against_reference(name):
    part = _load(name)
    mesh = trimesh.Trimesh(part.vertices, part.triangles, process=False)
    np.testing.assert_allclose(part.com, mesh.center_mass, atol=1e-9 * part.scale)
    problems = _check_all(part, name)
    assert not problems, "\n".join(problems[:30])


# --------------------------------------------------------------------------------------
# The checker's self-test: it accepts an oracle and rejects broken planners.


def _oracle_cell(ref, s, f, source, target):
    """A cell computed by sampling + bisection with the reference alone."""
    if np.linalg.norm(np.cross(s, f)) < 1e-9:
        return Cell(source, target, True)
    intervals = tuple(Interval(lo, hi, mu, f1, f2)
                      for lo, hi, mu, f1, f2 in reference_intervals(ref, s, f))
    return Cell(source, target, False, intervals, _grasp_for(ref, s, f, intervals))


def _grasp_for(ref, s, f, intervals, pick=None):
    if not intervals:
        return None
    mus = np.array([iv.mu for iv in intervals])
    widths = np.array([iv.hi - iv.lo for iv in intervals])
    if pick is None:
        ties = np.flatnonzero(mus <= mus.min() + 1e-12 * (1 + mus.min()))
        pick = ties[np.argmax(widths[ties])]
    iv = intervals[pick]
    lam = 0.5 * (iv.lo + iv.hi)
    r = reference_cell(ref, None, s, f, [lam])
    return Grasp(r["axis"], lam, r["p1"][0], r["p2"][0], iv.mu)


def _with(obj, **changes):
    """A copy of a planner result object (dataclass or named tuple) with changes."""
    if hasattr(obj, "_replace"):
        return obj._replace(**changes)
    return dataclasses.replace(obj, **changes)


def _mutations(ref, s, f, cell):
    """Broken variants of a correct, accessible cell: (what, cell)."""
    ivs = cell.intervals
    out = [("min_mu 0 everywhere",
            _with(cell, intervals=tuple(_with(iv, mu=0.0) for iv in ivs)))]
    if len(ivs) > 1:
        kept = ivs[::2]
        out.append(("drops half its intervals",
                    _with(cell, intervals=kept, grasp=_grasp_for(ref, s, f, kept))))
    out.append(("drops the top half of every interval",
                _with(cell, intervals=tuple(
                    _with(iv, hi=0.5 * (iv.lo + iv.hi)) for iv in ivs))))
    shift = 1e-4 * ref.scale
    out.append(("shifts interval ends by 1e-4 of the part's size",
                _with(cell, intervals=tuple(_with(iv, lo=iv.lo + shift, hi=iv.hi + shift)
                                            for iv in ivs))))
    out.append(("stretches intervals past the part",
                _with(cell, intervals=ivs[:-1] + (_with(
                    ivs[-1], hi=ivs[-1].hi + 0.2 * ref.lambda_max(f) + 1e-3 * ref.scale),))))
    out.append(("swaps the fingers' faces",
                _with(cell, intervals=tuple(_with(
                    iv, face_p1=iv.face_p2, face_p2=iv.face_p1) for iv in ivs))))
    g = cell.grasp
    out.append(("grasp at the wrong lambda",
                _with(cell, grasp=_with(g, lam=g.lam * 0.9))))
    out.append(("grasp with p1 and p2 swapped",
                _with(cell, grasp=_with(g, p1=g.p2, p2=g.p1))))
    out.append(("grasp point off the surface",
                _with(cell, grasp=_with(
                    g, p1=g.p1 + 1e-3 * ref.scale * np.asarray(g.axis)))))
    return out


SELF_TEST = ["star_prism-s1-rot", "u_shape-s0-rot", "l_bracket-s1", "roof-s0-rot"]
MUTATED_CELLS = 12   # accessible cells per part the mutations are applied to


def _worse_edge_face(ref, s, f, cell):
    """The cell with, on intervals whose contact is on an edge in the grasp plane, the
    edge's other face where it needs clearly more friction; None if there is none."""
    a = np.cross(s, f) / np.linalg.norm(np.cross(s, f))
    changed, out = False, []
    for iv in cell.intervals:
        r = reference_cell(ref, None, s, f, [0.5 * (iv.lo + iv.hi)])
        faces = {"1": iv.face_p1, "2": iv.face_p2}
        for side, sign in (("1", 1.0), ("2", -1.0)):
            cand = r["cand" + side][0]
            options = [int(x) for x in np.unique(ref.face_ids[cand[cand >= 0]])
                       if sign * ref.face_normals[x] @ a > 0]
            need = {x: float(friction(sign * ref.face_normals[x] @ a)) for x in options}
            if r["in_plane" + side][0] and len(options) > 1 and (
                    max(need.values()) > 1.01 * min(need.values()) + 1e-3):
                faces[side] = max(options, key=need.get)
        if (faces["1"], faces["2"]) != (iv.face_p1, iv.face_p2):
            changed = True
            mu = max(friction(ref.face_normals[faces["1"]] @ a),
                     friction(-ref.face_normals[faces["2"]] @ a))
            iv = _with(iv, face_p1=faces["1"], face_p2=faces["2"], mu=float(mu))
        out.append(iv)
    if not changed:
        return None
    out = tuple(out)
    return _with(cell, intervals=out, grasp=_grasp_for(ref, s, f, out))


def _self_test_cells(name):
    vertices, triangles, *com = next(g for g in GENERATED + DEGENERATE if g[0] == name)[1:]
    part = _part(vertices, triangles, *com)
    ref = _ref(part)
    normals = reference_stable_poses(part.vertices, part.com)[0]
    cells = []
    for i, j in itertools.permutations(range(len(normals)), 2):
        cells.append((normals[i], normals[j],
                      _oracle_cell(ref, normals[i], normals[j], i + 1, j + 1)))
    return ref, cells


@pytest.mark.parametrize("name", SELF_TEST)
def test_checker_accepts_oracle_and_rejects_broken_planners(name):
    ref, cells = _self_test_cells(name)
    for s, f, cell in cells:
        assert check_cell(ref, s, f, cell, label=name) == []
    mutated = [c for c in cells if c[2].intervals][:MUTATED_CELLS]
    caught = {}
    for s, f, cell in mutated:
        for what, broken in _mutations(ref, s, f, cell):
            caught.setdefault(what, []).append(bool(check_cell(ref, s, f, broken, label=name)))
    for what, flags in caught.items():
        if what != "min_mu 0 everywhere":   # caught only where friction is needed: below
            assert all(flags), f"checker accepted, in some cell, a planner that {what}"
    # Dropping the narrow intervals (under 2% of lambda_max, over 1e-4 of the size).
    for s, f, cell in mutated:
        narrow = [iv for iv in cell.intervals
                  if 1e-4 * ref.scale < iv.hi - iv.lo < 0.02 * ref.lambda_max(f)]
        if narrow and len(narrow) < len(cell.intervals):
            kept = tuple(iv for iv in cell.intervals if iv not in narrow)
            assert check_cell(ref, s, f, _with(cell, intervals=kept,
                                               grasp=_grasp_for(ref, s, f, kept)))
    for (s, f, cell), flag in zip(mutated, caught["min_mu 0 everywhere"]):
        assert flag or cell.min_mu < 1e-6, "checker accepted a planner that says mu 0"
    # A parallel pair reported with a grasp, and a grasp-less accessible cell.
    s, f, cell = mutated[0]
    assert check_cell(ref, s, f, _with(cell, grasp=None))
    assert check_cell(ref, s, -s, _with(cell, parallel=True))
    # On an edge in the grasp plane the finger must take the face needing less friction.
    edge_cells = [(s, f, w) for s, f, c in cells if c.intervals
                  for w in [_worse_edge_face(ref, s, f, c)] if w is not None]
    if name.startswith("roof"):
        assert edge_cells, "the roof part should have contacts on its ridge"
    for s, f, worse in edge_cells:
        assert check_cell(ref, s, f, worse), "checker accepted the steeper face of an edge"


def test_checker_rejects_mutated_planner_output():
    """The same mutations applied to the real planner's output are rejected too."""
    transition_matrix = planner_function("transition_matrix")
    counts = {}
    for name in ("star_prism-s2-rot", "roof-s1"):
        vertices, triangles, *com = next(g for g in GENERATED + DEGENERATE if g[0] == name)[1:]
        part = _part(vertices, triangles, *com)
        ref = _ref(part)
        matrix = transition_matrix(part)
        cells = [(p, q, matrix.cells[(p.id, q.id)])
                 for p, q in itertools.permutations(matrix.poses, 2)]
        for p, q, cell in [c for c in cells if c[2].intervals][:MUTATED_CELLS]:
            s, f = p.normal, q.normal
            worst = max(iv.mu for iv in cell.intervals)
            broken = _mutations(ref, s, f, cell) + [
                ("reports its worst friction for every interval",
                 _with(cell, intervals=tuple(_with(iv, mu=worst) for iv in cell.intervals)))]
            for what, bad in broken:
                counts.setdefault(what, []).append(bool(check_cell(ref, s, f, bad)))
        for p, q, cell in cells:
            worse = _worse_edge_face(ref, p.normal, q.normal, cell) if cell.intervals else None
            if worse is not None:
                counts.setdefault("takes an edge's steeper face", []).append(
                    bool(check_cell(ref, p.normal, q.normal, worse)))
    assert "takes an edge's steeper face" in counts
    for what, flags in counts.items():
        assert any(flags), f"checker accepted a planner that {what}"
