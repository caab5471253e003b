"""The PDF's "Capture regions and feeding" section (issue #10), read back from the PDF.

The capturing matrix comes from :func:`tests.capture_fixtures.from_exact` with a few
cells' friction lowered (so some cells are feasible only with capturing, and one
lowered cell stays exact-feasible and must not be marked): the section is tested
against it, not against the capturing planner. Probabilities are checked against the
planner's and, for the basins, against the brute-force descent of
:mod:`tests.capture_reference`; the feeding plan against a breadth-first search
written here.
"""
from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PART = ROOT / "resources" / "parts" / "angle_block.STL"
MU = 0.3

pypdf = pytest.importorskip("pypdf")
pytest.importorskip("reportlab")


def _squash(text: str) -> str:
    return " ".join(text.split())


def _section(path) -> str:
    """The text of the capture section: from its heading to the Assumptions."""
    reader = pypdf.PdfReader(str(path))
    text = "\n".join(page.extract_text() for page in reader.pages)
    start = text.index("Capture regions and feeding")
    return text[start:text.index("Assumptions", start)]


def _fake_capturing(matrix, mu, rng):
    """from_exact with lowered frictions: some infeasible (or inaccessible) cells become
    feasible at ``mu`` (distinct values, to find them in the text), one exact-feasible
    cell gets a lower friction and must stay unmarked."""
    from tests.capture_fixtures import from_exact

    feasible = matrix.feasible(mu)
    ids = [p.id for p in matrix.poses]
    hard = [(ids[i], ids[j]) for i in range(len(ids)) for j in range(len(ids))
            if i != j and not feasible[i, j]]
    easy = [(ids[i], ids[j]) for i in range(len(ids)) for j in range(len(ids))
            if i != j and feasible[i, j]]
    assert hard and easy, "the part must have cells of both kinds at this friction"
    picked = [hard[k] for k in rng.choice(len(hard), size=min(4, len(hard)), replace=False)]
    lower = {cell: round(0.05 + 0.041 * k, 3) for k, cell in enumerate(picked)}
    lower[easy[0]] = 0.5 * float(matrix.min_mu[ids.index(easy[0][0]), ids.index(easy[0][1])])
    return from_exact(matrix, lower=lower), lower, picked


@pytest.fixture(scope="module")
def planned():
    import planner
    return planner.transition_matrix(planner.load_part(PART))


@pytest.fixture(scope="module")
def generated():
    """A rotated L bracket far from the origin, rounded to float32 as an STL stores it."""
    import planner
    from tests.generated import float32_noise, l_bracket, rotated

    rng = np.random.default_rng(1010)
    v, t = float32_noise(rotated(l_bracket(rng), rng, shift=40.0))
    return planner.transition_matrix(planner.make_part(v, t))


@pytest.fixture(scope="module")
def with_capture(planned, tmp_path_factory):
    from app.render.report import build_report

    capturing, lower, picked = _fake_capturing(planned, MU, np.random.default_rng(3))
    out = tmp_path_factory.mktemp("capture") / "with.pdf"
    info = build_report(planned, MU, out, capturing=capturing)
    return {"path": out, "info": info, "capturing": capturing, "lower": lower,
            "picked": picked, "text": _section(out)}


@pytest.fixture(scope="module")
def without_capture(planned, tmp_path_factory):
    from app.render.report import build_report

    out = tmp_path_factory.mktemp("capture") / "without.pdf"
    build_report(planned, MU, out, pictures=False)
    return {"path": out, "text": _section(out)}


def _probability_rows(text, poses):
    """{pose id: (basin %, solid angle %)} from the probability table's rows."""
    out = {}
    block = text[text.index("Where a dropped part lands"):text.index("\ntotal ")]
    for line in block.splitlines():
        m = re.match(r"^(\d+) (.+?) (<?\d+\.\d)% (<?\d+\.\d)% ", line)
        if m and int(m.group(1)) in {p.id for p in poses}:
            out[int(m.group(1))] = tuple(0.0 if g.startswith("<") else float(g)
                                         for g in (m.group(3), m.group(4)))
    return out


