"""The report's "Capture regions and feeding" section (issue #10).

The sphere of orientations (basins, capture regions, poses), the pose
probabilities with both estimators, the capturing cells (when the report was
given them) and the feeding plan at the report's friction. The numbers come
from :mod:`.capture_data`; this module only lays them out.
"""
from __future__ import annotations

import math

import numpy as np

from .. import scene
from .capture_data import capture_facts, capture_min_mu, only_capturing
from .formatting import esc, fmt_mu, hex_color, mu_cell, percent, ranges, tint, unit_vector, vec
from .sphere import (
    POSE_COLORS,
    VIEW,
    SphereViews,
    _png,
    pose_color,
    sphere_raster,
    view_basis,
)

__all__ = ["CAPTURE_HINT", "capture_section"]

CAPTURE_HINT = "pivotfeed report PART --capture"
"""How to get a report with the capturing cells (the section says it when they are missing)."""

_MAX_GRASP_ROWS = 200  # only-capturing grasps listed in numbers
_MAX_MATRIX_POSES = 24  # above: the cells capturing changes, not the whole matrix
_MAX_CHANGED_ROWS = 400
_ESTIMATOR = {"basin": "the basin estimate", "solid_angle": "the solid-angle estimate",
              "uniform": "every pose alike (the poses carry no estimate)"}
MM = 72.0 / 25.4  # points per millimetre


def capture_section(b, capturing=None) -> list:
    """Flowables of the section for builder ``b`` (a :class:`.builder.Builder`)."""
    from reportlab.platypus import PageBreak

    facts = capture_facts(b.matrix, b.mu, capturing)
    out = [PageBreak(), b.P("Capture regions and feeding", "h1")]
    if not facts.all_poses:
        return out + [b.P("The part has no stable pose: there is nothing to capture or feed.")]
    out += _sphere(b, facts)
    out += _probabilities(b, facts)
    out += _capturing(b, facts)
    out += _feeding(b, facts)
    return out


def _name(pose) -> str:
    return f"Pose {pose.id}" + (f" {chr(0x2013)} {pose.name}" if pose.name else "")


# -- the sphere ----------------------------------------------------------------
def _sphere(b, facts) -> list:
    from reportlab.platypus import Spacer

    F = b.f
    if not b.pictures:
        return [b.P(
            "An orientation of the part is a direction of gravity in the part file's frame "
            "(a point of the sphere of orientations). Dropped at random, the part rolls "
            "downhill to a stable pose: the orientations it rolls from to a pose, slowly and "
            "without bouncing, are the pose's <b>basin</b>; those from which it ends on the "
            "pose whatever it does once released at rest are its <b>capture region</b> (Rao, "
            "Kriegman and Goldberg, Sec. 6): a capturing pivot grasp only has to swing the part "
            "into it. (The picture of the sphere is left out with the other pictures.)",
            "small")]
    out = [b.P(
        "Every orientation of the part is a point of this sphere: the direction of gravity in "
        "the part file's frame, the outward normal of the side it rests on, so each stable "
        "pose's number sits beyond the face it rests on. Dropped at random, the part rolls "
        "downhill to a stable pose: the coloured areas are the poses' <b>basins</b> (where it "
        "ends rolling slowly, without bouncing). Full colour inside the black outlines: the "
        "pose's <b>capture region</b>, from which the part ends on that pose whatever it does "
        "once released at rest (Rao, Kriegman and Goldberg, Sec. 6): a capturing pivot grasp "
        "only has to swing the part into it. Pale: the rest of the basin.", "small")]
    b.step("capture regions")
    part = b.part
    order = sorted(facts.all_poses, key=lambda p: (-facts.basin[p.id], p.id))
    gap = 6 * MM
    diameter = min((b.width - 3 * gap) / 2, 0.42 * b.height)
    px = int(diameter / 72 * 130)  # ~130 dpi: the basins' edges stay smooth
    arcs = [arc.points(max(16, int(abs(arc.sweep) / math.pi * 90)))
            for r in facts.regions.values() for arc in r.arcs]
    views = []
    for direction in (VIEW, -VIEW):
        image, _ = sphere_raster(part, facts.all_poses, facts.regions, direction, px)
        views.append({"basis": view_basis(direction), "png": _png(image), "arcs": arcs,
                      "poses": [(p.id, np.asarray(p.normal, float)) for p in order]})
    flow = SphereViews(views, b.width, diameter, font=F.cond, font_bold=F.cond_bold,
                       names=("seen from the side of the isometric view of the part",
                              "seen from the opposite side"))
    out += [Spacer(1, 4), flow]
    notes = [("A pose whose number would cover another's is a black dot; the numbers go to "
             "the likelier poses first. The x y z triad shows the part file's axes in each "
             "view.")]
    if len(order) <= len(POSE_COLORS):
        out += [Spacer(1, 4), _legend(b, sorted(order, key=lambda p: p.id))]
    else:
        notes.insert(0, "With this many poses, colours are hard to tell apart: the table "
                        "below gives each pose's colour and name.")
    out += [Spacer(1, 3), b.P(" ".join(notes), "small")]
    return out


