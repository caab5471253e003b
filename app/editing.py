"""``planner.editing`` bound to the installed edit tools (``app.plugins.edit_tools()``).

The planner takes the tools as a parameter (it never imports plugins); the
service, the window, the command line and the tests call these instead.
Nothing here imports Qt.
"""
from __future__ import annotations

import math
from typing import Mapping

from planner import editing as _editing
from planner.editing import OPS, EditError, warm_up

from . import plugins

__all__ = ["EditError", "OPS", "COM_OP", "validate_edit", "apply_edit", "describe_edit",
           "warm_up", "tool_kinds", "is_com_edit"]

COM_OP = "set_com"
"""A history entry that sets the centre of gravity, not a boolean:
``{"op": "set_com", "com": [x, y, z]}`` in file coordinates and units, or
``"com": None`` for uniform density. Checked as ``--com`` is (inside the hull)."""


def is_com_edit(edit) -> bool:
    return isinstance(edit, Mapping) and edit.get("op") == COM_OP


def _validate_com_edit(edit) -> dict:
    extra = sorted(set(edit) - {"op", "com"})
    if extra:
        raise EditError(f"Unknown field {extra[0]!r} in the COG entry.",
                        'It has only "op" and "com".')
    com = edit.get("com")
    if com is not None:
        ok = isinstance(com, (list, tuple)) and len(com) == 3 and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)
            for x in com)
        if not ok:
            raise EditError(f"The COG {com!r:.60} is not three finite numbers.",
                            "Give x, y, z in the part file's coordinates, or null for "
                            "uniform density.")
        com = [float(x) for x in com]
    return {"op": COM_OP, "com": com}


def tool_kinds() -> tuple[str, ...]:
    """The kinds of the installed edit tools, built-ins first."""
    return tuple(plugins.edit_tools())


def validate_edit(edit) -> dict:
    """:func:`planner.editing.validate_edit` with the installed tools (and COG entries)."""
    if is_com_edit(edit):
        return _validate_com_edit(edit)
    return _editing.validate_edit(edit, tools=plugins.edit_tools())


def apply_edit(part, edit, meshes: Mapping[str, bytes] | None = None):
    """:func:`planner.editing.apply_edit` with the installed tools (and COG entries)."""
    if is_com_edit(edit):
        from planner.loading import PartError, with_com

        try:
            return with_com(part, _validate_com_edit(edit)["com"])
        except PartError as err:
            raise EditError(err.message, err.hint) from err
    return _editing.apply_edit(part, edit, meshes, tools=plugins.edit_tools())


def describe_edit(edit) -> str:
    """:func:`planner.editing.describe_edit` with the installed tools (and COG entries)."""
    if is_com_edit(edit):
        com = edit.get("com")
        return ("COG: uniform density" if com is None else
                "Set COG (" + ", ".join(f"{float(x):.4g}" for x in com) + ")")
    return _editing.describe_edit(edit, tools=plugins.edit_tools())
