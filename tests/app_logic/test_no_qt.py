"""The editing, project and autosave logic and the planner's process never import Qt or a renderer."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def test_app_logic_imports_no_qt():
    code = ("import sys, planner.editing, app.service.project, app.service.autosave, app.service.process; "
            "bad = [m for m in ('PySide6', 'pyvista', 'pyvistaqt', 'vtk') if m in sys.modules]; "
            "print(bad); sys.exit(1 if bad else 0)")
    root = Path(__file__).resolve().parents[2]
    done = subprocess.run([sys.executable, "-c", code], cwd=root, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout + done.stderr
