"""Autosave: pending after a crash, discard, one slot per running instance."""
from __future__ import annotations

import os
import subprocess
import sys
import textwrap
from pathlib import Path


from app.service.autosave import Autosaver, default_directory
from app.service.project import Project, load_project


def test_default_directory(monkeypatch, tmp_path):
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    assert default_directory() == tmp_path / "pivotfeed"
    monkeypatch.delenv("XDG_STATE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert default_directory() == tmp_path / "home" / ".local" / "state" / "pivotfeed"
    monkeypatch.setenv("XDG_STATE_HOME", "relative/ignored")  # the spec: absolute only
    assert default_directory() == tmp_path / "home" / ".local" / "state" / "pivotfeed"


def test_save_discard_and_clean_exit(box, tmp_path):
    with Autosaver(tmp_path / "state") as saver:
        assert saver.path == tmp_path / "state" / "autosave.pivotfeed"
        assert saver.pending() is None
        saver.save(Project(base=box))
        assert load_project(saver.path).base.key == box.key
        saver.discard()
        assert not saver.path.exists()
    with Autosaver(tmp_path / "state") as again:
        assert again.pending() is None  # a clean exit leaves nothing to recover


def test_crash_leaves_pending(box, tmp_path):
    saver = Autosaver(tmp_path)
    saver.save(Project(base=box, mu=0.3))
    saver.close()  # the process died: no discard()
    with Autosaver(tmp_path) as after_crash:
        pending = after_crash.pending()
        assert pending is not None and pending.name.startswith("crashed-")
        assert load_project(pending).mu == 0.3
        # The next autosave does not overwrite what is to be recovered.
        after_crash.save(Project(base=box, mu=0.9))
        assert load_project(pending).mu == 0.3
        after_crash.discard_pending()
        assert after_crash.pending() is None and not pending.exists()
        assert load_project(after_crash.path).mu == 0.9


def test_two_instances_do_not_clobber(box, tmp_path):
    first = Autosaver(tmp_path)
    second = Autosaver(tmp_path)
    try:
        assert first.slot == 0 and second.slot == 1
        assert first.path != second.path
        first.save(Project(base=box, mu=0.1))
        second.save(Project(base=box, mu=0.2))
        assert load_project(first.path).mu == 0.1
        assert load_project(second.path).mu == 0.2
        assert second.pending() is None  # a running instance's autosave is not a crash
        assert (tmp_path / "autosave.lock").read_text().strip() == str(os.getpid())
    finally:
        first.close()
        second.close()
    with Autosaver(tmp_path) as third:  # slot 0 is free again
        assert third.slot == 0


def test_lock_held_by_another_process(tmp_path):
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(Path(__file__).resolve().parents[2])!r})
        from app.service.autosave import Autosaver
        saver = Autosaver({str(tmp_path)!r})
        print(saver.slot, flush=True)
        sys.stdin.readline()
    """)
    with subprocess.Popen([sys.executable, "-c", script], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, text=True) as child:
        try:
            assert child.stdout.readline().strip() == "0"
            with Autosaver(tmp_path) as mine:
                assert mine.slot == 1
        finally:
            child.stdin.close()
            child.wait(timeout=30)
    # The child exited without closing: the OS released its lock.
    with Autosaver(tmp_path) as mine:
        assert mine.slot == 0


def test_no_free_slot_disables_saving(box, tmp_path, monkeypatch):
    import app.service.autosave as autosave
    monkeypatch.setattr(autosave, "_MAX_SLOTS", 1)
    with Autosaver(tmp_path), Autosaver(tmp_path) as late:
        assert not late.active and late.path is None
        assert late.save(Project(base=box)) is None
        late.discard()
        assert late.pending() is None
