"""The primitive tools: box, cylinder, sphere and prism."""
from __future__ import annotations

import manifold3d

from planner.editing import MAX_SEGMENTS
from planner.plugin_api import Field

from ._base import CENTER, ROTATION, PrimitiveTool, fmt

__all__ = ["BoxTool", "CylinderTool", "SphereTool", "PrismTool"]


def _segments(default: int) -> Field:
    return Field("segments", "Segments", "count", default=default, minimum=3,
                 maximum=MAX_SEGMENTS, required=False,
                 tooltip="facets around the axis: more is rounder and slower")


class BoxTool(PrimitiveTool):
    """A box of ``size`` centred on ``center``."""

    def __init__(self):
        self.kind, self.name = "box", "Box"
        self.fields = (Field("size", "Size X Y Z", "size", default=(10.0, 10.0, 10.0)),
                       CENTER, ROTATION)

    def shape(self, params):
        return manifold3d.Manifold.cube(list(params["size"]), center=True)

    def label(self, params):
        return "box " + "×".join(fmt(x) for x in params["size"])


class CylinderTool(PrimitiveTool):
    """A cylinder along Z (before rotation), centred on ``center``."""

    def __init__(self):
        self.kind, self.name = "cylinder", "Cylinder"
        self.fields = (Field("radius", "Radius", "length", default=5.0),
                       Field("height", "Height", "length", default=10.0),
                       CENTER, ROTATION, _segments(64))

    def shape(self, params):
        r = params["radius"]
        return manifold3d.Manifold.cylinder(params["height"], r, r, params["segments"],
                                            center=True)

    def label(self, params):
        return f"cylinder r={fmt(params['radius'])} h={fmt(params['height'])}"


class SphereTool(PrimitiveTool):
    """A sphere (no rotation: it would change nothing but the facets)."""

    def __init__(self):
        self.kind, self.name = "sphere", "Sphere"
        self.fields = (Field("radius", "Radius", "length", default=5.0), CENTER,
                       _segments(48))

    def shape(self, params):
        return manifold3d.Manifold.sphere(params["radius"], params["segments"])

    def label(self, params):
        return f"sphere r={fmt(params['radius'])}"


class PrismTool(PrimitiveTool):
    """A regular polygon (first corner on +X) extruded along Z, centred on ``center``."""

    def __init__(self):
        self.kind, self.name = "prism", "Prism"
        self.fields = (Field("sides", "Sides", "count", default=6, minimum=3,
                             maximum=MAX_SEGMENTS),
                       Field("radius", "Radius", "length", default=5.0,
                             tooltip="circumradius: centre to corner"),
                       Field("height", "Height", "length", default=10.0),
                       CENTER, ROTATION)

    def shape(self, params):
        section = manifold3d.CrossSection.circle(params["radius"], params["sides"])
        return manifold3d.Manifold.extrude(section, params["height"]).translate(
            [0, 0, -params["height"] / 2])

    def label(self, params):
        return (f"{params['sides']}-sided prism r={fmt(params['radius'])} "
                f"h={fmt(params['height'])}")
