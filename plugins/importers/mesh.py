"""Mesh importers, one per format family, all reading through :func:`planner.load_part`.

``load_part`` keeps its checks and messages (empty files, images picked by
mistake, open or self-intersecting meshes); an importer only says which
suffixes it answers for.
"""
from __future__ import annotations

from pathlib import Path

from planner.loading import load_part

__all__ = ["MeshImporter", "STL", "OBJ", "PLY", "OFF", "THREEMF", "GLTF"]


class MeshImporter:
    """An :class:`planner.plugin_api.Importer` of trimesh-readable meshes.

    Parameters
    ----------
    id, name : str
        Entry-point id and the name file dialogs show ("STL").
    suffixes : tuple of str
        Lower case, with the dot.
    """

    def __init__(self, id: str, name: str, suffixes: tuple[str, ...]):
        self.id = id
        self.name = name
        self.suffixes = tuple(suffixes)

    def load(self, path: Path, *, com=None):
        return load_part(path, com=com)

    def __repr__(self) -> str:
        return f"MeshImporter({self.id!r}, {self.name!r}, {self.suffixes!r})"


STL = MeshImporter("stl", "STL", (".stl",))
OBJ = MeshImporter("obj", "Wavefront OBJ", (".obj",))
PLY = MeshImporter("ply", "PLY", (".ply",))
OFF = MeshImporter("off", "OFF", (".off",))
THREEMF = MeshImporter("3mf", "3MF", (".3mf",))
GLTF = MeshImporter("gltf", "glTF", (".glb", ".gltf"))
