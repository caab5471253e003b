"""The ``pivotfeed`` command: every subcommand in one place.

``pivotfeed`` with no arguments opens the window on the bundled sample part, or,
where there is no display, writes the sample's PDF report.

Subcommands import what they need when they run: ``pivotfeed --help`` imports
neither the planner nor Qt.
"""
from __future__ import annotations

import argparse
import gc
import math
import os
import sys
import time
from pathlib import Path

__all__ = ["build_parser", "main"]

DEFAULT_MAX_PICTURES = 400  # cell pictures in a report, unless --max-pictures says otherwise


# --------------------------------------------------------------------------- argument types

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


def _positive_mu(text: str):
    """``feed --mu``: a pad's coefficient, more than zero, or 'inf'."""
    value = _mu(text)
    if value is not None and not value > 0:
        raise argparse.ArgumentTypeError(f"friction must be a positive number or 'inf', got "
                                         f"{text!r}")
    return value


def _target(text: str):
    if text.lower() == "auto":
        return "auto"
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a pose number or 'auto', got {text!r}")
    return value


def _angle(text: str):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an angle in degrees, got {text!r}")
    if not (math.isfinite(value) and 0 <= value < 90):
        raise argparse.ArgumentTypeError(f"expected an angle from 0 to under 90 degrees, "
                                         f"got {text!r}")
    return value


def _length(text: str):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a length, got {text!r}")
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"expected a length of zero or more, got {text!r}")
    return value


def _max_pictures(text: str):
    if text.lower() in ("all", "none", "inf"):
        return None
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number of pictures or 'all', got {text!r}")
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected zero or more pictures, got {text!r}")
    return value


def _add_part(p: argparse.ArgumentParser) -> None:
    p.add_argument("part", type=Path,
                   help="mesh file (STL, OBJ, PLY, OFF, 3MF, GLB, or a plugin's format) or a "
                        ".pivotfeed project (with its edits)")


_MU_UNSET = object()  # --mu not given: the project's, else planner.types.DEFAULT_MU
DEFAULT_MU_TEXT = "0.5"  # planner.types.DEFAULT_MU, without importing the planner for --help


def _add_mu(p: argparse.ArgumentParser, what: str = "static friction coefficient of the fingers",
            kind=_mu) -> None:
    p.add_argument("--mu", type=kind, default=_MU_UNSET, metavar="MU",
                   help=f"{what} (default: {DEFAULT_MU_TEXT}, what a rubber pad reaches, or a "
                        f"project's own; 'inf' for infinite friction, every accessible grasp)")


def _add_criterion(p: argparse.ArgumentParser) -> None:
    p.add_argument("--criterion", default="least-friction", metavar="ID",
                   help="what a cell's recommended grasp optimises: least-friction (default), "
                        "widest-interval, largest-lambda, smallest-opening, or a plugin's id")


def _add_units(p: argparse.ArgumentParser) -> None:
    p.add_argument("--units", choices=("mm", "cm", "m", "inch"), type=str.lower,
                   help="units of the part file's numbers (a label: nothing is rescaled; "
                        "default: what the file or its name states, else mm)")


