"""The part panel says what loading repaired (issue 9: debris dropped, normals fixed)."""
from __future__ import annotations

import numpy as np
import trimesh

from app.gui.widgets.part_panel import PartPanel
from planner import make_part


def test_part_panel_lists_the_load_notes(qtbot):
    panel = PartPanel()
    qtbot.addWidget(panel)
    box = trimesh.creation.box(extents=(20.0, 12.0, 8.0))
    v, f = np.asarray(box.vertices), np.asarray(box.faces)
    clean = make_part(v, f)
    panel.set_part(clean, compute=True)
    assert panel.info["notes"].text() == "none"
    # A flattened tetrahedron on an edge: dropped, and said so.
    a, b = f[0][:2]
    k = len(v)
    c = v[f[0][2]]
    p = v[a] + 0.5 * (v[b] - v[a]) + 1e-4 * (c - v[a]) / np.linalg.norm(c - v[a])
    q = v[a] + 0.3 * (v[b] - v[a]) + 0.5e-4 * (c - v[a]) / np.linalg.norm(c - v[a])
    specked = make_part(np.r_[v, [p, q]],
                        np.r_[f, [[a, b, k], [a, k, k + 1], [a, k + 1, b], [b, k + 1, k]]])
    panel.set_part(specked, compute=True)
    assert "speck of debris without volume dropped" in panel.info["notes"].text()
    inverted = make_part(v, f[:, ::-1])
    panel.set_part(inverted, compute=True)
    assert "normals were inverted; fixed" in panel.info["notes"].text()
