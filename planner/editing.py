"""Boolean edits of a part with manifold3d.

An edit is a plain JSON-able dict, so it can live in a project file and on an
undo stack::

    {"op": "difference", "tool": {"kind": "cylinder", "radius": 2, "height": 10,
                                   "center": [1, 2, 3], "rotation": [0, 90, 0]}}

``op`` is ``"difference"``, ``"union"`` or ``"intersection"``. Tool kinds and
their fields (lengths in the part's units, angles in degrees, rotations are
Euler angles about the global X, then Y, then Z axis, applied about the tool's
centre):

- ``box``: ``size`` (3,), ``center`` (3,), ``rotation`` (3,)
- ``cylinder``: ``radius``, ``height``, ``center``, ``rotation``, ``segments``
  (along Z before rotation)
- ``sphere``: ``radius``, ``center``, ``segments``
- ``prism``: ``sides``, ``radius`` (circumradius), ``height``, ``center``,
  ``rotation`` (a regular polygon extruded along Z, first corner on +X)
- ``mesh``: ``name`` (file name, its suffix gives the format), ``sha256`` (of
  the file's bytes, which are passed separately), ``rotation`` (about the
  tool's bounding-box centre) and optionally ``center``: where the bounding-box
  centre goes; omitted or null keeps the file's placement.

``rotation`` defaults to ``[0, 0, 0]``, ``segments`` to 64 (cylinder) and 48
(sphere). Nothing here imports Qt.
"""
from __future__ import annotations

import hashlib
import math
import tempfile
import threading
import weakref
from pathlib import Path
from typing import Mapping, Sequence

import manifold3d
import numpy as np

from .loading import PartError, load_part, make_part
from .part import Part
from .types import UserError

__all__ = ["EditError", "OPS", "TOOL_KINDS", "validate_edit", "apply_edit", "warm_up", "describe_edit"]

OPS = ("difference", "union", "intersection")
TOOL_KINDS = ("box", "cylinder", "sphere", "prism", "mesh")

_MAX_SEGMENTS = 4096  # beyond this a tool only costs time, it looks no rounder
_DEFAULT_SEGMENTS = {"cylinder": 64, "sphere": 48}
_FIELDS = {  # kind -> (required, optional)
    "box": (("size", "center"), ("rotation",)),
    "cylinder": (("radius", "height", "center"), ("rotation", "segments")),
    "sphere": (("radius", "center"), ("segments",)),
    "prism": (("sides", "radius", "height", "center"), ("rotation",)),
    "mesh": (("name", "sha256"), ("center", "rotation")),
}
_OP_TYPES = {"difference": manifold3d.OpType.Subtract, "union": manifold3d.OpType.Add,
             "intersection": manifold3d.OpType.Intersect}
_SINGLE_BODY = "PivotFeed plans one part at a time"


class EditError(UserError):
    """An edit that cannot be applied: what is wrong and what to do.

    The part it was applied to is unchanged (parts are immutable).
    """


# --------------------------------------------------------------------------- validation

