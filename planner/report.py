"""Plan reports: the JSON contract (``pivotfeed.plan/1``), CSV, and text tables."""
from __future__ import annotations

import contextlib
import csv
import gc
import io
import json
import math
import os
import textwrap
import types
from dataclasses import dataclass

import numpy as np

from .assumptions import assumptions
from .fileio import atomic_path, atomic_write
from .frames import REFERENCE, grasps_in_table, to_table
from .pivot import ZERO_LENGTH
from .transitions import TransitionMatrix

__all__ = ["Capture", "capture_region_dict", "dumps_report", "format_capture", "format_mu",
           "format_table", "id_ranges", "plan_report", "report_fields", "write_csv", "write_json",
           "write_report"]

FORMAT = "pivotfeed.plan/1"


@dataclass(frozen=True)
class Capture:
    """What ``plan --capture`` adds to a report (``CONTRACT-capture-json.md``).

    ``capturing``: the :class:`planner.capturing.CapturingMatrix` of the
    matrix's poses; ``regions``: :func:`planner.capture.capture_regions` (at least
    the planned poses'), numbered as the matrix (:func:`planner.identity.relabel_regions`);
    ``feeding``: the :class:`planner.feeding.FeedingPlan` to report (None: none).
    """

    capturing: object
    regions: tuple
    feeding: object = None

    def region_of(self, pose_id: int):
        for r in self.regions:
            if r.pose == pose_id:
                return r
        return None


def plan_report(matrix: TransitionMatrix, mu: float | None, capture: Capture | None = None) -> dict:
    """The report of ``CONTRACT-plan-json.md``, plus a few extra fields, as one dict.

    Extra fields: ``units`` (of every length and coordinate, also ``part.units``:
    a label of the part file's numbers, :mod:`planner.units`), ``marginal_poses``,
    ``removed_poses`` (the stable poses that ``options.min_tip_angle`` left out of
    planning: not in ``stable_poses`` nor in any cell, their parts counted as not fed in
    ``feeding``), ``options``, ``components`` (strongly
    connected components at ``mu``), ``plans`` (shortest plans of the pairs
    that need more than one grasp), ``feeding`` (per target pose, the share of
    dropped parts that can be brought to it and the mean number of grasps),
    ``generator``, ``table_frame`` (the table frame in words: :mod:`planner.frames`),
    per pose ``to_table`` (the 4 x 4 transform part file -> table frame of the pose:
    the COG to ``(0, 0, distance)``, the normal to ``(0, 0, -1)``), per grasp
    ``table`` (:func:`planner.frames.grasp_in_table`: contacts, axis height and
    angle, opening, swing, the pose it lands on, in the start pose's table frame),
    ``criterion`` (the grasp criterion that chose each cell's
    ``grasp``: ``id``, ``name``, ``value_label``, ``unit`` (``"length"`` for a
    value in the part's units, ``""`` for a pure number), ``higher_is_better``
    and the ``mu`` it chose at, null when it does not use friction), and per
    cell ``value``: that criterion's number for the cell's grasp. Under a
    criterion other than least friction a cell's ``grasp`` is null where no
    interval is feasible at the criterion's ``mu``, though it is accessible.

    With ``capture`` (:class:`Capture`), the fields of ``CONTRACT-capture-json.md``:
    per pose ``probability_solid_angle`` and ``capture_region`` (each arc also with
    its ``sweep``, radians clockwise about ``vertex - com`` seen from outside, which of
    the circle's two arcs between ``from`` and ``to`` it is), ``capturing_cells``
    after ``cells``, ``tolerances.capture_angular_resolution`` and ``capture_margin``;
    and beyond the contract ``feeding_plan``
    (:meth:`planner.feeding.FeedingPlan.as_dict`, exact and capturing pivots).

    :func:`write_json` writes the same fields without building this dict (a
    part with hundreds of poses has tens of thousands of cells).
    """
    return {key: list(value) if isinstance(value, types.GeneratorType) else value
            for key, value in report_fields(matrix, mu, capture=capture).items()}


