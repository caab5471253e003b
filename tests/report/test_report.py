"""The PDF grasp report (issue 4), headless: text, numbers, pictures, errors.

One report of angle_block.STL is built per session (module fixture) and
inspected many ways; rendering runs off-screen (EGL with no DISPLAY, or the
Xvfb display pytest-xvfb provides).
"""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PART = ROOT / "resources" / "parts" / "angle_block.STL"

pypdf = pytest.importorskip("pypdf")
pytest.importorskip("reportlab")


@pytest.fixture(scope="module")
def planned():
    import planner
    part = planner.load_part(PART)
    return planner.transition_matrix(part)


@pytest.fixture(scope="module")
def report(planned, tmp_path_factory):
    from app.render.report import build_report
    out = tmp_path_factory.mktemp("report") / "angle_block.pdf"
    calls = []
    info = build_report(planned, 0.2, out, progress=lambda d, t, s: calls.append((d, t, s)))
    reader = pypdf.PdfReader(str(out))
    text = "\n".join(page.extract_text() for page in reader.pages)
    return dict(path=out, info=info, reader=reader, text=text, progress=calls)


def _squash(text: str) -> str:
    return " ".join(text.split())


def test_title_block_and_counts(report, planned):
    text = report["text"]
    assert "angle_block.STL" in text
    assert "PivotFeed grasp report" in text
    assert f"Stable poses ({planned.n_poses})" in text
    assert "μ = 0.2" in text
    # the friction margin note
    assert "1.25" in _squash(text) and "quasi-static" in _squash(text)
    assert f"page 1 of {len(report['reader'].pages)}" in text


def test_matrix_numbers_are_the_planners(report, planned):
    text = report["text"]
    finite = planned.min_mu[np.isfinite(planned.min_mu)]
    assert len(finite)
    for value in np.unique(np.round(finite, 3)):
        assert f"{value:.3f}" in text
    # cells that need more than mu = 0.2 carry the '*' mark
    over = finite[finite > 0.2]
    if len(over):
        assert f"{over.min():.3f}*" in text


def test_grasp_numbers_for_feasible_cells(report, planned):
    text = _squash(report["text"])
    from app.render.report.formatting import decimals as _decimals
    d = _decimals(planned.part.scale)
    feasible = planned.feasible(0.2)
    checked = 0
    for (s, f), cell in planned.cells.items():
        if not feasible[s - 1, f - 1] or cell.grasp is None:
            continue
        g = cell.grasp
        p1 = ", ".join(f"{x:.{d}f}" for x in g.p1)
        assert f"p1 {p1}" in text
        assert f"{g.opening:.{d}f}" in text
        checked += 1
    assert checked > 0


def test_grasps_in_the_table_frame(report, planned):
    """Each listed grasp also in its start pose's table frame, as planner.frames gives it."""
    from app.render.report.formatting import decimals
    from planner.frames import grasp_in_table

    text = _squash(report["text"])
    d = decimals(planned.part.scale)
    poses = {p.id: p for p in planned.poses}
    feasible = planned.feasible(0.2)
    checked = 0
    for (s, f), cell in planned.cells.items():
        if not feasible[s - 1, f - 1] or cell.grasp is None:
            continue
        g = grasp_in_table(planned.part, poses[s], poses[f], cell.grasp)
        p1 = ", ".join(f"{x:.{d}f}" for x in g["p1"])
        assert f"p1 {p1}" in text
        assert f"{g['swing_deg']:+.1f}°" in text
        checked += 1
    assert checked > 0 and "In the table frame of pose" in text


def test_summary_and_plans(report, planned):
    from planner.summary import summarize
    s = summarize(planned, 0.2)
    text = _squash(report["text"])
    assert f"{s.single} of {s.pairs} re-orientations" in text
    assert "Plans that need several grasps" in text
    for plan in planned.plans(0.2).values():
        if len(plan.steps) > 1:
            assert " → ".join(map(str, plan.poses)) in text
            break


def test_page_count_fits_the_part(report, planned):
    pages = len(report["reader"].pages)
    assert report["info"]["pages"] == pages
    # 6 poses: title + poses + matrix + Fig. 6 + grasps + plans on a handful of pages
    assert 3 <= pages <= 10
    assert report["info"]["picture_poses"] == planned.n_poses


