"""The planner is a pure core: importing it must not pull in Qt or a renderer."""
import subprocess
import sys


def test_planner_imports_no_gui():
    code = ("import sys, planner, planner.cli, planner.report, planner.bench; "
            "bad = [m for m in sys.modules if m.split('.')[0] in "
            "('PySide6', 'pyvista', 'pyvistaqt', 'vtk', 'vtkmodules')]; "
            "print(','.join(bad)); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, f"planner imported {proc.stdout.strip()} {proc.stderr}"