def _add_part_options(p: argparse.ArgumentParser) -> None:
    _add_units(p)
    p.add_argument("--com", type=lambda s: _floats(s, 3, "--com"), metavar="X,Y,Z",
                   help="centre of gravity in the file's coordinates (default: uniform density)")
    p.add_argument("--max-opening", type=_length, metavar="L",
                   help="widest jaw opening (file units); off by default")
    p.add_argument("--min-height", type=_length, metavar="L",
                   help="lowest contact height above the table (finger clearance); off by default")
    p.add_argument("--edge-margin", type=_length, metavar="L",
                   help="keep contacts this far from the edges of their face; off by default")
    p.add_argument("--min-tip-angle", type=_angle, metavar="DEG",
                   help="leave out of planning the stable poses whose tip angle is under DEG "
                        "degrees (a disc on its rim, a gear on a tooth tip: a part set down "
                        "there rolls off); they are listed as removed; off by default")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="pivotfeed",
        description="Plan pivot grasps that re-orient a part with a 4-axis robot. With no "
                    "command: the window on the bundled sample (or, with no display, its PDF "
                    "report).")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")

    gui = sub.add_parser("gui", help="open the window")
    gui.add_argument("part", nargs="?", type=Path, help="part or project to open (default: the bundled sample)")
    gui.add_argument("--screenshot", type=Path, metavar="OUT.png",
                     help="wait until the grid is complete, save a picture of the window and exit")
    _add_units(gui)

    plan = sub.add_parser("plan", help="stable poses and the transition matrix of a part")
    _add_part(plan)
    _add_mu(plan)
    plan.add_argument("--json", type=Path, metavar="OUT", help="write the plan report (JSON)")
    plan.add_argument("--csv", type=Path, metavar="OUT", help="write the matrix (CSV)")
    plan.add_argument("--capture", action="store_true",
                      help="also capturing pivots (the part swings into the target's capture "
                           "region and settles there), capture regions and the feeding plan "
                           "they give")
    _add_criterion(plan)
    _add_part_options(plan)

    feed = sub.add_parser(
        "feed", help="feeding plan: every dropped part to one target pose",
        description="The shortest plan from every stable pose to one target pose (fewest "
                    "grasps, then least friction, exact before capturing), the expected "
                    "number of grasps per dropped part and the share of parts that can be fed.")
    _add_part(feed)
    feed.add_argument("--target", type=_target, default="auto", metavar="K|auto",
                      help="target pose number, or auto (default): the best target")
    _add_mu(feed, kind=_positive_mu)
    feed.add_argument("--capture", action=argparse.BooleanOptionalAction, default=True,
                      help="with capturing pivots (default; --no-capture: exact pivots only, "
                           "much faster)")
    feed.add_argument("--estimator", choices=("basin", "solid_angle"), default="basin",
                      help="pose probabilities: gradient-flow basins (default) or solid angles")
    feed.add_argument("--json", type=Path, metavar="OUT", help="write the feeding plan (JSON)")
    _add_part_options(feed)

    report = sub.add_parser("report", help="PDF grasp report (no display needed)",
                            description="Write the PDF grasp report of a part (no display needed).")
    _add_part(report)
    _add_mu(report)
    _add_criterion(report)
    _add_part_options(report)
    report.add_argument("--paper", choices=("a4", "letter"), default="a4", type=str.lower,
                        help="page size (default: a4)")
    report.add_argument("-o", "--output", type=Path, metavar="OUT.pdf",
                        help="where to write the PDF (default: PART-report.pdf in the current folder)")
    report.add_argument("--no-pictures", action="store_true", help="text and tables only (fast)")
    report.add_argument("--capture", action="store_true",
                        help="also plan capturing pivot grasps: their cells, and feeding plans "
                             "with them (slower)")
    report.add_argument("--max-pictures", type=_max_pictures, default=DEFAULT_MAX_PICTURES,
                        metavar="N|all",
                        help=f"cap on the cell pictures of the picture matrix (default "
                             f"{DEFAULT_MAX_PICTURES}; 'all' for no cap)")

    export = sub.add_parser(
        "export", help="edited mesh (.stl .3mf .ply .obj), plan data (.json .csv), report (.pdf) "
                       "or a plugin's format",
        description="Write the part (with a project's edits) as a mesh, or its plan as JSON (the "
                    "pivotfeed.plan/1 report) or CSV (the matrix), or its report, by the suffix "
                    "of OUT; plugins add formats.")
    _add_part(export)
    export.add_argument("-o", "--output", type=Path, required=True, metavar="OUT")
    _add_mu(export, "friction for the JSON report's feasibility")
    _add_criterion(export)
    _add_part_options(export)

    bench = sub.add_parser("bench", help="timings and memory of the planner (source checkout)")
    bench.add_argument("--quick", action="store_true", help="small sizes only")
    bench.add_argument("--max-triangles", type=int, default=1_000_000)
    bench.add_argument("--no-reference", action="store_true",
                       help="skip the brute-force reference comparison")
    bench.add_argument("--cli", action="store_true",
                       help="time the command line instead: --help, import planner, loading "
                            "and planning counter.unitsmm.STL, each in a fresh process")
    bench.add_argument("--against", nargs="+", type=Path, metavar="DIR",
                       help="with --cli: also measure these checkouts (e.g. a git worktree of "
                            "an older commit), interleaved with this one in the same run")
    return parser


# --------------------------------------------------------------------------- helpers

def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version
    try:
        return version("pivotfeed")
    except PackageNotFoundError:  # a source tree that was never installed
        return "(not installed)"


