"""The sphere of orientations for the PDF: basins, capture regions, stable poses.

A point q of the sphere is an orientation of the part: the direction of
gravity in the part file's frame, i.e. the outward normal of the side the part
rests on. Two orthographic views of the sphere are drawn, one from the side
of the report's isometric view of the part and one from the opposite side, so
a pose's number sits beyond the face the part rests on, as seen in the part
picture.

Each pixel is coloured by the gradient-flow basin it settles into
(:func:`planner.capture.settle`): full colour inside the pose's capture region
(:func:`planner.capture.capture_regions`, the part settles there whatever
it does), paler outside it (it settles there only rolling quasi-statically).
The regions' boundary arcs, the pose markers and their numbers and a small
x/y/z triad are drawn over the raster as vector graphics (crisp, real text).
Pure numpy and reportlab: no OpenGL.
"""
from __future__ import annotations

import io
import math

import numpy as np

from planner.capture_view import POSE_COLORS, pose_color
from planner.capture_view import UNSETTLED_COLOR as UNSETTLED

from .formatting import tint

__all__ = ["POSE_COLORS", "VIEW", "SphereViews", "pose_color", "sphere_raster", "view_basis"]


VIEW = np.array([1.0, -1.3, 0.9]) / np.linalg.norm([1.0, -1.3, 0.9])
"""The report's isometric view direction (towards the camera), part file frame."""


def view_basis(direction) -> np.ndarray:
    """``(3, 3)`` rows right, up, towards the viewer, for a view along ``direction``
    with the file's +z up on the page."""
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(d)
    up = np.array([0.0, 0.0, 1.0]) - d[2] * d
    if np.linalg.norm(up) < 1e-9:
        up = np.array([0.0, 1.0, 0.0]) - d[1] * d
    up /= np.linalg.norm(up)
    return np.array([np.cross(up, d), up, d])


def _labels(part, poses, levels, q, chunk: int = 16384):
    """``(dest, in_region)`` of configurations ``q`` (n, 3): the pose each settles on
    (-1: none listed) and whether it lies in that pose's capture region. In chunks:
    the potential is a (chunk, hull vertices) product."""
    from planner.capture import potential, settle

    dest = np.empty(len(q), np.int64)
    inside = np.empty(len(q), bool)
    for k in range(0, len(q), chunk):
        part_q = q[k:k + chunk]
        d = settle(part, part_q, poses)
        level = np.array([levels.get(int(i), -np.inf) for i in d])
        dest[k:k + chunk] = d
        inside[k:k + chunk] = potential(part, part_q) < level
    return dest, inside


