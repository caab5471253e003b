"""The ``pivotfeed`` command: ``gui`` and ``report`` here, ``plan`` and ``bench`` in the planner.

``pivotfeed`` with no arguments opens the window on the bundled sample part, or,
where there is no display, writes the sample's PDF report.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from planner import cli as planner_cli

__all__ = ["main"]


def _gui_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pivotfeed gui", description="Open the PivotFeed window.")
    p.add_argument("part", nargs="?", type=Path, help="mesh file to open (default: the bundled sample)")
    p.add_argument("--screenshot", type=Path, metavar="OUT.png",
                   help="wait until the grid is complete, save a picture of the window and exit")
    return p


def _has_display() -> bool:
    if sys.platform in ("win32", "darwin"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        if _has_display():
            argv = ["gui"]
        else:
            # No screen (a server, CI, ssh): do the headless main job instead.
            out = Path("pivotfeed-sample-report.pdf")
            print(f"pivotfeed: no display to open a window on; writing the grasp report of the "
                  f"bundled sample to {out} instead (pivotfeed report --help for more)")
            argv = ["report", str(planner_cli.sample_part()), "-o", str(out)]
    command = argv[0]
    if command == "gui":
        args = _gui_parser().parse_args(argv[1:])
        from .main import run_gui
        return run_gui(args)
    if command == "report":
        from .report import report_main
        return report_main(argv[1:])
    if command == "export":
        return _export(argv[1:])
    if command in ("-h", "--help"):
        planner_cli._parser().print_help()
        print("\nalso:\n  gui [PART] [--screenshot OUT.png]   open the window\n"
              "  report PART -o report.pdf           PDF grasp report (no display needed)\n"
              "  export PART -o OUT                  edited mesh (.stl .3mf .ply .obj) or plan data (.json .csv)\n"
              "PART may be a mesh file or a .pivotfeed project (with its edits).")
        return 0
    from .project import ProjectError, load_input
    return planner_cli.main(argv, load=load_input, load_errors=(ProjectError,))


def _export(argv) -> int:
    """``pivotfeed export PART_OR_PROJECT -o OUT``: the (edited) mesh or the plan data."""
    p = argparse.ArgumentParser(
        prog="pivotfeed export",
        description="Write the part (with a project's edits) as a mesh, or its plan as "
                    "JSON (the pivotfeed.plan/1 report) or CSV (the matrix), by the suffix of OUT.")
    p.add_argument("part", type=Path, help="mesh file or .pivotfeed project")
    p.add_argument("-o", "--output", type=Path, required=True,
                   metavar="OUT.{stl,3mf,ply,obj,json,csv}")
    p.add_argument("--mu", type=planner_cli._mu, default=None, metavar="MU",
                   help="friction for the JSON report's feasibility (default: infinite)")
    planner_cli._add_part_options(p)
    args = p.parse_args(argv)
    from planner import transition_matrix
    from planner.loading import PartError
    from planner.report import write_csv, write_json

    from .project import EXPORT_FORMATS, ProjectError, export_mesh, load_input

    suffix = args.output.suffix.lower()
    if suffix not in (*EXPORT_FORMATS, ".json", ".csv"):
        p.error(f"cannot write {suffix or 'files without a suffix'}: use one of "
                + ", ".join((*EXPORT_FORMATS, ".json", ".csv")))
    try:
        part, project = load_input(args.part, com=args.com)
        if suffix in EXPORT_FORMATS:
            export_mesh(part, args.output)
        else:
            options = planner_cli._options(args)
            if project is not None and not options.active:
                options = project.options
            matrix = transition_matrix(part, options)
            (write_json(matrix, args.mu, args.output) if suffix == ".json"
             else write_csv(matrix, args.output))
    except (PartError, ProjectError) as err:
        print(f"pivotfeed: cannot export {args.part}: {err.message}", file=sys.stderr)
        print(f"  {err.hint}", file=sys.stderr)
        return 2
    except OSError as err:
        print(f"pivotfeed: cannot write {args.output}: {err.strerror or err}", file=sys.stderr)
        print("  Check that the folder exists and is writable.", file=sys.stderr)
        return 2
    print(f"wrote {args.output}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
