"""Gripper limits checked against the ray-casting reference on generated parts.

With a limit, the planner's intervals must be exactly the reference samples
whose (unlimited) grasp also satisfies the limit: jaw opening t1 - t2, contact
height d_s + lambda (s.f) above the table.
"""
from __future__ import annotations

import itertools

import numpy as np
import pytest

import planner
from planner import GripperOptions, Part
from tests.generated import generated_parts
from tests.reference import reference_cell

PARTS = generated_parts({"star_prism": 2, "box_holes": 1, "l_bracket": 1, "u_shape": 1})


def _inside(intervals, lam, pad):
    return np.array([any(iv.lo + pad < x < iv.hi - pad for iv in intervals) for x in lam])


def _near_end(intervals, lam, pad):
    ends = np.array([e for iv in intervals for e in (iv.lo, iv.hi)] or [np.inf])
    return np.min(np.abs(lam[:, None] - ends[None, :]), axis=1) < pad


@pytest.mark.parametrize("name,vertices,triangles", PARTS, ids=[p[0] for p in PARTS])
def test_limits_against_reference(name, vertices, triangles):
    mesh_com = planner.make_part(vertices, triangles).com
    part = Part(vertices, triangles, mesh_com)
    poses = planner.stable_poses(part)
    pad = 1e-5 * part.scale
    checked = 0
    for s, f in itertools.islice(itertools.permutations(poses, 2), 12):
        full = planner.pivot_cell(part, s, f)
        if not full.accessible:
            continue
        lam = np.linspace(1e-4, 1, 301) * max(iv.hi for iv in full.intervals)
        ref = reference_cell(part.mesh, part.com, s.normal, f.normal, lam)
        valid = ref["valid"]
        if not valid.any():
            continue
        opening = ref["t1"] - ref["t2"]
        height = s.distance + lam * float(s.normal @ f.normal)
        limits = [
            (GripperOptions(max_opening=float(np.median(opening[valid]))),
             opening <= float(np.median(opening[valid]))),
            (GripperOptions(min_height=float(np.median(height[valid]))),
             height >= float(np.median(height[valid]))),
        ]
        for options, allowed in limits:
            cell = planner.pivot_cell(part, s, f, options)
            inside = _inside(cell.intervals, lam, pad)
            clear = ~_near_end(cell.intervals, lam, pad) & ~_near_end(full.intervals, lam, pad)
            # Opening and height change linearly along lambda: away from the
            # limit itself, reference and planner must agree sample by sample.
            if options.max_opening is not None:
                clear &= np.abs(opening - options.max_opening) > pad
            else:
                clear &= np.abs(height - options.min_height) > pad
            want = valid & allowed
            missed = clear & want & ~inside
            false = clear & inside & ~want
            assert not missed.any(), f"{name} {s.id}->{f.id} {options}: missed {lam[missed][:3]}"
            assert not false.any(), f"{name} {s.id}->{f.id} {options}: false {lam[false][:3]}"
            checked += 1
    assert checked


def test_cells_say_which_gripper_limit_excludes_them():
    """An empty cell that has grasps without the limits names the limit that rules it out."""
    import planner
    from planner import GripperOptions
    from tests.conftest import sample_part_path

    part = planner.load_part(sample_part_path("angle_block.STL"))
    free = planner.transition_matrix(part)
    limit = 1e-3 * part.scale  # jaws that barely open: no grasp of this part fits
    limited = planner.transition_matrix(part, GripperOptions(max_opening=limit))
    checked = 0
    for key, cell in limited.cells.items():
        if free.cells[key].accessible and not cell.accessible:
            assert cell.excluded_by == ("max_opening",)
            checked += 1
        else:
            assert cell.excluded_by == ()  # a grasp, or the geometry rules it out
    assert checked
    # Two limits, one of which alone excludes: only that one is named.
    both = planner.transition_matrix(part, GripperOptions(max_opening=limit, min_height=0.0))
    assert all(c.excluded_by in ((), ("max_opening",)) for c in both.cells.values())
    from planner.report import plan_report
    report = plan_report(limited, None)
    assert any(c["excluded_by"] == ["max_opening"] for c in report["cells"])
