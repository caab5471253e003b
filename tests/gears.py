"""A spur gear with a hub: a part with hundreds of stable poses.

An involute spur gear standing on a tooth tip is stable, barely: the COG
projects just inside the tip's land (tip angles of a degree or so). A gear with
``z`` teeth therefore has about 3 z such poses (the tip lands, discretised in
segments, and the hull faces bridging neighbouring tips) besides its flat sides;
issue #9's 80-tooth gear with a hub has 251. Nothing here imports ``planner``.
"""
from __future__ import annotations

import numpy as np
from manifold3d import CrossSection, Manifold

from tests.generated import to_arrays

__all__ = ["gear_profile", "spur_gear"]


def gear_profile(teeth: int = 80, module: float = 0.65, *, pressure_deg: float = 20.0,
                 flank_points: int = 60, tip_points: int = 1,
                 root_points: int = 16) -> np.ndarray:
    """(n, 2) outline of an involute spur gear, counter-clockwise, centred on the origin.

    ``flank_points`` samples each involute flank between the root (or the base
    circle) and the addendum circle, ``tip_points`` the tip land (an arc of the
    addendum circle), ``root_points`` the root arc between teeth.
    """
    r = module * teeth / 2            # pitch radius
    rb = r * np.cos(np.radians(pressure_deg))
    ra = r + module                   # addendum
    rf = r - 1.25 * module            # dedendum
    inv = lambda a: np.tan(a) - a
    alpha_a = np.arccos(rb / ra)
    # Half the tooth's angular thickness at the pitch circle, then at radius rho.
    half_pitch = np.pi / (2 * teeth) + inv(np.radians(pressure_deg))
    rho = np.linspace(max(rf, rb), ra, flank_points)
    half = half_pitch - inv(np.arccos(np.clip(rb / rho, -1, 1)))
    if rf < rb:  # a radial line below the base circle
        rho = np.concatenate([[rf], rho])
        half = np.concatenate([[half[0]], half])
    pitch = 2 * np.pi / teeth
    tip_half = half_pitch - inv(alpha_a)
    points = []
    for k in range(teeth):
        c = k * pitch
        # right flank (clockwise side) going out, the tip, left flank going in, the root
        ang = np.concatenate([c - half, c + np.linspace(-tip_half, tip_half, tip_points + 2)[1:-1],
                              (c + half)[::-1]])
        rad = np.concatenate([rho, np.full(tip_points, ra), rho[::-1]])
        root_from, root_to = c + half[0], c + pitch - half[0]
        root = np.linspace(root_from, root_to, root_points + 2)[1:-1]
        ang = np.concatenate([ang, root])
        rad = np.concatenate([rad, np.full(root_points, rf)])
        points.append(np.stack([rad * np.cos(ang), rad * np.sin(ang)], axis=1))
    return np.concatenate(points)


def spur_gear(teeth: int = 80, module: float = 0.65, *, width: float = 6.0,
              hub_radius: float = 9.0, hub_height: float = 6.0, bore: float = 4.0,
              flank_points: int = 60, segments: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """A spur gear with a hub on one side and a bore: ``(vertices, triangles)``.

    The defaults give issue #9's part: 80 teeth, 53.3 mm across the tips, about
    47k triangles, some 250 stable poses, most on tooth tips.
    """
    outline = gear_profile(teeth, module, flank_points=flank_points)
    gear = Manifold.extrude(CrossSection([outline.tolist()]), width)
    hub = Manifold.cylinder(width + hub_height, hub_radius, hub_radius, segments)
    hole = Manifold.cylinder(3 * (width + hub_height), bore, bore, segments).translate(
        (0, 0, -(width + hub_height)))
    return to_arrays((gear + hub) - hole)
