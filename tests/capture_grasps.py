"""Capturing grasps with q away from the target's normal, by ray casting (for view tests).

The capturing planner (helper "capgrasp") is not needed: for a cell s -> f a
configuration q is taken on the great circle from f toward s, inside C(f), the
axis is s x q through ``com - lam q`` and the contacts are the first surface
points along it from either end (ray casting). The friction is not computed
(``mu`` = nan): these grasps are for drawing, not for planning.
"""
from __future__ import annotations

import numpy as np
import trimesh

from planner import capture
from planner.types import CaptureGrasp, CapturingCell


def _slerp(a, b, t):
    omega = np.arccos(np.clip(a @ b, -1.0, 1.0))
    return (np.sin((1 - t) * omega) * a + np.sin(t * omega) * b) / np.sin(omega)


def capture_grasp(part, poses, source, target, *, share=0.6):
    """A :class:`CapturingCell` ``source -> target`` with q inside C(f), ``share`` of
    the way from f to the region's boundary toward s; None where none is found."""
    by_id = {p.id: p for p in poses}
    s = np.asarray(by_id[source].normal, float)
    f = np.asarray(by_id[target].normal, float)
    if abs(s @ f) > 1 - 1e-6:
        return None
    region = next(r for r in capture.capture_regions(part, tuple(poses)) if r.pose == target)
    ts = np.linspace(0.0, 1.0, 201)[1:-1]
    qs = np.array([_slerp(f, s, t) for t in ts])
    inside = region.contains(qs)
    if not inside[0]:
        return None
    last = ts[np.argmin(inside)] if not inside.all() else ts[-1]
    q = _slerp(f, s, share * last)
    q /= np.linalg.norm(q)
    a = np.cross(s, q)
    a /= np.linalg.norm(a)
    mesh = trimesh.Trimesh(np.asarray(part.vertices, float), np.asarray(part.triangles),
                           process=False)
    com = np.asarray(part.com, float)
    far = 4.0 * float(part.scale)
    depth = float(np.max(-((np.asarray(part.vertices, float) - com) @ q)))
    for lam in np.linspace(0.05, 0.8, 16) * depth:
        c = com - lam * q
        hits, _, _ = mesh.ray.intersects_location([c + far * a, c - far * a], [-a, a])
        if len(hits) < 2:
            continue
        t = (hits - c) @ a
        p1, p2 = c + t.max() * a, c + t.min() * a
        if t.max() - t.min() < 1e-3 * part.scale:
            continue
        grasp = CaptureGrasp(q=q, axis=a, lam=float(lam), p1=p1, p2=p2, faces=(-1, -1),
                             mu=float("nan"))
        return CapturingCell(source, target, 0.42, grasp)
    return None
