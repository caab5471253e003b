"""``run_gui(args)``: the application entry point behind ``pivotfeed gui``."""
from __future__ import annotations

import sys
import time
from pathlib import Path

__all__ = ["run_gui"]

SCREENSHOT_TIMEOUT_S = 60.0


def run_gui(args) -> int:
    """Open the window on ``args.part`` (or the bundled sample); see ``app.cli``.

    With ``args.screenshot`` the window waits until the grid (and the pose
    pictures) are complete, saves ``window.grab()`` there and exits 0; 1 when
    it timed out, the picture could not be saved, or anything in the window
    raised meanwhile (a script must be able to trust the exit code: Qt prints
    a slot's traceback and carries on).
    """
    from PySide6.QtCore import QTimer
    from PySide6.QtWidgets import QApplication

    from app.resources import sample_part

    from app.gui.main_window import MainWindow

    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setApplicationName("PivotFeed")
    app.setOrganizationName("PivotFeed")
    screenshot = getattr(args, "screenshot", None)
    window = MainWindow(autosave_dir=False if screenshot else None)
    if screenshot is None:
        window.restore_layout()
    window.show()
    recovered = False if screenshot else window.offer_recovery()
    part = getattr(args, "part", None)
    if not recovered:
        if not window.open_part(Path(part) if part is not None else sample_part()):
            message, hint = window.last_error or ("", "")
            if screenshot:
                # A script asked for a picture of this part: no picture of another one.
                print(f"pivotfeed: cannot open {part or sample_part()}: {message}", file=sys.stderr)
                if hint:
                    print(f"  {hint}", file=sys.stderr)
                window.close()
                return 2
            if part is not None and window.open_part(sample_part()):
                window.statusBar().showMessage(
                    f"Could not open {Path(part).name}: {message} Showing the sample part.", 15000)
    if getattr(args, "units", None):
        window.document.set_units(args.units)  # --units: the user's choice, a label
    if screenshot is None:
        return app.exec()

    start = time.perf_counter()
    status = {"code": 1}
    errors = []
    previous_hook = sys.excepthook

    def hook(kind, value, tb):  # PySide6 hands a slot's exception to sys.excepthook
        errors.append(value)
        previous_hook(kind, value, tb)

    def finish():
        window.close()
        app.quit()

    def poll():
        try:
            shoot()
        except Exception:
            hook(*sys.exc_info())
            finish()  # never leave the loop running with no poll to end it

    def shoot():
        done = window.is_idle() and not window.thumbnails_pending()
        if done or time.perf_counter() - start > SCREENSHOT_TIMEOUT_S:
            if window.matrix is not None and window.model.rowCount():
                # Show the first feasible-looking cell so the picture has an overlay.
                _select_example_cell(window)
            app.processEvents()
            window.viewport.plotter.render()
            app.processEvents()
            ok = window.grab().save(str(screenshot))
            status["code"] = 0 if ok and done and not errors else 1
            if not done and not errors:
                print("pivotfeed: timed out waiting for the grid", file=sys.stderr)
            finish()
        else:
            QTimer.singleShot(50, poll)

    sys.excepthook = hook
    try:
        QTimer.singleShot(50, poll)
        app.exec()
    finally:
        sys.excepthook = previous_hook
    if errors:
        print(f"pivotfeed: the window raised {len(errors)} error(s) while making the "
              f"screenshot (the traceback is above): {errors[0]!r}", file=sys.stderr)
        return 1
    return status["code"]


def _select_example_cell(window) -> None:
    """Select the grasp that needs the most friction still within reach, for the picture."""
    from app.gui.models.transition_model import CellRole, StateRole

    model = window.model
    m = model.rowCount()
    best = None
    for r in range(m):
        for c in range(m):
            index = model.index(r, c)
            cell = index.data(CellRole)
            if cell is None or cell.grasp is None or index.data(StateRole) != "ok":
                continue
            if best is None or cell.min_mu > best[0]:
                best = (cell.min_mu, r, c)
    if best is not None:
        window.grid.select(best[1], best[2])
