"""What a PivotFeed plugin implements: importers, exporters, grasp criteria, edit tools.

A plugin is an object registered under one of four entry-point groups
(``pivotfeed.importers``, ``pivotfeed.exporters``, ``pivotfeed.grasp_criteria``,
``pivotfeed.edit_tools``); ``app.plugins`` finds and loads them. The built-ins in
``plugins/`` are registered the same way and are the examples to copy.

Everything here is Qt-free: plugins run in the window, in the planner's process
and on the command line alike. A plugin may use ``planner`` and ``app.render``,
never ``app.gui`` or ``app.service``.

Example, a complete importer plugin (``pyproject.toml`` of its package)::

    [project.entry-points."pivotfeed.importers"]
    xyz = "my_plugin:XyzImporter"

    # my_plugin.py
    import numpy as np
    from planner import make_part

    class XyzImporter:
        id, name, suffixes = "xyz", "Point-and-face text", (".xyz",)

        def load(self, path, *, com=None):
            data = np.loadtxt(path)
            return make_part(data[:8], data[8:].astype(int), com, source=path.name)
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Protocol, Sequence, runtime_checkable

import numpy as np

__all__ = ["GROUPS", "Importer", "Exporter", "GraspCriterion", "EditTool", "Field",
           "grasp_at"]

GROUPS = {
    "importers": "pivotfeed.importers",
    "exporters": "pivotfeed.exporters",
    "grasp_criteria": "pivotfeed.grasp_criteria",
    "edit_tools": "pivotfeed.edit_tools",
}
"""Extension point -> entry-point group."""


@runtime_checkable
class Importer(Protocol):
    """Reads a part from a file, by suffix.

    ``load`` returns a :class:`planner.Part` (use :func:`planner.make_part`,
    which checks and repairs the mesh) or raises :class:`planner.PartError`
    with a message and a hint.
    """

    id: str
    name: str
    suffixes: tuple[str, ...]  # lower case, with the dot: (".stl",)

    def load(self, path: Path, *, com=None): ...


@runtime_checkable
class Exporter(Protocol):
    """Writes a part, a plan or a report to a file, by suffix.

    ``subject`` is ``"mesh"`` (``export(part, path)``), ``"plan"``
    (``export(matrix, path, mu=...)``) or ``"report"`` (``export(matrix, path,
    mu=..., part_name=..., progress=...)``; the built-in PDF exporter also takes
    ``paper``, ``pictures`` and ``max_pictures``). ``export`` raises
    :class:`planner.types.UserError` for what the user can fix, ``OSError`` for
    a file that cannot be written. It may return a dict of facts about what it
    wrote (the PDF exporter: ``pages``, ``pictures``, ``picture_poses``), which
    the command line prints; None is fine.
    """

    id: str
    name: str
    suffixes: tuple[str, ...]
    subject: str

    def export(self, obj, path: Path, **options) -> dict | None: ...


@runtime_checkable
class GraspCriterion(Protocol):
    """Decides the recommended grasp of a cell and what the grid colours.

    ``choose(part, cell, mu)`` returns one of the cell's grasps (usually
    :func:`grasp_at` on one of ``cell.intervals``) or None when no grasp meets
    the criterion at friction ``mu`` (None: infinite). ``value(cell, grasp)``
    is the number shown in the cell; ``higher_is_better`` says which way the
    colour scale runs. ``uses_mu`` is True when the choice depends on ``mu``
    (then ``mu`` is part of a cell's cache key).

    The id names the choice: the planner caches re-picked cells under it, and
    it treats the id ``"least-friction"`` as the paper's choice, which it
    computes itself without calling ``choose``. Optional attribute ``unit``:
    ``"length"`` when ``value`` is a length in the part's units, ``""`` (the
    default) for a pure number; legends and reports say it. A grasp near an
    end of an interval should keep :data:`planner.criteria.EDGE_INSET` of its
    width away from it (at the end the contact lies on a face edge).
    """

    id: str
    name: str
    description: str
    value_label: str  # what value() measures, for legends and reports: "friction", "λ width"
    higher_is_better: bool
    uses_mu: bool

    def choose(self, part, cell, mu: float | None): ...

    def value(self, part, cell, grasp) -> float: ...


@dataclass(frozen=True)
class Field:
    """One parameter of an edit tool, enough to build its form and validate it.

    ``kind`` is ``"length"`` (a positive number in the part's units), ``"number"``,
    ``"count"`` (an integer), ``"point"`` (3 numbers, the part's units),
    ``"size"`` (3 positive lengths), ``"angles"`` (3 angles in degrees, about
    X then Y then Z) or ``"file"`` (a mesh file: the edit panel puts the file's
    base name under the field's name and its SHA-256 under ``"sha256"``; the
    bytes reach ``solid`` in ``meshes``, keyed by that digest).

    An optional field (``required=False``) with ``default=None`` gets a check
    box in the form; unchecked, the edit holds None. Generic validation of
    fields: :func:`planner.editing.validate_fields`.
    """

    name: str
    label: str
    kind: str
    default: Any = None
    minimum: float | None = None
    maximum: float | None = None
    required: bool = True
    tooltip: str = ""


@runtime_checkable
class EditTool(Protocol):
    """One kind of boolean tool (box, cylinder, ...): one object owns all of it.

    - ``fields``: the parameters, in form order (the edit panel builds its form
      from them).
    - ``validate(params)``: a normalised copy (floats, defaults filled in), or
      :class:`planner.editing.EditError` with a message and a hint
      (:func:`planner.editing.validate_fields` does it for plain fields).
    - ``solid(params, part, meshes)``: a ``manifold3d.Manifold`` in the part's
      frame; ``meshes`` maps sha256 -> bytes for tools that embed a file.
    - ``preview(params, part, meshes)``: ``(vertices (n, 3), triangles (k, 3))``
      the viewport draws while the user edits: the solid's own mesh, so the
      preview and the boolean can never disagree.
    - ``describe(params)``: the history text ("box 10×5×2 at (0, 0, 1)"); the
      op's verb ("Cut") is put before it.

    ``params`` is the edit's ``tool`` dict (with ``"kind"``); ``solid`` and
    ``describe`` get it validated, ``preview`` as the form has it (validate it
    first: an ``EditError`` there just hides the preview). ``part`` may be None in a
    preview before a part is open.
    """

    kind: str
    name: str
    fields: tuple[Field, ...]

    def validate(self, params: Mapping) -> dict: ...

    def solid(self, params: Mapping, part, meshes: Mapping[str, bytes]): ...

    def preview(self, params: Mapping, part, meshes: Mapping[str, bytes]): ...

    def describe(self, params: Mapping) -> str: ...


def grasp_at(part, cell, interval: int, lam: float):
    """The grasp of ``cell`` at height ``lam`` of its interval number ``interval``.

    Criteria build their choice with this: the contacts are where the axis
    through ``com - lam * f`` meets the interval's two faces (the paper's Eq. 3).

    Returns
    -------
    Grasp
    """
    from .pivot import contact_points
    from .types import Grasp, readonly

    iv = cell.intervals[interval]
    if not iv.lo - 1e-12 <= lam <= iv.hi + 1e-12:
        raise ValueError(f"lambda {lam} is outside interval {interval} [{iv.lo}, {iv.hi}]")
    p1, p2 = contact_points(part, cell, np.array([lam, lam]), np.array([iv.face_p1, iv.face_p2]))
    return Grasp(axis=cell.axis, lam=float(lam), p1=readonly(p1), p2=readonly(p2), mu=float(iv.mu))


def _check(obj, protocol) -> Sequence[str]:
    """Names of the attributes ``obj`` lacks to be a ``protocol`` (for the registry's errors)."""
    names = [n for n in getattr(protocol, "__annotations__", {})] + [
        n for n, v in vars(protocol).items() if callable(v) and not n.startswith("_")]
    return [n for n in dict.fromkeys(names) if not hasattr(obj, n)]