def report_fields(matrix: TransitionMatrix, mu: float | None, *, encoded: bool = False,
                  capture: Capture | None = None) -> dict:
    """The report's top-level fields, in order; ``cells`` is a generator, row by row.

    One line per field: a new top-level field is one line here, a new pose field one
    line in :func:`_pose`, a new cell field one in :meth:`planner.types.Cell.as_dict`.
    ``encoded``: the cells come as JSON text (for :func:`write_report`).
    """
    part = matrix.part
    plans = matrix.plans(mu)
    labels = matrix.components(mu)
    tables = {p.id: to_table(part, p) for p in matrix.poses}
    summary = {**part.summary(), "com_given": part.com_given, "notes": list(part.notes)}
    poses = [_pose(p, tables[p.id]) for p in matrix.poses]
    tolerances = {**part.tol.as_dict(), "zero_length": ZERO_LENGTH}
    out = {
        "format": FORMAT,
        "units": part.units,
        "part": summary,
        "mu": mu,
        "stable_poses": poses,
        "cells": _cells(matrix, mu, tables, encoded=encoded),
        "table_frame": REFERENCE,
        "tolerances": tolerances,
        "assumptions": assumptions(matrix.options),
        "marginal_poses": [p.as_dict() for p in matrix.marginal],
        "removed_poses": [p.as_dict() for p in matrix.removed_poses],
        "options": matrix.options.as_dict(),
        "components": [[matrix.poses[i].id for i in np.flatnonzero(labels == k)]
                       for k in np.unique(labels)],
        "plans": [p.as_dict() for key, p in sorted(plans.items()) if len(p.steps) > 1],
        "feeding": matrix.feeding(mu),
        "generator": "pivotfeed",
        "criterion": matrix.criterion_info.as_dict(),
    }
    if capture is None:
        return out
    for entry, pose in zip(poses, matrix.poses):
        entry["probability_solid_angle"] = pose.probability_solid_angle
        region = capture.region_of(pose.id)
        entry["capture_region"] = None if region is None else capture_region_dict(region)
    tolerances["capture_angular_resolution"] = float(capture.capturing.resolution)
    tolerances["capture_margin"] = float(capture.capturing.margin)
    # capturing_cells right after cells: the contract's order, the streamed file's too.
    keys = list(out)
    at = keys.index("cells") + 1
    out = {**{k: out[k] for k in keys[:at]},
           "capturing_cells": _capturing_cells(matrix, capture.capturing, mu, encoded=encoded),
           **{k: out[k] for k in keys[at:]}}
    if capture.feeding is not None:
        out["feeding_plan"] = capture.feeding.as_dict()
    return out


def capture_region_dict(region) -> dict:
    """A :class:`planner.capture.CaptureRegion` as the contract's ``capture_region``."""
    return {"level": None if region.level is None else float(region.level),
            "area": float(region.area),
            "saddle": None if region.saddle is None else np.asarray(region.saddle, float).tolist(),
            "arcs": [{"vertex": np.asarray(a.vertex, float).tolist(),
                      "from": np.asarray(a.start, float).tolist(),
                      "to": np.asarray(a.end, float).tolist(), "sweep": float(a.sweep)}
                     for a in region.arcs]}


def _capturing_cells(matrix, capturing, mu, *, encoded: bool = False):
    """The contract's ``capturing_cells``, every ordered pair of the matrix's poses, row by row."""
    from .types import CapturingCell

    cells = capturing.cells
    for s in matrix.poses:
        for f in matrix.poses:
            if f is s:
                continue
            cell = cells.get((s.id, f.id)) or CapturingCell(s.id, f.id)
            d = cell.as_dict(mu)
            yield _Encoded(_compact(d)) if encoded else d


def _pose(pose, table: np.ndarray) -> dict:
    """A stable pose of the report: :meth:`planner.types.Pose.as_dict` and its table frame."""
    return {**pose.as_dict(), "to_table": table.tolist()}


