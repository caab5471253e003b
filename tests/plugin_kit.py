"""A throw-away plugin package "installed" into the test environment.

:func:`install` writes, into a folder put on ``sys.path`` (and ``PYTHONPATH``
for subprocesses), two distributions as an installer would leave them
(``NAME-VERSION.dist-info/{METADATA,entry_points.txt}`` beside the module):

- ``madeup-plugin 1.0``: an importer of ``.madeup`` files (JSON: vertices and
  triangles), a mesh exporter to ``.madeupout``, a ``cube`` edit tool and a
  ``test_min_mu`` grasp criterion (the cell's own grasp, valued by its minimum
  friction);
- ``broken-plugin 0.3``: an importer whose module raises on import.
"""
from __future__ import annotations

import json
import os
import textwrap
from pathlib import Path

MADEUP = textwrap.dedent('''
    """A plugin as a third party would write it (tests/plugin_kit.py)."""
    import json
    from pathlib import Path

    import manifold3d
    import numpy as np

    from planner import make_part
    from planner.editing import manifold_arrays, validate_fields
    from planner.plugin_api import Field


    class MadeupImporter:
        def __init__(self):
            self.id, self.name, self.suffixes = "madeup", "Made-up mesh", (".madeup",)

        def load(self, path, *, com=None):
            data = json.loads(Path(path).read_text())
            return make_part(np.array(data["vertices"], float), np.array(data["triangles"]),
                             com, source=Path(path).name)


    class MadeupExporter:
        def __init__(self):
            self.id, self.name, self.suffixes = "madeupout", "Made-up mesh", (".madeupout",)
            self.subject = "mesh"

        def export(self, part, path, **options):
            Path(path).write_text(json.dumps({"vertices": np.asarray(part.vertices).tolist(),
                                              "triangles": np.asarray(part.triangles).tolist()}))


    class CubeTool:
        def __init__(self):
            self.kind, self.name = "cube", "Cube (plugin)"
            self.fields = (Field("edge", "Edge", "length", default=2.0),
                           Field("center", "Centre X Y Z", "point", default=(0.0, 0.0, 0.0)))

        def validate(self, params):
            return validate_fields(self.kind, self.fields, params)

        def solid(self, params, part, meshes):
            e = params["edge"]
            return manifold3d.Manifold.cube([e, e, e], center=True).translate(params["center"])

        def preview(self, params, part, meshes):
            return manifold_arrays(self.solid(self.validate(params), part, meshes))

        def describe(self, params):
            return f"cube {params['edge']:g}"


    class MinMuCriterion:
        def __init__(self):
            self.id, self.name = "test_min_mu", "The cell's grasp (test)"
            self.description = "returns cell.grasp"
            self.value_label, self.higher_is_better, self.uses_mu = "friction", False, False

        def choose(self, part, cell, mu):
            return cell.grasp

        def value(self, part, cell, grasp):
            return cell.min_mu
''')

BROKEN = 'raise RuntimeError("this plugin is broken on purpose")\n'

DISTRIBUTIONS = {
    ("madeup-plugin", "1.0", "madeup_plugin"): (MADEUP, {
        "pivotfeed.importers": {"madeup": "madeup_plugin:MadeupImporter"},
        "pivotfeed.exporters": {"madeupout": "madeup_plugin:MadeupExporter"},
        "pivotfeed.edit_tools": {"cube": "madeup_plugin:CubeTool"},
        "pivotfeed.grasp_criteria": {"test_min_mu": "madeup_plugin:MinMuCriterion"},
    }),
    ("broken-plugin", "0.3", "broken_plugin"): (BROKEN, {
        "pivotfeed.importers": {"broken": "broken_plugin:Importer"},
    }),
}


def install(folder: Path, monkeypatch) -> Path:
    """Write the distributions into ``folder`` and put it on the import paths."""
    folder.mkdir(parents=True, exist_ok=True)
    for (dist, version, module), (source, groups) in DISTRIBUTIONS.items():
        (folder / f"{module}.py").write_text(source)
        info = folder / f"{module}-{version}.dist-info"
        info.mkdir(exist_ok=True)
        (info / "METADATA").write_text(
            f"Metadata-Version: 2.1\nName: {dist}\nVersion: {version}\n")
        (info / "entry_points.txt").write_text("".join(
            f"[{group}]\n" + "".join(f"{k} = {v}\n" for k, v in eps.items()) + "\n"
            for group, eps in groups.items()))
    monkeypatch.syspath_prepend(str(folder))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(
        [str(folder), *filter(None, [os.environ.get("PYTHONPATH")])]))
    return folder


def write_madeup(path: Path, mesh) -> Path:
    """A part in the made-up format (a trimesh mesh's vertices and faces)."""
    path.write_text(json.dumps({"vertices": mesh.vertices.tolist(),
                                "triangles": mesh.faces.tolist()}))
    return path
