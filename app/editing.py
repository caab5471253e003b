"""``planner.editing`` bound to the installed edit tools (``app.plugins.edit_tools()``).

The planner takes the tools as a parameter (it never imports plugins); the
service, the window, the command line and the tests call these instead.
Nothing here imports Qt.
"""
from __future__ import annotations

from typing import Mapping

from planner import editing as _editing
from planner.editing import OPS, EditError, warm_up

from . import plugins

__all__ = ["EditError", "OPS", "validate_edit", "apply_edit", "describe_edit", "warm_up",
           "tool_kinds"]


def tool_kinds() -> tuple[str, ...]:
    """The kinds of the installed edit tools, built-ins first."""
    return tuple(plugins.edit_tools())


def validate_edit(edit) -> dict:
    """:func:`planner.editing.validate_edit` with the installed tools."""
    return _editing.validate_edit(edit, tools=plugins.edit_tools())


def apply_edit(part, edit, meshes: Mapping[str, bytes] | None = None):
    """:func:`planner.editing.apply_edit` with the installed tools."""
    return _editing.apply_edit(part, edit, meshes, tools=plugins.edit_tools())


def describe_edit(edit) -> str:
    """:func:`planner.editing.describe_edit` with the installed tools."""
    return _editing.describe_edit(edit, tools=plugins.edit_tools())