def _cells(matrix, mu, tables, *, encoded: bool = False):
    """The report's cells, row by row: each grasp also in its start pose's table frame.

    ``encoded``: each cell as its JSON text (:class:`_Encoded`), its intervals
    written by :func:`_intervals_json` (the bulk of a big report).
    """
    by_id = {p.id: p for p in matrix.poses}  # ids may have gaps (planner.identity.relabel)
    memo: dict = {}
    for s in matrix.poses:
        row = [matrix.cells[(s.id, f.id)] for f in matrix.poses if f is not s]
        dicts = [cell.as_dict(mu, intervals=not encoded) for cell in row]
        with_grasp = [k for k, cell in enumerate(row) if cell.grasp is not None]
        in_table = grasps_in_table(matrix.part, s, [by_id[row[k].target]
                                                    for k in with_grasp],
                                   [row[k].grasp for k in with_grasp], tables[s.id])
        for k, table in zip(with_grasp, in_table):
            dicts[k]["grasp"]["table"] = table
        if not encoded:
            yield from dicts
            continue
        for cell, d in zip(row, dicts):
            # The dict's closing brace, then the last field.
            yield _Encoded(f'{_compact(d)[:-1]},"intervals":{_intervals_json(cell.intervals, memo)}}}')


class _Encoded(str):
    """A list entry that is JSON text already (:func:`write_report` writes it as is)."""


_INTERVAL = '{"lambda":[%s,%s],"mu_required":%s,"faces":[%d,%d]}'
""":meth:`planner.types.Interval.as_dict` as text. ``%s`` of a float is its repr (the
shortest text that reads back as the same double, what json writes), also for numpy's."""


def _intervals_json(intervals, memo: dict) -> str:
    """A cell's intervals as JSON text, as ``json`` would write them, compactly.

    Several times faster than dicts through the encoder (a gear's report has 820,000
    intervals); cells that share one tuple of intervals (copied solutions) share
    the text (``memo``: id -> (intervals, text), the tuple kept alive with it).
    """
    known = memo.get(id(intervals))
    if known is not None and known[0] is intervals:
        return known[1]
    text = "[" + ",".join([_INTERVAL % iv for iv in intervals]) + "]"
    if "n" in text:  # inf or nan: no key and no finite number has an n
        raise ValueError(f"non-finite number in intervals {intervals!r:.200}")
    memo[id(intervals)] = (intervals, text)
    return text


def write_json(matrix: TransitionMatrix, mu: float | None, path,
               capture: Capture | None = None) -> int:
    """Write the report of :func:`plan_report` as JSON, atomically, streamed.

    The cells go to the file a row at a time, never all in memory as dicts or
    as text (the capturing cells too, with ``capture``). Returns the file's size
    in bytes.
    """
    with atomic_path(path) as tmp:
        with open(tmp, "w", encoding="utf-8", newline="\n") as fh, _gc_paused():
            write_report(report_fields(matrix, mu, encoded=True, capture=capture), fh)
        size = os.path.getsize(tmp)
    return size


@contextlib.contextmanager
def _gc_paused():
    """Hold the cyclic garbage collector while a report's dicts and lists are built.

    A big part's report is some 10^5 small containers, none in a cycle: each
    allocation burst would set off a collection that walks the whole heap,
    numpy and all, for nothing (about half the time of :func:`write_json`).
    """
    was_enabled = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was_enabled:
            gc.enable()


def write_report(report: dict, fh) -> None:
    """A report as JSON to the text file ``fh``: one line per field, and per list entry.

    ``indent`` would send ``json`` to its pure-Python encoder, about ten times
    slower (a part with 64 poses has 4032 cells: seconds); each line is
    written by the C encoder instead, and the file stays readable and diffs
    well, one pose, cell or plan a line. Separators are compact (no space after
    ``,`` and ``:``: a tenth of a big report). json writes floats with repr:
    full double precision, as the contract asks. A generator (the cells) is
    written as a list, entry by entry, as it yields.
    """
    fh.write("{")
    first = True
    for key, value in report.items():
        fh.write("\n" if first else ",\n")
        first = False
        name = _compact(key)
        if isinstance(value, (list, types.GeneratorType)):
            fh.write(f" {name}:[")
            sep = "\n  "
            for item in value:
                fh.write(sep)
                fh.write(item if isinstance(item, _Encoded) else _compact(item))
                sep = ",\n  "
            fh.write("]" if sep == "\n  " else "\n ]")
        else:
            fh.write(f" {name}:{_compact(value)}")
    fh.write("\n}\n")


