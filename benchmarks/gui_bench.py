"""Benchmark of the live grid in the real window (not a timed test).

On a ~20k-triangle part (``tests.generated.plate_with_holes``) it applies boolean
edits through the window, as the Apply button does, and measures

- *first cell*: from the edit to the first paint of the grid that shows a
  computed cell of the edited part (not one of the parallel-normal cells,
  which are known without work);
- *full grid*: from the edit to the first paint that shows every cell;
- *longest stall*: the largest gap of a 5 ms heartbeat ``QTimer`` on the GUI
  thread from the edit until the window is idle again (grid complete, plan
  panel and part panel updated).

Targets: first cell < 100 ms, full grid < 300 ms, no stall > 50 ms. Needs a
display (``xvfb-run -a python -m benchmarks.gui_bench``); software GL (Mesa llvmpipe)
makes every repaint of the window cost tens of milliseconds, so read stalls
against the machine. ``main(["--n", "20000", "--edits", "4"])``.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time

__all__ = ["main"]

EDITS = [
    {"op": "difference", "tool": {"kind": "cylinder", "radius": 4.0, "height": 40.0,
                                  "center": [0.0, 0.0, 0.0]}},
    {"op": "difference", "tool": {"kind": "box", "size": [14.0, 6.0, 40.0],
                                  "center": [40.0, 0.0, 0.0]}},
    {"op": "union", "tool": {"kind": "cylinder", "radius": 6.0, "height": 16.0,
                             "center": [-8.0, 6.0, 4.0]}},
    {"op": "difference", "tool": {"kind": "prism", "sides": 6, "radius": 5.0, "height": 40.0,
                                  "center": [0.0, -40.0, 0.0]}},
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks.gui_bench", description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=20000, help="triangles of the test part")
    ap.add_argument("--edits", type=int, default=len(EDITS), help="edits to time (max %d)" % len(EDITS))
    ap.add_argument("--profile", action="store_true", help="cProfile the GUI thread")
    ap.add_argument("--bare", action="store_true",
                    help="without autosave and pose pictures (the planner and grid alone)")
    ap.add_argument("--skip-3d", action="store_true",
                    help="do not render the viewport (shows what the 3-D frames cost)")
    args = ap.parse_args(argv)

    from PySide6.QtCore import QEvent, QEventLoop, QObject, QSettings, QTimer
    from PySide6.QtWidgets import QApplication

    import planner
    from tests.generated import plate_with_holes

    from app.editing import apply_edit
    from app.gui.main_window import MainWindow
    from app.gui.settings import Settings

    app = QApplication.instance() or QApplication(sys.argv[:1])  # noqa: F841 (kept alive)
    tmp = tempfile.TemporaryDirectory(prefix="pivotfeed-bench-")
    # As the app runs: autosave after every edit, pose pictures after every plan.
    window = MainWindow(settings=Settings(QSettings(f"{tmp.name}/s.ini", QSettings.IniFormat)),
                        autosave_dir=False if args.bare or os.environ.get("NOAUTO") else f"{tmp.name}/autosave",
                        thumbnails=not args.bare and not os.environ.get("NOTHUMB"))
    window.resize(1500, 940)
    window.show()
    part = planner.make_part(*plate_with_holes(args.n), source="plate_with_holes")
    print(f"part: {part.n_triangles} triangles, {part.n_faces} faces")

    def spin_until(predicate, timeout=60.0):
        # The real event loop, as app.exec() runs it: a Python loop around
        # processEvents() would hold the GIL and starve the planner's threads.
        if predicate():
            return
        loop = QEventLoop()
        check = QTimer()
        check.setInterval(2)
        check.timeout.connect(lambda: predicate() and loop.quit())
        check.start()
        QTimer.singleShot(int(timeout * 1000), loop.quit)
        loop.exec()
        check.stop()
        if not predicate():
            raise TimeoutError("the window did not finish")

    window.document.load(part)
    if args.skip_3d:
        window.viewport._render = lambda: None
    spin_until(window.is_idle)

    beats: list[float] = []
    heartbeat = QTimer()
    heartbeat.setInterval(5)
    heartbeat.timeout.connect(lambda: beats.append(time.perf_counter()))
    heartbeat.start()

    class PaintWatch(QObject):
        def __init__(self):
            super().__init__()
            self.t0 = 0.0
            self.first = None
            self.full = None
            self.key = None

        def eventFilter(self, obj, event):
            if event.type() == QEvent.Paint and self.t0 and window.document.part.key == self.key:
                model = window.model
                if self.first is None and model.n_known(computed=True) > 0:
                    self.first = time.perf_counter() - self.t0
                if self.full is None and model.is_complete():
                    self.full = time.perf_counter() - self.t0
            return False

    watch = PaintWatch()
    window.grid.view.viewport().installEventFilter(watch)
    rows = []
    current = part
    if args.profile:
        import cProfile
        profile = cProfile.Profile()
        profile.enable()
    for edit in EDITS[: args.edits]:
        t = time.perf_counter()
        expected = apply_edit(current, edit)
        edit_s = time.perf_counter() - t
        watch.first = watch.full = None
        watch.key = expected.key
        beats.clear()
        watch.t0 = time.perf_counter()
        beats.append(watch.t0)
        window.apply_edit(edit)
        spin_until(lambda: watch.full is not None and window.is_idle())
        t_end = time.perf_counter()  # stalls count until the window is idle again
        gaps = [b - a for a, b in zip(beats, beats[1:]) if b <= t_end + 0.005]
        stall = max(gaps, default=0.0)
        rows.append((edit["op"] + " " + edit["tool"]["kind"], expected.n_triangles, edit_s,
                     window.matrix.seconds, watch.first, watch.full, stall))
        current = window.document.part
        # let the view settle between edits
        settle = QEventLoop()
        QTimer.singleShot(300, settle.quit)
        settle.exec()
    heartbeat.stop()
    if args.profile:
        import pstats
        profile.disable()
        pstats.Stats(profile).sort_stats(os.environ.get("PIVOTFEED_PROFILE_SORT", "tottime")).print_stats(int(os.environ.get("PIVOTFEED_PROFILE_ROWS", "25")))
    print(f"{'edit':22} {'tris':>6} {'boolean':>8} {'planner':>8} {'first':>8} {'full':>8} {'stall':>8}  (ms)")
    for name, n, e, p, first, full, stall in rows:
        print(f"{name:22} {n:6d} {e*1e3:8.1f} {p*1e3:8.1f} {first*1e3:8.1f} {full*1e3:8.1f} {stall*1e3:8.1f}")
    med = lambda k: statistics.median(r[k] for r in rows) * 1e3  # noqa: E731
    print(f"median: first cell {med(4):.0f} ms (target 100), full grid {med(5):.0f} ms "
          f"(target 300), longest stall {max(r[6] for r in rows)*1e3:.0f} ms (target 50)")
    window.close()
    tmp.cleanup()
    return 0


if __name__ == "__main__":
    sys.exit(main())
