"""Crash recovery: the current project is autosaved after every edit.

Each running PivotFeed holds a *slot* in the autosave folder: slot 0 is
``autosave.pivotfeed`` with its lock ``autosave.lock``; a second instance
running at the same time gets ``autosave-1.pivotfeed``, and so on, so two
windows never overwrite each other's autosave. The lock is an OS file lock
(``fcntl.flock`` / ``msvcrt.locking``) on the lock file, which also holds the
owner's pid for people reading the folder; the OS drops the lock when a process
dies, so a crash never leaves a slot blocked.

An autosave that is already in the slot when it is taken was left by a crash.
It is moved aside to ``crashed-<time>[-slot].pivotfeed`` at once (so the next
autosave cannot overwrite it) and :meth:`Autosaver.pending` returns it until
:meth:`Autosaver.discard_pending` removes it. Plain files only; no Qt.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from .project import Project, save_project

__all__ = ["Autosaver", "default_directory"]

_MAX_SLOTS = 16


def default_directory() -> Path:
    """``$XDG_STATE_HOME/pivotfeed``, else ``~/.local/state/pivotfeed``."""
    state = os.environ.get("XDG_STATE_HOME")
    base = Path(state) if state and os.path.isabs(state) else Path.home() / ".local" / "state"
    return base / "pivotfeed"


def _try_lock(fd: int) -> bool:
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt
        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)
            return True
        except OSError:
            return False
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        return True
    except OSError:
        return False


def _unlock(fd: int) -> None:
    try:
        import fcntl
    except ImportError:
        import msvcrt
        try:
            os.lseek(fd, 0, os.SEEK_SET)
            msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)
        except OSError:
            pass
        return
    fcntl.flock(fd, fcntl.LOCK_UN)


class Autosaver:
    """Autosave slot of this running instance.

    Parameters
    ----------
    directory : str or Path, optional
        Default :func:`default_directory`; created if missing (``OSError`` if
        it cannot be: the caller may then run without autosave).

    Attributes
    ----------
    path : Path or None
        This instance's autosave file; None when every slot is taken by other
        running instances (then :meth:`save` does nothing).
    slot : int or None

    Call :meth:`close` (or use it as a context manager) when the window closes,
    after :meth:`discard` if the project was saved or closed cleanly.
    """

    def __init__(self, directory=None):
        self.directory = Path(directory) if directory is not None else default_directory()
        self.directory.mkdir(parents=True, exist_ok=True)
        self.path: Path | None = None
        self.slot: int | None = None
        self._lock_path: Path | None = None
        self._fd: int | None = None
        self._pending: Path | None = None
        for slot in range(_MAX_SLOTS):
            stem = "autosave" if slot == 0 else f"autosave-{slot}"
            lock = self.directory / f"{stem}.lock"
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
            if not _try_lock(fd):
                os.close(fd)
                continue
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
            self._fd, self._lock_path, self.slot = fd, lock, slot
            self.path = self.directory / f"{stem}.pivotfeed"
            break
        if self.path is not None and self.path.exists():
            self._pending = self._set_aside(self.path)

    def _set_aside(self, path: Path) -> Path:
        stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(path.stat().st_mtime))
        suffix = f"-{self.slot}" if self.slot else ""
        target = self.directory / f"crashed-{stamp}{suffix}.pivotfeed"
        n = 1
        while target.exists():
            target = self.directory / f"crashed-{stamp}{suffix}-{n}.pivotfeed"
            n += 1
        os.replace(path, target)
        return target

    @property
    def active(self) -> bool:
        """Whether this instance holds a slot (and so autosaves)."""
        return self.path is not None

    def pending(self) -> Path | None:
        """The autosave a crash left in this slot (moved aside at start-up), if any."""
        if self._pending is not None and not self._pending.exists():
            self._pending = None
        return self._pending

    def discard_pending(self) -> None:
        """Delete the crash autosave, once recovered or declined."""
        if self._pending is not None:
            self._pending.unlink(missing_ok=True)
            self._pending = None

    def save(self, project: Project) -> Path | None:
        """Autosave atomically (after every edit); returns the file, None without a slot.

        Raises
        ------
        ProjectError
        """
        if self.path is None:
            return None
        save_project(self.path, project)
        return self.path

    def discard(self) -> None:
        """Remove this instance's autosave (clean exit, or after the user saved)."""
        if self.path is not None:
            self.path.unlink(missing_ok=True)

    def close(self) -> None:
        """Release the slot; the autosave file stays unless :meth:`discard` ran first."""
        if self._fd is None:
            return
        try:
            # The lock file stays: unlinking it would let a newcomer lock a fresh file
            # while another still waits on the old one, and both take the slot.
            os.ftruncate(self._fd, 0)
            _unlock(self._fd)
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __del__(self):
        try:
            self.close()
        except Exception:
            pass