def _legend(b, poses):
    """The pose colours with the pose names (the numbers on the sphere), two per row."""
    from reportlab.platypus import Table, TableStyle

    F, per_row = b.f, 2
    removed = {p.id for p in b.matrix.removed_poses}
    cells = [[f"{p.id}", b.P(esc(p.name or f"pose {p.id}")
                             + (" (removed, not planned)" if p.id in removed else ""), "cell")]
             for p in poses]
    rows = [[x for cell in cells[k:k + per_row] for x in cell]
            for k in range(0, len(cells), per_row)]
    if rows and len(rows[-1]) < 2 * per_row:
        rows[-1] += [""] * (2 * per_row - len(rows[-1]))
    w = b.width / per_row
    legend = Table(rows, colWidths=[8 * MM, w - 8 * MM] * per_row, hAlign="LEFT")
    style = [("FONT", (0, 0), (-1, -1), F.cond_bold, 7.5), ("ALIGN", (0, 0), (-1, -1), "LEFT"),
             ("VALIGN", (0, 0), (-1, -1), "MIDDLE"),
             ("TOPPADDING", (0, 0), (-1, -1), 1), ("BOTTOMPADDING", (0, 0), (-1, -1), 1)]
    for k, p in enumerate(poses):
        r, c = divmod(k, per_row)
        rgb = pose_color(p.id)
        style += [("BACKGROUND", (2 * c, r), (2 * c, r), hex_color(rgb)),
                  ("TEXTCOLOR", (2 * c, r), (2 * c, r), hex_color(scene.text_color(rgb))),
                  ("ALIGN", (2 * c, r), (2 * c, r), "CENTER")]
    legend.setStyle(TableStyle(style))
    return legend


# -- probabilities ---------------------------------------------------------------
def _probabilities(b, facts) -> list:
    from reportlab.platypus import CondPageBreak, Table, TableStyle

    F = b.f
    removed = {p.id for p in b.matrix.removed_poses}
    out = [CondPageBreak(60 * MM), b.P("Where a dropped part lands", "h2"), b.P(
        "Two estimates of how often a part dropped onto the table lands in each pose. "
        "<b>Basin</b> (quasi-static): the area of the pose's basin on the sphere, the share "
        "of random orientations from which the part rolls slowly to the pose; the feeding "
        "plan below uses it. <b>Solid angle</b>: the simpler estimate from the hull faces "
        "seen from the COG. They differ where a pose's basin reaches far beyond its own face. "
        "<b>Capture region</b>: its area as a share of the sphere (the larger, the less "
        "precisely a capturing grasp must swing the part). Measured frequencies, when you "
        "have them, are what to trust over both.", "small")]
    rows = [["Pose", "Name", "Basin", "Solid angle", "Difference", "Capture region"]]
    order = sorted(facts.all_poses, key=lambda p: p.id)
    for p in order:
        basin, solid = facts.basin[p.id], facts.solid[p.id]
        area = facts.regions[p.id].area / (4 * math.pi) if p.id in facts.regions else None
        rows.append([str(p.id), b.P(esc(p.name) + (" <i>(removed, not planned)</i>"
                                                  if p.id in removed else ""), "cell"),
                     percent(basin), percent(solid), _points(_shown(basin) - _shown(solid), F),
                     "-" if area is None else percent(area)])
    total_b = sum(facts.basin.values())
    total_s = sum(facts.solid.values())
    if total_b < 1 - 5e-4:
        rows.append(["", b.P("<i>no listed pose</i> (grey on the sphere: the planner's "
                             "descent ends on no stable pose)", "cell"),
                     percent(1 - total_b), "", "", ""])
        total_b = 1.0
    rows.append(["", b.P("<b>total</b>", "cell"), percent(total_b), percent(total_s), "", ""])
    widths = np.array([10, 80, 20, 20, 20, 24], float)
    widths = widths * (b.width / MM) / widths.sum() * MM
    table = Table(rows, colWidths=list(widths), repeatRows=1, hAlign="LEFT")
    style = [("FONT", (0, 0), (-1, -1), F.cond, 7.5), ("FONT", (0, 0), (-1, 0), F.cond_bold, 7.5),
             ("FONT", (0, 1), (0, -1), F.cond_bold, 7.5),
             ("ALIGN", (2, 0), (-1, -1), "RIGHT"), ("ALIGN", (0, 0), (0, -1), "CENTER"),
             ("VALIGN", (0, 0), (-1, -1), "MIDDLE"),
             ("BACKGROUND", (0, 0), (-1, 0), "#e9ecef"),
             ("LINEBELOW", (0, 0), (-1, -1), 0.25, "#bbbbbb"),
             ("LINEABOVE", (0, -1), (-1, -1), 0.6, "#888888"),
             ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5)]
    for r, p in enumerate(order, start=1):
        rgb = pose_color(p.id)
        style += [("BACKGROUND", (0, r), (0, r), hex_color(rgb)),
                  ("TEXTCOLOR", (0, r), (0, r), hex_color(scene.text_color(rgb)))]
    table.setStyle(TableStyle(style))
    out.append(table)
    return out


