"""Mesh exporters: the (edited) part as STL, 3MF, PLY or OBJ, written atomically."""
from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from planner.fileio import atomic_write
from planner.types import UserError

__all__ = ["MeshExporter", "STL", "THREEMF", "PLY", "OBJ"]


class MeshExporter:
    """An :class:`planner.plugin_api.Exporter` of parts, through trimesh.

    Parameters
    ----------
    id, name : str
    suffix : str
        The one suffix it writes, lower case with the dot; trimesh's file type.
    """

    subject = "mesh"

    def __init__(self, id: str, name: str, suffix: str):
        self.id = id
        self.name = name
        self.suffixes = (suffix,)

    def export(self, part, path: Path, **options) -> None:
        """Write ``part`` to ``path``.

        Raises
        ------
        UserError
            If trimesh cannot write the format or the file cannot be written.
        """
        import trimesh

        path = Path(path)
        kind = self.suffixes[0][1:]
        mesh = trimesh.Trimesh(np.array(part.vertices), np.array(part.triangles), process=False,
                               validate=False)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                data = mesh.export(file_type=kind)
        except Exception as err:  # trimesh's writers raise whatever their libraries do
            raise UserError(f"The part could not be written as {kind.upper()} ({err}).",
                            "Try another format, such as STL.") from err
        if isinstance(data, str):
            data = data.encode()
        if kind == "3mf":
            data = _with_3mf_unit(data, getattr(part, "units", "mm"))
        try:
            atomic_write(path, data)
        except OSError as err:
            raise UserError(f"{path.name} could not be written ({err.strerror or err}).",
                            "Check that the folder exists, that you may write to it and that "
                            "the disk is not full.") from err


_3MF_UNITS = {"mm": "millimeter", "cm": "centimeter", "m": "meter", "inch": "inch"}


def _with_3mf_unit(data: bytes, units: str) -> bytes:
    """trimesh's 3MF with the model's ``unit`` set to the part's units (it writes mm always)."""
    import io
    import re
    import zipfile

    unit = _3MF_UNITS.get(units, "millimeter")
    out = io.BytesIO()
    with zipfile.ZipFile(io.BytesIO(data)) as src, \
            zipfile.ZipFile(out, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            member = src.read(info)
            if info.filename.lower().endswith(".model"):
                member = re.sub(rb'(<model\b[^>]*?)\s+unit="[^"]*"', rb"\1", member, count=1)
                member = re.sub(rb"<model\b", b'<model unit="' + unit.encode() + b'"', member,
                                count=1)
            dst.writestr(info, member)
    return out.getvalue()


STL = MeshExporter("stl", "STL", ".stl")
THREEMF = MeshExporter("3mf", "3MF", ".3mf")
PLY = MeshExporter("ply", "PLY", ".ply")
OBJ = MeshExporter("obj", "Wavefront OBJ", ".obj")
