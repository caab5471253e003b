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


HEAVY = "('scipy', 'trimesh', 'manifold3d')"


@pytest.mark.parametrize("code", [
    "import planner",
    "import planner; dir(planner); planner.__all__",
    "from planner import TOL, GripperOptions, UserError",  # the CLI's first look-ups
    "import app.cli; app.cli.build_parser()",
])
def test_heavy_packages_load_on_first_use_only(code):
    """``import planner`` (and ``pivotfeed --help``) must not pull in scipy, trimesh or manifold3d.

    A property, not a timing: those imports cost about a second before any
    subcommand could run.
    """
    check = (f"{code}; import sys; "
             f"bad = [m for m in sys.modules if m.split('.')[0] in {HEAVY}]; "
             "print(','.join(sorted({m.split('.')[0] for m in bad}))); sys.exit(1 if bad else 0)")
    proc = subprocess.run([sys.executable, "-c", check], capture_output=True, text=True)
    assert proc.returncode == 0, f"{code!r} imported {proc.stdout.strip()} {proc.stderr}"


def test_lazy_names_resolve_like_attributes():
    import planner
    from planner.loading import load_part
    from planner.part import Part

    assert planner.load_part is load_part and planner.Part is Part
    assert set(planner.__all__) <= set(dir(planner))
    assert all(getattr(planner, name) is not None for name in planner.__all__)
    with pytest.raises(AttributeError):
        planner.no_such_name  # noqa: B018


def test_planning_a_binary_stl_needs_no_trimesh():
    """``pivotfeed plan`` of a binary STL reads it with numpy and builds the hull without trimesh."""
    code = ("import contextlib, io, sys; from app.cli import main\n"
            "from app.resources import sample_part\n"
            "with contextlib.redirect_stdout(io.StringIO()):\n"
            "    code = main(['plan', str(sample_part())])\n"
            "bad = [m for m in sys.modules if m.split('.')[0] in ('trimesh', 'networkx')]\n"
            "print(','.join(bad[:3])); sys.exit(code or (1 if bad else 0))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert proc.returncode == 0, f"imported {proc.stdout.strip()} {proc.stderr}"
