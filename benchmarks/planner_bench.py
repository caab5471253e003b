"""``pivotfeed bench``: planner timings, throughput and memory, in one run.

Every part is measured in a fresh subprocess so that its peak memory (the
process's maximum resident set) is its own and caches start cold. Medians of a
few repetitions are printed; the machine is shared, so compare the ratios of
one run rather than absolute numbers across runs.
"""
from __future__ import annotations

import json
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from tests.gears import spur_gear
from tests.generated import plate_with_holes

__all__ = ["run_bench"]

REPO = Path(__file__).resolve().parent.parent
RESOURCES = REPO / "resources"
TEST_PARTS = REPO / "tests" / "data" / "parts"


def _measure(spec: dict) -> dict:
    """Runs in the child process: load or generate, then time each stage."""
    from planner import stable_poses, transition_matrix
    from planner.caching import CACHE
    from planner.capture import basin_probabilities, capture_regions
    from planner.loading import load_part, make_part
    from planner.pivot import prepare

    if spec["kind"] == "file":
        t0 = time.perf_counter()
        part = load_part(spec["path"])
    else:
        with np.load(spec["path"]) as data:
            v, t = data["vertices"], data["triangles"]
        t0 = time.perf_counter()
        part = make_part(v, t, source=f"{spec['kind']}-{spec['triangles']}")
    load_s = time.perf_counter() - t0
    out = {"name": spec["name"], "triangles": part.n_triangles, "load_s": load_s}
    poses_s, matrix_s, prep_s = [], [], []
    def forget():
        CACHE.clear()
        for name in ("face_ids", "face_normals", "adjacency", "_frame", "triangle_areas"):
            part.__dict__.pop(name, None)

    for _ in range(spec.get("repeat", 3)):
        forget()
        t0 = time.perf_counter()
        poses = stable_poses(part)
        poses_s.append(time.perf_counter() - t0)
        forget()
        t0 = time.perf_counter()
        prepare(part)  # poses, faces and plane index, on two threads
        prep_s.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        matrix = transition_matrix(part)
        matrix_s.append(time.perf_counter() - t0)
    capture_s = []   # issue #10: capture regions and basin probabilities, poses known
    for _ in range(spec.get("repeat", 3)):
        forget()
        stable_poses(part)
        t0 = time.perf_counter()
        capture_regions(part)
        basin_probabilities(part)
        capture_s.append(time.perf_counter() - t0)
    out["capture_s"] = statistics.median(capture_s)
    n_cells = len(poses) * (len(poses) - 1)
    out.update(poses=len(poses), cells=n_cells, poses_s=statistics.median(poses_s),
               prep_s=statistics.median(prep_s), matrix_s=statistics.median(matrix_s))
    out["cells_per_s"] = n_cells / out["matrix_s"] if out["matrix_s"] > 0 else float("inf")
    if spec.get("capturing"):
        out.update(_capturing(part, spec, forget))
    out["peak_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    if spec.get("reference") and n_cells:
        out.update(_reference_ratio(part, poses, matrix, spec["reference"]))
    return out


def _capturing(part, spec, forget) -> dict:
    """Issue #10: capturing cells at the default resolution (capture regions
    included, poses and faces known), and the brute-force sampler of
    tests/capture_reference.py at the same axis-direction step (pi / n_phi), timed
    on a few source poses and extrapolated to all."""
    import math

    from planner import stable_poses
    from planner.capturing import DEFAULT_RESOLUTION, capturing_cells
    from planner.pivot import prepare

    times = []
    for _ in range(spec.get("repeat", 3)):
        forget()
        prepare(part)
        t0 = time.perf_counter()
        capturing_cells(part)
        times.append(time.perf_counter() - t0)
    out = {"capturing_s": statistics.median(times)}
    if spec.get("reference"):
        from tests import capture_reference as cr

        m = len(stable_poses(part))
        sources = list(range(0, m, max(1, m // 2)))[:2]
        pairs = [(i, j) for i in sources for j in range(m) if j != i]
        t0 = time.perf_counter()
        cr.capturing_cells(part, n_phi=round(math.pi / DEFAULT_RESOLUTION), pairs=pairs)
        ref_s = (time.perf_counter() - t0) * m / len(sources)
        out.update(capturing_reference_s=ref_s,
                   capturing_speedup=ref_s / out["capturing_s"] if out["capturing_s"] else
                   float("inf"))
    return out


def _reference_ratio(part, poses, matrix, n_min: int) -> dict:
    """Time the brute-force reference (tests/reference.py) on a subset of cells.

    Same lambda resolution: for each cell the reference casts rays at enough
    heights to land once in the narrowest interval the planner reports
    (lambda range / narrowest width, between ``n_min`` and 20,000). The time
    is extrapolated from at most ~100 cells to the whole matrix.
    """
    from tests.reference import reference_cell  # benchmarks run from a checkout (cwd: REPO)
    pairs = [(s, f) for s in poses for f in poses if s is not f
             and np.linalg.norm(np.cross(s.normal, f.normal)) > 1e-9]
    step = max(1, len(pairs) // 100)
    subset = pairs[::step]
    rel = np.asarray(part.vertices) - part.com
    samples = 0
    t0 = time.perf_counter()
    for s, f in subset:
        lam_max = float((-(rel @ f.normal)).max())
        widths = [iv.width for iv in matrix.cell(s.id, f.id).intervals]
        n = n_min if not widths else int(np.clip(np.ceil(lam_max / max(min(widths), 1e-12)),
                                                 n_min, 20_000))
        lambdas = lam_max * (np.arange(n) + 0.5) / n
        reference_cell(part.mesh, part.com, s.normal, f.normal, lambdas)
        samples += n
    ref_s = (time.perf_counter() - t0) * len(pairs) / len(subset)
    return {"reference_s": ref_s, "reference_samples_per_cell": samples / len(subset),
            "speedup": ref_s / matrix.seconds if matrix.seconds > 0 else float("inf")}


def _specs(args) -> list[dict]:
    specs = []
    bundled = sorted((RESOURCES / "parts").glob("*.[sS][tT][lL]"))
    for path in bundled:
        specs.append({"name": path.name, "kind": "file", "path": str(path), "reference": 400,
                      "capturing": path.name == "featuretype.STL"})
    counter = TEST_PARTS / "counter.unitsmm.STL"
    if counter.exists():
        specs.append({"name": counter.name, "kind": "file", "path": str(counter),
                      "reference": 400})
    if not args.quick:
        # Issue #9's gear: hundreds of poses, most on tooth tips (cells shared by axis).
        specs.append({"name": "spur gear 80 teeth", "kind": "gear", "reference": None,
                      "repeat": 1})
    sizes = [1_000, 20_000] if args.quick else [1_000, 10_000, 20_000, 100_000, 1_000_000]
    for n in sizes:
        if n <= args.max_triangles:
            specs.append({"name": f"plate {n // 1000}k", "kind": "plate", "triangles": n,
                          "reference": 400 if n <= 100_000 else None,
                          "repeat": 3 if n <= 100_000 else 1, "capturing": n == 20_000})
    # Issue #10: a part whose capturing cells need friction (a subdivided star prism,
    # 32k triangles): the grid is sampled to the full resolution there.
    specs.append({"name": "star prism 32k", "kind": "star", "reference": 400,
                  "capturing": True})
    return specs


def _star_prism_32k():
    """tests.generated's star prism subdivided to 32,768 triangles, rotated far from
    the origin and rounded to float32."""
    import trimesh

    from tests import generated

    v, t = generated.star_prism(np.random.default_rng(2))
    while len(t) < 20_000:
        v, t = trimesh.remesh.subdivide(v, t)
    return generated.float32_noise(generated.rotated((v, t), np.random.default_rng(12),
                                                     shift=30.0))


def run_bench(args) -> int:
    if getattr(args, "one", None):
        print(json.dumps(_measure(json.loads(args.one))))
        return 0
    specs = _specs(args)
    if args.no_reference:
        for s in specs:
            s["reference"] = None
    env = dict(os.environ)
    print(f"pivotfeed bench: {os.cpu_count()} cores, median of 3 (1 for 1M), "
          "each part in a fresh process")
    header = (f"{'part':24s} {'tris':>8s} {'poses':>5s} {'cells':>5s} {'load s':>7s} "
              f"{'poses s':>8s} {'prep s':>7s} {'matrix s':>8s} {'cells/s':>8s} {'us/cell':>8s} "
              f"{'peak MB':>8s} {'ref s':>8s} {'speedup':>8s} {'capture s':>9s}"
              f" {'capt. cells s':>13s} {'sampler s':>9s} {'speedup':>8s}")
    print(header)
    rows = []
    scratch = tempfile.TemporaryDirectory(prefix="pivotfeed-bench-")
    for spec in specs:
        if spec["kind"] in ("plate", "gear", "star"):
            # Generated here, so the child's peak memory is the planner's alone.
            v, t = (plate_with_holes(spec["triangles"]) if spec["kind"] == "plate" else
                    _star_prism_32k() if spec["kind"] == "star" else spur_gear())
            spec["path"] = os.path.join(scratch.name, f"{spec['kind']}-{len(t)}.npz")
            spec["triangles"] = len(t)
            np.savez(spec["path"], vertices=v, triangles=t)
        cmd = [sys.executable, "-c",
               "import sys; from benchmarks.planner_bench import _measure; import json; "
               "print(json.dumps(_measure(json.loads(sys.argv[1]))))", json.dumps(spec)]
        proc = subprocess.run(cmd, capture_output=True, text=True, cwd=str(REPO), env=env)
        if proc.returncode != 0:
            print(f"{spec['name']:24s} failed: {proc.stderr.strip().splitlines()[-1:]}")
            continue
        r = json.loads(proc.stdout.strip().splitlines()[-1])
        rows.append(r)
        us = 1e6 * r["matrix_s"] / r["cells"] if r["cells"] else float("nan")
        ref = f"{r['reference_s']:8.2f}" if "reference_s" in r else f"{'-':>8s}"
        spd = f"{r['speedup']:7.0f}x" if "speedup" in r else f"{'-':>8s}"
        print(f"{r['name']:24s} {r['triangles']:8d} {r['poses']:5d} {r['cells']:5d} "
              f"{r['load_s']:7.3f} {r['poses_s']:8.4f} {r['prep_s']:7.3f} {r['matrix_s']:8.3f} "
              f"{r['cells_per_s']:8.0f} {us:8.1f} {r['peak_mb']:8.0f} {ref} {spd} "
              f"{r.get('capture_s', float('nan')):9.3f}{_capturing_columns(r)}", flush=True)
    plates = [r for r in rows if r["name"].startswith("plate ") and r["cells"]]
    if len(plates) >= 2:
        n = np.array([r["triangles"] for r in plates], float)
        per_cell = np.array([r["matrix_s"] / r["cells"] for r in plates])
        slope = np.polyfit(np.log(n), np.log(per_cell), 1)[0]
        print(f"cost per cell grows as n^{slope:.2f} over {int(n[0])}..{int(n[-1])} triangles "
              "(n log n would be ~n^1.05; a pass over every triangle, n^1.0)")
    return 0


def _capturing_columns(r: dict) -> str:
    """Issue #10's capturing-cells columns (blank where not measured)."""
    if "capturing_s" not in r:
        return ""
    ref = r.get("capturing_reference_s")
    return (f" {r['capturing_s']:13.2f} " + (f"{ref:9.1f} {r['capturing_speedup']:7.1f}x"
                                              if ref is not None else f"{'-':>9s} {'-':>8s}"))
