"""The report's story: one method per section, flowables in reading order."""
from __future__ import annotations

import datetime as _dt
import io
import math

import numpy as np

from planner.frames import REFERENCE, grasps_in_table, to_table
from planner.summary import FRAGILE_TIP_DEG, MARGIN, chosen_interval, summarize
from planner.types import DEFAULT_MU

from .. import scene
from .formatting import (decimals, esc, fmt_mu, hex_color, length, mu_cell, ranges, tint,
                         unit_vector, vec, volume)
from .pictures import PictureFactory

__all__ = ["Builder", "numbered_canvas", "MM"]

MM = 72.0 / 25.4  # points per millimetre


def numbered_canvas(fonts, footer: str, date: str):
    """A canvas class that writes "page i of n" once n is known (two passes
    over the saved page states, the standard reportlab recipe)."""
    from reportlab.pdfgen import canvas

    class NumberedCanvas(canvas.Canvas):
        pages = 0

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self._saved_pages = []

        def showPage(self):
            self._saved_pages.append(dict(self.__dict__))
            self._startPage()

        def save(self):
            n = len(self._saved_pages)
            NumberedCanvas.pages = n
            for state in self._saved_pages:
                self.__dict__.update(state)
                self._footer(n)
                super().showPage()
            super().save()

        def _footer(self, n):
            w, _ = self._pagesize
            self.saveState()
            self.setFont(fonts.regular, 7.5)
            self.setFillColorRGB(0.35, 0.35, 0.35)
            y = 10 * MM
            self.drawString(14 * MM, y, footer[:110])
            self.drawRightString(w - 14 * MM, y, f"page {self._pageNumber} of {n}")
            self.drawCentredString(w / 2, y - 3.5 * MM, date)
            self.restoreState()

    return NumberedCanvas


