"""``pivotfeed bench --cli``: how long the command line takes, start to exit.

Four numbers against their targets, on ``tests/data/parts/counter.unitsmm.STL``
(83,750 triangles, six overlapping shells): ``pivotfeed --help``, ``python -c
"import planner"``, :func:`planner.load_part` of counter (its work: the
packages an eager planner imports are imported first) and ``pivotfeed plan
counter --json OUT``, start to exit, every import included; and, for
comparison, the load with the imports it sets off, and the planner's matrix
time. Every measurement is a fresh process; medians of 5.

And a part with many poses, issue #9's spur gear (:func:`tests.gears.spur_gear`: 80
teeth with a hub, 53 mm, 46k triangles, 242 stable poses, 58,322 cells), generated
once by this checkout and planned by each: ``pivotfeed plan gear`` with and without
``--json`` (the difference is the JSON's writing), the planner's own time, the JSON's
size and the process's peak memory; medians of :data:`GEAR_RUNS` (``--quick``: no gear).

``--against DIR`` measures another checkout (e.g. ``git worktree add /tmp/base
COMMIT``) in the same run, interleaved with this one, so the two columns share
the machine's load: it is shared, so compare columns of one run, not runs.
"""
from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["TARGETS", "run_cli_bench"]

REPO = Path(__file__).resolve().parent.parent
PART = Path("tests") / "data" / "parts" / "counter.unitsmm.STL"  # in each checkout
RUNS = 5

# (label, target in seconds or None)
TARGETS = {
    "help": ("pivotfeed --help", 0.3),
    "import": ('python -c "import planner"', 0.4),
    "load": ("load_part(counter)", 0.3),
    "load_cold": ("load_part(counter), its imports too", None),
    "plan": ("pivotfeed plan counter --json", 1.5),
    "matrix": ("matrix (planner, for comparison)", None),
}

GEAR_RUNS = 3

# The console script's own two lines, so that any checkout runs the same way.
_MAIN = "import sys; from app.cli import main; sys.exit(main())"
# The same, saying its peak memory (the maximum resident set) at exit, on stderr.
_MAIN_PEAK = ("import atexit, resource, sys; atexit.register(lambda: print('peak_mb', "
              "resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, file=sys.stderr)); "
              "from app.cli import main; sys.exit(main())")
# Timed inside the child. The load and the matrix are timed after importing
# what an eager ``import planner`` imports (as before the imports were made
# lazy), so that they time the work alike in any checkout; the imports that
# the load sets off are timed too, in a row of their own, and the plan's wall
# time has them all.
_EAGER = "import scipy.spatial, scipy.sparse.csgraph, trimesh, manifold3d; "
_LOAD = ("import sys, time, planner; t = time.perf_counter(); planner.load_part(sys.argv[1]); "
         "print(time.perf_counter() - t)")
_MATRIX = ("import sys, planner; part = planner.load_part(sys.argv[1]); "
           "print(planner.transition_matrix(part).seconds)")


def _run(tree: Path, argv: list[str], timed_inside: bool) -> float:
    """Seconds of one fresh process in ``tree``: its wall time, or what it prints."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, *argv], cwd=tree, env=env, capture_output=True,
                          text=True, check=False)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        raise RuntimeError(f"{' '.join(argv[:3])} failed in {tree}: {tail}")
    return float(proc.stdout.split()[-1]) if timed_inside else wall


def _commands(out: Path) -> dict:
    """Measurement name -> (argv after the interpreter, timed inside the child)."""
    part = str(PART)
    return {"help": (["-c", _MAIN, "--help"], False),
            "import": (["-c", "import planner"], False),
            "load": (["-c", _EAGER + _LOAD, part], True),
            "load_cold": (["-c", _LOAD, part], True),
            "plan": (["-c", _MAIN, "plan", part, "--json", str(out)], False),
            "matrix": (["-c", _EAGER + _MATRIX, part], True)}


def measure(trees: list[Path], runs: int = RUNS) -> dict:
    """``{tree: {name: [seconds, ...]}}``, the trees interleaved run by run."""
    times = {tree: {name: [] for name in TARGETS} for tree in trees}
    with tempfile.TemporaryDirectory(prefix="pivotfeed-cli-bench-") as scratch:
        commands = _commands(Path(scratch) / "plan.json")
        for _ in range(runs):
            for tree in trees:
                for name, (argv, inside) in commands.items():
                    times[tree][name].append(_run(tree, argv, inside))
    return times


def _gear(folder: Path) -> Path:
    """Issue #9's gear as an STL in ``folder`` (this checkout's generator, every tree's part)."""
    import trimesh

    from tests.gears import spur_gear
    path = folder / "spur-gear-80.stl"
    trimesh.Trimesh(*spur_gear(), process=False).export(path)
    return path


