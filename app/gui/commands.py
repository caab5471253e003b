"""Undoable edits of a :class:`~app.gui.document.PartDocument`.

Each command keeps the state before and after (parts are immutable, so this
is cheap) and swaps them; undo therefore never recomputes geometry, and the
document's matrix cache gives back the grid without replanning.
"""
from __future__ import annotations

from PySide6.QtGui import QUndoCommand

from planner import Part

__all__ = ["BooleanCommand", "CogCommand"]


class BooleanCommand(QUndoCommand):
    """A boolean edit with a primitive: ``edit`` is the dict of ``planner.editing``."""

    def __init__(self, document, edit: dict, before: Part, after: Part, text: str = ""):
        super().__init__(text or edit.get("op", "edit"))
        self.document = document
        self.edit = dict(edit)
        self.before = before
        self.after = after

    def redo(self):
        self.document.set_part(self.after)

    def undo(self):
        self.document.set_part(self.before)


class CogCommand(BooleanCommand):
    """Setting the COG: ``edit`` is ``{"op": "set_com", "com": [x, y, z] or None}``.

    Kept in the history and the project like a boolean (the same before/after
    swap), so undo restores the previous COG and its grid from the cache.
    """
