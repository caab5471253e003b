"""Help → What the numbers assume (issue 9): the PDF's and the JSON's sentences, in the window."""
from __future__ import annotations

import html

from planner import GripperOptions
from planner.assumptions import assumptions


def test_the_window_says_them_for_its_limits(qtbot, fake_window):
    w = fake_window
    box = w.show_assumptions()
    text = box.informativeText()
    for item in assumptions(w.document.options):
        assert html.escape(item["text"]) in text
    assert "edge margin stands for" not in text  # no edge margin is set
    box.close()
    # With a limit set, what it assumes of the fingers is said too.
    with qtbot.waitSignal(w.grid_completed, timeout=15000):
        w.document.set_options(GripperOptions(edge_margin=0.05))
    box = w.show_assumptions()
    assert "edge margin stands for" in box.informativeText()
    box.close()
