"""The ``pivotfeed`` command line."""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

__all__ = ["main", "sample_part"]

RESOURCES = Path(__file__).resolve().parent.parent / "resources"


def sample_part() -> Path:
    """The bundled sample part (a machined block with pockets, holes and slots)."""
    return RESOURCES / "parts" / "featuretype.STL"


def _floats(text: str, n: int, what: str):
    try:
        values = [float(x) for x in text.replace(";", ",").split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"{what} must be {n} numbers separated by commas, got {text!r}")
    if len(values) != n or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"{what} must be {n} finite numbers separated by commas, got {text!r}")
    return values


def _mu(text: str):
    if text.lower() in ("inf", "infinite", "infinity", "none"):
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"friction must be a number or 'inf', got {text!r}")
    if not value >= 0:
        raise argparse.ArgumentTypeError(f"friction must be zero or positive, got {text!r}")
    return None if math.isinf(value) else value


def _length(text: str):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a length, got {text!r}")
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a length of zero or more, got {text!r}")
    return value


def _add_part_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--com", type=lambda s: _floats(s, 3, "--com"), metavar="X,Y,Z",
                   help="centre of gravity in the file's coordinates (default: uniform density)")
    p.add_argument("--max-opening", type=_length, metavar="L",
                   help="widest jaw opening (file units); off by default")
    p.add_argument("--min-height", type=_length, metavar="L",
                   help="lowest contact height above the table (finger clearance); off by default")
    p.add_argument("--edge-margin", type=_length, metavar="L",
                   help="keep contacts this far from the edges of their face; off by default")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pivotfeed",
        description="Plan pivot grasps that re-orient a part with a 4-axis robot.")
    sub = parser.add_subparsers(dest="command")
    plan = sub.add_parser("plan", help="stable poses and the transition matrix of a part")
    plan.add_argument("part", nargs="?", type=Path,
                      help="mesh file (STL, OBJ, PLY, OFF, 3MF, GLB); default: the bundled sample")
    plan.add_argument("--mu", type=_mu, default=None, metavar="MU",
                      help="static friction coefficient of the fingers (default: infinite)")
    plan.add_argument("--json", type=Path, metavar="OUT", help="write the plan report (JSON)")
    plan.add_argument("--csv", type=Path, metavar="OUT", help="write the matrix (CSV)")
    _add_part_options(plan)
    bench = sub.add_parser("bench", help="timings and memory of the planner")
    bench.add_argument("--quick", action="store_true", help="small sizes only")
    bench.add_argument("--max-triangles", type=int, default=1_000_000)
    bench.add_argument("--no-reference", action="store_true",
                       help="skip the brute-force reference comparison")
    return parser


def _options(args):
    from .types import GripperOptions
    return GripperOptions(max_opening=args.max_opening, min_height=args.min_height,
                          edge_margin=args.edge_margin)


def _load(path, com):
    """The planner's own loader: mesh files only."""
    from .loading import load_part
    return load_part(path, com=com), None


def _plan(args, load=_load, errors=()) -> int:
    from . import transition_matrix
    from .loading import PartError
    from .report import format_table, write_csv, write_json

    path = args.part or sample_part()
    try:
        part, project = load(path, args.com)
    except (PartError, *errors) as err:
        print(f"pivotfeed: cannot plan {path}: {err.message}", file=sys.stderr)
        print(f"  {err.hint}", file=sys.stderr)
        return 2
    options = _options(args)
    if project is not None and not options.active:
        options = project.options
    matrix = transition_matrix(part, options)
    print(format_table(matrix, args.mu), end="")
    print(f"(planned in {matrix.seconds:.3f} s)")
    try:
        if args.json:
            write_json(matrix, args.mu, args.json)
            print(f"wrote {args.json}")
        if args.csv:
            write_csv(matrix, args.csv)
            print(f"wrote {args.csv}")
    except OSError as err:
        print(f"pivotfeed: cannot write the report: {err.strerror or err} ({err.filename})",
              file=sys.stderr)
        return 2
    return 0


def main(argv=None, *, load=_load, load_errors=()) -> int:
    """``load(path, com) -> (part, project or None)`` lets the app add project files."""
    parser = _parser()
    args = parser.parse_args(argv)
    if args.command == "plan":
        return _plan(args, load, load_errors)
    if args.command == "bench":
        from .bench import run_bench
        return run_bench(args)
    parser.print_help()
    return 0


if __name__ == "__main__":
    sys.exit(main())
