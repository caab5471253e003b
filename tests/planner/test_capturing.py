"""Capturing pivot grasps (planner.capturing) against the brute-force sampler of
tests/capture_reference.py, closed forms (boxes) and the exact planner.

The sampler is independent of planner.capture / planner.capturing: ray casting along
sampled axes, capture regions certified on a sampled sphere. Tolerances:
- the planner is complete up to its angular resolution delta (every face-pair family
  whose admissible (theta, psi) set holds a delta x delta square) and refines each
  family to its optimum, so it is never worse than the sampler's best by more than one
  resolution step of the axis direction: the friction tan(angle) moves by at most
  (1 + mu^2) delta per delta of axis direction;
- friction that is zero in closed form (faces square to the axis): float noise, 1e-6
  on parts rounded to float32 far from the origin (normals good to ~1e-7).
"""
from __future__ import annotations

import itertools
import math
import threading
from pathlib import Path

import numpy as np
import pytest
import trimesh

from planner import GripperOptions, Part, load_part, stable_poses, transition_matrix
from planner.capturing import DEFAULT_RESOLUTION, capturing_cells
from planner.types import Cancelled
from tests import capture_reference as cr
from tests import generated

DATA = Path(__file__).resolve().parents[1] / "data" / "parts"
ZERO = 1e-6  # friction that is 0 in closed form, on float32-rounded rotated parts


def mu_tol(mu, resolution=DEFAULT_RESOLUTION):
    return (1 + mu * mu) * resolution + 1e-9


def box_part(extents, seed=None):
    """A box; with ``seed``: rotated, moved far from the origin, rounded to float32.
    Returns the part and the rotation (part frame = rot @ box frame) and the centre."""
    mesh = trimesh.creation.box(extents=extents)
    v, t = mesh.vertices, mesh.faces
    rot = np.eye(3)
    if seed is not None:
        v, t = generated.float32_noise(generated.rotated((v, t), np.random.default_rng(seed),
                                                         shift=30.0))
        rot = np.linalg.lstsq(mesh.vertices - mesh.vertices.mean(0), v - v.mean(0),
                              rcond=None)[0].T
    com = trimesh.Trimesh(v, t, process=False).center_mass
    return Part(v, t, com), rot


def _generated(kind, seed):
    v, t = generated.GENERATORS[kind](np.random.default_rng(seed))
    v, t = generated.float32_noise(generated.rotated((v, t), np.random.default_rng(seed + 10),
                                                     shift=30.0))
    return Part(v, t, trimesh.Trimesh(v, t, process=False).center_mass)


def _as_ref(grasp):
    return {"q": grasp.q, "axis": grasp.axis, "lam": grasp.lam, "p1": grasp.p1,
            "p2": grasp.p2, "mu": grasp.mu}


def _check_against_exact(part, cap):
    exact = transition_matrix(part)
    assert [p.id for p in cap.poses] == [p.id for p in exact.poses]
    ex, cm = exact.min_mu, cap.min_mu()
    finite = np.isfinite(ex)
    # never more than the exact cell (its rows are seeds: the same solve, bitwise)
    assert (cm[finite] <= ex[finite]).all()
    return ex, cm


@pytest.mark.parametrize("name", ["u_shape", "star_prism", "l_bracket", "7_8ths_cube"])
def test_never_worse_than_the_sampler(name):
    """Generated non-convex parts (rotated, far from the origin, float32) and a real
    one: accessible wherever the sampler found a grasp, never worse than its best by
    more than the stated tolerance, every recommended grasp verifies (q certified
    inside C(f), first hits, friction), and no cell needs more than exact pivots."""
    if name == "7_8ths_cube":
        part = load_part(DATA / "7_8ths_cube.stl")
    else:
        part = _generated(name, {"u_shape": 1, "star_prism": 2, "l_bracket": 3}[name])
    poses = stable_poses(part)
    cap = capturing_cells(part)
    ref = cr.capturing_cells(part)
    assert len(cap.cells) == len(poses) * (len(poses) - 1)
    improved = 0
    for (i, j), r in ref.items():
        cell = cap.cell(poses[i].id, poses[j].id)
        if r["accessible"]:
            assert cell.accessible, (name, i, j, r)
            assert cell.min_mu <= r["mu"] + mu_tol(r["mu"]), (name, i, j, cell.min_mu, r["mu"])
            improved += cell.min_mu < r["mu"] - 1e-3
        if cell.accessible:
            g = cell.grasp
            assert g is not None
            assert g.mu >= cell.min_mu - 1e-12
            assert np.linalg.norm(np.cross(poses[i].normal, g.q)) >= 1e-9
            problems = cr.check_capturing_grasp(part, i, j, _as_ref(g))
            assert not problems, (name, i, j, problems)
    # refinement to the optimum beats the sampler's grid somewhere
    assert improved >= 1
    ex, cm = _check_against_exact(part, cap)
    # capturing pivots do better than exact ones somewhere (inversions at least)
    assert np.nansum(cm < np.where(np.isfinite(ex), ex - 1e-3, np.inf)) >= 1