def _planner_estimates(matrix):
    """Basin and solid-angle estimates from the planner, whichever fields hold them."""
    from planner.capture import basin_probabilities

    poses = tuple(matrix.poses) + tuple(matrix.removed_poses)
    basin = basin_probabilities(matrix.part, poses)
    if all(p.probability_solid_angle is not None for p in poses):
        solid = {p.id: p.probability_solid_angle for p in poses}
        for p in poses:  # the basin estimate is the pose's own probability then
            assert p.probability == pytest.approx(basin[p.id], abs=2e-3)
    else:
        solid = {p.id: p.probability for p in poses}
    return basin, solid


@pytest.mark.parametrize("which", ["with_capture", "without_capture"])
def test_probabilities_of_both_estimators(which, planned, request):
    text = request.getfixturevalue(which)["text"]
    rows = _probability_rows(text, planned.poses)
    assert set(rows) == {p.id for p in planned.poses}
    basin, solid = _planner_estimates(planned)
    for pid, (b, s) in rows.items():
        assert b == pytest.approx(100 * basin[pid], abs=0.051)
        assert s == pytest.approx(100 * solid[pid], abs=0.051)
    # Names as planner.naming gives them, one row each.
    for p in planned.poses:
        assert f"{p.id} {p.name} " in text


def test_basin_column_against_brute_force_descent(with_capture, planned):
    """The printed basin shares against an independent steepest descent (tests.capture_reference),
    to its sampling error (3000 Fibonacci points: ~1 percentage point)."""
    from planner.poses import stable_poses
    from tests.capture_reference import basin_probabilities as brute

    ref = brute(planned.part, n=3000)
    assert ref[-1] == 0  # nothing stalled
    order = [p.id for p in stable_poses(planned.part)]  # the reference's order
    rows = _probability_rows(with_capture["text"], planned.poses)
    for k, pid in enumerate(order):
        assert rows[pid][0] == pytest.approx(100 * ref[k], abs=1.5)


def _capture_matrix_rows(text, ids):
    """{(source, target): (value text, marked)} from the capturing matrix's rows."""
    start = text.index("from→to", text.index("Capturing pivot grasps"))
    lines = text[start:].splitlines()[1:]
    out = {}
    token = re.compile(r"(–|\d\.\d{3}\*?)( ◆)?")
    for src in ids:
        line = next(ln for ln in lines if ln.startswith(f"{src} "))
        cells = token.findall(line[len(str(src)) + 1:])
        targets = [t for t in ids if t != src]
        assert len(cells) == len(targets), line
        for t, (value, mark) in zip(targets, cells):
            out[src, t] = (value, bool(mark))
    return out


def test_only_capturing_markers_match_the_matrix(with_capture, planned):
    capturing, lower = with_capture["capturing"], with_capture["lower"]
    ids = [p.id for p in planned.poses]
    rows = _capture_matrix_rows(with_capture["text"], ids)
    exact = planned.feasible(MU)
    marked = set()
    for (s, t), (value, mark) in rows.items():
        cell = capturing.cell(s, t)
        # The number is the capturing cell's friction, * where it needs more than MU.
        if cell.min_mu is None:
            assert value == "–"
        else:
            assert value.rstrip("*") == f"{cell.min_mu:.3f}"
            assert value.endswith("*") == (cell.min_mu > MU)
        if mark:
            marked.add((s, t))
    # Independent of the report's helper: feasible with capturing, not with exact.
    expected = {(s, t) for (s, t), mu in lower.items()
                if mu <= MU and not exact[ids.index(s), ids.index(t)]}
    assert expected == set(with_capture["picked"])
    assert marked == expected
    text = _squash(with_capture["text"])
    assert f"{len(expected)} of them only with capturing" in text
    assert f"{int(exact.sum())} cells with exact pivots" in text


