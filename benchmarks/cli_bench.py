"""``pivotfeed bench --cli``: how long the command line takes, start to exit.

Four numbers against their targets, on ``tests/data/parts/counter.unitsmm.STL``
(83,750 triangles, six overlapping shells): ``pivotfeed --help``, ``python -c
"import planner"``, :func:`planner.load_part` of counter (its work: the
packages an eager planner imports are imported first) and ``pivotfeed plan
counter --json OUT``, start to exit, every import included; and, for
comparison, the load with the imports it sets off, and the planner's matrix
time. Every measurement is a fresh process; medians of 5.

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

__all__ = ["run_cli_bench", "TARGETS"]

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

# The console script's own two lines, so that any checkout runs the same way.
_MAIN = "import sys; from app.cli import main; sys.exit(main())"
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
                          text=True)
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
    print(report(times))
    return 0


if __name__ == "__main__":
    import argparse

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--against", nargs="*", default=[], metavar="DIR")
    sys.exit(run_cli_bench(parser.parse_args()))