def test_progress_is_reported(report):
    calls = report["progress"]
    assert calls and all(0 < d <= t for d, t, _ in calls)
    assert calls[-1][0] == calls[-1][1]  # reaches 100%
    assert len({t for _, t, _ in calls}) == 1  # the total is known from the start


def test_embedded_images_are_not_blank(report):
    images = []
    for page in report["reader"].pages[:4]:
        for image in page.images:
            images.append(np.asarray(image.image.convert("RGB"), float))
    assert len(images) >= 3 + 6
    for arr in images[:12]:
        assert arr.std() > 5.0  # a blank render is one flat colour


@pytest.mark.skipif(shutil.which("pdftoppm") is None, reason="poppler-utils not installed")
def test_pages_render_with_content(report, tmp_path):
    from PIL import Image
    subprocess.run(["pdftoppm", "-r", "50", "-png", "-f", "1", "-l", "4",
                    str(report["path"]), str(tmp_path / "p")], check=True)
    pngs = sorted(tmp_path.glob("p-*.png"))
    assert len(pngs) == min(4, report["info"]["pages"])
    for png in pngs:
        arr = np.asarray(Image.open(png).convert("L"), float)
        assert arr.std() > 10.0


def test_letter_and_no_pictures(planned, tmp_path):
    from app.render.report import build_report
    out = tmp_path / "letter.pdf"
    info = build_report(planned, None, out, paper="letter", pictures=False)
    reader = pypdf.PdfReader(str(out))
    box = reader.pages[0].mediabox
    assert (round(float(box.width)), round(float(box.height))) == (612, 792)
    assert info["pictures"] == 0
    assert "μ = infinite" in reader.pages[0].extract_text()


def test_cancel_from_progress_leaves_no_file(planned, tmp_path):
    from app.render.report import build_report

    class Stop(Exception):
        pass

    def progress(done, total, text):
        if done >= 3:
            raise Stop()

    out = tmp_path / "cancelled.pdf"
    with pytest.raises(Stop):
        build_report(planned, 0.2, out, progress=progress, pictures=False)
    assert not out.exists()
    assert not list(tmp_path.iterdir())


def test_cli_writes_report(tmp_path, capsys):
    from app.cli import main
    out = tmp_path / "cli.pdf"
    code = main(["report", str(PART), "--mu", "0.3", "--no-pictures", "--max-opening", "5",
                        "-o", str(out)])
    assert code == 0
    assert out.is_file() and out.read_bytes()[:5] == b"%PDF-"
    assert "wrote" in capsys.readouterr().out
    text = pypdf.PdfReader(str(out)).pages[0].extract_text()
    assert "max opening 5" in text