def _plan_gear(tree: Path, gear: Path, out: Path | None) -> dict:
    """One ``pivotfeed plan gear [--json out]`` in ``tree``: wall, matrix s, peak MB, size."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    argv = [sys.executable, "-c", _MAIN_PEAK, "plan", str(gear), "--mu", "inf"]
    if out is not None:
        argv += ["--json", str(out)]
    start = time.perf_counter()
    proc = subprocess.run(argv, cwd=tree, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - start
    if proc.returncode != 0:
        tail = (proc.stderr.strip().splitlines() or ["?"])[-1]
        raise RuntimeError(f"plan {gear.name} failed in {tree}: {tail}")
    planned = next(float(line.split()[2]) for line in proc.stdout.splitlines()
                   if line.startswith("(planned in "))
    peak = next(float(line.split()[1]) for line in proc.stderr.splitlines()
                if line.startswith("peak_mb "))
    size = out.stat().st_size if out is not None else 0
    return {"wall": wall, "matrix": planned, "peak": peak, "size": size}


def measure_gear(trees: list[Path], runs: int = GEAR_RUNS) -> dict:
    """``{tree: {"plan": [...], "json": [...]}}`` of :func:`_plan_gear` runs, interleaved."""
    out = {tree: {"plan": [], "json": []} for tree in trees}
    with tempfile.TemporaryDirectory(prefix="pivotfeed-cli-bench-gear-") as scratch:
        gear = _gear(Path(scratch))
        for _ in range(runs):
            for tree in trees:
                out[tree]["plan"].append(_plan_gear(tree, gear, None))
                json_out = Path(scratch) / "gear.json"
                out[tree]["json"].append(_plan_gear(tree, gear, json_out))
                json_out.unlink()
    return out


def report_gear(results: dict) -> str:
    """The gear's table: medians, one column per tree."""
    trees = list(results)
    names = [str(t) if t != REPO else "this checkout" for t in trees]
    med = statistics.median
    rows = [
        ("plan gear, start to exit (s)", lambda r: med(x["wall"] for x in r["plan"])),
        ("plan gear --json, start to exit (s)", lambda r: med(x["wall"] for x in r["json"])),
        ("  of which the matrix (s)", lambda r: med(x["matrix"] for x in r["json"])),
        ("  writing the JSON, the difference (s)",
         lambda r: med(x["wall"] for x in r["json"]) - med(x["wall"] for x in r["plan"])),
        ("JSON size (MB)", lambda r: med(x["size"] for x in r["json"]) / 1e6),
        ("peak memory, plan --json (MB)", lambda r: med(x["peak"] for x in r["json"])),
        ("peak memory, plan (MB)", lambda r: med(x["peak"] for x in r["plan"])),
    ]
    lines = [f"{'spur gear, 242 poses: median':40s} " + "  ".join(f"{n[-14:]:>14s}" for n in names)]
    for label, value in rows:
        lines.append(f"{label:40s} " + "  ".join(f"{value(results[t]):14.2f}" for t in trees))
    return "\n".join(lines)


def _cell(seconds: float, target: float | None) -> str:
    verdict = "" if target is None else (" ok" if seconds < target else " SLOW")
    return f"{seconds:7.3f}{verdict:5s}"


def report(times: dict) -> str:
    """The table of medians, one column per tree."""
    trees = list(times)
    names = [str(t) if t != REPO else "this checkout" for t in trees]
    lines = [f"{'median s':34s} {'target':>8s}  " + "  ".join(f"{n[-14:]:>12s}" for n in names)]
    for name, (label, target) in TARGETS.items():
        goal = f"< {target:.2f}" if target is not None else "-"
        cells = "  ".join(_cell(statistics.median(times[t][name]), target) for t in trees)
        lines.append(f"{label:34s} {goal:>8s}  {cells}")
    return "\n".join(lines)


def run_cli_bench(args) -> int:
    """The ``pivotfeed bench --cli`` entry: 0, or 2 where a checkout lacks the part."""
    trees = [REPO] + [Path(p).resolve() for p in (getattr(args, "against", None) or [])]
    missing = [t for t in trees if not (t / PART).is_file()]
    if missing:
        print(f"pivotfeed: bench --cli needs {PART} in {missing[0]}", file=sys.stderr)
        return 2
    print(f"pivotfeed bench --cli: {PART.name}, median of {RUNS}, each a fresh process, "
          f"{os.cpu_count()} cores (shared: compare the columns of one run)", flush=True)
    try:
        times = measure(trees)
    except RuntimeError as err:  # a checkout that cannot plan counter: say which
        print(f"pivotfeed: {err}", file=sys.stderr)
        return 2
    print(report(times), flush=True)
    if getattr(args, "quick", False):
        return 0
    print(f"\nissue #9's spur gear (tests/gears.py), median of {GEAR_RUNS}", flush=True)
    try:
        gear = measure_gear(trees)
    except RuntimeError as err:
        print(f"pivotfeed: {err}", file=sys.stderr)
        return 2
    print(report_gear(gear))
    return 0


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", nargs="*", default=[], metavar="DIR")
    parser.add_argument("--quick", action="store_true", help="without the gear")
    sys.exit(run_cli_bench(parser.parse_args()))