def _shown(share: float) -> float:
    """A share as :func:`percent` prints it (one decimal of a percent)."""
    return round(100 * share, 1) / 100


def _points(diff: float, F) -> str:
    """A difference of two shares in percentage points, signed, of the shares as
    printed (one decimal), so that the row adds up."""
    value = round(100 * diff, 1)
    if abs(value) < 0.05:
        return "0.0"
    return ("+" if value > 0 else F.minus) + f"{abs(value):.1f}"


# -- capturing cells --------------------------------------------------------------
def _capturing(b, facts) -> list:
    from reportlab.platypus import CondPageBreak, Spacer

    F = b.f
    out = [CondPageBreak(70 * MM), b.P("Capturing pivot grasps", "h2")]
    capturing = facts.capturing
    if capturing is None:
        out.append(b.P(
            f"<b>Capturing cells were not computed for this report.</b> A capturing pivot "
            f"grasp only has to swing the part into the target's capture region; it can turn "
            f"the part where no exact pivot grasp can (upside down, say), or with less "
            f"friction. To include them, write the report with "
            f"<i>{esc(CAPTURE_HINT)}</i> (the window's report includes them once its grid "
            f"has them). The feeding plan below uses exact pivot grasps only.", "note"))
        return out
    m = b.m
    new = only_capturing(b.matrix, capturing, b.mu)
    exact = b.matrix.feasible(b.mu)
    cap_mu = capture_min_mu(b.matrix, capturing)
    with np.errstate(invalid="ignore"):
        cap_ok = (np.isfinite(cap_mu) & (cap_mu <= (np.inf if b.mu is None else b.mu)))
    counts = (f"At {F.mu} = {b.mu_text()}: <b>{int(exact.sum())}</b> cells with exact pivots, "
              f"<b>{int((exact | cap_ok).sum())}</b> with exact or capturing ones, "
              f"<b>{int(new.sum())}</b> of them only with capturing.")
    search = (f"(found to an angular resolution of {math.degrees(capturing.resolution):.2g}"
              f"{F.deg}; the recommended grasp lies {math.degrees(capturing.margin):.2g}{F.deg} "
              f"inside the capture region)")
    if m <= _MAX_MATRIX_POSES:
        out.append(b.P(
            f"Cell (row i, column j): the least friction {F.mu} of a capturing pivot grasp from "
            f"pose i to pose j {search}. <b>Boxed with {_mark(F)}</b>: only capturing makes the "
            f"cell possible at {F.mu} = {b.mu_text()} (no exact grasp, or the exact one needs "
            f"more). {F.dash} : no capturing grasp; pale with * : needs more than {F.mu} = "
            f"{b.mu_text()}. {counts}", "small"))
        out += [Spacer(1, 3)] + _capture_matrix(b, cap_mu, cap_ok, new)
    else:
        out.append(b.P(
            f"With {m} poses the capturing matrix is not drawn in full: the table lists the "
            f"cells where a capturing pivot grasp {search} needs less friction than the exact "
            f"one, or exists where no exact one does; every other cell is as in the exact "
            f"matrix. {_mark(F)}: only capturing makes the cell possible at {F.mu} = "
            f"{b.mu_text()}. {counts}", "small"))
        out += [Spacer(1, 3)] + _capture_changes(b, cap_mu, cap_ok, new)
    out += _capture_grasps(b, capturing, new)
    return out


