"""What the planner's numbers rest on, said once for the PDF, the JSON and the window.

Every friction number and every grasp PivotFeed reports comes from the paper's
quasi-static model (Rao, Kriegman and Goldberg); a designer or an integrator must
be able to read which idealisations that means, and where the advice on top of it
(the pad margin) comes from.
"""
from __future__ import annotations

from .summary import FRAGILE_TIP_DEG, MARGIN

__all__ = ["assumptions"]


def assumptions(options=None) -> list[dict]:
    """The assumptions behind a plan, as ``[{"id": ..., "text": ...}, ...]``.

    Parameters
    ----------
    options : GripperOptions or None
        The limits planned with; a limit that is set adds what it assumes about
        the fingers.

    Returns
    -------
    list of dict
        In reading order; ``id`` is stable (for scripts), ``text`` one sentence
        or two, in plain words, with no markup.
    """
    out = [
        ("rigid", "The part, the fingers and the table are rigid; the part has the stated "
                  "centre of gravity (uniform density unless a COG is given)."),
        ("point-contacts", "Each finger touches the part at a single point (point contacts, "
                           "no pad area, no finger radius); a contact on an edge or a vertex "
                           "only is not counted as a grasp."),
        ("coulomb", "Friction is Coulomb friction with one static coefficient at both "
                    "contacts: a contact holds while the angle between its surface normal "
                    "and the grasp axis is within the friction cone, tan(angle) <= mu. The "
                    "numbers are the least such mu; they do not depend on the units or on "
                    "the squeeze force."),
        ("quasi-static", "The swing is quasi-static: the part turns about the grasp axis "
                         "until its COG hangs directly below it, with no overshoot, and is "
                         "set down onto the target face without bouncing."),
        ("stable-poses", "A pose is stable when the COG projects strictly inside a face of "
                         "the convex hull; the part settles into the pose whose face it is "
                         "set down on. Pose probabilities are quasi-static estimates (the area "
                         "of each pose's gradient-flow basin: the part rolls without inertia "
                         "from a random orientation), not measured drops. A capturing pivot "
                         "relies on the same model: released inside the target's capture "
                         "region, the part settles on the target under any dissipative "
                         "motion."),
        ("pad-margin", f"The advice to choose pads with friction >= {MARGIN:g} x the number "
                       f"comes from rigid-body simulation (MuJoCo, 14 parts) at a squeeze "
                       f"force of 20 x the part's weight: at {MARGIN:g} x the planned "
                       f"minimum 97% of cells ended in the planned pose, at 0.6 x all "
                       f"slipped; the swing and the lift-off needed 5-25% more than the "
                       f"static value at that squeeze, 18-39% at 5 x the weight. A lighter "
                       f"squeeze needs a larger margin."),
        ("small-lambda", "A grasp axis close to the COG (small lambda) is fragile: in "
                         "simulation a placement error of 0.2% of the part's size left the part "
                         "hanging 11-45 degrees off. Among grasps of equal friction prefer a "
                         "larger lambda."),
        ("fragile", f"Poses with a tip angle under {FRAGILE_TIP_DEG:g} degrees rolled off at "
                    f"set-down in simulation; treat them as unreliable targets."),
    ]
    if options is not None:
        if options.edge_margin is not None:
            out.append(("edge-margin", "The edge margin stands for the finger's contact "
                                       "patch and placement error: contacts closer than it "
                                       "to an edge of their face are not used."))
        if options.min_height is not None:
            out.append(("min-height", "The minimum contact height is the fingers' clearance "
                                      "above the table in the start pose (finger tips are "
                                      "taken as points at the contacts)."))
        if options.max_opening is not None:
            out.append(("max-opening", "The maximum opening is compared with the distance "
                                       "between the two contact points (fingers of zero "
                                       "thickness)."))
    return [{"id": key, "text": text} for key, text in out]