def _axis_index(normal, rot):
    local = rot.T @ normal
    k = int(np.argmax(np.abs(local)))
    return k, int(np.sign(local[k]))


@pytest.mark.parametrize("seed", [None, 5])
def test_cube_needs_no_friction_anywhere(seed):
    """Cube: for s -> f (adjacent or opposite) an axis along the normal of a side face
    square to both s and f pierces two opposite faces (mu = 0) and its swings pass
    through f, inside C(f) (q = f itself for adjacent f; for an inversion, q on that
    great circle near -s). So all 30 cells need mu = 0, the 6 inversions included,
    which have no exact pivot at all."""
    part, rot = box_part((1, 1, 1), seed)
    poses = stable_poses(part)
    assert len(poses) == 6
    cap = capturing_cells(part)
    exact = transition_matrix(part)
    for s, f in itertools.permutations(poses, 2):
        cell = cap.cell(s.id, f.id)
        assert cell.accessible and cell.min_mu <= ZERO, (s.id, f.id, cell.min_mu)
        g = cell.grasp
        assert g.mu <= ZERO
        # contacts on two opposite side faces, square to the axis
        k, _ = _axis_index(g.axis, rot)
        assert abs(abs((rot.T @ g.axis)[k]) - 1) < 1e-5
        n1, n2 = part.face_normals[g.faces[0]], part.face_normals[g.faces[1]]
        assert n1 @ g.axis > 1 - 1e-9 and n2 @ g.axis < -1 + 1e-9
        if s.normal @ f.normal < -0.5:
            if seed is None:  # (rounded to float32, s x f is noise, not zero)
                assert not np.isfinite(exact.min_mu[exact.index_of[s.id],
                                                    exact.index_of[f.id]])
            assert cr.settle(part, g.q[None])[0] == poses.index(f)


@pytest.mark.parametrize("seed", [None, 8])
def test_cuboid_inversions_need_no_friction(seed):
    """1x2x3 box on any face s: an axis along one of the two side directions (square to
    two side faces: mu = 0) through a point on the table side of the COG swings the part
    over; on that swing's great circle u rises from its height on -s toward the saddle
    between -s and the side, so q just past -s lies in C(-s). Exact pivots have no axis
    for an inversion. Every other cell needs mu = 0 as well (axis along the third
    direction), and every grasp verifies against the sampler's checks."""
    part, rot = box_part((1, 2, 3), seed)
    poses = stable_poses(part)
    cap = capturing_cells(part)
    inversions = 0
    for s, f in itertools.permutations(poses, 2):
        cell = cap.cell(s.id, f.id)
        assert cell.accessible and cell.min_mu <= ZERO, (s.id, f.id, cell.min_mu)
        if s.normal @ f.normal < -0.99:
            inversions += 1
            g = cell.grasp
            assert (-g.lam * g.q) @ s.normal > 0           # axis below the COG
            assert abs(rot.T @ g.axis).max() > 1 - 1e-6   # along a side direction
            assert not cr.check_capturing_grasp(part, poses.index(s), poses.index(f),
                                                _as_ref(g))
    assert inversions == 6