def validate_edit(edit) -> dict:
    """Check an edit and return a normalised copy (floats, lists, defaults filled in).

    Raises
    ------
    EditError
        For a missing, unknown, non-finite or non-positive field, or an unknown op or kind.
    """
    if not isinstance(edit, Mapping):
        raise EditError(f"An edit must be a dictionary, not {type(edit).__name__}.",
                        'Write it as {"op": ..., "tool": {...}}.')
    extra = sorted(set(edit) - {"op", "tool"})
    if extra:
        raise EditError(f"Unknown field {extra[0]!r} in the edit.",
                        'An edit has only "op" and "tool".')
    op = edit.get("op")
    if op not in OPS:
        raise EditError(f"Unknown edit operation {op!r}.",
                        "Use one of " + ", ".join(OPS) + ".")
    tool = edit.get("tool")
    if not isinstance(tool, Mapping):
        raise EditError("The edit has no tool." if tool is None else
                        f"The edit's tool must be a dictionary, not {type(tool).__name__}.",
                        'Give a tool such as {"kind": "box", "size": [...], "center": [...]}.')
    kind = tool.get("kind")
    if kind not in TOOL_KINDS:
        raise EditError(f"Unknown tool kind {kind!r}.", "Use one of " + ", ".join(TOOL_KINDS) + ".")
    required, optional = _FIELDS[kind]
    for name in required:
        if tool.get(name) is None:
            raise EditError(f"The {kind} tool has no {name!r}.",
                            f"A {kind} tool needs " + ", ".join(required) + ".")
    extra = sorted(set(tool) - {"kind", *required, *optional})
    if extra:
        raise EditError(f"Unknown field {extra[0]!r} in the {kind} tool.",
                        f"A {kind} tool has " + ", ".join(required + optional) + ".")

    out = {"kind": kind}
    if kind == "box":
        out["size"] = _vector(tool["size"], "size", kind, positive=True)
    if kind in ("cylinder", "sphere", "prism"):
        out["radius"] = _number(tool["radius"], "radius", kind)
    if kind in ("cylinder", "prism"):
        out["height"] = _number(tool["height"], "height", kind)
    if kind == "prism":
        out["sides"] = _count(tool["sides"], "sides", kind)
    if kind in ("cylinder", "sphere"):
        out["segments"] = _count(tool.get("segments", _DEFAULT_SEGMENTS[kind]), "segments", kind)
    if kind == "mesh":
        name, sha = tool["name"], tool["sha256"]
        if (not isinstance(name, str) or not name.strip() or len(name) > 255
                or "\x00" in name or "\\" in name or Path(name).name != name):
            raise EditError(f"The mesh tool's name must be a file name, not {name!r:.60}.",
                            "Give the tool file's base name, such as cutter.stl.")
        if not (isinstance(sha, str) and len(sha) == 64
                and all(c in "0123456789abcdef" for c in sha.lower())):
            raise EditError(f"The mesh tool's sha256 is not a SHA-256 digest: {sha!r:.80}.",
                            "Give the 64 hexadecimal digits of the file's SHA-256.")
        out["name"], out["sha256"] = name, sha.lower()
        center = tool.get("center")
        out["center"] = None if center is None else _vector(center, "center", kind)
    else:
        out["center"] = _vector(tool["center"], "center", kind)
    if kind != "sphere":
        out["rotation"] = _vector(tool.get("rotation", (0, 0, 0)), "rotation", kind)
    return {"op": op, "tool": out}


def _number(value, name, kind, *, positive=True) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise EditError(f"The {kind} tool's {name} must be a number, not {value!r:.60}.",
                        f"Enter the {name} as a number.")
    value = float(value)
    if not math.isfinite(value):
        raise EditError(f"The {kind} tool's {name} is not finite ({value}).",
                        f"Enter a finite {name}.")
    if positive and value <= 0:
        raise EditError(f"The {kind} tool's {name} must be positive, not {value:g}.",
                        f"Enter a {name} greater than zero.")
    return value


def _vector(value, name, kind, *, positive=False) -> list[float]:
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__len__") or len(value) != 3:
        raise EditError(f"The {kind} tool's {name} must be three numbers (x, y, z), "
                        f"not {value!r:.60}.", f"Enter the {name} as [x, y, z].")
    return [_number(v, name, kind, positive=positive) for v in value]


def _count(value, name, kind) -> int:
    if (isinstance(value, bool) or not isinstance(value, (int, float, np.number))
            or not float(value).is_integer()):
        raise EditError(f"The {kind} tool's {name} must be a whole number, not {value!r:.60}.",
                        f"Enter the number of {name} as an integer.")
    if not 3 <= value <= _MAX_SEGMENTS:
        raise EditError(f"The {kind} tool's {name} must be between 3 and {_MAX_SEGMENTS}, "
                        f"not {int(value)}.", f"Enter between 3 and {_MAX_SEGMENTS} {name}.")
    return int(value)


# --------------------------------------------------------------------------- applying