def test_cli_bad_file_exit_2(tmp_path, capsys):
    from app.cli import main
    bad = tmp_path / "bad.stl"
    bad.write_text("this is not a mesh\n")
    out = tmp_path / "bad.pdf"
    code = main(["report", str(bad), "-o", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert "bad.stl" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 2  # message, then the hint
    assert not out.exists()


def test_cli_missing_file_exit_2(tmp_path, capsys):
    from app.cli import main
    code = main(["report", str(tmp_path / "nope.stl"), "-o", str(tmp_path / "x.pdf")])
    assert code == 2
    assert "does not exist" in capsys.readouterr().err


def test_headless_subprocess_without_display(tmp_path):
    """The real command with no DISPLAY at all (EGL), as on a build server."""
    import os
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    out = tmp_path / "headless.pdf"
    proc = subprocess.run(
        [sys.executable, "-m", "app.cli", "report", str(PART), "--mu", "0.5", "-o", str(out)],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    reader = pypdf.PdfReader(str(out))
    assert len(reader.pages) >= 3
    images = [im for page in reader.pages[:2] for im in page.images]
    assert images and np.asarray(images[0].image.convert("L"), float).std() > 5.0


def test_friction_colour_scale():
    from app.render import scene
    assert scene.friction_color(None) == scene.NO_GRASP_COLOR
    assert scene.friction_color(math.inf) == scene.NO_GRASP_COLOR
    low, high = scene.friction_color(0.0), scene.friction_color(5.0)
    assert low == tuple(scene.VIRIDIS[0]) and high == tuple(scene.VIRIDIS[-1])
    assert scene.text_color(low) == (1.0, 1.0, 1.0)
    assert scene.text_color(high) == (0.0, 0.0, 0.0)
    assert [mu for mu, _ in scene.FRICTION_LEGEND][0] == 0.0


def test_pose_transform_puts_part_on_table(planned):
    from app.render import scene
    part = planned.part
    for pose in planned.poses:
        T = scene.pose_transform(part, pose)
        assert np.allclose(T[:3, :3] @ pose.normal, [0, 0, -1])
        world = part.vertices @ T[:3, :3].T + T[:3, 3]
        assert abs(world[:, 2].min()) < part.tol.planar * part.scale  # the planner's flatness
        cog = T[:3, :3] @ part.com + T[:3, 3]
        assert np.allclose(cog, [0, 0, pose.distance])


def test_cell_overlay_geometry(planned):
    from app.render import scene
    part = planned.part
    cell = next(c for c in planned.cells.values() if c.grasp is not None)
    ov = scene.cell_overlay(part, planned, cell)
    assert set(ov) == {"plane", "envelope_p1", "envelope_p2", "contacts", "axis", "jaws", "swing"}
    assert ov["envelope_p1"].n_cells == len(cell.intervals)
    # the axis line passes through both contacts
    a, b = ov["axis"].points
    for p in (cell.grasp.p1, cell.grasp.p2):
        d = np.linalg.norm(np.cross(b - a, p - a)) / np.linalg.norm(b - a)
        assert d < 1e-9 * part.scale
    empty = next((c for c in planned.cells.values() if c.grasp is None), None)
    if empty is not None:
        assert scene.cell_overlay(part, planned, empty) == {}


def test_render_functions_shapes_and_content(planned):
    from app.render import offscreen as render
    r = render.Renderer()
    try:
        part = planned.part
        img = r.render_pose(part, planned.poses[0], (160, 120))
        assert img.shape == (120, 160, 3) and img.dtype == np.uint8 and img.std() > 5
        cell = next(c for c in planned.cells.values() if c.grasp is not None)
        a = r.render_cell(part, planned, cell, (120, 96))
        b = r.render_cell(part, planned, cell, (120, 96))
        assert a.shape == (96, 120, 3) and np.array_equal(a, b)  # deterministic, reusable
        # the overlay is drawn: the contact disks are orange
        orange = (a[..., 0] > 200) & (a[..., 1] > 100) & (a[..., 1] < 190) & (a[..., 2] < 80)
        assert orange.any()
        views = r.render_views(part, (100, 80))
        assert len(views) == 3 and all(v.shape == (80, 100, 3) for v in views)
        assert not np.array_equal(views[0], views[1])
    finally:
        r.close()


def test_export_and_report_take_a_project_with_its_edits(tmp_path):
    """The command line reads .pivotfeed projects: the edited part, not the base."""
    import json
    import subprocess
    import sys

    import planner
    from app.service.project import Project, save_project

    base = planner.load_part(ROOT / "resources" / "parts" / "angle_block.STL")
    edit = {"op": "difference", "tool": {"kind": "box", "size": [0.4, 0.4, 3.0],
                                        "center": [0.0, 0.3, -0.6], "rotation": [0, 0, 0]}}
    project = Project(base=base, edits=[edit])
    path = tmp_path / "cut.pivotfeed"
    save_project(path, project)
    edited = project.part()
    assert edited.key != base.key

    def run(*args):
        return subprocess.run([sys.executable, "-m", "app.cli", *map(str, args)],
                              capture_output=True, text=True, cwd=ROOT)

    stl, js = tmp_path / "cut.stl", tmp_path / "cut.json"
    assert run("export", path, "-o", stl).returncode == 0
    assert planner.load_part(stl).n_triangles == edited.n_triangles
    assert run("export", path, "-o", js).returncode == 0
    assert json.loads(js.read_text())["part"]["triangles"] == edited.n_triangles
    proc = run("plan", path)
    assert proc.returncode == 0 and f"{edited.n_triangles} triangles" in proc.stdout
    proc = run("report", path, "--no-pictures", "-o", tmp_path / "cut.pdf")
    assert proc.returncode == 0, proc.stderr
    bad = tmp_path / "bad.pivotfeed"
    bad.write_bytes(b"not a zip")
    proc = run("export", bad, "-o", stl)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