def _capture_changes(b, cap_mu, cap_ok, new) -> list:
    """The cells where capturing differs from exact (as printed), only-capturing first."""
    from reportlab.platypus import Table, TableStyle

    F = b.f
    exact_mu = b.matrix.min_mu
    exact_ok = b.matrix.feasible(b.mu)
    changed = []
    for i in range(b.m):
        for j in range(b.m):
            if i == j or not math.isfinite(cap_mu[i, j]):
                continue
            if fmt_mu(cap_mu[i, j]) != fmt_mu(exact_mu[i, j]) or new[i, j]:
                changed.append((not new[i, j], i, j))
    changed.sort()
    if not changed:
        return [b.P("No cell: capturing pivots change nothing at this resolution.", "body")]

    def shown(value, ok):
        return F.dash if not math.isfinite(value) else fmt_mu(value) + ("" if ok else "*")

    rows = [["From", "To", f"Exact {F.mu} min", f"Capturing {F.mu} min", ""]]
    for _, i, j in changed[:_MAX_CHANGED_ROWS]:
        rows.append([str(b.poses[i].id), str(b.poses[j].id),
                     shown(exact_mu[i, j], exact_ok[i, j]), shown(cap_mu[i, j], cap_ok[i, j]),
                     _mark(F) if new[i, j] else ""])
    table = Table(rows, colWidths=[16 * MM, 16 * MM, 26 * MM, 26 * MM, 8 * MM], repeatRows=1,
                  hAlign="LEFT")
    style = [("FONT", (0, 0), (-1, -1), F.cond, 7.5), ("FONT", (0, 0), (-1, 0), F.cond_bold, 7.5),
             ("ALIGN", (0, 0), (-1, -1), "CENTER"), ("BACKGROUND", (0, 0), (-1, 0), "#e9ecef"),
             ("LINEBELOW", (0, 0), (-1, -1), 0.25, "#bbbbbb"),
             ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5)]
    for r, (_, i, j) in enumerate(changed[:_MAX_CHANGED_ROWS], start=1):
        for col, value, ok in ((2, exact_mu[i, j], exact_ok[i, j]), (3, cap_mu[i, j], cap_ok[i, j])):
            rgb = scene.friction_color(value if math.isfinite(value) else None)
            rgb = rgb if ok or not math.isfinite(value) else tint(rgb)
            style += [("BACKGROUND", (col, r), (col, r), hex_color(rgb)),
                      ("TEXTCOLOR", (col, r), (col, r), hex_color(scene.text_color(rgb)))]
    table.setStyle(TableStyle(style))
    out = [table]
    if len(changed) > _MAX_CHANGED_ROWS:
        out.append(b.P(f"... and {len(changed) - _MAX_CHANGED_ROWS} more (all of them are in "
                       f"the JSON export, <i>pivotfeed plan --capture --json</i>).", "small"))
    return out


def _mark(F) -> str:
    return "\u25c6" if F.unicode else "#"