def apply_edit(part: Part, edit, meshes: Mapping[str, bytes] | None = None) -> Part:
    """Apply a boolean edit to a part and return the new part.

    Parameters
    ----------
    part : Part
    edit : dict
        See the module docstring; validated with :func:`validate_edit`.
    meshes : dict, optional
        The bytes of mesh tools, keyed by their ``sha256`` (or by ``name``).

    Returns
    -------
    Part
        Same ``source`` and tolerances; the COG is kept if the user gave it,
        else recomputed for uniform density.

    Raises
    ------
    EditError
        If the edit is invalid, the boolean fails, the result is empty, splits
        into several bodies, equals the part, or is refused by ``make_part``.
        ``part`` itself is never changed.
    """
    edit = validate_edit(edit)
    op, kind = edit["op"], edit["tool"]["kind"]
    solid = _part_manifold(part)
    tool = _tool_manifold(edit["tool"], meshes, part)
    try:
        result = manifold3d.Manifold.batch_boolean([solid, tool], _OP_TYPES[op])
        status = result.status()
        if status != manifold3d.Error.NoError:
            raise EditError(f"The {op} failed inside the geometry kernel ({status.name}).",
                            "Move or resize the tool slightly and try again.")
        volume = result.volume()
        bodies = [p for p in result.decompose() if p.volume() > 0] if volume > 0 else []
    except EditError:
        raise
    except Exception as err:  # manifold3d raises plain RuntimeErrors
        raise EditError(f"The {op} failed inside the geometry kernel ({err}).",
                        "Move or resize the tool slightly and try again.") from err
    if not bodies:
        if op == "difference":
            raise EditError("The difference removed the whole part.",
                            "Make the tool smaller or move it so that some of the part remains.")
        raise EditError("The intersection is empty: the tool does not overlap the part.",
                        "Move the tool so that it overlaps the part.")
    if len(bodies) > 1:
        if op == "union":
            raise EditError(f"The union gives {len(bodies)} separate bodies: the tool does not "
                            f"touch the part; {_SINGLE_BODY}.",
                            "Move the tool so that it overlaps the part.")
        what = "cut" if op == "difference" else "intersection"
        raise EditError(f"The {what} splits the part into {len(bodies)} pieces; {_SINGLE_BODY}.",
                        "Change the tool so that the part stays in one piece.")
    # A tool that misses (difference) or lies inside (union) would add a no-op to the history.
    if abs(volume - part.volume) <= part.tol.planar * max(part.volume, 0.0) and \
            result.num_tri() == part.n_triangles:
        raise EditError(f"The {op} does not change the part: the {kind} tool "
                        + ("does not touch it." if op == "difference" else
                           "lies inside it." if op == "union" else "encloses all of it."),
                        "Move or resize the tool.")
    mesh = result.to_mesh64()
    vertices = np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3]
    triangles = np.asarray(mesh.tri_verts, dtype=np.int64)
    try:
        # One body (decompose above) straight from the kernel: the quick check.
        return make_part(vertices, triangles, part.com if part.com_given else None,
                         source=part.source, tol=part.tol, manifold_output=True)
    except PartError as err:
        raise EditError(f"The result of the {op} is not a valid part: {err.message}",
                        err.hint) from err


_MANIFOLDS: "weakref.WeakKeyDictionary[Part, manifold3d.Manifold]" = weakref.WeakKeyDictionary()
_MANIFOLDS_LOCK = threading.Lock()


def warm_up(part: Part) -> None:
    """Build what the next edit of ``part`` needs (its manifold3d solid) ahead of time.

    Always from the part's own arrays, never from the boolean that made it:
    the same part must give the same edit result whatever came before.
    """
    try:
        _part_manifold(part)
    except EditError:
        pass  # the edit itself reports it


def _part_manifold(part: Part) -> manifold3d.Manifold:
    """The part as a manifold3d solid, cached per part (parts are immutable)."""
    with _MANIFOLDS_LOCK:
        solid = _MANIFOLDS.get(part)
    if solid is not None:
        return solid
    # Part vertices are already merged by make_part; Mesh64 keeps them in float64.
    # Copies: nanobind refuses the part's read-only arrays.
    solid = manifold3d.Manifold(manifold3d.Mesh64(
        vert_properties=np.array(part.vertices, np.float64, order="C"),
        tri_verts=np.array(part.triangles, np.uint64, order="C")))
    if solid.status() != manifold3d.Error.NoError:
        raise EditError(f"The part cannot be edited: the geometry kernel rejects it "
                        f"({solid.status().name}).",
                        "Repair the mesh in your CAD program and load it again.")
    with _MANIFOLDS_LOCK:
        _MANIFOLDS[part] = solid
    return solid