def sphere_raster(part, poses, regions, direction, px: int, *,
                  step: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """The visible hemisphere seen along ``direction``, ``px`` pixels across.

    Descent is followed exactly at every ``step``-th pixel; a block of pixels
    whose four corners agree (same pose, same side of the capture region's
    boundary) takes their label, the others are followed pixel by pixel. A basin
    or region narrower than ``step`` pixels that no corner sees can be missed:
    at the report's ~130 dpi, under a degree of the sphere.

    Returns
    -------
    image : (px, px, 4) uint8, RGBA (transparent outside the disk)
    dest : (px, px) int, the pose id each pixel settles on (0 outside the disk)
    """
    B = view_basis(direction)
    c = (np.arange(px) + 0.5) / px * 2.0 - 1.0
    x, y = np.meshgrid(c, -c)  # image rows go down the page
    r2 = x * x + y * y
    inside = r2 < 1.0
    z = np.sqrt(np.clip(1.0 - r2, 0.0, None))
    view = np.stack([x, y, z], axis=-1)
    q_all = view @ B  # (px, px, 3)
    # -1: descent that ends on no listed pose (the planner's label); drawn grey.
    levels = {i: (r.level if r.level is not None else np.inf) for i, r in regions.items()}
    # Label = 2 * pose + in region; -9 outside the disk, -8 not known yet.
    label = np.full((px, px), -8, np.int64)
    label[~inside] = -9
    nodes = np.unique(np.r_[np.arange(0, px, max(1, step)), px - 1])
    R, C = np.meshgrid(nodes, nodes, indexing="ij")
    at = inside[R, C]
    d, r = _labels(part, poses, levels, q_all[R[at], C[at]])
    label[R[at], C[at]] = 2 * d + r
    corner = label[R, C]
    same = ((corner[:-1, :-1] == corner[1:, :-1]) & (corner[:-1, :-1] == corner[:-1, 1:])
            & (corner[:-1, :-1] == corner[1:, 1:]) & (corner[:-1, :-1] >= -2))
    for bi, bj in zip(*np.nonzero(same)):
        r0, r1, c0, c1 = nodes[bi], nodes[bi + 1], nodes[bj], nodes[bj + 1]
        block = label[r0:r1 + 1, c0:c1 + 1]
        block[block == -8] = corner[bi, bj]
    todo = label == -8
    if todo.any():
        d, r = _labels(part, poses, levels, q_all[todo])
        label[todo] = 2 * d + r
    dest = np.where(inside, label // 2, 0)
    in_region = (label % 2 == 1) & inside
    ids = sorted({p.id for p in poses})
    out = np.ones((px, px, 3))
    out[inside] = UNSETTLED
    for i in ids:
        here = dest == i
        out[here & in_region] = pose_color(i)
        out[here & ~in_region] = tint(pose_color(i), 0.62)
    # A little Lambert shading (light from the upper left) so the disk reads as a ball.
    light = np.array([-0.35, 0.45, 0.82])
    light /= np.linalg.norm(light)
    shade = 0.80 + 0.20 * np.clip(view @ light, 0.0, 1.0)
    out[inside] *= shade[inside][:, None]
    # Basin boundaries: a thin white line where a neighbouring pixel settles elsewhere.
    edge = np.zeros((px, px), bool)
    edge[:, 1:] |= dest[:, 1:] != dest[:, :-1]
    edge[1:, :] |= dest[1:, :] != dest[:-1, :]
    out[edge & inside] = 1.0
    image = np.zeros((px, px, 4), np.uint8)
    image[..., :3] = np.round(out * 255).astype(np.uint8)
    # Soft disk edge: alpha from the distance to the rim, one pixel wide.
    rim = np.clip((1.0 - np.sqrt(r2)) * px / 2.0 + 0.5, 0.0, 1.0)
    image[..., 3] = np.round(rim * 255).astype(np.uint8)
    return image, dest


def _png(image) -> bytes:
    from PIL import Image
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(image)).save(buf, format="PNG", compress_level=3)
    return buf.getvalue()


def _flowable_class():
    from reportlab.lib.utils import ImageReader
    from reportlab.platypus import Flowable

    from .. import scene

    class SphereViews(Flowable):
        """Two sphere views side by side, each a raster with vector overlays."""

        def __init__(self, views, width, diameter, *, font, font_bold, names=("", "")):
            super().__init__()
            self.views, self.width, self.d = views, width, diameter
            self.font, self.font_bold, self.names = font, font_bold, names
            self.height = diameter + 14
            self.labelled = set()  # pose ids given a number in some view

        def wrap(self, *_):
            return self.width, self.height

        def draw(self):
            c = self.canv
            gap = (self.width - 2 * self.d) / 3
            for k, view in enumerate(self.views):
                x0 = gap + k * (self.d + gap)
                self._draw_view(c, view, x0, 14)
                c.setFont(self.font, 7.5)
                c.setFillColorRGB(0.25, 0.25, 0.25)
                c.drawCentredString(x0 + self.d / 2, 2, self.names[k])

        def _to_page(self, B, q, x0, y0):
            v = np.asarray(q, float) @ B.T
            r = self.d / 2
            return x0 + r + r * v[..., 0], y0 + r + r * v[..., 1], v[..., 2]

        def _draw_view(self, c, view, x0, y0):
            B, r = view["basis"], self.d / 2
            c.drawImage(ImageReader(io.BytesIO(view["png"])), x0, y0, self.d, self.d,
                        mask="auto")
            c.setStrokeColorRGB(0.45, 0.45, 0.45)
            c.setLineWidth(0.5)
            c.circle(x0 + r, y0 + r, r, stroke=1, fill=0)
            # Capture region boundaries: the visible parts of each arc.
            c.setStrokeColorRGB(0.12, 0.12, 0.12)
            c.setLineWidth(0.8)
            for arc in view["arcs"]:
                xs, ys, zs = self._to_page(B, arc, x0, y0)
                path, pen = c.beginPath(), False
                for xx, yy, zz in zip(xs, ys, zs):
                    if zz < 0.0:
                        pen = False
                        continue
                    if pen:
                        path.lineTo(xx, yy)
                    else:
                        path.moveTo(xx, yy)
                        pen = True
                c.drawPath(path, stroke=1, fill=0)
            # Stable poses: a dot each; a numbered disk where it fits (likeliest first).
            placed = []
            size = 7.0
            for pose_id, normal in view["poses"]:
                px, py, pz = self._to_page(B, normal, x0, y0)
                if pz < 0.02:
                    continue
                rgb = pose_color(pose_id)
                label = str(pose_id)
                w = max(2 * size, c.stringWidth(label, self.font_bold, size) + 4)
                free = all(abs(px - qx) > (w + qw) / 2 + 0.5 or abs(py - qy) > size * 2 + 0.5
                           for qx, qy, qw in placed)
                if free:
                    placed.append((px, py, w))
                    self.labelled.add(pose_id)
                    c.setFillColorRGB(*rgb)
                    c.setStrokeColorRGB(0.1, 0.1, 0.1)
                    c.setLineWidth(0.6)
                    c.roundRect(px - w / 2, py - size, w, 2 * size, size, stroke=1, fill=1)
                    c.setFillColorRGB(*scene.text_color(rgb))
                    c.setFont(self.font_bold, size + 0.5)
                    c.drawCentredString(px, py - 2.7, label)
                else:
                    c.setFillColorRGB(0.1, 0.1, 0.1)
                    c.circle(px, py, 1.3, stroke=0, fill=1)
            self._triad(c, B, x0 + 4, y0 + 4)

        def _triad(self, c, B, x, y):
            """x, y, z of the part file frame as seen in this view, bottom left."""
            length = 17.0
            c.setFont(self.font_bold, 7)
            for k, name in enumerate("xyz"):
                e = B[:, k]
                dx, dy = length * e[0], length * e[1]
                c.setStrokeColorRGB(0.3, 0.3, 0.3)
                c.setLineWidth(0.6 if e[2] >= 0 else 0.4)
                c.line(x + length, y + length, x + length + dx, y + length + dy)
                c.setFillColorRGB(0.2, 0.2, 0.2)
                n = math.hypot(dx, dy) or 1.0
                c.drawCentredString(x + length + dx + 5 * dx / n,
                                    y + length + dy + 5 * dy / n - 2.5, name)

    return SphereViews


def SphereViews(*args, **kwargs):
    return _flowable_class()(*args, **kwargs)