def _reference_plan(matrix, capturing, mu, basin, target):
    """Fewest grasps to ``target`` per start pose (BFS on the union of the feasible
    exact and capturing cells), the share fed and the mean grasps of the fed parts."""
    ids = [p.id for p in matrix.poses]
    exact = matrix.feasible(mu)

    def ok(s, t):
        i, j = ids.index(s), ids.index(t)
        c = capturing.cells.get((s, t)) if capturing is not None else None
        return bool(exact[i, j]) or (c is not None and c.feasible(mu))

    hops = {target: 0}
    frontier, depth = [target], 0
    while frontier:
        depth += 1
        frontier = [s for s in ids if s not in hops and any(ok(s, t) for t in frontier)]
        hops.update((s, depth) for s in frontier)
    fed = sum(basin[s] for s in hops)
    mean = sum(basin[s] * h for s, h in hops.items()) / fed
    return hops, fed, mean


@pytest.mark.parametrize("which", ["with_capture", "without_capture"])
def test_feeding_plan_lines_match_the_plan(which, planned, request):
    from app.render.report.capture_data import feedability

    data = request.getfixturevalue(which)
    capturing = data.get("capturing")
    text = data["text"]
    plans = feedability(planned, capturing, MU)
    best = plans[0]
    feeding = text[text.index("Feeding plan"):]
    assert f"Best target: pose {best.target}" in _squash(feeding)
    # Starts weighted by Pose.probability (the contract's basin estimate).
    basin = {p.id: p.probability for p in planned.poses}
    ids = [p.id for p in planned.poses]
    # The best target feeds the most parts (then the fewest grasps), by the reference.
    refs = {t: _reference_plan(planned, capturing, MU, basin, t) for t in ids}
    top = max(refs[t][1] for t in ids)
    assert refs[best.target][1] == pytest.approx(top, abs=1e-9)
    hops, fed, mean = refs[best.target]
    assert best.share_fed == pytest.approx(fed, abs=1e-9)
    assert best.expected_grasps == pytest.approx(mean, abs=1e-9)
    assert f"{100 * fed:.1f}% of the parts can be fed" in _squash(feeding)
    assert f"with {mean:.2f} grasps per fed part" in _squash(feeding)
    lines = feeding.splitlines()
    for start in best.starts:
        pid = getattr(start.pose, "id", start.pose)
        pose = next(p for p in planned.poses if p.id == pid)
        line = next(ln for ln in lines if ln.startswith(f"{pid} {pose.name} "))
        if pid not in hops:
            assert start.steps is None and "cannot be fed" in line
            continue
        assert len(start.steps) == hops[pid]
        assert f" {len(start.steps)} " in line
        for step in start.steps:
            i, j = ids.index(step.source), ids.index(step.target)
            if step.kind == "exact":
                assert planned.feasible(MU)[i, j]
                assert step.mu == pytest.approx(planned.min_mu[i, j])
            else:
                assert step.kind == "capturing" and capturing is not None
                cell = capturing.cell(step.source, step.target)
                assert cell.feasible(MU)
                assert not planned.feasible(MU)[i, j] or cell.min_mu < planned.min_mu[i, j]
                assert step.mu == pytest.approx(cell.min_mu)
            assert f"{step.source}→{step.target} {step.kind} (μ {step.mu:.3f})" in line


def test_report_without_capturing_says_so(without_capture):
    text = _squash(without_capture["text"])
    assert "Capturing cells were not computed for this report" in text
    assert "pivotfeed report PART --capture" in text
    assert "with exact pivot grasps at" in text  # the feeding plan's kind
    assert "◆" not in text


def test_capture_page_has_the_sphere(with_capture, tmp_path):
    """The section's first page holds the sphere picture: rendered, it has the pose
    colours over a good share of its area."""
    import shutil
    import subprocess

    from PIL import Image

    from app.render.report.sphere import pose_color

    reader = pypdf.PdfReader(str(with_capture["path"]))
    page = next(k for k, p in enumerate(reader.pages)
                if "Capture regions and feeding" in p.extract_text())
    images = reader.pages[page].images
    assert images, "no sphere picture on the section's page"
    if shutil.which("pdftoppm") is None:
        return
    subprocess.run(["pdftoppm", "-png", "-r", "40", "-f", str(page + 1), "-l", str(page + 1),
                    str(with_capture["path"]), str(tmp_path / "p")], check=True)
    png = next(tmp_path.glob("p*.png"))
    rgb = np.asarray(Image.open(png).convert("RGB"), float) / 255
    coloured = 0
    for p in with_capture["capturing"].poses:
        c = np.array(pose_color(p.id))
        coloured += int((np.abs(rgb - c).max(axis=2) < 0.12).sum())
    assert coloured > 0.01 * rgb.shape[0] * rgb.shape[1]