def _has_display() -> bool:
    if sys.platform in ("win32", "darwin"):
        return True
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


_OPTION_NAMES = ("max_opening", "min_height", "edge_margin", "min_tip_angle")


def _options(args, project=None):
    """The planning options: each one given here, else the project's, else off."""
    from planner.types import GripperOptions
    saved = project.options if project is not None else GripperOptions()
    return GripperOptions(**{name: getattr(saved, name) if getattr(args, name) is None
                             else getattr(args, name) for name in _OPTION_NAMES})


def _resolve_mu(args, project=None) -> None:
    """``args.mu``: as given, else the project's, else the default; ``args.mu_default``
    says it is the default (the CLI's output says so)."""
    from planner.types import DEFAULT_MU
    args.mu_default = False
    if args.mu is _MU_UNSET:
        if project is not None:
            args.mu = project.mu
        else:
            args.mu, args.mu_default = DEFAULT_MU, True


def _size(n: int) -> str:
    """A file size for people: ``812 kB``, ``118 MB``."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if n >= scale:
            return f"{n / scale:.3g} {unit}"
    return f"{n} bytes"


def _say_error(what: str, err) -> int:
    print(f"pivotfeed: {what}: {err.message}", file=sys.stderr)
    if err.hint:
        print(f"  {err.hint}", file=sys.stderr)
    return 2


def _load(args, what: str):
    """``(part, options)`` or an exit code: the part (a project with its edits) and its limits."""
    from app.service.project import load_input
    from planner.types import UserError

    path = args.part
    try:
        part, project = load_input(path, com=args.com, units=args.units)
    except UserError as err:
        return _say_error(f"cannot {what} {path}", err), None
    except OSError as err:
        print(f"pivotfeed: cannot {what} {path}: it could not be read "
              f"({err.strerror or err}).", file=sys.stderr)
        print("  Check the path and permissions.", file=sys.stderr)
        return 2, None
    except Exception as err:  # a plugin importer's bug: a message, not a traceback
        print(f"pivotfeed: cannot {what} {path}: the importer of {path.suffix or 'the file'} "
              f"failed ({type(err).__name__}: {err}).", file=sys.stderr)
        print("  A plugin's importer has a bug; report it to its authors.", file=sys.stderr)
        return 2, None
    _resolve_mu(args, project)
    args.project = project  # its pose numbers number every output (_matrix)
    return part, _options(args, project)


def _matrix(args, part, options):
    """The transition matrix with the criterion of ``--criterion`` (None: unknown, said why).

    A project's poses carry the numbers its window showed (saved with it); a
    mesh file's, the planner's (what the window shows on opening it).
    """
    from planner import transition_matrix
    from planner.types import UserError

    project = getattr(args, "project", None)
    args.labels = None  # {planner pose id: number shown}: the capturing cells' too

    def number(matrix):
        if project is None:
            return matrix
        numbering = project.numbering()
        matrix = numbering.relabel(matrix)
        args.labels = dict(numbering.labels)
        return matrix

    if getattr(args, "criterion", "least-friction") == "least-friction":
        return number(transition_matrix(part, options))
    from app import plugins

    try:
        criterion = plugins.grasp_criterion(args.criterion)
    except UserError as err:
        _say_error(f"cannot plan {args.part}", err)
        return None
    return number(transition_matrix(part, options, criterion=criterion, mu=args.mu))


def _capturing(args, part, options, n_poses: int):
    """``(capturing cells, capture regions)`` numbered as the matrix.

    Looked up on the module at each call (tests stand a fake in for the planner)."""
    import planner.capturing
    from planner.capture import capture_regions
    from planner.identity import relabel_capturing, relabel_regions

    # Seconds for a small part, minutes for a big one: say so before the wait.
    print(f"planning capturing pivots: {n_poses * (n_poses - 1)} cells …", flush=True)
    start = time.perf_counter()
    capturing = planner.capturing.capturing_cells(part, options)
    regions = capture_regions(part)
    print(f"(capturing pivots planned in {time.perf_counter() - start:.3f} s)")
    return relabel_capturing(capturing, args.labels), relabel_regions(regions, args.labels)


# --------------------------------------------------------------------------- subcommands

def _plan(args) -> int:
    import planner.report  # noqa: F401 (imported before the freeze below)

    part, options = _load(args, "plan")
    if isinstance(part, int):
        return part
    # Everything alive now (the modules the load imported, the part) lives to
    # the end: frozen, the garbage collector's passes during the matrix (tens of
    # thousands of cells and intervals) no longer walk it: ~40 ms on counter.
    # Where main() is the program (no argv given), it stays frozen, so the
    # collection at exit skips it too (~60 ms more); a caller that passes argv
    # may run on, and gets it back.
    gc.freeze()
    try:
        return _plan_matrix(args, part, options)
    finally:
        if not getattr(args, "is_program", False):
            gc.unfreeze()


def _plan_matrix(args, part, options) -> int:
    from planner.report import format_table, write_csv, write_json

    matrix = _matrix(args, part, options)
    if matrix is None:
        return 2
    print(format_table(matrix, args.mu, mu_default=args.mu_default), end="")
    print(f"(planned in {matrix.seconds:.3f} s)")
    capture = None
    if args.capture:
        from planner.feeding import feeding_plan
        from planner.report import Capture, format_capture

        capturing, regions = _capturing(args, part, options, matrix.n_poses)
        plan = feeding_plan(matrix, capturing, args.mu) if matrix.n_poses else None
        capture = Capture(capturing, tuple(regions), plan)
        print(format_capture(matrix, capture, args.mu), end="")
    target = None
    try:
        if args.json:
            target = args.json
            start = time.perf_counter()
            size = write_json(matrix, args.mu, args.json, capture)
            print(f"wrote {args.json}: {_size(size)} in {time.perf_counter() - start:.1f} s")
        if args.csv:
            target = args.csv
            write_csv(matrix, args.csv)
            print(f"wrote {args.csv}")
    except OSError as err:
        # Name the user's path: err.filename may be the temporary file beside it.
        print(f"pivotfeed: cannot write {target}: {err.strerror or err}", file=sys.stderr)
        print("  Check that the folder exists and is writable, or choose another path.",
              file=sys.stderr)
        return 2
    return 0


def _feed(args) -> int:
    """0: the plan printed (and written); 2: bad input, or the JSON cannot be written."""
    from planner.feeding import feedability, feeding_plan
    from planner.types import UserError

    part, options = _load(args, "feed")
    if isinstance(part, int):
        return part
    matrix = _matrix(args, part, options)
    if matrix is None:
        return 2
    capturing = None
    if args.capture:
        capturing = _capturing(args, part, options, matrix.n_poses)[0]
    try:
        if args.target == "auto":
            ranked = feedability(matrix, capturing, args.mu, estimator=args.estimator)
            if not ranked:
                raise UserError("the part has no planned stable pose to feed to.",
                                "Check the part, its centre of gravity and --min-tip-angle.")
            plan, others = ranked[0], ranked[1:]
        else:
            plan = feeding_plan(matrix, capturing, args.mu, target=args.target,
                                estimator=args.estimator)
            others = []
    except UserError as err:
        return _say_error(f"cannot feed {args.part}", err)
    print(_feed_text(args, matrix, plan, others, capturing), end="")
    if args.json:
        from planner.fileio import atomic_write
        from planner.report import dumps_report

        out = {"format": "pivotfeed.feed/1", "units": part.units,
               "part": {"source": part.summary()["source"]}, **plan.as_dict(),
               "removed_poses": [p.id for p in matrix.removed_poses],
               "runners_up": [p.summary() for p in others]}
        for entry in out["runners_up"]:
            if not math.isfinite(entry["expected_grasps"]):
                entry["expected_grasps"] = None
        try:
            atomic_write(args.json, dumps_report(out))
        except OSError as err:
            print(f"pivotfeed: cannot write {args.json}: {err.strerror or err}", file=sys.stderr)
            print("  Check that the folder exists and is writable, or choose another path.",
                  file=sys.stderr)
            return 2
        print(f"wrote {args.json}")
    return 0


_ESTIMATOR_WORDS = {"basin": "quasi-static basins", "solid_angle": "solid angles",
                    "uniform": "every pose alike (no estimate)"}


def _feed_text(args, matrix, plan, others, capturing) -> str:
    from planner.report import format_mu

    part = matrix.part
    by_id = {p.id: p for p in matrix.poses}
    name = by_id[plan.target].name
    lines = [f"part      {part.summary()['source'] or '(in memory)'}",
             f"friction  μ = {format_mu(args.mu)}"
             + (" (default; --mu to change)" if args.mu_default else ""),
             "pivots    " + ("exact and capturing" if capturing is not None else
                            "exact only (--capture for capturing pivots too)"),
             f"target    pose {plan.target}" + (f" ({name})" if name else "")
             + (f", the best of {matrix.n_poses}" if args.target == "auto" else "")]
    grasps = (f"{plan.expected_grasps:.2f}" if math.isfinite(plan.expected_grasps) else "–")
    lines.append(f"fed       {100 * plan.share_fed:.1f} % of dropped parts, {grasps} grasps "
                 f"each on average; {100 * plan.share_unfed:.1f} % cannot be fed"
                 + (" (with the poses --min-tip-angle removed)" if matrix.removed_poses else ""))
    lines.append(f"          needs μ ≥ {plan.worst_mu:.3f}; probabilities: "
                 f"{_ESTIMATOR_WORDS.get(plan.estimator, plan.estimator)}")
    lines.append("")
    lines.append("  start  probability  grasps  plan (each grasp: kind, friction needed)")
    for start in plan.starts:
        if start.steps is None:
            count, text = "-", f"cannot be fed at μ = {format_mu(args.mu)}"
        elif not start.steps:
            count, text = "0", "already on the target"
        else:
            count = str(len(start.steps))
            text = "; ".join(f"{s.source} -> {s.target} {s.kind} μ {s.mu:.3f}"
                             for s in start.steps)
        lines.append(f"  {start.pose.id:5d}  {100 * start.probability:9.1f} %  {count:>6s}  "
                     f"{text}")
    if others:
        lines.append("")
        lines.append("runner-up targets:")
        for p in others[:5]:
            g = f"{p.expected_grasps:.2f}" if math.isfinite(p.expected_grasps) else "–"
            n = by_id[p.target].name
            lines.append(f"  pose {p.target}{f' ({n})' if n else ''}: {100 * p.share_fed:.1f} % "
                         f"fed, {g} grasps on average")
        if len(others) > 5:
            lines.append(f"  ({len(others) - 5} more; --target K for another target's plan)")
    return "\n".join(lines) + "\n"


def _report(args) -> int:
    """0: written; 2: the part cannot be read or the PDF cannot be written."""
    out = args.output or Path(args.part.stem + "-report.pdf")  # current folder
    start = time.perf_counter()
    part, options = _load(args, "report on")
    if isinstance(part, int):
        return part
    from app import plugins
    from planner.types import UserError
    try:
        exporter = plugins.exporter_for(out, "report")
    except UserError as err:
        return _say_error(f"cannot write the report {out}", err)
    matrix = _matrix(args, part, options)
    if matrix is None:
        return 2
    extra = {}
    if args.capture and exporter.id != "pdf":
        print(f"pivotfeed: --capture is for the PDF report; {out.name} is written without it",
              file=sys.stderr)
    elif args.capture:
        import planner.capturing
        from planner.identity import relabel_capturing

        # In the planner's numbering (its regions are), then numbered as the matrix
        # (args.labels: a project's numbers, set by _matrix; None for a mesh file).
        capturing = relabel_capturing(planner.capturing.capturing_cells(part, options),
                                      args.labels)
        extra["capturing"] = capturing
    try:
        info = exporter.export(matrix, out, mu=args.mu, paper=args.paper,
                               pictures=not args.no_pictures, max_pictures=args.max_pictures,
                               **extra)
    except UserError as err:
        return _say_error(f"cannot write the report {out}", err)
    except OSError as err:
        print(f"pivotfeed: cannot write the report {out}: {err.strerror or err}", file=sys.stderr)
        print("  Check that the folder exists and is writable, or choose another -o.",
              file=sys.stderr)
        return 2
    if not isinstance(info, dict):  # a plugin's report format need not count its pages
        print(f"wrote {out}, {time.perf_counter() - start:.1f} s")
        return 0
    note = ""
    if not args.no_pictures and info["picture_poses"] < matrix.n_poses and matrix.n_poses > 1:
        note = ("; picture matrix left out (--max-pictures)" if info["picture_poses"] < 2 else
                f"; picture matrix limited to poses {matrix.poses[0].id}-"
                f"{matrix.poses[info['picture_poses'] - 1].id} "
                f"(--max-pictures all for every cell)")
    print(f"wrote {out}: {info['pages']} pages, {info['pictures']} pictures, "
          f"{time.perf_counter() - start:.1f} s{note}")
    return 0


def _export(args, parser) -> int:
    """The (edited) mesh, the plan data or the report, by the suffix of ``-o``.

    Every format is an exporter of ``app.plugins`` (built-in or a plugin's).
    """
    from app import plugins
    from planner.types import UserError

    try:
        exporter = plugins.exporter_for(args.output)
    except UserError as err:
        parser.error(f"{err.message} {err.hint}")
    part, options = _load(args, "export")
    if isinstance(part, int):
        return part
    try:
        if exporter.subject == "mesh":
            exporter.export(part, args.output)
        else:
            matrix = _matrix(args, part, options)
            if matrix is None:
                return 2
            exporter.export(matrix, args.output, mu=args.mu)
    except UserError as err:
        return _say_error(f"cannot export {args.part}", err)
    except OSError as err:
        print(f"pivotfeed: cannot write {args.output}: {err.strerror or err}", file=sys.stderr)
        print("  Check that the folder exists and is writable.", file=sys.stderr)
        return 2
    print(f"wrote {args.output}")
    return 0


def _bench(args) -> int:
    root = Path(__file__).resolve().parent.parent
    if not (root / "benchmarks" / "planner_bench.py").is_file():
        print("pivotfeed: bench runs from a source checkout (its benchmarks/ folder and the "
              "test reference); this installation has none.", file=sys.stderr)
        return 2
    if str(root) not in sys.path:
        sys.path.insert(0, str(root))
    if args.against and not args.cli:
        print("pivotfeed: bench --against goes with --cli", file=sys.stderr)
        return 2
    if args.cli:
        from benchmarks.cli_bench import run_cli_bench
        return run_cli_bench(args)
    from benchmarks.planner_bench import run_bench
    return run_bench(args)


class _PipeSafe:
    """stdout that outlives its reader: ``pivotfeed plan PART --json out | head``.

    When the reader goes away the rest of the text is dropped, and the files the
    command was asked to write are still written (a BrokenPipeError would end it
    with "cannot write out.json: Broken pipe" or a traceback).
    """

    def __init__(self, stream):
        self._stream = stream

    def write(self, text):
        try:
            return self._stream.write(text)
        except BrokenPipeError:
            self._drop()
            return len(text)

    def flush(self):
        try:
            self._stream.flush()
        except BrokenPipeError:
            self._drop()

    def _drop(self):
        # The interpreter flushes stdout at exit: point the descriptor at /dev/null.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, self._stream.fileno())
        os.close(devnull)
        self._stream = open(os.devnull, "w")  # noqa: SIM115 - lives as long as the process

    def __getattr__(self, name):
        return getattr(self._stream, name)


def main(argv=None) -> int:
    is_program = argv is None  # the console script's call: nothing runs after it
    if is_program and not isinstance(sys.stdout, _PipeSafe):
        sys.stdout = _PipeSafe(sys.stdout)
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv:
        if _has_display():
            argv = ["gui"]
        else:
            # No screen (a server, CI, ssh): do the headless main job instead.
            from app.resources import sample_part
            out = Path("pivotfeed-sample-report.pdf")
            print(f"pivotfeed: no display to open a window on; writing the grasp report of the "
                  f"bundled sample to {out} instead (pivotfeed report --help for more)")
            argv = ["report", str(sample_part()), "-o", str(out)]
    parser = build_parser()
    args = parser.parse_args(argv)
    args.is_program = is_program
    if args.command == "gui":
        if not _has_display():
            # Qt would abort the process (rc 134) with a message about platform plugins.
            print("pivotfeed: no display to open the window on (DISPLAY is not set).",
                  file=sys.stderr)
            print("  Run it on a desktop, under xvfb-run, or use `pivotfeed report PART` for "
                  "the PDF.", file=sys.stderr)
            return 2
        from app.gui.main import run_gui
        return run_gui(args)
    if args.command == "plan":
        return _plan(args)
    if args.command == "feed":
        return _feed(args)
    if args.command == "report":
        return _report(args)
    if args.command == "export":
        return _export(args, parser)
    if args.command == "bench":
        return _bench(args)
    parser.print_help()
    return 0


if __name__ == "__main__":
    sys.exit(main())