def dumps_report(report: dict) -> str:
    """:func:`write_report` to a string."""
    out = io.StringIO()
    write_report(report, out)
    return out.getvalue()


# One for the thousands of lines of a report; compact separators.
_ENCODER = json.JSONEncoder(allow_nan=False, separators=(",", ":"))


def _compact(value) -> str:
    return _ENCODER.encode(value)


CSV_DIGITS = 6
"""Significant digits of the CSV's frictions: far below what any finger pad can tell
apart, and readable in a spreadsheet (the JSON report keeps full precision)."""


def matrix_csv(matrix: TransitionMatrix) -> str:
    """The m x m minimum friction numbers: ``-`` where no exact pivot grasp exists.

    The diagonal (a pose to itself) is empty; values are rounded to
    :data:`CSV_DIGITS` significant digits.
    """
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    ids = [p.id for p in matrix.poses]
    writer.writerow(["from\\to"] + ids)
    for i, pid in enumerate(ids):
        row = []
        for j in range(len(ids)):
            value = matrix.min_mu[i, j]
            row.append("" if i == j else "-" if not math.isfinite(value)
                       else f"{float(value):.{CSV_DIGITS}g}")
        writer.writerow([pid] + row)
    return out.getvalue()


def write_csv(matrix: TransitionMatrix, path) -> None:
    atomic_write(path, matrix_csv(matrix))


def format_mu(mu: float | None) -> str:
    return "infinite" if mu is None else f"{mu:g}"


def id_ranges(ids) -> str:
    """Pose ids compactly: ``3-64, 70, 72-75``."""
    ids = sorted(ids)
    runs, k = [], 0
    while k < len(ids):
        j = k
        while j + 1 < len(ids) and ids[j + 1] == ids[j] + 1:
            j += 1
        runs.append(str(ids[k]) if j == k else f"{ids[k]}-{ids[j]}")
        k = j + 1
    return ", ".join(runs)


WIDE_POSES = 2 * 12
"""Above this many poses the terminal gets no matrix (blocks of 12 columns would run
to thousands of lines) but, per pose, its one-grasp ways out and in; ``--csv`` has it."""