def test_sphere_raster_covers_the_basins(planned):
    """The two hemispheres, each pixel weighted by the sphere's area element 1/z of an
    orthographic view, split the sphere as the basins do; each pose normal's pixel
    settles there in full colour."""
    from app.render.report.capture_data import probabilities
    from app.render.report.sphere import VIEW, pose_color, sphere_raster, view_basis
    from planner.capture import capture_regions

    poses = planned.poses
    regions = {r.pose: r for r in capture_regions(planned.part, poses)}
    basin, _ = probabilities(planned)
    px = 160
    c = (np.arange(px) + 0.5) / px * 2 - 1
    x, y = np.meshgrid(c, -c)
    r2 = x * x + y * y
    inside = r2 < 1
    z = np.sqrt(np.clip(1 - r2, 1e-12, None))
    weight = np.where(inside & (z > 0.05), 1 / z, 0.0)  # the rim is too coarse to count
    area = {p.id: 0.0 for p in poses}
    for direction in (VIEW, -VIEW):
        image, dest = sphere_raster(planned.part, poses, regions, direction, px)
        assert image.shape == (px, px, 4) and (image[..., 3][~inside] < 128).all()
        for p in poses:
            area[p.id] += float(weight[dest == p.id].sum())
        B = view_basis(direction)
        for p in poses:
            v = B @ np.asarray(p.normal, float)
            if v[2] < 0.3:
                continue
            col = int((v[0] + 1) / 2 * px)
            row = int((1 - v[1]) / 2 * px)
            assert dest[row, col] == p.id
            # Full colour (shaded by at most 20%): the normal is inside its capture region.
            rgb = image[row, col, :3] / 255
            full = np.array(pose_color(p.id))
            shade = float(rgb @ full / (full @ full))
            assert 0.78 < shade < 1.01
            assert np.abs(rgb - shade * full).max() < 0.02
    total = sum(area.values())
    for p in poses:
        assert area[p.id] / total == pytest.approx(basin[p.id], abs=0.02)


def test_generated_part_section(generated, tmp_path):
    """A rotated, float32-rounded part far from the origin: the section is complete and
    its numbers are the planner's."""
    from app.render.report import build_report

    capturing, _, picked = _fake_capturing(generated, MU, np.random.default_rng(5))
    out = tmp_path / "gen.pdf"
    build_report(generated, MU, out, pictures=False, capturing=capturing)
    text = _section(out)
    ids = [p.id for p in generated.poses]
    rows = _capture_matrix_rows(text, ids)
    assert {k for k, (_, mark) in rows.items() if mark} == set(picked)
    basin, solid = _planner_estimates(generated)
    got = _probability_rows(text, generated.poses)
    assert set(got) == set(ids)
    for pid, (b, s) in got.items():
        assert b == pytest.approx(100 * basin[pid], abs=0.051)
        assert s == pytest.approx(100 * solid[pid], abs=0.051)
    assert math.isclose(sum(basin.values()), 1.0, abs_tol=1e-9)


def test_cli_report_capture(tmp_path, capsys, monkeypatch):
    """``pivotfeed report --capture`` plans the capturing cells and the PDF shows them."""
    import planner.capturing
    from tests.capture_fixtures import from_exact

    def fake(part, options=None, *, poses=None, **_):
        import planner
        return from_exact(planner.transition_matrix(part, options), lower=None)

    monkeypatch.setattr(planner.capturing, "capturing_cells", fake)
    from app.cli import main

    out = tmp_path / "r.pdf"
    assert main(["report", str(PART), "--capture", "--no-pictures", "-o", str(out)]) == 0
    text = _squash(_section(out))
    assert "Capturing cells were not computed" not in text
    assert "0 of them only with capturing" in text
    assert "with exact and capturing pivot grasps" in text