class Builder:
    """Assembles the story (list of flowables) section by section."""

    def __init__(self, matrix, mu, name, fonts, pagesize, progress, pictures, max_pictures,
                 renderer, capturing=None):
        from reportlab.lib.styles import ParagraphStyle

        self.matrix, self.mu, self.name, self.f = matrix, mu, name, fonts
        self.picture_box = PictureFactory(fonts.cond, fonts.cond_bold)
        self.part = matrix.part
        self.poses = matrix.poses
        self.m = matrix.n_poses
        self.width = pagesize[0] - 28 * MM
        self.height = pagesize[1] - 32 * MM
        self.progress = progress
        self.pictures = pictures
        self.max_pictures = max_pictures
        self.capturing = capturing  # planner.capturing.CapturingMatrix or None (not computed)
        self.rendered = 0
        self.picture_poses = 0
        self.date = _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z").strip()
        self.dec = decimals(self.part.scale)
        self.u = self.part.units  # every length is printed with it
        self.summary = summarize(matrix, mu)
        self._renderer = renderer
        self._own_renderer = False
        self._done = 0
        # One size for pose pictures (poses section and picture-matrix headers).
        self._pose_px = (330, 248) if self.m <= 24 else (220, 165)
        self._total = 6
        F = fonts
        self.st = {
            "title": ParagraphStyle("title", fontName=F.bold, fontSize=17, leading=21,
                                    spaceAfter=4),
            "h1": ParagraphStyle("h1", fontName=F.bold, fontSize=13, leading=16,
                                 spaceBefore=8, spaceAfter=5),
            "h2": ParagraphStyle("h2", fontName=F.bold, fontSize=10.5, leading=13,
                                 spaceBefore=6, spaceAfter=3),
            "body": ParagraphStyle("body", fontName=F.regular, fontSize=9, leading=12,
                                   spaceAfter=4),
            "small": ParagraphStyle("small", fontName=F.regular, fontSize=7.5, leading=9.5),
            "note": ParagraphStyle("note", fontName=F.regular, fontSize=8.5, leading=11.5,
                                   backColor="#fff6d6", borderColor="#e0b000",
                                   borderWidth=0.6, borderPadding=5, spaceBefore=6,
                                   spaceAfter=8),
            "cell": ParagraphStyle("cell", fontName=F.cond, fontSize=7.5, leading=9),
            "cellb": ParagraphStyle("cellb", fontName=F.cond_bold, fontSize=7.5, leading=9),
            "caption": ParagraphStyle("caption", fontName=F.regular, fontSize=7.5,
                                      leading=9.2, alignment=1),
            "bullet": ParagraphStyle("bullet", fontName=F.regular, fontSize=9, leading=12,
                                     leftIndent=10, bulletIndent=0, spaceAfter=2),
        }

    # -- plumbing -------------------------------------------------------------
    def step(self, text):
        self._done += 1
        if self.progress is not None:
            self.progress(min(self._done, self._total), self._total, text)

    @property
    def renderer(self):
        if self._renderer is None:
            from ..offscreen import Renderer
            self._renderer = Renderer()
            self._own_renderer = True
        return self._renderer

    def close(self):
        if self._own_renderer and self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def P(self, text, style="body"):
        from reportlab.platypus import Paragraph
        return Paragraph(text, self.st[style])

    def mu_text(self):
        return "infinite" if self.mu is None else f"{self.mu:g}"

    def _cap(self) -> int:
        """Poses 1..k covered by the picture matrix: the most whose accessible
        cells fit in ``max_pictures`` (0 or 1: no matrix)."""
        m = self.m
        if self.max_pictures is None:
            return m
        accessible = np.isfinite(self.matrix.min_mu)
        k = 0
        for kk in range(2, m + 1):
            if int(accessible[:kk, :kk].sum()) > self.max_pictures:
                break  # the count only grows with kk
            k = kk
        return k

    # -- story ----------------------------------------------------------------
    def story(self):
        # Steps: views, poses, cell pictures, matrix, grasps, plans, layout.
        k = self._cap()
        n_pic = int(np.isfinite(self.matrix.min_mu[:k, :k]).sum()) if k >= 2 else 0
        self._total = 4 + (2 + self.m + n_pic if self.pictures else 0)
        out = []
        out += self.title_block()
        out += self.summary_section()
        if self.pictures:
            out += self.views_section()
        out += self.poses_section()
        self.step("matrix")
        out += self.matrix_section()
        if self.pictures:
            out += self.pictures_section()
        self.step("grasps")
        out += self.grasps_section()
        self.step("plans")
        out += self.plans_section()
        from .capture_section import capture_section
        out += capture_section(self, self.capturing)
        out += self.assumptions_section()
        return out

    # -- sections -------------------------------------------------------------
    def criterion_text(self) -> str:
        """Which grasp criterion chose each cell's recommended grasp, in words."""
        info = getattr(self.matrix, "criterion_info", None)
        if info is None or info.id == "least-friction":
            return "least friction (the paper's criterion)"
        at = f" at {self.f.mu} = {fmt_mu(info.mu)}" if info.uses_mu and info.mu is not None else ""
        unit = f" (a length, in {self.u})" if info.unit == "length" else ""
        better = "highest" if info.higher_is_better else "lowest"
        return f"{info.name}{at}: the {better} {info.value_label}{unit}"

    def title_block(self):
        from reportlab.platypus import Spacer, Table, TableStyle
        F, part, m = self.f, self.part, self.m
        opts = self.matrix.options
        summary = part.summary()

        def opt(v):
            return "off" if v is None else f"{v:g} {self.u}"

        com = vec(part.com, self.dec)
        com_src = "given" if part.com_given else "uniform density"
        tol = part.tol.as_dict()
        tol_text = ", ".join(f"{k} {v:g}" for k, v in tol.items() if isinstance(v, (int, float)))
        tol_text += f" (relative to the {tol.get('relative_to', 'part size')})"
        rows = [
            ("Part", self.name),
            ("Date", self.date),
            ("Finger friction", f"{F.mu} = {self.mu_text()}  ("
             + ("the default; " if self.mu == DEFAULT_MU else "")
             + ("every accessible grasp counts)" if self.mu is None
                else "cells needing more are marked *)")),
            ("Recommended grasp", self.criterion_text()),
            ("Gripper limits", f"max opening {opt(opts.max_opening)}, min contact height "
                               f"{opt(opts.min_height)}, edge margin {opt(opts.edge_margin)}"),
            ("Mesh", f"{summary['triangles']} triangles, {summary['faces']} planar faces, "
                     f"size (bounding-box diagonal) {part.scale:.4g} {self.u}"),
            ("Units", f"{self.u}: every length and coordinate in this report (the part "
                      f"file's numbers, labelled; nothing is rescaled)"),
            ("Volume", volume(part.volume, self.u)),
            ("COG", f"({com}) {self.u}  {com_src}"),
            ("Stable poses", f"{m}" + (f"  (+{len(self.matrix.marginal)} marginal, not planned)"
                                       if self.matrix.marginal else "")),
            *self._removed_rows(),
            ("Cells", f"{self.summary.accessible} of {self.summary.pairs} ordered pairs have an "
                      f"exact pivot grasp; {self.summary.single} possible at {F.mu} = "
                      f"{self.mu_text()}"),
            ("Tolerances", tol_text),
            ("Planning time", f"{self.matrix.seconds:.2f} s"),
        ]
        for note in part.notes:
            rows.append(("Note", note))
        data = [[self.P(f"<b>{k}</b>", "cell"), self.P(esc(v), "cell")] for k, v in rows]
        table = Table(data, colWidths=[32 * MM, self.width - 32 * MM])
        table.setStyle(TableStyle([
            ("VALIGN", (0, 0), (-1, -1), "TOP"),
            ("LINEBELOW", (0, 0), (-1, -1), 0.25, "#cccccc"),
            ("BACKGROUND", (0, 0), (0, -1), "#f2f4f7"),
            ("TOPPADDING", (0, 0), (-1, -1), 2), ("BOTTOMPADDING", (0, 0), (-1, -1), 2),
        ]))
        note = (f"<b>Friction numbers are quasi-static minimums.</b> Each number is the least "
                f"static friction coefficient {F.mu} the finger pads must have for the grasp to "
                f"hold while gravity swings the part about the grasp axis. Choose pads with "
                f"<b>pad friction {F.ge} {MARGIN:g} {F.times} the number shown</b>: in "
                f"rigid-body simulation, 97% of cells executed at {MARGIN:g}{F.times} the planned "
                f"minimum ended in the planned pose, and all slipped at 0.6{F.times}. The swing "
                f"and the lift-off drag need 5{F.dash}25% more than the static value at a squeeze "
                f"force of 20{F.times} the part's weight, 18{F.dash}39% at 5{F.times}. Among "
                f"grasps of equal friction a larger {F.lam} (axis further from the COG) is more "
                f"robust. Poses with a tip angle under {FRAGILE_TIP_DEG:g}{F.deg} may roll off at "
                f"set-down. Lengths are in {self.u}, the part file's units.")
        return [self.P(f"PivotFeed grasp report: {esc(self.name)}", "title"),
                self.P("Exact pivot grasps for a 4-axis robot with a passively pivoting "
                       "parallel-jaw gripper (Rao, Kriegman and Goldberg).", "small"),
                Spacer(1, 4), table, self.P(note, "note")]

    def summary_section(self):
        F, s, m = self.f, self.summary, self.m
        out = [self.P("Summary", "h1")]
        if m == 0:
            out.append(self.P("The part has no stable pose: its COG does not project inside "
                              "any face of its convex hull. Nothing can be planned."))
            return out
        if m == 1:
            out.append(self.P("The part has a single stable pose: it always lands the same way "
                              "up, and no re-orientation is needed."))
            return out
        pct = 100.0 * s.single / s.pairs if s.pairs else 0.0
        items = [
            f"<b>{s.single} of {s.pairs}</b> re-orientations (ordered pairs of the {m} stable "
            f"poses) are possible with <b>one grasp</b> at {F.mu} = {self.mu_text()} "
            f"({pct:.0f}%); {s.accessible} have a grasp at some friction.",
            f"{s.multi} more need <b>several grasps</b> (set down and re-grasp in between); "
            f"<b>{s.impossible}</b> cannot be done at this friction at all.",
        ]
        if len(s.components) == 1:
            items.append("Every pose can be turned into every other (one strongly connected "
                         "component).")
        else:
            groups = "; ".join("{" + ranges(c) + "}" for c in s.components[:12])
            more = f" and {len(s.components) - 12} more" if len(s.components) > 12 else ""
            items.append(f"The poses fall into <b>{len(s.components)} groups</b> that can "
                         f"reach each other only within the group (strongly connected "
                         f"components): {groups}{more}.")
        if s.mu_all is not None and s.mu_all < 5e-4:  # prints as 0.000
            items.append("Even near-frictionless fingers connect all poses (possibly with "
                         "several grasps).")
        elif s.mu_all is None:
            items.append("No friction connects all poses: some poses can never be left or "
                         "reached by exact pivot grasps.")
        else:
            items.append(f"Friction needed to connect all poses (possibly with several grasps): "
                         f"<b>{F.mu} = {fmt_mu(s.mu_all)}</b>; with the {MARGIN:g}{F.times} "
                         f"margin, pads of {F.mu} {F.ge} {MARGIN * s.mu_all:.2f}.")
        few = "fewer than a quarter of the other poses"

        def degree_list(ids, deg):
            by = {p.id: k for k, p in enumerate(self.poses)}
            return ", ".join(f"{i} ({deg[by[i]]})" for i in ids[:20]) + (
                f" and {len(ids) - 20} more" if len(ids) > 20 else "")

        if s.hard_to_leave:
            items.append(f"<b>Hard to leave</b> (one-grasp ways out, {few}): poses "
                         f"{degree_list(s.hard_to_leave, s.out_degree)}.")
        else:
            items.append(f"No pose is hard to leave: each has at least {min(s.out_degree)} "
                         f"one-grasp ways out.")
        if s.hard_to_reach:
            items.append(f"<b>Hard to reach</b> (one-grasp ways in, {few}): poses "
                         f"{degree_list(s.hard_to_reach, s.in_degree)}.")
        else:
            items.append(f"No pose is hard to reach: each has at least {min(s.in_degree)} "
                         f"one-grasp ways in.")
        if s.fragile:
            items.append(f"<b>Fragile set-down</b> (tip angle under {FRAGILE_TIP_DEG:g}{F.deg}): "
                         f"poses {ranges(s.fragile)}.")
        from reportlab.platypus import Paragraph
        bullet = "•" if self.f.unicode else "-"
        out += [Paragraph(t, self.st["bullet"], bulletText=bullet) for t in items]
        return out

    # -- pictures -------------------------------------------------------------
    def _removed_rows(self) -> list:
        """The title block's row for the poses the tip-angle filter left out, if any."""
        removed = self.matrix.removed_poses
        if not removed:
            return []
        low, high = (f"{x:.2f}{self.f.deg}" for x in (
            min(math.degrees(p.tip_angle) for p in removed),
            max(math.degrees(p.tip_angle) for p in removed)))
        share = sum(p.probability or 0.0 for p in removed)
        text = (f"{len(removed)} with a tip angle under {self.matrix.options.min_tip_angle:g}"
                f"{self.f.deg} ({low if low == high else f'{low}-{high}'}), not planned: "
                f"poses {ranges(p.id for p in removed)}; {100 * share:.1f} % of drops land "
                f"on them and count as not fed")
        return [("Removed poses", text)]

    def _png(self, image):
        from PIL import Image
        buf = io.BytesIO()
        Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", compress_level=3)
        buf.seek(0)
        return buf.getvalue()

    def views_section(self):
        from reportlab.platypus import Table, TableStyle
        self.step("views")
        w = (self.width - 6 * MM) / 3
        h = w * 0.75
        px = (int(w / 72 * 170), int(h / 72 * 170))  # ~170 dpi on paper
        images = self.renderer.render_views(self.part, px)
        self.rendered += 3
        caps = ["Isometric", f"Top (looking down {self.f.minus}z)", "Front (looking along +y)"]
        cells = [self.picture_box(self._png(im), w, h) for im in images]
        table = Table([cells, [self.P(c, "caption") for c in caps]], colWidths=[w + 2 * MM] * 3)
        table.setStyle(TableStyle([("ALIGN", (0, 0), (-1, -1), "CENTER"),
                                   ("LEFTPADDING", (0, 0), (-1, -1), 1),
                                   ("RIGHTPADDING", (0, 0), (-1, -1), 1)]))
        return [self.P("The part (file frame)", "h1"), table]

    def _pose_pictures(self, px):
        if not hasattr(self, "_pose_png"):
            self._pose_png = {}
            for pose in self.poses:
                self._pose_png[pose.id] = self._png(self.renderer.render_pose(self.part, pose, px))
                self.rendered += 1
                self.step(f"pose {pose.id}")
        return self._pose_png

    def poses_section(self):
        from reportlab.platypus import CondPageBreak, Table, TableStyle
        F = self.f
        out = [CondPageBreak(90 * MM), self.P(f"Stable poses ({self.m})", "h1"),
               self.P("Each picture shows the part resting on the table (grey). Normal: the "
                      "direction of gravity in the part frame (the outward normal of the face "
                      "on the table). Tip angle: how far the part can tilt before it tips "
                      "off the face. The black dot is the COG.", "small")]
        if not self.m:
            return out
        per_row = 3 if self.m <= 9 else 4
        w = (self.width - per_row * 2 * MM) / per_row
        h = w * 0.75
        rows, row = [], []
        if self.pictures:
            pngs = self._pose_pictures(self._pose_px)
        for pose in self.poses:
            tip = math.degrees(pose.tip_angle)
            lines = [f"<b>Pose {pose.id}</b> {F.dash} tip angle {tip:.2f}{F.deg}"
                     + ("  <font color='#c00000'>(fragile)</font>" if tip < FRAGILE_TIP_DEG else ""),
                     *([f"<i>{esc(pose.name)}</i>"] if pose.name else []),
                     f"COG height {length(pose.distance, self.dec, self.u)}",
                     f"normal ({unit_vector(pose.normal, 4 if per_row == 3 else 3)})"]
            if pose.probability is not None:
                lines.append(f"probability {100 * pose.probability:.1f}%")
            caption = self.P("<br/>".join(lines), "caption")
            if self.pictures:
                row.append([self.picture_box(pngs[pose.id], w, h), caption])
            else:
                row.append(caption)
            if len(row) == per_row:
                rows.append(row)
                row = []
        if row:
            rows.append(row + [""] * (per_row - len(row)))
        table = Table(rows, colWidths=[w + 2 * MM] * per_row)
        table.setStyle(TableStyle([("ALIGN", (0, 0), (-1, -1), "CENTER"),
                                   ("VALIGN", (0, 0), (-1, -1), "TOP"),
                                   ("LEFTPADDING", (0, 0), (-1, -1), 1),
                                   ("RIGHTPADDING", (0, 0), (-1, -1), 1),
                                   ("BOTTOMPADDING", (0, 0), (-1, -1), 5)]))
        out.append(table)
        return out

    # -- the matrix -----------------------------------------------------------
    def matrix_section(self):
        from reportlab.platypus import (
            CondPageBreak,
            Spacer,
            Table,
            TableStyle,
        )
        F, m = self.f, self.m
        # Small matrices share the page with the poses; big ones start a page.
        out = [CondPageBreak(min(self.height, (40 + 5.5 * m) * MM)),
               self.P("Transition matrix: minimum friction", "h1"),
               self.P(f"Cell (row i, column j): the least finger friction {F.mu} of an exact "
                      f"pivot grasp that turns the part from pose i to pose j. "
                      f"{F.dash} : no exact pivot grasp at any friction (grey)."
                      + ("" if self.mu is None else
                         f" Pale with * : needs more than {F.mu} = {self.mu_text()}.")
                      + " Colours: the viridis scale below (also used on screen).", "small"),
               Spacer(1, 3), self.legend(), Spacer(1, 6)]
        if m < 2:
            return out
        feasible = self.matrix.feasible(self.mu)
        head_w = 14 * MM
        col_w = max(10.5 * MM, min(22 * MM, (self.width - head_w) / m))
        per_block = max(1, int((self.width - head_w) // col_w))
        blocks = [list(range(k, min(m, k + per_block))) for k in range(0, m, per_block)]
        font = 8 if col_w >= 12 * MM else 7.5
        for b, cols in enumerate(blocks):
            if len(blocks) > 1:
                out.append(CondPageBreak(40 * MM))
                out.append(self.P(f"Columns (to poses) {self.poses[cols[0]].id}{F.dash}"
                                  f"{self.poses[cols[-1]].id} (part {b + 1} of {len(blocks)})",
                                  "h2"))
            data = [[f"from{F.arrow}to"] + [str(self.poses[j].id) for j in cols]]
            style = [
                ("FONT", (0, 0), (-1, -1), F.cond, font),
                ("FONT", (0, 0), (-1, 0), F.cond_bold, font),
                ("FONT", (0, 0), (0, -1), F.cond_bold, font),
                ("ALIGN", (0, 0), (-1, -1), "CENTER"),
                ("VALIGN", (0, 0), (-1, -1), "MIDDLE"),
                ("BACKGROUND", (0, 0), (-1, 0), "#e9ecef"),
                ("BACKGROUND", (0, 0), (0, -1), "#e9ecef"),
                ("GRID", (0, 0), (-1, -1), 0.4, "#ffffff"),
                ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
                ("LEFTPADDING", (0, 0), (-1, -1), 1), ("RIGHTPADDING", (0, 0), (-1, -1), 1),
            ]
            for r in range(m):
                row = [str(self.poses[r].id)]
                for c, j in enumerate(cols):
                    value = self.matrix.min_mu[r, j]
                    if r == j:
                        row.append("")
                        style.append(("BACKGROUND", (c + 1, r + 1), (c + 1, r + 1), "#ffffff"))
                        continue
                    text, rgb = mu_cell(value, feasible[r, j], F.dash)
                    row.append(text)
                    style.append(("BACKGROUND", (c + 1, r + 1), (c + 1, r + 1), hex_color(rgb)))
                    style.append(("TEXTCOLOR", (c + 1, r + 1), (c + 1, r + 1),
                                  hex_color(scene.text_color(rgb))))
                data.append(row)
            table = Table(data, colWidths=[head_w] + [col_w] * len(cols), repeatRows=1,
                          hAlign="LEFT")
            table.setStyle(TableStyle(style))
            out.append(table)
            out.append(Spacer(1, 6))
        return out

    def legend(self):
        from reportlab.platypus import Table, TableStyle
        F = self.f
        ticks = list(scene.FRICTION_LEGEND)
        labels = [f"{mu:g}" for mu, _ in ticks]
        labels[-1] = f"{F.ge} {ticks[-1][0]:g}"
        data = [[f"{F.mu} min"] + labels + ["no grasp"]]
        style = [("FONT", (0, 0), (-1, -1), self.f.cond, 7.5),
                 ("ALIGN", (0, 0), (-1, -1), "CENTER"),
                 ("GRID", (1, 0), (-1, -1), 0.4, "#ffffff"),
                 ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5)]
        for k, (_, rgb) in enumerate(ticks):
            style.append(("BACKGROUND", (k + 1, 0), (k + 1, 0), hex_color(rgb)))
            style.append(("TEXTCOLOR", (k + 1, 0), (k + 1, 0), hex_color(scene.text_color(rgb))))
        style.append(("BACKGROUND", (-1, 0), (-1, 0), hex_color(scene.NO_GRASP_COLOR)))
        table = Table(data, colWidths=[16 * MM] + [13 * MM] * len(ticks) + [16 * MM],
                      hAlign="LEFT")
        table.setStyle(TableStyle(style))
        return table

    # -- Fig. 6 ---------------------------------------------------------------
    def pictures_section(self):
        from reportlab.platypus import PageBreak, Table, TableStyle
        F, m = self.f, self.m
        out = [PageBreak(), self.P("Transition pictures (the paper's Fig. 6)", "h1")]
        if m < 2:
            return out + [self.P("A single pose: nothing to show.")]
        accessible = np.isfinite(self.matrix.min_mu)
        k = self.picture_poses = self._cap()
        key = "; ".join(f"{label.replace(chr(0x2212), F.minus)} ({colour})"
                        for _, label, colour in scene.OVERLAY_LEGEND)
        intro = (f"Cell (i, j): the part in pose i (row) with the recommended grasp: {key}. "
                 f"The jaws are drawn to the part's size, not the gripper's; the arrow turns "
                 f"the way the part swings about the axis (right hand), by the swing angle. "
                 f"The number is the cell's minimum friction. The part and the jaws are drawn "
                 f"translucent and the contacts over them, so both contacts show. Column "
                 f"headers show the target pose j.")
        out.append(self.P(intro, "small"))
        if k < 2:
            out.append(self.P(
                f"<b>Picture matrix left out</b> (limit of {self.max_pictures} pictures); every "
                f"cell's grasp is given in numbers in the next section.", "note"))
            return out
        if k < m:
            out.append(self.P(
                f"<b>This part has {int(accessible.sum())} cells with a grasp; the picture "
                f"matrix is limited to {self.max_pictures} pictures and shows poses {self.poses[0].id}"
                f"{F.dash}{self.poses[k - 1].id} only</b> (rows and columns). Every cell's grasp "
                f"is given in numbers in the next section; the app shows any cell in 3-D. "
                f"Use <i>--max-pictures all</i> for the full matrix.", "note"))
        if k < 2:
            return out
        feasible = self.matrix.feasible(self.mu)
        head = 13 * MM
        min_w = 24 * MM
        n_cols = max(1, min(k, int((self.width - head) // min_w)))
        cw = min(38 * MM, (self.width - head) / n_cols)
        ch = cw * 0.8
        # Rows per page: the first page also holds the heading, the intro and
        # maybe the cap note; later pages only a one-line block heading.
        usable = self.height - 12 - ch * 0.55 - 8  # frame padding, header row
        block_head = self._height([self.P("Rows 1, columns 1 (block 1 of 2)", "h2")])
        first_rows = max(1, int((usable - self._height(out[1:]) - block_head) // ch))  # out[0]: PageBreak
        n_rows = max(1, int((usable - block_head) // ch))
        n_acc = int(accessible[:k, :k].sum())
        big = (int(cw / 72 * 200), int(ch / 72 * 200))
        # Pixels per picture: ~200 dpi for a few cells, then smaller so a big
        # matrix stays fast (render time scales with the pixel count).
        if n_acc <= 60:
            px = big
        elif n_acc <= 200:
            px = (int(cw / 72 * 140), int(ch / 72 * 140))
        else:
            px = (110, 88)
        # Headers reuse the pose pictures (drawn smaller): no extra rendering.
        pose_png = self._pose_pictures(self._pose_px)
        starts = [0] + list(range(first_rows, k, n_rows))
        row_blocks = [list(range(r, min(k, r + (first_rows if r == 0 else n_rows))))
                      for r in starts]
        col_blocks = [list(range(c, min(k, c + n_cols))) for c in range(0, k, n_cols)]
        n_blocks = len(row_blocks) * len(col_blocks)
        b = 0
        for rows in row_blocks:
            for cols in col_blocks:
                b += 1
                if b > 1:
                    out.append(PageBreak())
                if n_blocks > 1:
                    out.append(self.P(
                        f"Rows (from) {self.poses[rows[0]].id}{F.dash}{self.poses[rows[-1]].id}, "
                        f"columns (to) {self.poses[cols[0]].id}{F.dash}{self.poses[cols[-1]].id} "
                        f"(block {b} of {n_blocks})", "h2"))
                data = [[self.P(f"from{F.arrow}to", "cellb")]
                        + [self.picture_box(pose_png[self.poses[j].id], cw - 4, ch * 0.55,
                                    label=f"{self.poses[j].id}", border=False)
                           for j in cols]]
                for i in rows:
                    src = self.poses[i]
                    row = [self.picture_box(pose_png[src.id], head - 4, (head - 4) * 0.75,
                                    label=f"{src.id}", border=False)]
                    for j in cols:
                        dst = self.poses[j]
                        if i == j:
                            row.append("")
                            continue
                        cell = self.matrix.cell(src.id, dst.id)
                        value = self.matrix.min_mu[i, j]
                        if not math.isfinite(value):
                            row.append(self.picture_box(None, cw - 3, ch - 3, label=F.dash,
                                                label_rgb=scene.NO_GRASP_COLOR,
                                                empty_text="no grasp"))
                            continue
                        image = self.renderer.render_cell(self.part, self.matrix, cell, px)
                        self.rendered += 1
                        self.step(f"cell {src.id}{F.arrow}{dst.id}")
                        text = fmt_mu(value) + ("" if feasible[i, j] else "*")
                        rgb = scene.friction_color(value)
                        row.append(self.picture_box(self._png(image), cw - 3, ch - 3, label=text,
                                            label_rgb=rgb if feasible[i, j] else tint(rgb)))
                    data.append(row)
                table = Table(data, colWidths=[head] + [cw] * len(cols),
                              rowHeights=[ch * 0.55 + 4] + [ch] * len(rows), hAlign="LEFT")
                table.setStyle(TableStyle([
                    ("ALIGN", (0, 0), (-1, -1), "CENTER"),
                    ("VALIGN", (0, 0), (-1, -1), "MIDDLE"),
                    ("LEFTPADDING", (0, 0), (-1, -1), 1.5),
                    ("RIGHTPADDING", (0, 0), (-1, -1), 1.5),
                    ("TOPPADDING", (0, 0), (-1, -1), 1.5),
                    ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
                    ("LINEBELOW", (0, 0), (-1, 0), 0.6, "#888888"),
                    ("LINEAFTER", (0, 0), (0, -1), 0.6, "#888888"),
                    ("BACKGROUND", (0, 0), (-1, 0), "#f2f4f7"),
                    ("BACKGROUND", (0, 0), (0, -1), "#f2f4f7"),
                ]))
                out.append(table)
        return out

    def _height(self, flowables) -> float:
        """Height the flowables take in the frame (spaces between them included)."""
        total = 0.0
        for fl in flowables:
            _, h = fl.wrap(self.width, self.height)
            total += h + fl.getSpaceBefore() + fl.getSpaceAfter()
        return total

    # -- numbers --------------------------------------------------------------
    def grasps_section(self):
        from reportlab.platypus import CondPageBreak, PageBreak, Table, TableStyle
        F, d = self.f, self.dec
        out = [PageBreak(), self.P("Grasps in numbers", "h1"),
               self.P(f"For every cell possible at {F.mu} = {self.mu_text()}: the recommended "
                      f"grasp (least friction; among equals the most robust). Coordinates are in "
                      f"the part file's frame, lengths in {self.u}; COG = "
                      f"({vec(self.part.com, d)}) {self.u}. "
                      f"p1 is touched by the finger coming from +axis, p2 by the one from "
                      f"{F.minus}axis; the axis a is horizontal in the start pose. Height: the "
                      f"height of the grasp axis (both contacts) above the table in the start "
                      f"pose. The grasp axis "
                      f"passes through COG {F.minus} {F.lam}{F.times}f (f: the target pose's "
                      f"normal); any {F.lam} in the interval works with the same pair of faces "
                      f"and friction, the contacts then slide along the faces. Faces: the "
                      f"planner's face numbers. {F.lam} marked ! : the axis passes within 1% of "
                      f"the part size of the COG; such grasps are fragile (in simulation a "
                      f"placement error of 0.2% of the part size left the part hanging 11"
                      f"{F.dash}45{F.deg} off).", "small")]
        feasible = self.matrix.feasible(self.mu)
        u = self.u
        header = ["To", f"{F.mu} min", f"Contacts p1 / p2 (x, y, z; {u})", "Face",
                  "Axis a (unit)", f"Height\n({u})", f"{F.lam}\n({u})", f"{F.lam} interval\n({u})",
                  f"Opening\n({u})"]  # units on a second line: the columns are narrow
        widths = np.array([8, 11, 46, 9, 31, 15, 12, 27, 13], float)
        widths = widths * (self.width / MM) / widths.sum() * MM
        any_rows = False
        for i, src in enumerate(self.poses):
            listed, skipped = [], 0  # (target, cell, interval) of the cells shown
            for j, dst in enumerate(self.poses):
                if i == j:
                    continue
                cell = self.matrix.cell(src.id, dst.id)
                if not feasible[i, j]:
                    skipped += bool(cell.accessible)
                    continue
                iv = chosen_interval(cell)
                if cell.grasp is not None and iv is not None:
                    listed.append((dst, cell, iv))
            T = to_table(self.part, src)
            in_table = grasps_in_table(self.part, src, [dst for dst, _, _ in listed],
                                       [cell.grasp for _, cell, _ in listed], T)
            rows = [header]
            for (dst, cell, iv), table in zip(listed, in_table):
                g = cell.grasp
                rows.append([
                    str(dst.id), fmt_mu(cell.min_mu),
                    f"p1  {vec(g.p1, d)}\np2  {vec(g.p2, d)}",
                    f"{iv.face_p1}\n{iv.face_p2}",
                    unit_vector(g.axis, 3), f"{table['axis']['height']:.{d}f}",
                    f"{g.lam:.{d}f}" + (" !" if g.lam < 0.01 * self.part.scale else ""),
                    f"{iv.lo:.{d}f} {F.dash} {iv.hi:.{d}f}", f"{g.opening:.{d}f}",
                ])
            if len(rows) == 1 and not skipped:
                continue
            any_rows = True
            out.append(CondPageBreak(30 * MM))
            tip = math.degrees(src.tip_angle)
            out.append(self.P(f"From pose {src.id}"
                              + (f" {F.dash} {esc(src.name)}" if src.name else ""), "h2"))
            out.append(self.P(f"Tip angle {tip:.2f}{F.deg}, COG height "
                              f"{length(src.distance, d, self.u)}."
                              + (f" {skipped} more cell{'s' if skipped > 1 else ''} from this "
                                 f"pose need{'' if skipped > 1 else 's'} more friction than "
                                 f"{F.mu} = {self.mu_text()} (not listed)." if skipped else "")
                              + ("<br/>To pose " + " &middot; ".join(
                                  f"<b>{dst.id}</b>: {esc(dst.name)}" for dst, _, _ in listed)
                                 if listed and all(dst.name for dst, _, _ in listed) else ""),
                              "small"))
            if len(rows) == 1:
                continue
            table = Table(rows, colWidths=list(widths), repeatRows=1, hAlign="LEFT")
            style = [
                ("FONT", (0, 0), (-1, -1), F.cond, 7.5),
                ("LEADING", (0, 0), (-1, -1), 9),
                ("FONT", (0, 0), (-1, 0), F.cond_bold, 7.5),
                ("FONT", (0, 1), (0, -1), F.cond_bold, 7.5),
                ("VALIGN", (0, 0), (-1, -1), "MIDDLE"),
                ("ALIGN", (0, 0), (1, -1), "CENTER"),
                ("ALIGN", (3, 0), (3, -1), "CENTER"),
                ("BACKGROUND", (0, 0), (-1, 0), "#e9ecef"),
                ("LINEBELOW", (0, 0), (-1, -1), 0.25, "#bbbbbb"),
                ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
                ("LEFTPADDING", (0, 0), (-1, -1), 2), ("RIGHTPADDING", (0, 0), (-1, -1), 2),
            ]
            for r in range(1, len(rows)):
                rgb = scene.friction_color(float(rows[r][1]))
                style.append(("BACKGROUND", (1, r), (1, r), hex_color(rgb)))
                style.append(("TEXTCOLOR", (1, r), (1, r), hex_color(scene.text_color(rgb))))
            table.setStyle(TableStyle(style))
            out.append(table)
            out += self._table_frame_rows(src, T, in_table)
        if not any_rows:
            out.append(self.P(f"No cell is possible at {F.mu} = {self.mu_text()}."))
        return out

    def _table_frame_rows(self, src, T, in_table):
        """The grasps listed for ``src`` in its table frame ``T``: what a robot is taught."""
        from reportlab.platypus import Table, TableStyle

        F, d = self.f, self.dec
        k = min(d, 4)
        clean = np.where(np.abs(T[:3]) < 0.5 * 10.0 ** -k, 0.0, T[:3])  # no "-0.0000"
        matrix_text = "; ".join("[" + ", ".join(f"{x:.{k}f}" for x in row) + "]" for row in clean)
        out = [self.P(f"<b>In the table frame of pose {src.id}</b> ({esc(REFERENCE)}). "
                      f"Part file {F.arrow} table: [R | t] = {matrix_text}. Axis angle: its "
                      f"direction about z from x; swing: the part turns about the axis "
                      f"direction by this signed angle (right-hand rule) and lands on the "
                      f"target pose.", "small")]
        rows = [["To", f"Contacts p1 / p2 (x, y, z; {self.u}), table frame",
                 f"Axis height ({self.u})", "Axis angle", f"Opening ({self.u})", "Swing"]]
        for g in in_table:
            rows.append([str(g["lands_on"]), f"p1  {vec(g['p1'], d)}\np2  {vec(g['p2'], d)}",
                         f"{g['axis']['height']:.{d}f}", f"{g['axis']['angle_deg']:.1f}{F.deg}",
                         f"{g['opening']:.{d}f}", f"{g['swing_deg']:+.1f}{F.deg}"])
        widths = np.array([8, 62, 18, 16, 16, 14], float)
        widths = widths * (self.width / MM) / widths.sum() * MM
        table = Table(rows, colWidths=list(widths), repeatRows=1, hAlign="LEFT")
        table.setStyle(TableStyle([
            ("FONT", (0, 0), (-1, -1), F.cond, 7.5), ("LEADING", (0, 0), (-1, -1), 9),
            ("FONT", (0, 0), (-1, 0), F.cond_bold, 7.5),
            ("FONT", (0, 1), (0, -1), F.cond_bold, 7.5),
            ("VALIGN", (0, 0), (-1, -1), "MIDDLE"), ("ALIGN", (0, 0), (0, -1), "CENTER"),
            ("BACKGROUND", (0, 0), (-1, 0), "#e9ecef"),
            ("LINEBELOW", (0, 0), (-1, -1), 0.25, "#bbbbbb"),
            ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
            ("LEFTPADDING", (0, 0), (-1, -1), 2), ("RIGHTPADDING", (0, 0), (-1, -1), 2),
        ]))
        return out + [table]

    def plans_section(self):
        from reportlab.platypus import CondPageBreak, Table, TableStyle
        F, m = self.f, self.m
        out = [CondPageBreak(50 * MM), self.P("Plans that need several grasps", "h1")]
        if m < 2:
            return out + [self.P("None.")]
        plans = self.matrix.plans(self.mu)
        multi = sorted((p for p in plans.values() if len(p.steps) > 1),
                       key=lambda p: (p.start, p.goal))
        missing = [(s.id, g.id) for s in self.poses for g in self.poses
                   if s is not g and (s.id, g.id) not in plans]
        out.append(self.P(
            f"Shortest sequences at {F.mu} = {self.mu_text()}: fewest grasps, then least "
            f"friction (the largest single-grasp requirement along the way). The part is set "
            f"down in each intermediate pose and grasped again.", "small"))
        cap = 400
        if multi:
            rows = [["From", "To", "Grasps", "Poses on the way", f"{F.mu} needed"]]
            for p in multi[:cap]:
                rows.append([str(p.start), str(p.goal), str(len(p.steps)),
                             f" {F.arrow} ".join(map(str, p.poses)), fmt_mu(p.mu)])
            table = Table(rows, colWidths=[14 * MM, 14 * MM, 16 * MM,
                                           self.width - 66 * MM, 22 * MM],
                          repeatRows=1, hAlign="LEFT")
            table.setStyle(TableStyle([
                ("FONT", (0, 0), (-1, -1), F.cond, 8),
                ("FONT", (0, 0), (-1, 0), F.cond_bold, 8),
                ("ALIGN", (0, 0), (2, -1), "CENTER"), ("ALIGN", (4, 0), (4, -1), "CENTER"),
                ("BACKGROUND", (0, 0), (-1, 0), "#e9ecef"),
                ("LINEBELOW", (0, 0), (-1, -1), 0.25, "#bbbbbb"),
                ("TOPPADDING", (0, 0), (-1, -1), 1.5), ("BOTTOMPADDING", (0, 0), (-1, -1), 1.5),
            ]))
            out.append(table)
            if len(multi) > cap:
                out.append(self.P(f"... and {len(multi) - cap} more (all of them are in the "
                                  f"JSON export, <i>pivotfeed plan --json</i>).", "small"))
        else:
            out.append(self.P("No pair needs several grasps."))
        if missing:
            shown = ", ".join(f"{a}{F.arrow}{b}" for a, b in missing[:60])
            more = f" and {len(missing) - 60} more" if len(missing) > 60 else ""
            out.append(self.P(f"<b>Not possible at all at this friction ({len(missing)} pairs):"
                              f"</b> {shown}{more}.", "body"))
        return out

    def assumptions_section(self):
        """What the numbers rest on (planner.assumptions), in the words the JSON uses."""
        from reportlab.platypus import CondPageBreak, Paragraph

        from planner.assumptions import assumptions
        out = [CondPageBreak(40 * MM), self.P("Assumptions", "h1")]
        bullet = "•" if self.f.unicode else "-"
        for item in assumptions(self.matrix.options):
            text = esc(item["text"]).replace(" mu", f" {self.f.mu}").replace(" x ", f" {self.f.times} ")
            out.append(Paragraph(text, self.st["bullet"], bulletText=bullet))
        return out
