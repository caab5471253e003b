"""The ``pivotfeed`` command: ``gui`` and ``report`` here, ``plan`` and ``bench`` in the planner.

``pivotfeed`` with no arguments opens the window on the bundled sample part.
"""
from __future__ import annotations

import argparse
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


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        argv = ["gui"]
    command = argv[0]
    if command == "gui":
        args = _gui_parser().parse_args(argv[1:])
        from .main import run_gui
        return run_gui(args)
    if command == "report":
        from .report import report_main
        return report_main(argv[1:])
    if command in ("-h", "--help"):
        planner_cli._parser().print_help()
        print("\nalso:\n  gui [PART] [--screenshot OUT.png]   open the window\n"
              "  report PART -o report.pdf           PDF grasp report (no display needed)")
        return 0
    return planner_cli.main(argv)


if __name__ == "__main__":
    sys.exit(main())
