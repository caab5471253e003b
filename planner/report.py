"""Plan reports: the JSON contract (``pivotfeed.plan/1``), CSV, and text tables."""
from __future__ import annotations

import contextlib
import csv
import gc
import io
import json
import math

import numpy as np

from .fileio import atomic_write
from .frames import REFERENCE, grasps_in_table, to_table
from .transitions import TransitionMatrix

__all__ = ["plan_report", "write_json", "dumps_report", "write_csv", "format_table", "format_mu"]

FORMAT = "pivotfeed.plan/1"


def plan_report(matrix: TransitionMatrix, mu: float | None) -> dict:
    """The report of ``CONTRACT-plan-json.md``, plus a few extra fields.

    Extra fields: ``units`` (of every length and coordinate, also ``part.units``:
    a label of the part file's numbers, :mod:`planner.units`), ``marginal_poses``, ``options``, ``components`` (strongly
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
    """
    part = matrix.part
    plans = matrix.plans(mu)
    labels = matrix.components(mu)
    tables = {p.id: to_table(part, p) for p in matrix.poses}
    report = {
        "format": FORMAT,
        "units": part.units,
        "part": part.summary(),
        "mu": mu,
        "stable_poses": [{**p.as_dict(), "to_table": tables[p.id].tolist()}
                         for p in matrix.poses],
        "cells": _cells(matrix, mu, tables),
        "table_frame": REFERENCE,
        "tolerances": part.tol.as_dict(),
        "marginal_poses": [p.as_dict() for p in matrix.marginal],
        "options": matrix.options.as_dict(),
        "components": [[matrix.poses[i].id for i in np.flatnonzero(labels == k)]
                       for k in np.unique(labels)],
        "plans": [p.as_dict() for key, p in sorted(plans.items()) if len(p.steps) > 1],
        "feeding": matrix.feeding(mu),
        "generator": "pivotfeed",
        "criterion": matrix.criterion_info.as_dict(),
    }
    report["part"]["com_given"] = part.com_given
    report["part"]["notes"] = list(part.notes)
    return report


def _cells(matrix, mu, tables) -> list[dict]:
    """The report's cells, row by row: each grasp also in its start pose's table frame."""
    out = []
    by_id = {p.id: p for p in matrix.poses}  # ids may have gaps (planner.identity.relabel)
    for s in matrix.poses:
        row = [matrix.cells[(s.id, f.id)] for f in matrix.poses if f is not s]
        dicts = [cell.as_dict(mu) for cell in row]
        with_grasp = [k for k, cell in enumerate(row) if cell.grasp is not None]
        in_table = grasps_in_table(matrix.part, s, [by_id[row[k].target]
                                                    for k in with_grasp],
                                   [row[k].grasp for k in with_grasp], tables[s.id])
        for k, table in zip(with_grasp, in_table):
            dicts[k]["grasp"]["table"] = table
        out += dicts
    return out


def write_json(matrix: TransitionMatrix, mu: float | None, path) -> None:
    """Write :func:`plan_report` as JSON, atomically."""
    with _gc_paused():
        text = dumps_report(plan_report(matrix, mu))
    atomic_write(path, text)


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


def dumps_report(report: dict) -> str:
    """A report as JSON text: one line per field, and per entry of a list field.

    ``indent`` would send ``json`` to its pure-Python encoder, about ten times
    slower (a part with 64 poses has 4032 cells: seconds); each line is
    written by the C encoder instead, and the file stays readable and diffs
    well, one pose, cell or plan a line. json writes floats with repr: full
    double precision, as the contract asks.
    """
    lines = []
    for key, value in report.items():
        name = json.dumps(key)
        if isinstance(value, list) and value:
            items = ",\n".join("  " + _compact(item) for item in value)
            lines.append(f" {name}: [\n{items}\n ]")
        else:
            lines.append(f" {name}: {_compact(value)}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


_ENCODER = json.JSONEncoder(allow_nan=False)  # one for the thousands of lines of a report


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


def format_table(matrix: TransitionMatrix, mu: float | None) -> str:
    """Poses and the matrix as plain text, for the terminal."""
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
    lines.append(f"friction  mu = {format_mu(mu)}")
    lines.append("")
    lines.append(f"{len(matrix.poses)} stable poses (normal = direction of gravity in the part "
                 f"frame; COG height in {u})")
    lines.append("  pose  normal                   COG height  tip angle  probability  name")
    for p in matrix.poses:
        n = " ".join(f"{x:+.4f}" for x in p.normal)
        prob = f"{'':11s}" if p.probability is None else f"{100 * p.probability:9.1f} %"
        lines.append(f"  {p.id:4d}  {n:23s}  {p.distance:10.5g}  {math.degrees(p.tip_angle):6.2f} deg"
                     f"  {prob}  {p.name}".rstrip())
    lines.append("  (probability: quasi-static estimate of how often a dropped part lands in the pose)")
    lines.append("  (name: the side of the part file it rests on; base = -Z)")
    for p in matrix.marginal:
        n = " ".join(f"{x:+.4f}" for x in p.normal)
        lines.append(f"  (marginal, not planned: normal {n}, COG projection on the face's edge)")
    lines.append("")
    m = len(matrix.poses)
    if not m:
        lines.append("no stable poses: the COG does not project inside any face of the convex hull")
        return "\n".join(lines) + "\n"
    feasible = matrix.feasible(mu)
    lines.append("minimum friction to pivot from pose (row) to pose (column)")
    lines.append("  '-' no exact pivot grasp; '*' needs more friction than mu")
    lines += _matrix_blocks(matrix, feasible)
    n_ok = int(feasible.sum())
    lines.append("")
    lines.append(f"{n_ok} of {m * (m - 1)} transitions possible in one grasp at mu = {format_mu(mu)}")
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
                 f"dropped parts can be brought to it, {best['expected_grasps']:.2f} grasps on average")
    multi = [p for p in matrix.plans(mu).values() if len(p.steps) > 1]
    if multi:
        lines.append(f"{len(multi)} pairs need several grasps, e.g.:")
        for p in sorted(multi, key=lambda p: (p.start, p.goal))[:8]:
            lines.append(f"  {p.start} -> {p.goal}: via {' -> '.join(map(str, p.poses))}"
                         f" (mu {p.mu:.3f})")
    return "\n".join(lines) + "\n"


TABLE_COLUMNS = 12
"""Matrix columns per block of the terminal table (12 x 7 characters fit 100 columns)."""


def _matrix_blocks(matrix: TransitionMatrix, feasible: np.ndarray) -> list[str]:
    """The matrix as text, in blocks of :data:`TABLE_COLUMNS` target poses.

    A part with tens of poses (a disc on its rim) would otherwise print lines of
    hundreds of characters; the CSV (``--csv``) has the whole matrix in one table.
    """
    width, m = 7, len(matrix.poses)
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
                value = matrix.min_mu[i, j]
                if i == j:
                    text = "."
                elif not math.isfinite(value):
                    text = "-"
                else:
                    text = f"{value:.3f}" + ("" if feasible[i, j] else "*")
                cells.append(f"{text:>{width}s}")
            lines.append(f" {p.id:7d} " + "".join(cells))
        if start + TABLE_COLUMNS < m:
            lines.append("")
    return lines