def test_many_poses_list_the_changed_cells(planned, tmp_path, monkeypatch):
    """Above the matrix's size limit the section lists the cells capturing changes: the
    only-capturing ones marked, every other listed cell needing less friction than exact."""
    from app.render.report import build_report, capture_section

    monkeypatch.setattr(capture_section, "_MAX_MATRIX_POSES", 3)
    capturing, lower, picked = _fake_capturing(planned, MU, np.random.default_rng(3))
    out = tmp_path / "list.pdf"
    build_report(planned, MU, out, pictures=False, capturing=capturing)
    text = _section(out)
    block = text[text.index("is not drawn in full"):text.index("Feeding plan")]
    listed = {}
    for line in block.splitlines():
        m = re.match(r"^(\d+) (\d+) (–|\d\.\d{3}\*?) (\d\.\d{3}\*?)( ◆)?$", line.strip())
        if m:
            listed[int(m.group(1)), int(m.group(2))] = (m.group(3), m.group(4), bool(m.group(5)))
    ids = [p.id for p in planned.poses]
    expected = {(s, t) for (s, t) in lower
                if f"{capturing.cell(s, t).min_mu:.3f}"
                != ("–" if planned.cell(s, t).min_mu is None else
                    f"{planned.cell(s, t).min_mu:.3f}")}
    assert set(listed) == expected
    assert {k for k, v in listed.items() if v[2]} == set(picked)
    for (s, t), (exact, cap, _) in listed.items():
        assert cap.rstrip("*") == f"{capturing.cell(s, t).min_mu:.3f}"
        i, j = ids.index(s), ids.index(t)
        assert exact == ("–" if not math.isfinite(planned.min_mu[i, j])
                         else f"{planned.min_mu[i, j]:.3f}" + ("" if planned.min_mu[i, j] <= MU
                                                               else "*"))


def test_capture_table_counts(planned, capsys):
    """benchmarks.capture_table with the stand-in: the exact counts are the matrix's, and
    the exact grasps as capturing ones make nothing new."""
    from benchmarks import capture_table

    assert capture_table.main(["--stand-in", "--parts", PART.name]) == 0
    row = next(ln for ln in capsys.readouterr().out.splitlines() if PART.name in ln)
    cells = [c.strip() for c in row.strip("|").split("|")]
    m = planned.n_poses
    assert cells[2:4] == [str(m), str(m * (m - 1))]
    for k, mu in enumerate((0.3, 0.5)):
        n = str(int(planned.feasible(mu).sum()))
        assert cells[4 + 3 * k: 7 + 3 * k] == [n, n, "0"]


def test_cli_report_capture_numbers_a_projects_poses(tmp_path, monkeypatch, planned):
    """A project shows its own pose numbers: the capturing cells (planned in the planner's
    numbering) are numbered as the matrix, so the marked cell is the renumbered one."""
    import planner.capturing
    from app.cli import main
    from app.service.project import Project, save_project
    from tests.capture_fixtures import from_exact

    poses = planned.poses
    m = len(poses)
    shown = {p.id: m + 1 - p.id for p in poses}  # reversed numbers
    project = Project(base=planned.part, edits=[],
                      pose_numbers={shown[p.id]: tuple(p.normal) for p in poses})
    path = tmp_path / "renumbered.pivotfeed"
    save_project(path, project)
    ids = [p.id for p in poses]
    feasible = planned.feasible(MU)
    s, t = next((a, b) for a in ids for b in ids
                if a != b and not feasible[ids.index(a), ids.index(b)])

    def fake(part, options=None, *, poses=None, **_):
        import planner
        return from_exact(planner.transition_matrix(part, options), lower={(s, t): 0.123})

    monkeypatch.setattr(planner.capturing, "capturing_cells", fake)
    out = tmp_path / "r.pdf"
    assert main(["report", str(path), "--capture", "--no-pictures", "--mu", str(MU),
                 "-o", str(out)]) == 0
    rows = _capture_matrix_rows(_section(out), sorted(shown.values()))
    assert {k for k, (_, mark) in rows.items() if mark} == {(shown[s], shown[t])}
    assert rows[shown[s], shown[t]][0] == "0.123"
