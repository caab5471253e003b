"""Coulomb friction a two-finger pivot grasp needs."""
from __future__ import annotations

import numpy as np

__all__ = ["required_mu"]


def required_mu(cosines, *, zero=1e-12):
    """Friction needed at contacts whose normal makes ``arccos(cosines)`` with the squeeze.

    Parameters
    ----------
    cosines : (n,) float
        ``n.a`` for the finger coming from +inf (``-n.a`` for the other): the
        cosine between the outward normal and the direction the finger pushes
        against. A contact must face its finger, so ``cosines <= zero`` needs
        infinite friction.

    Returns
    -------
    mu : (n,) float
        ``tan(theta) = sqrt(1 - c^2) / c``; inf where the contact does not face
        its finger. (The paper's ``|n.a| <= cos(alpha)`` has the inequality the
        wrong way round; see NOTES.md.)
    """
    c = np.asarray(cosines, dtype=float)
    safe = np.where(c > zero, c, 1.0)
    mu = np.sqrt(np.clip(1.0 - safe * safe, 0.0, None)) / safe
    return np.where(c > zero, mu, np.inf)
