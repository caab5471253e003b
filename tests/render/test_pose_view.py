"""Pose pictures: a standing part is seen so that its poses differ; the contact shows."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from manifold3d import CrossSection

import planner
from app.render import offscreen, scene

SIZE = (160, 120)


@pytest.fixture(scope="module")
def renderer():
    r = offscreen.Renderer(SIZE)
    yield r
    r.close()


def _disc_with_notch():
    """A 24-gon disc (radius 1, thickness 0.25) with a notch cut in its face: its rim
    poses are alike but the notch turns with the pose."""
    angles = np.linspace(0, 2 * np.pi, 24, endpoint=False)
    disc = CrossSection([np.column_stack([np.cos(angles), np.sin(angles)])]).extrude(0.25)
    notch = CrossSection.square((0.3, 0.3)).translate((0.3, -0.15)).extrude(0.1).translate(
        (0, 0, 0.2))
    mesh = (disc - notch).to_mesh64()
    tm = trimesh.Trimesh(np.asarray(mesh.vert_properties)[:, :3], np.asarray(mesh.tri_verts))
    tm.merge_vertices()
    return planner.make_part(tm.vertices, tm.faces)


def _orange(image):
    return (image[..., 0] > 200) & (image[..., 1] > 100) & (image[..., 1] < 190) & (
        image[..., 2] < 80)


def _differing(a, b) -> int:
    """Pixels that differ clearly between two pictures."""
    return int((np.abs(a.astype(int) - b).max(axis=2) > 40).sum())


def test_rim_poses_are_drawn_differently_with_the_contact(renderer, monkeypatch):
    part = _disc_with_notch()
    rim = [p for p in planner.stable_poses(part) if abs(p.normal[2]) < 1e-6]
    assert len(rim) >= 20
    images = [renderer.render_pose(part, p, SIZE) for p in rim[:6]]
    for image in images:
        assert _orange(image).sum() > 5  # the contact outline shows
    # Every pair of rim pictures differs (the notch has turned) ...
    pairs = [(a, b) for a in range(len(images)) for b in range(a + 1, len(images))]
    new = [_differing(images[a], images[b]) for a, b in pairs]
    # ... far more than with the old fixed iso camera, which drew near copies.
    monkeypatch.setattr(offscreen, "_pose_view", lambda world, T: offscreen._ISO)
    old_images = [renderer.render_pose(part, p, SIZE) for p in rim[:6]]
    old = [_differing(old_images[a], old_images[b]) for a, b in pairs]
    assert min(new) > 40, new
    assert min(new) > 3 * max(1, min(old)), (new, old)


def test_standing_part_is_seen_across_its_thin_side():
    part = _disc_with_notch()
    pose = next(p for p in planner.stable_poses(part) if abs(p.normal[2]) < 1e-6)
    T = scene.pose_transform(part, pose)
    world = np.asarray(part.vertices) @ T[:3, :3].T + T[:3, 3]
    view = offscreen._pose_view(world, T)
    axis = T[:3, :3] @ np.array([0.0, 0.0, 1.0])  # the disc's axis, horizontal here
    horizontal = view[:2] / np.linalg.norm(view[:2])
    # 20 degrees round from the axis, 20 degrees up.
    assert abs(horizontal @ axis[:2]) == pytest.approx(np.cos(np.radians(20)), abs=0.02)
    assert np.degrees(np.arcsin(view[2])) == pytest.approx(20, abs=0.5)


def test_contact_outline_surrounds_the_contact():
    box = trimesh.creation.box((1, 2, 3))
    part = planner.make_part(box.vertices, box.faces)
    pose = planner.stable_poses(part)[0]
    T = scene.pose_transform(part, pose)
    world = np.asarray(part.vertices) @ T[:3, :3].T + T[:3, 3]
    segments = offscreen._contact_outline(world, part.scale)
    touching = world[np.abs(world[:, 2]) < 1e-9][:, :2]
    ring = segments[:, 0, :2]
    # Each corner of the contact face lies inside the grown outline.
    from matplotlib.path import Path as MplPath
    assert MplPath(ring).contains_points(touching).all()
