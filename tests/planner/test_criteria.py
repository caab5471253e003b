"""Grasp criteria: each built-in's grasp checked by ray casting, its optimality by brute force.

For generated and sample parts, every built-in criterion's grasp must be a real
grasp (contacts on the surface where the fingers' rays stop, on the axis line
through com - lambda f, friction at most mu, by the reference's own normals),
and no densely sampled feasible grasp of the reference may be better than it by
more than the sampling step (and the documented edge inset). Least friction
as an object gives exactly the solver's grasps; criteria and mu are in the
cache key.
"""
from __future__ import annotations

import json
import math

import numpy as np
import pytest
import trimesh

import planner.transitions as transitions
from planner import Part, load_part, transition_matrix
from planner.caching import CACHE
from planner.criteria import EDGE_INSET, LEAST_FRICTION, info_of
from planner.plugin_api import GraspCriterion
from planner.report import plan_report
from plugins.criteria.largest_lambda import LargestLambda
from plugins.criteria.least_friction import LeastFriction
from plugins.criteria.smallest_opening import SmallestOpening
from plugins.criteria.widest import WidestInterval
from tests import generated
from tests.conftest import sample_part_path
from tests.reference import RefPart, mu_tol, reference_cell, reference_lambdas

OTHERS = (WidestInterval(), LargestLambda(), SmallestOpening())
MUS = (None, 0.4)
N_SAMPLES = 500  # lambdas per cell for the brute force
CELLS_PER_PART = 8


def _parts():
    out = []
    for name, vertices, triangles in generated.generated_parts(
            {"star_prism": 1, "box_holes": 1, "u_shape": 1, "l_bracket": 1}):
        com = trimesh.Trimesh(vertices, triangles, process=False).center_mass
        out.append((name, Part(vertices, triangles, com)))
    for name in ("featuretype.STL", "angle_block.STL"):
        out.append((name, load_part(sample_part_path(name))))
    return out


PARTS = _parts()


def _cells(matrix):
    """A deterministic subset of the accessible cells."""
    keys = sorted(k for k, c in matrix.cells.items() if c.accessible)
    if len(keys) > CELLS_PER_PART:
        pick = np.random.default_rng(len(keys)).choice(len(keys), CELLS_PER_PART, replace=False)
        keys = [keys[k] for k in sorted(pick)]
    return keys


def _runs(r, feasible):
    """Runs of consecutive feasible samples with one pair of contact faces: (first, last) index."""
    out, start = [], None
    pair = list(zip(r["face1"], r["face2"]))
    for k in range(len(feasible) + 1):
        if start is not None and (k == len(feasible) or not feasible[k] or pair[k] != pair[start]):
            out.append((start, k - 1))
            start = None
        if k < len(feasible) and feasible[k] and start is None:
            start = k
    return out


def test_built_ins_satisfy_the_protocol():
    for criterion in (LeastFriction(), *OTHERS):
        assert isinstance(criterion, GraspCriterion)
        assert criterion.unit in ("", "length")
    assert LeastFriction().id == LEAST_FRICTION
    assert len({c.id for c in OTHERS}) == 3
    assert 0 < EDGE_INSET <= 0.1  # off the face edges, giving up little of the ideal


def test_least_friction_object_gives_exactly_the_solvers_grasps():
    for name, part in PARTS:
        base = transition_matrix(part)
        via_object = transition_matrix(part, criterion=LeastFriction(), mu=0.1)
        assert via_object.criterion == LEAST_FRICTION and base.criterion == LEAST_FRICTION
        for key, cell in base.cells.items():
            other = via_object.cells[key]
            assert other.grasp == cell.grasp or (other.grasp.lam == cell.grasp.lam
                                                 and np.array_equal(other.grasp.p1, cell.grasp.p1))
            chosen = LeastFriction().choose(part, cell, None)
            if cell.grasp is None:
                assert chosen is None
                continue
            assert chosen.lam == cell.grasp.lam and chosen.mu == cell.grasp.mu, (name, key)
            np.testing.assert_allclose(chosen.p1, cell.grasp.p1, atol=1e-9 * part.scale)
            np.testing.assert_allclose(chosen.p2, cell.grasp.p2, atol=1e-9 * part.scale)
            assert cell.value == cell.grasp.mu
        np.testing.assert_array_equal(np.isnan(base.values), ~np.isfinite(base.min_mu))