def _capture_matrix(b, cap_mu, cap_ok, new) -> list:
    from reportlab.platypus import CondPageBreak, Spacer, Table, TableStyle

    F, m = b.f, b.m
    if m < 2:
        return []
    head_w = 14 * MM
    col_w = max(10.5 * MM, min(22 * MM, (b.width - head_w) / m))
    per_block = max(1, int((b.width - head_w) // col_w))
    blocks = [list(range(k, min(m, k + per_block))) for k in range(0, m, per_block)]
    font = 8 if col_w >= 12 * MM else 7.5
    out = []
    for n, cols in enumerate(blocks):
        if len(blocks) > 1:
            out.append(CondPageBreak(40 * MM))
            out.append(b.P(f"Columns (to poses) {b.poses[cols[0]].id}{F.dash}"
                           f"{b.poses[cols[-1]].id} (part {n + 1} of {len(blocks)})", "h2"))
        data = [[f"from{F.arrow}to"] + [str(b.poses[j].id) for j in cols]]
        style = [("FONT", (0, 0), (-1, -1), F.cond, font),
                 ("FONT", (0, 0), (-1, 0), F.cond_bold, font),
                 ("FONT", (0, 0), (0, -1), F.cond_bold, font),
                 ("ALIGN", (0, 0), (-1, -1), "CENTER"), ("VALIGN", (0, 0), (-1, -1), "MIDDLE"),
                 ("BACKGROUND", (0, 0), (-1, 0), "#e9ecef"),
                 ("BACKGROUND", (0, 0), (0, -1), "#e9ecef"),
                 ("GRID", (0, 0), (-1, -1), 0.4, "#ffffff"),
                 ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
                 ("LEFTPADDING", (0, 0), (-1, -1), 1), ("RIGHTPADDING", (0, 0), (-1, -1), 1)]
        boxes = []
        for r in range(m):
            row = [str(b.poses[r].id)]
            for c, j in enumerate(cols):
                at = (c + 1, r + 1)
                if r == j:
                    row.append("")
                    style.append(("BACKGROUND", at, at, "#ffffff"))
                    continue
                text, rgb = mu_cell(cap_mu[r, j], cap_ok[r, j], F.dash)
                if new[r, j]:
                    text += f" {_mark(F)}"
                    boxes.append(("BOX", at, at, 1.4, "#d62728"))
                row.append(text)
                style.append(("BACKGROUND", at, at, hex_color(rgb)))
                style.append(("TEXTCOLOR", at, at, hex_color(scene.text_color(rgb))))
            data.append(row)
        table = Table(data, colWidths=[head_w] + [col_w] * len(cols), repeatRows=1,
                      hAlign="LEFT")
        table.setStyle(TableStyle(style + boxes))  # boxes last: over the white grid
        out += [table, Spacer(1, 6)]
    return out


def _capture_grasps(b, capturing, new) -> list:
    from reportlab.platypus import Table, TableStyle

    F, d, u = b.f, b.dec, b.u
    cells = [capturing.cell(b.poses[i].id, b.poses[j].id)
             for i, j in zip(*np.nonzero(new))]
    cells = [c for c in cells if c.grasp is not None]
    if not cells:
        return []
    out = [b.P(
        f"<b>The grasps only capturing makes possible</b>, in the part file's frame (lengths "
        f"in {u}). q: the direction of gravity after the swing (inside the target's capture "
        f"region); the axis a = s {F.times} q / |s {F.times} q| passes through COG {F.minus} "
        f"{F.lam}{F.times}q; p1 is touched by the finger from +axis, p2 by the one from "
        f"{F.minus}axis. {F.mu} grasp: what the recommended grasp needs (a little over the "
        f"cell's minimum: it keeps clear of the region's edge).", "small")]
    header = ["From", "To", f"{F.mu} min", f"{F.mu} grasp", "q (unit)", "Axis a (unit)",
              f"{F.lam} ({u})", f"Contacts p1 / p2 (x, y, z; {u})", f"Opening ({u})"]
    rows = [header]
    for c in cells[:_MAX_GRASP_ROWS]:
        g = c.grasp
        rows.append([str(c.source), str(c.target), fmt_mu(c.min_mu), fmt_mu(g.mu),
                     unit_vector(g.q, 3), unit_vector(g.axis, 3), f"{g.lam:.{d}f}",
                     f"p1  {vec(g.p1, d)}\np2  {vec(g.p2, d)}", f"{g.opening:.{d}f}"])
    widths = np.array([7, 7, 10, 10, 30, 30, 11, 46, 11], float)
    widths = widths * (b.width / MM) / widths.sum() * MM
    table = Table(rows, colWidths=list(widths), repeatRows=1, hAlign="LEFT")
    table.setStyle(TableStyle([
        ("FONT", (0, 0), (-1, -1), F.cond, 7.5), ("LEADING", (0, 0), (-1, -1), 9),
        ("FONT", (0, 0), (-1, 0), F.cond_bold, 7.5), ("FONT", (0, 1), (1, -1), F.cond_bold, 7.5),
        ("VALIGN", (0, 0), (-1, -1), "MIDDLE"), ("ALIGN", (0, 0), (3, -1), "CENTER"),
        ("BACKGROUND", (0, 0), (-1, 0), "#e9ecef"),
        ("LINEBELOW", (0, 0), (-1, -1), 0.25, "#bbbbbb"),
        ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
        ("LEFTPADDING", (0, 0), (-1, -1), 2), ("RIGHTPADDING", (0, 0), (-1, -1), 2)]))
    out.append(table)
    if len(cells) > _MAX_GRASP_ROWS:
        out.append(b.P(f"... and {len(cells) - _MAX_GRASP_ROWS} more (all of them are in the "
                       f"JSON export, <i>pivotfeed plan --capture --json</i>).", "small"))
    return out


# -- feeding -------------------------------------------------------------------------
def feeding_lines(b, plan) -> list[tuple[int, str, str, str]]:
    """Per start pose of ``plan``: (pose id, probability, grasps, the steps in words)."""
    F = b.f
    out = []
    for start in plan.starts:
        pid = getattr(start.pose, "id", start.pose)
        if start.steps is None:
            grasps, steps = F.dash, "cannot be fed at this friction"
        elif not start.steps:
            grasps, steps = "0", "already on the target"
        else:
            grasps = str(len(start.steps))
            steps = "; ".join(f"{s.source}{F.arrow}{s.target} {s.kind} "
                              f"({F.mu} {fmt_mu(s.mu)})" for s in start.steps)
        out.append((int(pid), percent(start.probability), grasps, steps))
    return out


def _feeding(b, facts) -> list:
    from reportlab.platypus import CondPageBreak, Spacer, Table, TableStyle

    F = b.f
    out = [CondPageBreak(60 * MM), b.P("Feeding plan", "h2")]
    plans = facts.plans
    kinds = "exact and capturing" if facts.capturing is not None else "exact"
    if not plans:
        return out + [b.P("No pose is planned: nothing to feed.")]
    best = plans[0]
    by_id = {p.id: p for p in facts.all_poses}
    target = by_id.get(best.target)
    unfed = best.share_unfed
    out.append(b.P(
        f"A feeder drops parts at random and turns each into one target pose with {kinds} "
        f"pivot grasps at {F.mu} = {b.mu_text()} (fewest grasps, then least friction). "
        f"<b>Best target: pose {best.target}</b>"
        + (f" ({esc(target.name)})" if target is not None and target.name else "")
        + f": <b>{percent(best.share_fed)}</b> of the parts can be fed, with "
        f"<b>{_grasps(best.expected_grasps)}</b> grasps per fed part on average"
        + (f"; {percent(unfed)} cannot be fed" if unfed > 5e-4 else "")
        + f". Probabilities: {_ESTIMATOR.get(best.estimator, esc(best.estimator))}.", "body"))
    last = f"Grasps to pose {best.target} (kind, friction needed)"
    rows = [["Start pose", "Name", "Probability", "Grasps", last]]
    for pid, prob, grasps, steps in feeding_lines(b, best):
        pose = by_id.get(pid)
        rows.append([str(pid), b.P(esc(pose.name if pose is not None else ""), "cell"), prob,
                     grasps, b.P(esc(steps), "cell")])
    widths = np.array([14, 62, 17, 13, 74], float)
    widths = widths * (b.width / MM) / widths.sum() * MM
    table = Table(rows, colWidths=list(widths), repeatRows=1, hAlign="LEFT")
    table.setStyle(TableStyle([
        ("FONT", (0, 0), (-1, -1), F.cond, 7.5), ("FONT", (0, 0), (-1, 0), F.cond_bold, 7.5),
        ("FONT", (0, 1), (0, -1), F.cond_bold, 7.5),
        ("ALIGN", (0, 0), (0, -1), "CENTER"), ("ALIGN", (2, 0), (3, -1), "CENTER"),
        ("VALIGN", (0, 0), (-1, -1), "MIDDLE"), ("BACKGROUND", (0, 0), (-1, 0), "#e9ecef"),
        ("LINEBELOW", (0, 0), (-1, -1), 0.25, "#bbbbbb"),
        ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5)]))
    out += [table, Spacer(1, 4)]
    if len(plans) > 1:
        out.append(b.P("Other targets, best first (share fed, grasps per fed part): "
                       + "; ".join(f"pose {pl.target}: {percent(pl.share_fed)}, "
                                   f"{_grasps(pl.expected_grasps)}" for pl in plans[1:8])
                       + (f"; and {len(plans) - 8} more" if len(plans) > 8 else "") + ".",
                       "small"))
    removed = b.matrix.removed_poses
    if removed:
        out.append(b.P(f"Parts landing on the removed poses ({ranges(p.id for p in removed)}) "
                       f"count as not fed.", "small"))
    return out


def _grasps(value) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.2f}"
