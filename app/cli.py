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
    if command in ("-h", "--help"):
        planner_cli._parser().print_help()
        print("\nalso:\n  gui [PART] [--screenshot OUT.png]   open the window\n"
              "  report PART -o report.pdf           PDF grasp report (no display needed)")
        return 0
    return planner_cli.main(argv)


if __name__ == "__main__":
    sys.exit(main())
