"""Coulomb friction a two-finger pivot grasp needs."""
from __future__ import annotations

import numpy as np

__all__ = ["required_mu"]


def required_mu(cosines, sines):
    """Friction needed at a contact whose normal makes ``theta`` with the squeeze.

    Parameters
    ----------
    cosines : (n,) float
        ``n.a`` for the finger coming from +inf (``-n.a`` for the other): the
        cosine between the outward normal and the direction the finger pushes
        against. A contact must face its finger, so ``cosines <= 0`` needs
        infinite friction.
    sines : (n,) float
        ``|n x a|``. Passing the sine, rather than ``sqrt(1 - c^2)``, keeps a
        face square to the axis at a friction of ~1e-16 instead of ~1e-8.

    Returns
    -------
    mu : (n,) float
        ``tan(theta)``; inf where the contact does not face its finger. (The
        paper's ``|n.a| <= cos(alpha)`` has the inequality the wrong way round;
        see NOTES.md.)
    """
    c = np.asarray(cosines, dtype=float)
    facing = c > 0
    return np.where(facing, np.asarray(sines, float) / np.where(facing, c, 1.0), np.inf)
