"""How many cells capturing pivots make feasible that exact pivots do not (issue #10).

For every bundled part (``resources/parts``) and test part (``tests/data/parts``, those
that load), at mu = 0.3 and 0.5: the ordered pairs of stable poses feasible with exact
pivots, with exact or capturing pivots, and only with capturing ones, and the time
the exact matrix and the capturing cells took. Prints a Markdown table (the closing
note's)::

    python -m benchmarks.capture_table [--stand-in] [--parts NAME ...] [--mu 0.3 0.5]

``--stand-in`` uses :func:`tests.capture_fixtures.from_exact` (the exact grasps as
capturing ones: "only capturing" is then 0 everywhere) instead of the capturing
planner, to check the script itself while the planner is being written. Parts run
one after the other in this process (caches warm across mu, not across parts); the
machine may be shared, so times are single runs on a loaded machine, to be read as
orders of magnitude.
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
FOLDERS = (("bundled", REPO / "resources" / "parts"), ("test", REPO / "tests" / "data" / "parts"))
SUFFIXES = {".stl", ".obj", ".ply", ".off", ".3mf", ".glb", ".step", ".stp"}


def part_files(names=None) -> list[tuple[str, Path]]:
    """(kind, path) of the mesh files of both folders (subfolders too), by name."""
    out = []
    for kind, folder in FOLDERS:
        for path in sorted(folder.rglob("*")):
            if path.suffix.lower() in SUFFIXES and (not names or path.name in names
                                                     or path.stem in names):
                out.append((kind, path))
    return out


def count(matrix, capturing, mu) -> dict:
    """Cells feasible at ``mu``: exact, exact or capturing, only capturing."""
    exact = matrix.feasible(mu)
    ids = [p.id for p in matrix.poses]
    cap = np.zeros_like(exact)
    for i, s in enumerate(ids):
        for j, t in enumerate(ids):
            if i != j:
                cell = capturing.cells.get((s, t))
                cap[i, j] = cell is not None and cell.feasible(mu)
    return {"exact": int(exact.sum()), "both": int((exact | cap).sum()),
            "only": int((cap & ~exact).sum())}


def measure(path: Path, mus, stand_in: bool) -> dict:
    from planner import load_part, transition_matrix
    from planner.types import UserError

    try:
        part = load_part(path)
    except (UserError, ValueError, OSError) as err:
        return {"error": str(err).splitlines()[0]}
    start = time.perf_counter()
    matrix = transition_matrix(part)
    t_exact = time.perf_counter() - start
    start = time.perf_counter()
    if stand_in:
        sys.path.insert(0, str(REPO))
        from tests.capture_fixtures import from_exact
        capturing = from_exact(matrix)
    else:
        from planner.capturing import capturing_cells
        capturing = capturing_cells(part, matrix.options, poses=matrix.poses)
    t_cap = time.perf_counter() - start
    return {"poses": matrix.n_poses, "pairs": matrix.n_poses * (matrix.n_poses - 1),
            "t_exact": t_exact, "t_cap": t_cap,
            "counts": {mu: count(matrix, capturing, mu) for mu in mus}}


def table(rows, mus, stand_in: bool) -> str:
    head = ["Part", "", "poses", "pairs"]
    for mu in mus:
        head += [f"exact μ={mu:g}", f"+capturing μ={mu:g}", f"only capturing μ={mu:g}"]
    head += ["exact (s)", "capturing (s)"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    notes = []
    for kind, path, r in rows:
        if "error" in r:
            notes.append(f"- {path.name} ({kind}) does not load: {r['error']}")
            continue
        cells = [f"`{path.name}`", kind, str(r["poses"]), str(r["pairs"])]
        for mu in mus:
            c = r["counts"][mu]
            cells += [str(c["exact"]), str(c["both"]), f"**{c['only']}**" if c["only"] else "0"]
        cells += [f"{r['t_exact']:.2f}", f"{r['t_cap']:.2f}"]
        lines.append("| " + " | ".join(cells) + " |")
    out = "\n".join(lines)
    if stand_in:
        out += ("\n\n(stand-in: capturing cells = the exact grasps, tests.capture_fixtures."
                "from_exact; not the capturing planner)")
    if notes:
        out += "\n\n" + "\n".join(notes)
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--stand-in", action="store_true",
                        help="capturing cells from the exact ones (tests.capture_fixtures)")
    parser.add_argument("--parts", nargs="+", metavar="NAME", help="only these files")
    parser.add_argument("--mu", nargs="+", type=float, default=[0.3, 0.5])
    args = parser.parse_args(argv)
    rows = []
    for kind, path in part_files(args.parts):
        print(f"... {path.name}", file=sys.stderr, flush=True)
        rows.append((kind, path, measure(path, args.mu, args.stand_in)))
    print(table(rows, args.mu, args.stand_in))
    return 0


if __name__ == "__main__":
    sys.exit(main())
