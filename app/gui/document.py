"""The edited part: current part, planner options, units, revision and undo stack."""
from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoStack

from planner import GripperOptions, Part, TransitionMatrix
from planner.caching import LRU
from planner.units import UnitsGuess

__all__ = ["PartDocument"]

_MAX_MATRICES = 64


class PartDocument(QObject):
    """What the window shows, owned by the GUI thread.

    Every change of part or options bumps :attr:`revision` and emits
    ``part_changed(revision)``; planning results carry the revision they were
    computed for, and stale ones are dropped. Matrices computed so far are kept
    by ``(part.key, options)`` so undo/redo show them without replanning.
    """

    part_changed = Signal(int)
    """The part or the options changed; argument: the new revision."""
    units_changed = Signal(str)
    """The label of the part's numbers changed (nothing was rescaled, nothing replans)."""

    def __init__(self, parent=None):
        super().__init__(parent)
        self.undo_stack = QUndoStack(self)
        self._part: Part | None = None
        self._options = GripperOptions()
        self._revision = 0
        self._path: Path | None = None
        self.base_part: Part | None = None
        self._units = UnitsGuess()
        # Per document, not planner.caching.CACHE: whole matrices are big and only
        # this document's undo/redo asks for them again.
        self._matrices = LRU(maxsize=_MAX_MATRICES)
        self._captures = LRU(maxsize=_MAX_MATRICES)  # (part key, options) -> CaptureResult

    # -- state --------------------------------------------------------------
    @property
    def part(self) -> Part | None:
        return self._part

    @property
    def options(self) -> GripperOptions:
        return self._options

    @property
    def revision(self) -> int:
        return self._revision

    @property
    def path(self) -> Path | None:
        return self._path

    # -- units: a label of the file's numbers, like a CAD importer's "file units" --
    @property
    def units(self) -> str:
        """``"mm"``, ``"cm"``, ``"m"`` or ``"inch"``: how every length is labelled."""
        return self._units.units

    @property
    def units_guess(self) -> UnitsGuess:
        """The units and why (stated by the file, its name, the user, or assumed)."""
        return self._units

    def set_units(self, units: str, *, chosen: bool = True) -> None:
        """Relabel the part's numbers; the geometry is not rescaled and nothing replans.

        Not an edit on the undo stack: frictions, angles and every number the
        planner computes are the same in any units; only their labels change.
        """
        guess = UnitsGuess(units, "chosen", "chosen by you") if chosen else UnitsGuess(units)
        if guess != self._units:
            self._units = guess
            self.units_changed.emit(guess.units)

    def relabelled(self, thing):
        """``thing`` (a Part or a TransitionMatrix) labelled with :attr:`units`, for exports."""
        from dataclasses import replace

        if isinstance(thing, Part):
            return thing.with_units(self.units)
        if isinstance(thing, TransitionMatrix) and thing.part.units != self.units:
            return replace(thing, part=thing.part.with_units(self.units))
        return thing

    def set_com(self, com) -> None:
        """Set the COG (file coordinates and units; None: uniform density) as an undoable edit.

        Checked as ``--com`` is (inside the convex hull); the part replans.

        Raises
        ------
        EditError
            The COG is refused (the planner's message); the part and history are unchanged.
        """
        from app.editing import COM_OP, apply_edit, describe_edit
        from app.gui.commands import CogCommand

        part = self._part
        if part is None:
            return
        edit = {"op": COM_OP, "com": None if com is None else [float(x) for x in com]}
        # Checked under the window's units label, so a refusal says "by 0.7 m", not "mm".
        after = apply_edit(part.with_units(self.units), edit).with_units(part.units)  # EditError
        self.undo_stack.push(CogCommand(self, edit, part, after, describe_edit(edit)))

    def set_path(self, path) -> None:
        self._path = Path(path) if path is not None else None

    # -- changes (called by commands and by opening files) -------------------
    def set_part(self, part: Part) -> None:
        self._part = part
        self._bump()

    def set_options(self, options: GripperOptions) -> None:
        self._options = options
        self._bump()

    def load(self, part: Part, path=None, options: GripperOptions | None = None,
             units: UnitsGuess | None = None) -> None:
        """A new base part: the history starts again.

        ``units``: the part's units and why (default: ``part.units``, not stated).
        """
        self.undo_stack.clear()
        guess = units or UnitsGuess(part.units)
        if guess != self._units:
            self._units = guess
            self.units_changed.emit(guess.units)
        self.base_part = part
        self._path = Path(path) if path is not None else None
        self._part = part
        if options is not None:
            self._options = options
        self._bump()

    def _bump(self) -> None:
        self._revision += 1
        self.part_changed.emit(self._revision)

    # -- matrices -----------------------------------------------------------
    def _matrix_key(self, part: Part | None = None, options: GripperOptions | None = None,
                    criterion: tuple = ()):
        part = self._part if part is None else part
        options = self._options if options is None else options
        return (part.key, options, criterion) if part is not None else None

    def cached_matrix(self, criterion: tuple = ()) -> TransitionMatrix | None:
        """The matrix of the current part and options, if one was stored.

        ``criterion``: what the grasps were chosen by beyond least friction
        (the scheduler's ``(id, mu or None)``; empty for least friction).
        """
        key = self._matrix_key(criterion=criterion)
        return None if key is None else self._matrices.get(key)

    def store_matrix(self, matrix: TransitionMatrix, criterion: tuple = ()) -> None:
        """Keep ``matrix`` for its own part, options and criterion (stale or not)."""
        self._matrices.put(self._matrix_key(matrix.part, matrix.options, criterion), matrix)

    def cached_capture(self):
        """The complete capturing result of the current part and options, if one was stored."""
        key = self._matrix_key()
        return None if key is None else self._captures.get(key[:2])

    def store_capture(self, part: Part, options: GripperOptions, capture) -> None:
        """Keep a complete capturing result (regions, probabilities, cells) for undo and redo."""
        self._captures.put((part.key, options), capture)