def _tool_manifold(tool: dict, meshes, part: Part) -> manifold3d.Manifold:
    kind = tool["kind"]
    M = manifold3d.Manifold
    if kind == "box":
        solid = M.cube(tool["size"], center=True)
    elif kind == "cylinder":
        solid = M.cylinder(tool["height"], tool["radius"], tool["radius"], tool["segments"],
                           center=True)
    elif kind == "sphere":
        solid = M.sphere(tool["radius"], tool["segments"])
    elif kind == "prism":
        section = manifold3d.CrossSection.circle(tool["radius"], tool["sides"])
        solid = M.extrude(section, tool["height"]).translate([0, 0, -tool["height"] / 2])
    else:
        return _mesh_tool(tool, meshes, part)
    if any(tool.get("rotation", (0, 0, 0))):
        solid = solid.rotate(tool["rotation"])
    return solid.translate(tool["center"])


def _mesh_tool(tool: dict, meshes, part: Part) -> manifold3d.Manifold:
    data = (meshes or {}).get(tool["sha256"])
    if data is None:
        data = (meshes or {}).get(tool["name"])
    if data is None:
        raise EditError(f"The tool mesh {tool['name']} is missing.",
                        "Load the tool file again.")
    if hashlib.sha256(data).hexdigest() != tool["sha256"]:
        raise EditError(f"The tool mesh {tool['name']} does not match its checksum.",
                        "The file changed or is damaged; load the tool file again.")
    with tempfile.TemporaryDirectory(prefix="pivotfeed-tool-") as folder:
        path = Path(folder) / tool["name"]
        path.write_bytes(data)
        try:
            tool_part = load_part(path, tol=part.tol)
        except PartError as err:
            raise EditError(f"The tool mesh {tool['name']} cannot be used: {err.message}",
                            err.hint) from err
    solid = _part_manifold(tool_part)
    lo, hi = np.asarray(tool_part.vertices).min(axis=0), np.asarray(tool_part.vertices).max(axis=0)
    middle = 0.5 * (lo + hi)
    target = middle if tool.get("center") is None else np.asarray(tool["center"])
    if any(tool.get("rotation", (0, 0, 0))):
        solid = solid.translate(-middle).rotate(tool["rotation"]).translate(target)
    elif tool.get("center") is not None:
        solid = solid.translate(target - middle)
    return solid


# --------------------------------------------------------------------------- history text

_VERBS = {"difference": "Cut", "union": "Add", "intersection": "Intersect with"}


def describe_edit(edit) -> str:
    """Short text for the undo history, e.g. ``"Cut cylinder r=2 h=10 at (1, 2, 3)"``."""
    try:
        edit = validate_edit(edit)
    except EditError:
        return "Invalid edit"
    tool = edit["tool"]
    kind = tool["kind"]
    if kind == "box":
        shape = "box " + "×".join(_g(x) for x in tool["size"])
    elif kind == "cylinder":
        shape = f"cylinder r={_g(tool['radius'])} h={_g(tool['height'])}"
    elif kind == "sphere":
        shape = f"sphere r={_g(tool['radius'])}"
    elif kind == "prism":
        shape = f"{tool['sides']}-sided prism r={_g(tool['radius'])} h={_g(tool['height'])}"
    else:
        shape = f"mesh {tool['name']}"
    text = f"{_VERBS[edit['op']]} {shape}"
    if tool.get("center") is not None:
        text += " at " + _point(tool["center"])
    if any(tool.get("rotation", (0, 0, 0))):
        text += " rotated " + _point(tool["rotation"])
    return text


def _g(x: float) -> str:
    return f"{x:.4g}"


def _point(p) -> str:
    return "(" + ", ".join(_g(x) for x in p) + ")"