def test_gripper_limits_are_respected():
    """1x2x3 box (float32, rotated): max_opening, min_height and edge_margin, against
    closed forms of the box: every grasp's opening, contact heights above the table in
    the start pose and distance of its contacts from their faces' edges."""
    extents = np.array([1.0, 2.0, 3.0])
    part, rot = box_part(tuple(extents), 21)
    poses = stable_poses(part)
    free = capturing_cells(part)
    half = extents / 2
    centre = part.com  # the box's COG is its centre

    def box_coords(p):
        return rot.T @ (np.asarray(p) - centre)

    for options in (GripperOptions(max_opening=1.5), GripperOptions(min_height=1.2),
                    GripperOptions(edge_margin=0.2)):
        cap = capturing_cells(part, options)
        feasible = 0
        for s, f in itertools.permutations(poses, 2):
            cell, base = cap.cell(s.id, f.id), free.cell(s.id, f.id)
            if not cell.accessible:
                continue
            feasible += 1
            # limits only remove grasps (up to the zero floor: the search stops at a
            # friction within the angle tolerance of 0)
            assert cell.min_mu >= base.min_mu - part.tol.angle
            g = cell.grasp
            tol = 1e-6 * part.scale
            if options.max_opening is not None:
                assert g.opening <= options.max_opening + tol
            if options.min_height is not None:
                for p in (g.p1, g.p2):
                    height = s.distance - (p - part.com) @ s.normal
                    assert height >= options.min_height - tol, (s.id, f.id, height)
            if options.edge_margin is not None:
                for p in (g.p1, g.p2):
                    c = np.abs(box_coords(p))
                    on = int(np.argmax(c / half))             # the face it lies on
                    others = [k for k in range(3) if k != on]
                    assert (c[others] <= half[others] - options.edge_margin + tol).all()
        assert feasible >= 6, options
    # A jaw narrower than the box's smallest width only holds chords across a corner:
    # two perpendicular faces, whose angles to the axis add up to at least 90 degrees,
    # so the friction is at least tan 45 = 1.
    narrow = capturing_cells(part, GripperOptions(max_opening=0.9))
    held = [c for c in narrow.cells.values() if c.accessible]
    assert held
    assert all(c.min_mu >= 1 - 1e-6 and c.grasp.opening <= 0.9 + 1e-6 for c in held)


def test_rows_stream_and_cancel():
    part, _ = box_part((1, 2, 3), 3)
    poses = stable_poses(part)
    rows = []
    cap = capturing_cells(part, resolution=math.pi / 40,
                          on_row=lambda sid, cells: rows.append((sid, len(cells))))
    assert rows == [(p.id, len(poses) - 1) for p in poses]
    assert cap.resolution == math.pi / 40
    # cached: the same rows again, no work
    again = []
    assert capturing_cells(part, resolution=math.pi / 40,
                           on_row=lambda sid, cells: again.append(sid)) is cap
    assert again == [p.id for p in poses]
    token = threading.Event()
    token.set()
    with pytest.raises(Cancelled):
        capturing_cells(part, resolution=math.pi / 41, cancel=token)
    token = threading.Event()
    seen = []

    def first_row(sid, cells):
        seen.append(sid)
        token.set()

    with pytest.raises(Cancelled):
        capturing_cells(part, resolution=math.pi / 42, cancel=token, on_row=first_row)
    assert len(seen) == 1


def test_bad_arguments_are_refused():
    part, _ = box_part((1, 1, 1))
    with pytest.raises(ValueError, match="resolution"):
        capturing_cells(part, resolution=0.0)
    with pytest.raises(ValueError, match="margin"):
        capturing_cells(part, margin=-1.0)


def test_sample_part_against_exact_pivots():
    """featuretype.STL (the bundled sample): no cell needs more than its exact pivot,
    every recommended grasp verifies, and capturing pivots make cells feasible that
    exact pivots cannot (its three anti-parallel pairs have no exact axis at all)."""
    part = load_part(Path(__file__).resolve().parents[2] / "resources" / "parts"
                     / "featuretype.STL")
    poses = stable_poses(part)
    cap = capturing_cells(part)
    ex, cm = _check_against_exact(part, cap)
    assert np.nansum((cm <= 0.3) & ~(ex <= 0.3)) >= 4
    for (s, f), cell in cap.cells.items():
        if cell.grasp is not None:
            i = next(k for k, p in enumerate(poses) if p.id == s)
            j = next(k for k, p in enumerate(poses) if p.id == f)
            assert not cr.check_capturing_grasp(part, i, j, _as_ref(cell.grasp)), (s, f)