def format_table(matrix: TransitionMatrix, mu: float | None, *, mu_default: bool = False) -> str:
    """Poses and the matrix as plain text, for the terminal.

    ``mu_default``: ``mu`` is :data:`planner.types.DEFAULT_MU`, not asked for (said so).
    """
    part = matrix.part
    lines = []
    summary = part.summary()
    u = part.units
    lines.append(f"part      {summary['source'] or '(in memory)'}: {summary['triangles']} triangles, "
                 f"{summary['faces']} faces, volume {summary['volume']:.6g} {u}³")
    lines.append(f"units     {u} (every length and coordinate)")
    com = ", ".join(f"{x:.6g}" for x in part.com)
    lines.append(f"COG       ({com}) {u}{' (given)' if part.com_given else ''}")
    for note in part.notes:
        lines.append(f"note      {note}")
    lines.append(f"friction  μ = {format_mu(mu)}"
                 + (" (default; --mu to change)" if mu_default else ""))
    lines.append("")
    m = len(matrix.poses)
    wide = m > WIDE_POSES
    feasible = matrix.feasible(mu)
    planned = "planned " if matrix.removed_poses else ""
    lines.append(f"{m} {planned}stable poses (normal = direction of gravity in the part "
                 f"frame; COG height in {u})")
    lines.append("  pose  normal                   COG height  tip angle  probability"
                 + ("   out   in" if wide else "") + "  name")
    for k, p in enumerate(matrix.poses):
        n = " ".join(f"{x:+.4f}" for x in p.normal)
        prob = f"{'':11s}" if p.probability is None else f"{100 * p.probability:9.1f} %"
        line = (f"  {p.id:4d}  {n:23s}  {p.distance:10.5g}  {math.degrees(p.tip_angle):6.2f} deg"
                f"  {prob}")
        if wide:  # the row's and the column's feasible cells (the diagonal is nan: False)
            line += f"  {int(feasible[k].sum()):4d} {int(feasible[:, k].sum()):4d}"
        lines.append(f"{line}  {p.name}".rstrip())
    lines.append("  (probability: quasi-static estimate of how often a dropped part lands in the pose:")
    lines.append("   the share of all orientations its gradient-flow basin covers)")
    lines.append("  (name: the side of the part file it rests on; base = -Z)")
    for p in matrix.marginal:
        n = " ".join(f"{x:+.4f}" for x in p.normal)
        lines.append(f"  (marginal, not planned: normal {n}, COG projection on the face's edge)")
    removed = matrix.removed_poses
    if removed:
        tips = [math.degrees(p.tip_angle) for p in removed]
        limit = matrix.options.min_tip_angle
        low, high = f"{min(tips):.2f}", f"{max(tips):.2f}"
        span = f" {low}°" if low == high else f"s {low}-{high}°"
        text = (f"removed {len(removed)} poses with tip angle under {limit:g}°: "
                f"{id_ranges(p.id for p in removed)} (tip angle{span}; "
                f"{100 * matrix.removed_probability:.1f} % of drops land on them, counted as "
                "not fed)")
        lines += textwrap.wrap(text, 96, subsequent_indent="  ", break_on_hyphens=False)
    lines.append("")
    if not m:
        lines.append("no stable poses: the COG does not project inside any face of the convex hull")
        return "\n".join(lines) + "\n"
    if wide:
        lines.append(f"minimum friction matrix: {m} x {m}, too wide to print; 'out' and 'in' "
                     f"above count each")
        lines.append(f"  pose's one-grasp transitions at μ = {format_mu(mu)}. --csv OUT writes "
                     "the whole matrix,")
        lines.append("  --json OUT every grasp.")
    else:
        lines.append("minimum friction to pivot from pose (row) to pose (column)")
        lines.append("  '-' no exact pivot grasp; '*' needs more friction than μ")
        lines += _matrix_blocks(matrix, feasible)
    n_ok = int(feasible.sum())
    lines.append("")
    lines.append(f"{n_ok} of {m * (m - 1)} transitions possible in one grasp at μ = {format_mu(mu)}")
    labels = matrix.components(mu)
    n_comp = len(np.unique(labels))
    if n_comp == 1:
        lines.append("every pose can reach every other (one strongly connected component)")
    else:
        groups = [[matrix.poses[i].id for i in np.flatnonzero(labels == k)] for k in np.unique(labels)]
        lines.append(f"{n_comp} strongly connected components: "
                     + "  ".join("{" + ",".join(map(str, g)) + "}" for g in groups))
    best = matrix.feeding(mu)[0]
    lines.append(f"best feeding target: pose {best['target']} — {100 * best['reachable']:.1f} % of "
                 f"dropped parts reach it, {best['expected_grasps']:.2f} grasps on average")
    multi = [p for p in matrix.plans(mu).values() if len(p.steps) > 1]
    if multi:
        lines.append(f"{len(multi)} pairs need several grasps, e.g.:")
        for p in sorted(multi, key=lambda p: (p.start, p.goal))[:8]:
            lines.append(f"  {p.start} -> {p.goal}: via {' -> '.join(map(str, p.poses))}"
                         f" (mu {p.mu:.3f})")
    return "\n".join(lines) + "\n"


TABLE_COLUMNS = 12
"""Matrix columns per block of the terminal table (12 x 7 characters fit 100 columns)."""


def _matrix_blocks(matrix: TransitionMatrix, feasible: np.ndarray, values=None,
                   marks=None) -> list[str]:
    """The matrix as text, in blocks of :data:`TABLE_COLUMNS` target poses.

    A part with tens of poses (a disc on its rim) would otherwise print lines of
    hundreds of characters; the CSV (``--csv``) has the whole matrix in one table.
    ``values``: other (m, m) frictions to print (default ``matrix.min_mu``);
    ``marks``: (m, m) bool, cells to mark with ``+``.
    """
    width, m = 7, len(matrix.poses)
    values = matrix.min_mu if values is None else values
    lines = []
    blocks = range(0, m, TABLE_COLUMNS)
    if len(blocks) > 1:
        lines.append(f"  ({m} poses: columns in blocks of {TABLE_COLUMNS}; --csv writes the "
                     "whole matrix)")
    for start in blocks:
        cols = range(start, min(start + TABLE_COLUMNS, m))
        lines.append(" from\\to " + "".join(f"{matrix.poses[j].id:>{width}d}" for j in cols))
        for i, p in enumerate(matrix.poses):
            cells = []
            for j in cols:
                value = values[i, j]
                if i == j:
                    text = "."
                elif not math.isfinite(value):
                    text = "-"
                else:
                    text = f"{value:.3f}" + ("" if feasible[i, j] else "*")
                    if marks is not None and marks[i, j]:
                        text += "+"
                cells.append(f"{text:>{width}s}")
            lines.append(f" {p.id:7d} " + "".join(cells))
        if start + TABLE_COLUMNS < m:
            lines.append("")
    return lines


