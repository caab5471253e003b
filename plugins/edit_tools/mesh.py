"""The mesh tool: a closed mesh file (its bytes travel with the edit's project)."""
from __future__ import annotations

import hashlib
import tempfile
import threading
from collections import OrderedDict
from pathlib import Path
from typing import Mapping

import manifold3d
import numpy as np

from planner.editing import EditError, manifold_arrays, mesh_manifold, validate_fields
from planner.loading import PartError, load_part
from planner.plugin_api import Field
from planner.tolerances import TOL

from ._base import ROTATION, point

__all__ = ["MeshTool"]

_CACHED_PARTS = 8  # tool files kept parsed: previews rebuild the solid on every keystroke


class MeshTool:
    """A mesh file as the tool, rotated about its bounding-box centre.

    ``center`` (optional): where the bounding-box centre goes; None keeps the
    file's placement.
    """

    def __init__(self):
        self.kind, self.name = "mesh", "Mesh file"
        self.fields = (
            Field("name", "Tool file", "file", tooltip="a closed mesh (STL, OBJ, PLY, ...)"),
            Field("center", "Centre X Y Z", "point", default=None, required=False,
                  tooltip="where the file's bounding-box centre goes; unset: where it is"),
            ROTATION)
        self._parts: OrderedDict = OrderedDict()  # (sha256, tol) -> Part
        self._lock = threading.Lock()

    def validate(self, params: Mapping) -> dict:
        out = validate_fields(self.kind, self.fields, params, extra=("sha256",))
        name, sha = params["name"], params["sha256"]
        if (not isinstance(name, str) or not name.strip() or len(name) > 255
                or "\x00" in name or "\\" in name or Path(name).name != name):
            raise EditError(f"The mesh tool's name must be a file name, not {name!r:.60}.",
                            "Give the tool file's base name, such as cutter.stl.")
        if not (isinstance(sha, str) and len(sha) == 64
                and all(c in "0123456789abcdef" for c in sha.lower())):
            raise EditError(f"The mesh tool's sha256 is not a SHA-256 digest: {sha!r:.80}.",
                            "Give the 64 hexadecimal digits of the file's SHA-256.")
        out["name"], out["sha256"] = name, sha.lower()
        return out

    def _tool_part(self, params, meshes, tol):
        data = meshes.get(params["sha256"])
        if data is None:
            data = meshes.get(params["name"])
        if data is None:
            raise EditError(f"The tool mesh {params['name']} is missing.",
                            "Load the tool file again.")
        if hashlib.sha256(data).hexdigest() != params["sha256"]:
            raise EditError(f"The tool mesh {params['name']} does not match its checksum.",
                            "The file changed or is damaged; load the tool file again.")
        # Checked above on every call: what an edit gives must not depend on what came
        # before; only the parsing is cached.
        key = (params["sha256"], tol)
        with self._lock:
            if key in self._parts:
                self._parts.move_to_end(key)
                return self._parts[key]
        with tempfile.TemporaryDirectory(prefix="pivotfeed-tool-") as folder:
            path = Path(folder) / params["name"]
            path.write_bytes(data)
            try:
                tool_part = load_part(path, tol=tol)
            except PartError as err:
                raise EditError(f"The tool mesh {params['name']} cannot be used: "
                                f"{err.message}", err.hint) from err
        with self._lock:
            self._parts[key] = tool_part
            while len(self._parts) > _CACHED_PARTS:
                self._parts.popitem(last=False)
        return tool_part

    def solid(self, params: Mapping, part, meshes: Mapping[str, bytes]):
        tool_part = self._tool_part(params, meshes, part.tol if part is not None else TOL)
        # A fresh solid from the arrays every time: manifold3d evaluates lazily and a
        # solid reused after a preview's evaluation gives a (slightly) different boolean.
        solid = mesh_manifold(tool_part.vertices, tool_part.triangles)
        if solid.status() != manifold3d.Error.NoError:
            raise EditError(f"The tool mesh {params['name']} cannot be used: the geometry "
                            f"kernel rejects it ({solid.status().name}).",
                            "Repair the tool mesh and load it again.")
        vertices = np.asarray(tool_part.vertices)
        middle = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        target = middle if params.get("center") is None else np.asarray(params["center"])
        if any(params.get("rotation") or (0, 0, 0)):
            solid = solid.translate(-middle).rotate(list(params["rotation"])).translate(target)
        elif params.get("center") is not None:
            solid = solid.translate(target - middle)
        return solid

    def preview(self, params: Mapping, part, meshes: Mapping[str, bytes]):
        return manifold_arrays(self.solid(self.validate(params), part, meshes))

    def describe(self, params: Mapping) -> str:
        text = f"mesh {params['name']}"
        if params.get("center") is not None:
            text += " at " + point(params["center"])
        if any(params.get("rotation") or (0, 0, 0)):
            text += " rotated " + point(params["rotation"])
        return text

    def __repr__(self) -> str:
        return "MeshTool()"
