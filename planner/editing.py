"""Boolean edits of a part with manifold3d: the generic machinery.

An edit is a plain JSON-able dict, so it can live in a project file and on an
undo stack::

    {"op": "difference", "tool": {"kind": "cylinder", "radius": 2, "height": 10,
                                   "center": [1, 2, 3], "rotation": [0, 90, 0]}}

``op`` is ``"difference"``, ``"union"`` or ``"intersection"``. What a tool
``kind`` means (its fields, their validation, its solid, its preview and its
history text) belongs to one :class:`planner.plugin_api.EditTool` object per
kind; the built-ins (box, cylinder, sphere, prism, mesh) are in
``plugins/edit_tools/`` and documented there. The planner never imports them:
every function here takes ``tools`` (kind -> EditTool), which the application
gets from ``app.plugins.edit_tools()`` (``app.editing`` binds it).

Here: the op, the boolean, its error wrapping, the part's cached solid
(:func:`warm_up`) and the field checks tools share (:func:`validate_fields`).
Nothing here imports Qt.
"""
from __future__ import annotations

import math
import threading
import weakref
from typing import Mapping, Sequence

import manifold3d
import numpy as np

from .loading import PartError, make_part
from .part import Part
from .plugin_api import Field
from .types import UserError

__all__ = ["EditError", "OPS", "MAX_SEGMENTS", "validate_edit", "validate_fields",
           "apply_edit", "warm_up", "describe_edit", "part_manifold", "mesh_manifold",
           "manifold_arrays"]

OPS = ("difference", "union", "intersection")
MAX_SEGMENTS = 4096  # beyond this a tool only costs time, it looks no rounder

_OP_TYPES = {"difference": manifold3d.OpType.Subtract, "union": manifold3d.OpType.Add,
             "intersection": manifold3d.OpType.Intersect}
_SINGLE_BODY = "PivotFeed plans one part at a time"


class EditError(UserError):
    """An edit that cannot be applied: what is wrong and what to do.

    The part it was applied to is unchanged (parts are immutable).
    """


# --------------------------------------------------------------------------- validation

def validate_edit(edit, *, tools: Mapping) -> dict:
    """Check an edit and return a normalised copy (floats, lists, defaults filled in).

    Parameters
    ----------
    edit : dict
    tools : mapping of str to EditTool
        Tool kind -> the tool that validates its parameters.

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
    if not isinstance(kind, str) or kind not in tools:
        raise EditError(f"Unknown tool kind {kind!r}.", "Use one of " + ", ".join(tools)
                        + " (a plugin can add more).")
    params = tools[kind].validate(tool)
    return {"op": op, "tool": {**params, "kind": kind}}


def validate_fields(kind: str, fields: Sequence[Field], params: Mapping, *,
                    extra: Sequence[str] = ()) -> dict:
    """The generic check of a tool's parameters against its fields.

    Parameters
    ----------
    kind : str
        For the messages ("The box tool's size ...").
    fields : sequence of Field
    params : mapping
        The tool dict; ``"kind"`` and the names in ``extra`` are allowed
        besides the fields (and left to the caller to check).

    Returns
    -------
    dict
        ``kind`` and every field: floats, lists of floats, ints, the default
        where a field is missing (``None`` stays ``None`` for a field whose
        default is ``None``). ``"file"`` fields are returned as given.

    Raises
    ------
    EditError
    """
    required = [f.name for f in fields if f.required] + [n for n in extra]
    for name in required:
        if params.get(name) is None:
            raise EditError(f"The {kind} tool has no {name!r}.",
                            f"A {kind} tool needs " + ", ".join(required) + ".")
    names = [f.name for f in fields] + list(extra)
    unknown = sorted(set(params) - {"kind", *names})
    if unknown:
        raise EditError(f"Unknown field {unknown[0]!r} in the {kind} tool.",
                        f"A {kind} tool has " + ", ".join(names) + ".")
    out = {"kind": kind}
    for f in fields:
        value = params.get(f.name)
        if value is None:
            value = f.default
        out[f.name] = None if value is None else _convert(f, value, kind)
    return out


def _convert(f: Field, value, kind: str):
    if f.kind == "length":
        return _number(value, f.name, kind)
    if f.kind == "number":
        return _number(value, f.name, kind, positive=False)
    if f.kind == "count":
        return _count(value, f.name, kind, 3 if f.minimum is None else int(f.minimum),
                      MAX_SEGMENTS if f.maximum is None else int(f.maximum))
    if f.kind in ("point", "angles"):
        return _vector(value, f.name, kind)
    if f.kind == "size":
        return _vector(value, f.name, kind, positive=True)
    return value  # "file" and kinds of plugins: the tool checks them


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


def _count(value, name, kind, lo=3, hi=MAX_SEGMENTS) -> int:
    if (isinstance(value, bool) or not isinstance(value, (int, float, np.number))
            or not float(value).is_integer()):
        raise EditError(f"The {kind} tool's {name} must be a whole number, not {value!r:.60}.",
                        f"Enter the number of {name} as an integer.")
    if not lo <= value <= hi:
        raise EditError(f"The {kind} tool's {name} must be between {lo} and {hi}, "
                        f"not {int(value)}.", f"Enter between {lo} and {hi} {name}.")
    return int(value)


# --------------------------------------------------------------------------- applying

def apply_edit(part: Part, edit, meshes: Mapping[str, bytes] | None = None, *,
               tools: Mapping) -> Part:
    """Apply a boolean edit to a part and return the new part.

    Parameters
    ----------
    part : Part
    edit : dict
        See the module docstring; validated with :func:`validate_edit`.
    meshes : dict, optional
        The bytes of mesh tools, keyed by their ``sha256`` (or by ``name``).
    tools : mapping of str to EditTool
        Tool kind -> tool (``app.plugins.edit_tools()``).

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
    edit = validate_edit(edit, tools=tools)
    op, kind = edit["op"], edit["tool"]["kind"]
    solid = part_manifold(part)
    try:
        tool = tools[kind].solid(edit["tool"], part, meshes or {})
    except UserError as err:
        raise EditError(err.message, err.hint) from err
    except Exception as err:  # a tool plugin's bug must not take the planner's process down
        raise EditError(f"The {kind} tool failed to build its solid ({type(err).__name__}: "
                        f"{err}).", "Change the tool's parameters, or report the plugin's "
                        "bug.") from err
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
                         source=part.source, tol=part.tol, manifold_output=True,
                         units=part.units)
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
        part_manifold(part)
    except EditError:
        pass  # the edit itself reports it