def _capturing_min_mu(matrix: TransitionMatrix, capturing) -> np.ndarray:
    """The capturing cells' least friction in the matrix's pose order (inf: none)."""
    ids = [p.id for p in matrix.poses]
    out = np.full((len(ids), len(ids)), np.inf)
    np.fill_diagonal(out, np.nan)
    for i, s in enumerate(ids):
        for j, t in enumerate(ids):
            cell = capturing.cells.get((s, t)) if i != j else None
            if cell is not None and cell.min_mu is not None:
                out[i, j] = cell.min_mu
    return out


def format_capture(matrix: TransitionMatrix, capture: Capture, mu: float | None) -> str:
    """What ``plan --capture`` adds to the terminal: capturing cells, regions, feeding."""
    m, u = len(matrix.poses), matrix.part.units
    capturing = capture.capturing
    values = _capturing_min_mu(matrix, capturing)
    with np.errstate(invalid="ignore"):  # nan on the diagonal
        by_capture = np.isfinite(values) if mu is None else values <= mu
    exact = matrix.feasible(mu).copy()
    np.fill_diagonal(exact, False)
    np.fill_diagonal(by_capture, False)
    only = by_capture & ~exact
    lines = ["", ("capturing pivots (the part swings into the target's capture region and "
                  f"settles; angular resolution {math.degrees(capturing.resolution):.3g}°, grasp "
                  f"margin {math.degrees(capturing.margin):.3g}°)")]
    lines.append(f"  at μ = {format_mu(mu)}: {int((exact | by_capture).sum())} of {m * (m - 1)} "
                 f"transitions in one grasp: {int(exact.sum())} exact, {int(by_capture.sum())} "
                 f"capturing, {int(only.sum())} only by capturing")
    if m and m <= WIDE_POSES:
        lines.append("")
        lines.append("least friction of a capturing pivot from pose (row) to pose (column)")
        lines.append("  '-' none; '*' needs more friction than μ; '+' possible at μ only by "
                     "capturing")
        lines += _matrix_blocks(matrix, by_capture | np.eye(m, dtype=bool), values, only)
        lines.append("")
        lines.append(f"capture regions (probability of landing in each pose: quasi-static basins "
                     f"and solid angles; region C(f) in steradians; level: COG height in {u})")
        lines.append("  pose       basin  solid angle  region sr  of sphere  level")
        for p in matrix.poses:
            r = capture.region_of(p.id)
            basin = "" if p.probability is None else f"{100 * p.probability:.1f} %"
            solid = "" if p.probability_solid_angle is None else \
                f"{100 * p.probability_solid_angle:.1f} %"
            area = "" if r is None else f"{r.area:9.4f}  {100 * r.area / (4 * math.pi):7.1f} %"
            level = "" if r is None else "whole sphere" if r.level is None else f"{r.level:.5g}"
            lines.append(f"  {p.id:4d}  {basin:>10s}  {solid:>11s}  {area:20s}  {level}".rstrip())
    elif m:
        lines.append("  (--json OUT writes every capturing cell and capture region)")
    plan = capture.feeding
    if plan is not None:
        grasps = (f"{plan.expected_grasps:.2f}" if math.isfinite(plan.expected_grasps)
                  else "no")
        lines.append(f"best feeding target with capturing pivots: pose {plan.target} — "
                     f"{100 * plan.share_fed:.1f} % of dropped parts reach it, {grasps} grasps on "
                     f"average ({plan.n_capturing} capturing grasps in its plans; "
                     f"pivotfeed feed for the plan)")
    return "\n".join(lines) + "\n"
