"""The assumptions behind the numbers (issue 9): said once, in the PDF and for scripts."""
from __future__ import annotations

from pathlib import Path

import pytest

from planner.assumptions import assumptions
from planner.summary import MARGIN
from planner.types import GripperOptions

ROOT = Path(__file__).resolve().parents[2]
PART = ROOT / "resources" / "parts" / "angle_block.STL"

pypdf = pytest.importorskip("pypdf")


def test_the_model_and_the_pad_advice_are_stated():
    ids = [a["id"] for a in assumptions()]
    assert {"point-contacts", "coulomb", "quasi-static", "pad-margin"} <= set(ids)
    assert len(ids) == len(set(ids))
    pad = next(a["text"] for a in assumptions() if a["id"] == "pad-margin")
    # Where the margin comes from, and at which squeeze it was measured.
    assert f"{MARGIN:g} x" in pad and "20 x the part's weight" in pad and "simulation" in pad


def test_each_limit_set_says_what_it_assumes_of_the_fingers():
    plain = {a["id"] for a in assumptions(GripperOptions())}
    assert not plain & {"edge-margin", "min-height", "max-opening"}
    ids = {a["id"] for a in assumptions(GripperOptions(edge_margin=0.1, max_opening=5.0))}
    assert {"edge-margin", "max-opening"} <= ids and "min-height" not in ids


def test_the_pdf_has_them(tmp_path):
    import planner
    from app.render.report import build_report
    options = GripperOptions(min_height=0.05)
    matrix = planner.transition_matrix(planner.load_part(PART), options)
    out = tmp_path / "r.pdf"
    build_report(matrix, 0.5, out, pictures=False)
    text = " ".join(" ".join(p.extract_text() for p in pypdf.PdfReader(str(out)).pages).split())
    assert "Assumptions" in text
    for item in assumptions(options):
        # The PDF writes mu and x as symbols where its font has them.
        words = item["text"].split()[:6]
        assert " ".join(words) in text, words


def test_the_json_has_them_and_every_tolerance(tmp_path):
    import json

    import planner
    from planner.pivot import ZERO_LENGTH
    from planner.report import write_json
    options = GripperOptions(max_opening=5.0)
    matrix = planner.transition_matrix(planner.load_part(PART), options)
    out = tmp_path / "plan.json"
    write_json(matrix, 0.5, out)
    doc = json.loads(out.read_text())
    assert doc["assumptions"] == assumptions(options)
    assert doc["tolerances"]["zero_length"] == ZERO_LENGTH