def part_manifold(part: Part) -> manifold3d.Manifold:
    """The part as a manifold3d solid, cached per part (parts are immutable)."""
    with _MANIFOLDS_LOCK:
        solid = _MANIFOLDS.get(part)
    if solid is not None:
        return solid
    # Part vertices are already merged by make_part; Mesh64 keeps them in float64.
    solid = mesh_manifold(part.vertices, part.triangles)
    if solid.status() != manifold3d.Error.NoError:
        raise EditError(f"The part cannot be edited: the geometry kernel rejects it "
                        f"({solid.status().name}).",
                        "Repair the mesh in your CAD program and load it again.")
    with _MANIFOLDS_LOCK:
        _MANIFOLDS[part] = solid
    return solid


def mesh_manifold(vertices, triangles) -> manifold3d.Manifold:
    """A manifold3d solid of a mesh, in float64 (check its ``status()``)."""
    # Copies: nanobind refuses read-only arrays (a Part's are).
    return manifold3d.Manifold(manifold3d.Mesh64(
        vert_properties=np.array(vertices, np.float64, order="C"),
        tri_verts=np.array(triangles, np.uint64, order="C")))


def manifold_arrays(solid: manifold3d.Manifold):
    """``(vertices (n, 3) float64, triangles (k, 3) int64)`` of a solid (for previews)."""
    mesh = solid.to_mesh64()
    return (np.asarray(mesh.vert_properties, dtype=np.float64)[:, :3],
            np.asarray(mesh.tri_verts, dtype=np.int64))


# --------------------------------------------------------------------------- history text

_VERBS = {"difference": "Cut", "union": "Add", "intersection": "Intersect with"}


def describe_edit(edit, *, tools: Mapping) -> str:
    """Short text for the undo history, e.g. ``"Cut cylinder r=2 h=10 at (1, 2, 3)"``.

    The verb is the op's; the rest is the tool's ``describe``.
    """
    try:
        edit = validate_edit(edit, tools=tools)
        return f"{_VERBS[edit['op']]} {tools[edit['tool']['kind']].describe(edit['tool'])}"
    except EditError:
        return "Invalid edit"
    except Exception:  # a plugin's describe must not break the history
        return f"{_VERBS[edit['op']]} {edit['tool']['kind']}"