@pytest.mark.parametrize("name, part", PARTS, ids=[n for n, _ in PARTS])
def test_built_in_grasps_are_real_and_optimal(name, part):
    ref = RefPart(part.vertices, part.triangles, part.com, part.face_ids)
    mesh = trimesh.Trimesh(part.vertices, part.triangles, process=False)
    matrices = {(c.id, mu): transition_matrix(part, criterion=c, mu=mu)
                for c in OTHERS for mu in MUS}
    any_matrix = next(iter(matrices.values()))
    poses = {p.id: p for p in any_matrix.poses}
    problems = []
    for key in _cells(any_matrix):
        s, f = poses[key[0]].normal, poses[key[1]].normal
        a = np.cross(s, f) / np.linalg.norm(np.cross(s, f))
        lams = reference_lambdas(ref, None, f, n=N_SAMPLES)
        step = float(np.max(np.diff(lams)))
        r = reference_cell(ref, None, s, f, lams)
        opening = np.abs(r["t1"] - r["t2"])
        for (cid, mu), matrix in matrices.items():
            cell = matrix.cells[key]
            label = f"{name} {key} {cid} mu={mu}"
            grasp = cell.grasp
            # Strictly feasible samples: clear of the friction limit by the tolerance.
            ok = r["valid"] & r["solid1"] & r["solid2"]
            if mu is not None:
                ok &= r["mu"] <= mu - mu_tol(mu)
            if grasp is None:
                if ok.any():
                    problems.append(f"{label}: no grasp, but the rays find a feasible one at "
                                    f"lambda {lams[ok][0]:.6g} (mu {r['mu'][ok][0]:.6g})")
                assert cell.value is None and math.isnan(matrix.values[key[0] - 1, key[1] - 1])
                continue
            # A real grasp: where the fingers stop, on the axis line, within mu.
            g = reference_cell(ref, None, s, f, [grasp.lam])
            np.testing.assert_allclose(grasp.axis, a, atol=1e-9)
            for side, p in (("1", grasp.p1), ("2", grasp.p2)):
                offset = np.linalg.norm(np.cross(p - (part.com - grasp.lam * f), a))
                if offset > 1e-7 * part.scale:
                    problems.append(f"{label}: p{side} is {offset:.3g} off the axis line")
                (_, dist, _) = trimesh.proximity.closest_point(mesh, [p])
                if dist[0] > 1e-6 * part.scale:
                    problems.append(f"{label}: p{side} is {dist[0]:.3g} off the surface")
                if np.linalg.norm(g["p" + side][0] - p) > 1e-6 * part.scale:
                    problems.append(f"{label}: p{side} {p} but finger {side} stops at "
                                    f"{g['p' + side][0]}")
            if not (g["valid"][0] and (mu is None or g["mu"][0] <= mu + mu_tol(mu))):
                problems.append(f"{label}: the rays find friction {g['mu'][0]} > mu at the grasp")
            if not (g["solid1"][0] and g["solid2"][0]):
                problems.append(f"{label}: the grasp only grazes the part (on an edge)")
            # Optimal against the brute force.
            value = cell.value
            runs = _runs(r, ok)
            if not runs:
                continue  # feasible only within the friction tolerance
            width = [lams[j] - lams[i] for i, j in runs]
            if cid == "widest-interval":
                best = max(width)
                if value < best - 2 * step:
                    problems.append(f"{label}: width {value:.6g}, but the rays find "
                                    f"{best:.6g}")
                assert value <= ref.lambda_max(f) + 1e-9
            elif cid == "largest-lambda":
                assert value == grasp.lam
                top_run = max(runs, key=lambda run: lams[run[1]])
                top = lams[top_run[1]]
                run_width = lams[top_run[1]] - lams[top_run[0]] + 2 * step
                if value < top - EDGE_INSET * run_width - 2 * step:
                    problems.append(f"{label}: lambda {value:.6g}, but the rays find a feasible "
                                    f"grasp up to {top:.6g}")
                if value > top + 2 * step:
                    problems.append(f"{label}: lambda {value:.6g} above every feasible sample")
            elif cid == "smallest-opening":
                np.testing.assert_allclose(value, np.linalg.norm(grasp.p1 - grasp.p2))
                k = int(np.argmin(np.where(ok, opening, np.inf)))
                (run,) = [(i, j) for i, j in runs if i <= k <= j]
                spread = np.ptp(opening[run[0]:run[1] + 1])
                slope = spread / max(lams[run[1]] - lams[run[0]], step)
                slack = EDGE_INSET * (spread + 2 * step * slope) + 2 * step * slope
                # Ray-cast contacts are float32 (Embree): 1e-6 of the part's size.
                if value > opening[k] + slack + 1e-6 * part.scale:
                    problems.append(f"{label}: opening {value:.6g}, but the rays find "
                                    f"{opening[k]:.6g} at lambda {lams[k]:.6g}")
    assert not problems, "\n".join(problems[:20])


