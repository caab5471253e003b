"""Narrow intervals on fans of sliver faces, against exact float64 casts (issue 9).

A grasp plane that passes close to the apex of a fan of slivers (a fillet's
corner, a cone's tip), or across a finely tessellated cam or knurl, crosses
hundreds of small faces over lambda widths of 1e-7 to 1e-5 of the part's size.
The contract lists every maximal interval however narrow, so each of them must
be there with its own faces, and no neighbour may claim its lambdas.

The reference (:func:`tests.reference.exact_intervals`) knows every height where
the contact faces can change (the exact crossings of the part's edges with the
grasp half-plane), casts the axis line exactly at the middle of every gap between
two of them and joins equal neighbours: it misses no interval, however narrow.
Both directions are checked: every reference interval's middle lies in a planner
interval with the same faces, and every planner interval's middle casts onto its
faces.

Exempt, as zero-length within the planner's stated tolerances: intervals under
1e-9 of the part's size, and those under 1e-6 of it (the planar tolerance) on, or
within 1e-6 of the size of an interval on, a face within 1e-3 rad (the angle
tolerance) of parallel to the axis: float32 noise tilts a face that lies along
the axis line, whose lambda is then spread over ~1e-7 of the size, and the
finger only slides along such a face to its edge.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest
import trimesh

from planner import Interval, Part
from tests import generated
from tests.conftest import planner_function
from tests.reference import RefPart, exact_cast, exact_intervals

SLIVERS = generated.sliver_parts({"fan_apex_block": 2, "knurled_knob": 1, "sliver_cam": 1,
                                  "sliver_fan_prism": 1})
CELLS_PER_PART = 10
ZERO = 1e-9        # of the part's size: zero-length
PLANAR = 1e-6      # of the part's size: the planar tolerance
ANGLE = 1e-3       # rad: faces this close to parallel to the axis graze it


def _part(vertices, triangles):
    return Part(vertices, triangles, trimesh.Trimesh(vertices, triangles, process=False).center_mass)


def _ref(part):
    return RefPart(part.vertices, part.triangles, part.com, part.face_ids)


def _grazing(ref, a, f1, f2):
    return min(abs(ref.face_normals[f1] @ a), abs(ref.face_normals[f2] @ a)) < np.sin(ANGLE)


def _exempt(ref, a, lo, hi, f1, f2, flat_ranges=()):
    width = hi - lo
    if width <= ZERO * ref.scale:
        return True
    if width > PLANAR * ref.scale:
        return False
    near = PLANAR * ref.scale
    return bool(_grazing(ref, a, f1, f2)
                or any(g_lo - near <= lo and hi <= g_hi + near for g_lo, g_hi in flat_ranges))


def interval_problems(ref, s, f, intervals, label=""):
    """Differences between a cell's intervals and the exact ones: missing (or claimed
    by a neighbour with other faces) and false."""
    s, f = np.asarray(s, float), np.asarray(f, float)
    a = np.cross(s, f) / np.linalg.norm(np.cross(s, f))
    exact = exact_intervals(ref, s, f)
    flat = [(e_lo, e_hi) for e_lo, e_hi, _, f1, f2 in exact
            if e_hi - e_lo <= PLANAR * ref.scale and _grazing(ref, a, f1, f2)]
    lo = np.array([iv.lo for iv in intervals])
    hi = np.array([iv.hi for iv in intervals])
    pairs = [(iv.face_p1, iv.face_p2) for iv in intervals]
    problems = []
    for e_lo, e_hi, mu, f1, f2 in exact:
        if _exempt(ref, a, e_lo, e_hi, f1, f2, flat):
            continue
        mid = 0.5 * (e_lo + e_hi)
        holding = np.flatnonzero((lo <= mid) & (mid <= hi))
        if not any(pairs[k] == (f1, f2) for k in holding):
            claimed = [pairs[k] for k in holding]
            problems.append(f"{label}: MISSED [{e_lo:.12g}, {e_hi:.12g}] (width "
                            f"{(e_hi - e_lo) / ref.scale:.2e} of the size, mu {mu:.6g}, faces "
                            f"{(f1, f2)}); planner there: {claimed}")
    if len(intervals):
        mids = 0.5 * (lo + hi)
        r = exact_cast(ref, s, f, mids)
        for k, iv in enumerate(intervals):
            if _exempt(ref, a, iv.lo, iv.hi, iv.face_p1, iv.face_p2, flat):
                continue
            if iv.face_p1 not in r["faces1"][k] or iv.face_p2 not in r["faces2"][k]:
                problems.append(f"{label}: FALSE [{iv.lo:.12g}, {iv.hi:.12g}] faces "
                                f"{pairs[k]}; exact casts at its middle: {r['faces1'][k]}, "
                                f"{r['faces2'][k]}")
    return problems, exact


def _cells(part, matrix):
    """A deterministic subset of the non-parallel cells, the ones crossing most small
    faces first (the engineered ones of the fan blocks among them)."""
    pairs = [(p, q) for p, q in itertools.permutations(matrix.poses, 2)
             if not matrix.cells[(p.id, q.id)].parallel]
    pairs.sort(key=lambda pq: (-len(matrix.cells[(pq[0].id, pq[1].id)].intervals), pq[0].id,
                               pq[1].id))
    return pairs[:CELLS_PER_PART]


@pytest.mark.parametrize("name,vertices,triangles", SLIVERS, ids=[g[0] for g in SLIVERS])
def test_every_narrow_interval_is_found(name, vertices, triangles):
    mesh = trimesh.Trimesh(vertices, triangles, process=False)
    assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0, name
    part = _part(vertices, triangles)
    matrix = planner_function("transition_matrix")(part)
    ref = _ref(part)
    problems, narrow = [], 0
    for src, dst in _cells(part, matrix):
        cell = matrix.cells[(src.id, dst.id)]
        found, exact = interval_problems(ref, src.normal, dst.normal, cell.intervals,
                                         f"{name} {src.id}->{dst.id}")
        problems += found
        narrow += sum(PLANAR * ref.scale < hi - lo < 1e-5 * ref.scale
                      for lo, hi, *_ in exact)
    assert not problems, "\n".join(problems[:20]) + f"\n({len(problems)} in all)"
    if name.startswith("fan_apex"):
        # The fan's apex lies ~1e-4..1e-3 of the size off the grasp planes of
        # several cells: the test must see many narrow intervals to mean anything.
        assert narrow >= 50, f"{name}: only {narrow} intervals of 1e-6..1e-5 of the size"


def _fused(intervals, width):
    """What a planner that fuses breakpoints closer than ``width`` reports: each
    narrower interval swallowed by the next one (its faces claim the lambdas)."""
    out = list(intervals)
    k = 0
    while k < len(out) - 1:
        if out[k].hi - out[k].lo < width and abs(out[k + 1].lo - out[k].hi) < width:
            out[k + 1] = out[k + 1]._replace(lo=out[k].lo)
            del out[k]
        else:
            k += 1
    return tuple(out)


def test_check_rejects_swallowed_narrow_intervals():
    """The check fails for the planner's old behaviour (breakpoints fused within the
    planar tolerance, 1e-6 of the size: the fan's intervals absent and a neighbour
    claiming their lambdas) and for a planner that reports a neighbour's faces."""
    _, vertices, triangles = SLIVERS[0]
    part = _part(vertices, triangles)
    matrix = planner_function("transition_matrix")(part)
    ref = _ref(part)
    def n_narrow(pq):
        return sum(iv.hi - iv.lo < 1e-6 * part.scale
                   for iv in matrix.cells[(pq[0].id, pq[1].id)].intervals)
    src, dst = max(_cells(part, matrix), key=n_narrow)
    cell = matrix.cells[(src.id, dst.id)]
    good, _ = interval_problems(ref, src.normal, dst.normal, cell.intervals)
    assert not good, good[:5]
    fused = _fused(cell.intervals, 1e-6 * part.scale)
    assert len(fused) < len(cell.intervals)
    bad, _ = interval_problems(ref, src.normal, dst.normal, fused)
    assert any("MISSED" in p for p in bad)
    narrow = [k for k, iv in enumerate(cell.intervals)
              if 2e-8 * part.scale < iv.hi - iv.lo < 1e-5 * part.scale][1:-1]
    assert narrow
    k = narrow[len(narrow) // 2]
    ivs = list(cell.intervals)
    ivs[k] = ivs[k]._replace(face_p1=ivs[k - 1].face_p1, face_p2=ivs[k - 1].face_p2)
    bad, _ = interval_problems(ref, src.normal, dst.normal, tuple(ivs))
    assert any("FALSE" in p for p in bad) and any("MISSED" in p for p in bad)


def test_fan_intervals_are_consistent():
    """Sorted, disjoint, positive widths, each interval's friction from its faces, and the
    recommended grasp the widest of the least-friction intervals (ties within the
    contract's tolerance), on the narrowest cells."""
    for name, vertices, triangles in SLIVERS[:2]:
        part = _part(vertices, triangles)
        matrix = planner_function("transition_matrix")(part)
        for src, dst in _cells(part, matrix)[:4]:
            cell = matrix.cells[(src.id, dst.id)]
            ivs = cell.intervals
            assert all(isinstance(iv, Interval) for iv in ivs)
            lo = np.array([iv.lo for iv in ivs])
            hi = np.array([iv.hi for iv in ivs])
            assert (hi > lo).all() and (lo[1:] >= hi[:-1] - 1e-12 * part.scale).all()
            mu = np.array([iv.mu for iv in ivs])
            tied = mu <= mu.min() * (1 + 1e-9) + 1e-9
            widest = (hi - lo)[tied].max()
            assert cell.grasp is not None
            chosen = [k for k in range(len(ivs)) if abs(0.5 * (lo[k] + hi[k]) - cell.grasp.lam)
                      <= 1e-12 * part.scale]
            assert chosen and tied[chosen[0]] and (hi - lo)[chosen[0]] == widest, name
