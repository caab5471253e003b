"""What the primitive tools share: placement (centre, rotation), preview and history text."""
from __future__ import annotations

from typing import Mapping

from planner.editing import manifold_arrays, validate_fields
from planner.plugin_api import Field

__all__ = ["PrimitiveTool", "CENTER", "ROTATION", "fmt", "point"]

CENTER = Field("center", "Centre X Y Z", "point", default=(0.0, 0.0, 0.0),
               tooltip="where the tool's centre goes, in the part's frame")
ROTATION = Field("rotation", "Rotation X Y Z", "angles", default=(0.0, 0.0, 0.0),
                 required=False, tooltip="degrees about X, then Y, then Z, about the centre")


def fmt(x: float) -> str:
    return f"{x:.4g}"


def point(p) -> str:
    return "(" + ", ".join(fmt(x) for x in p) + ")"


class PrimitiveTool:
    """A solid made at the origin by :meth:`shape`, rotated, then moved to ``center``.

    Subclasses set ``kind``, ``name`` and ``fields`` in ``__init__`` and define
    ``shape(params)`` (a ``manifold3d.Manifold`` centred on the origin) and
    ``label(params)`` (the history text before the placement).
    """

    kind = ""
    name = ""

    def validate(self, params: Mapping) -> dict:
        return validate_fields(self.kind, self.fields, params)

    def solid(self, params: Mapping, part, meshes: Mapping[str, bytes]):
        solid = self.shape(params)
        if any(params.get("rotation") or (0, 0, 0)):
            solid = solid.rotate(list(params["rotation"]))
        return solid.translate(list(params["center"]))

    def preview(self, params: Mapping, part, meshes: Mapping[str, bytes]):
        return manifold_arrays(self.solid(self.validate(params), part, meshes))

    def describe(self, params: Mapping) -> str:
        text = f"{self.label(params)} at {point(params['center'])}"
        if any(params.get("rotation") or (0, 0, 0)):
            text += " rotated " + point(params["rotation"])
        return text

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