def test_criterion_and_mu_are_in_the_cache_key(monkeypatch):
    part = load_part(sample_part_path("angle_block.STL"))
    CACHE.clear()
    base = transition_matrix(part)
    n_cells = len(base.cells)

    def no_geometry(*args, **kwargs):
        raise AssertionError("cells were recomputed; the criterion only re-picks")

    monkeypatch.setattr(transitions, "pivot_cells", no_geometry)
    calls = []

    class Counting(WidestInterval):
        def choose(self, part, cell, mu):
            calls.append((cell.source, cell.target, mu))
            return super().choose(part, cell, mu)

    widest = transition_matrix(part, criterion=Counting(), mu=0.4)
    n_accessible = sum(c.accessible for c in base.cells.values())
    assert len(calls) == n_accessible  # re-picked from the cached cells
    assert widest.criterion == "widest-interval" and widest.criterion_info.mu == 0.4
    calls.clear()
    again = transition_matrix(part, criterion=Counting(), mu=0.4)
    assert calls == []  # same criterion, same mu: cached
    assert all(again.cells[k].grasp is widest.cells[k].grasp for k in widest.cells)
    transition_matrix(part, criterion=Counting(), mu=0.5)
    assert len(calls) == n_accessible  # mu is part of the key of a criterion that uses it
    highest = transition_matrix(part, criterion=LargestLambda(), mu=0.4)
    assert highest.criterion == "largest-lambda"
    differ = [k for k in base.cells if widest.cells[k].grasp is not None
              and widest.cells[k].grasp.lam != highest.cells[k].grasp.lam]
    assert differ  # another criterion, other grasps
    back = transition_matrix(part)
    assert all(back.cells[k].grasp is base.cells[k].grasp for k in base.cells)
    assert len(back.cells) == n_cells


def test_no_feasible_interval_leaves_the_cell_accessible_without_a_grasp():
    part = load_part(sample_part_path("featuretype.STL"))
    matrix = transition_matrix(part, criterion=WidestInterval(), mu=0.0)
    base = transition_matrix(part)
    np.testing.assert_array_equal(matrix.min_mu, base.min_mu)
    for key, cell in matrix.cells.items():
        feasible = [iv for iv in cell.intervals if iv.mu <= 0.0]
        assert (cell.grasp is None) == (not feasible)
        assert cell.accessible == base.cells[key].accessible
        if cell.grasp is None:
            assert cell.value is None and math.isnan(matrix.values[key[0] - 1, key[1] - 1])
        else:
            assert cell.value == matrix.values[key[0] - 1, key[1] - 1]


def test_streamed_cells_carry_the_criterions_grasp_and_the_result_pickles():
    import pickle

    part = load_part(sample_part_path("angle_block.STL"))
    CACHE.clear()
    streamed = {}
    matrix = transition_matrix(part, criterion=SmallestOpening(), mu=None,
                               on_cells=lambda cells: streamed.update(
                                   {(c.source, c.target): c for c in cells}))
    assert streamed == dict(matrix.cells)
    again = transitions.assemble_matrix(part, matrix.poses, matrix.options, streamed,
                                        criterion=SmallestOpening(), mu=None)
    assert again.criterion_info == matrix.criterion_info
    np.testing.assert_array_equal(again.values, matrix.values)
    # What crosses the process boundary: the cells and the criterion's record.
    cells, info = pickle.loads(pickle.dumps((dict(matrix.cells), matrix.criterion_info)))
    assert info == matrix.criterion_info and not matrix.values.flags.writeable
    assert {k: c.value for k, c in cells.items()} == {k: c.value for k, c in streamed.items()}


def test_report_says_which_criterion_chose_the_grasps():
    part = load_part(sample_part_path("featuretype.STL"))
    report = plan_report(transition_matrix(part), 0.3)
    assert report["criterion"]["id"] == LEAST_FRICTION
    assert report["criterion"]["name"] == "Least friction"
    report = plan_report(transition_matrix(part, criterion=LargestLambda(), mu=0.3), 0.3)
    assert report["criterion"] == info_of(LargestLambda(), 0.3).as_dict()
    assert report["criterion"]["unit"] == "length" and report["criterion"]["mu"] == 0.3
    for key in ("format", "part", "mu", "stable_poses", "cells", "tolerances"):
        assert key in report
    json.dumps(report, allow_nan=False)
    for cell in report["cells"]:
        assert (cell["value"] is None) == (cell["grasp"] is None)
        if cell["grasp"] is not None:
            assert cell["value"] == cell["grasp"]["lambda"]


def test_checked_parts_have_accessible_cells():
    # Else the brute-force checks above would prove nothing.
    for name, part in PARTS:
        assert _cells(transition_matrix(part)), name


def test_a_criterion_that_cancels_stops_the_matrix():
    import threading

    from planner import Cancelled

    part = load_part(sample_part_path("angle_block.STL"))
    stop = threading.Event()

    class Cancelling(LargestLambda):
        id = "cancelling"

        def choose(self, part, cell, mu):
            stop.set()  # the user cancelled while the first cell was re-picked
            return super().choose(part, cell, mu)

    for cached in (False, True):
        if not cached:
            CACHE.clear()
        else:
            transition_matrix(part)
        stop.clear()
        with pytest.raises(Cancelled):
            transition_matrix(part, criterion=Cancelling(), mu=None, cancel=stop)
