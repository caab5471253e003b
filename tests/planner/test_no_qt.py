"""The planner is a pure core: importing it must not pull in Qt or a renderer."""
import subprocess
import sys

import pytest

GUI = "('PySide6', 'pyvista', 'pyvistaqt', 'vtk', 'vtkmodules')"


@pytest.mark.parametrize("modules", [
    "planner, planner.report, planner.editing, planner.identity, planner.summary",
    "app.cli",  # the command line loads the GUI only for `pivotfeed gui`
    "benchmarks.planner_bench",
])
def test_imports_no_gui(modules):
    code = (f"import sys, {modules}; "
            f"bad = [m for m in sys.modules if m.split('.')[0] in {GUI}]; "
            "print(','.join(bad)); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, f"{modules} imported {proc.stdout.strip()} {proc.stderr}"
