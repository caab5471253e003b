"""The immutable part model: a closed triangle mesh, its COG and its faces.

Validation and repair of user files live in :mod:`planner.loading`; a
:class:`Part` is only ever built from a mesh that passed it.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse
import scipy.sparse.csgraph
import trimesh

from .tolerances import TOL, Tolerances
from .types import readonly

__all__ = ["Part", "merge_coplanar"]


def merge_coplanar(mesh, *, angle, planar):
    """Group adjacent triangles of ``mesh`` into planar faces.

    Two adjacent triangles join when the smaller one's far vertex lies within
    ``planar`` of the larger one's plane *and* their normals are within
    ``angle``: distance alone would fuse the fine facets of a hole wall. A
    sliver's normal is only known to about ``planar / height``, so the angle
    test allows that much for slivers. Groups are then checked against their
    own mean normal, so a slowly curving surface cannot creep into one face.

    Parameters
    ----------
    mesh : trimesh.Trimesh
    angle : float
        Radians.
    planar : float
        Absolute distance.

    Returns
    -------
    labels : (n_triangles,) int
        Face id of each triangle, numbered in order of first triangle.
    """
    n = len(mesh.faces)
    normals = np.asarray(mesh.face_normals)
    # Smallest altitude of each triangle: how well its normal is defined.
    tri = np.asarray(mesh.triangles)
    edge_len = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2)
    height = 2.0 * np.asarray(mesh.area_faces) / edge_len.max(axis=1).clip(1e-300)
    slack = np.maximum(angle, np.arctan(planar / height.clip(1e-300)))
    adjacency = np.asarray(mesh.face_adjacency).reshape(-1, 2)
    if len(adjacency):
        area = np.asarray(mesh.area_faces)
        big_side = (area[adjacency[:, 1]] > area[adjacency[:, 0]]).astype(int)
        rows = np.arange(len(adjacency))
        big = adjacency[rows, big_side]
        far = np.asarray(mesh.face_adjacency_unshared)[rows, 1 - big_side]
        origin = mesh.vertices[mesh.faces[big, 0]]
        distance = np.abs(np.einsum("ij,ij->i", mesh.vertices[far] - origin, normals[big]))
        cos = np.einsum("ij,ij->i", normals[adjacency[:, 0]], normals[adjacency[:, 1]])
        limit = np.minimum(np.maximum(slack[adjacency[:, 0]], slack[adjacency[:, 1]]), np.pi / 2)
        join = (distance <= planar) & (cos >= np.cos(limit))
        pairs = adjacency[join]
    else:
        pairs = np.empty((0, 2), int)
    graph = scipy.sparse.coo_matrix(
        (np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = scipy.sparse.csgraph.connected_components(graph, directed=False)
    labels = _split_drifting(labels, normals, pairs, np.minimum(slack, np.pi / 2))
    # Renumber by first occurrence so ids follow the file's triangle order.
    _, inverse = np.unique(labels, return_inverse=True)
    _, first = np.unique(inverse, return_index=True)
    rank = np.empty(len(first), int)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[inverse]


def _split_drifting(labels, normals, pairs, slack):
    """Split groups whose triangles stray from the group's mean normal."""
    n_groups = labels.max() + 1 if len(labels) else 0
    mean = np.zeros((n_groups, 3))
    np.add.at(mean, labels, normals)
    mean /= np.linalg.norm(mean, axis=1, keepdims=True).clip(1e-300)
    stray = np.einsum("ij,ij->i", normals, mean[labels]) < np.cos(slack)
    bad = np.unique(labels[stray])
    if not len(bad):
        return labels
    # Rare: grow regions against each seed's own normal instead.
    labels = labels.copy()
    next_label = n_groups
    neighbours = {}
    for a, b in pairs:
        neighbours.setdefault(a, []).append(b)
        neighbours.setdefault(b, []).append(a)
    for group in bad:
        members = set(np.flatnonzero(labels == group).tolist())
        while members:
            seed = min(members)
            members.discard(seed)
            region, frontier = [seed], [seed]
            while frontier:
                tri = frontier.pop()
                for other in neighbours.get(tri, ()):
                    if other in members and normals[other] @ normals[seed] >= np.cos(slack[other]):
                        members.discard(other)
                        region.append(other)
                        frontier.append(other)
            labels[region] = next_label
            next_label += 1
    return labels


@dataclass(frozen=True, eq=False)
class Part:
    """A closed, consistently wound triangle mesh with its centre of gravity.

    Arrays are read-only, so a part can be shared between threads and used as
    a cache key (:attr:`key`). Coordinates are in the file's own frame.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    com: np.ndarray
    source: str = ""
    com_given: bool = False
    notes: tuple[str, ...] = ()
    tol: Tolerances = field(default=TOL)

    def __post_init__(self):
        object.__setattr__(self, "vertices", readonly(self.vertices, float))
        object.__setattr__(self, "triangles", readonly(self.triangles, np.int64))
        object.__setattr__(self, "com", readonly(self.com, float))

    @cached_property
    def key(self) -> str:
        """Content hash of geometry, COG and tolerances."""
        h = hashlib.blake2b(digest_size=16)
        for array in (self.vertices, self.triangles, self.com):
            h.update(array.tobytes())
        h.update(repr(self.tol).encode())
        return h.hexdigest()

    @cached_property
    def mesh(self) -> trimesh.Trimesh:
        return trimesh.Trimesh(self.vertices, self.triangles, process=False, validate=False)

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    @cached_property
    def scale(self) -> float:
        """Diagonal of the bounding box: the unit of the relative tolerances."""
        return float(np.linalg.norm(np.ptp(self.vertices, axis=0)))

    @cached_property
    def volume(self) -> float:
        return float(self.mesh.volume)

    @cached_property
    def triangle_normals(self) -> np.ndarray:
        tri = self.vertices[self.triangles]
        normals = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        length = np.linalg.norm(normals, axis=1, keepdims=True)
        return readonly(normals / np.where(length > 0, length, 1.0))

    @cached_property
    def triangle_areas(self) -> np.ndarray:
        tri = self.vertices[self.triangles]
        return readonly(0.5 * np.linalg.norm(
            np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1))

    @cached_property
    def face_ids(self) -> np.ndarray:
        """(n_triangles,) int: the planar face each triangle belongs to."""
        # A throwaway mesh: its adjacency caches are ~150 MB at 1M triangles.
        scratch = trimesh.Trimesh(self.vertices, self.triangles, process=False, validate=False)
        return readonly(merge_coplanar(scratch, angle=self.tol.angle,
                                       planar=self.tol.planar * self.scale))

    @property
    def n_faces(self) -> int:
        return int(self.face_ids.max()) + 1 if len(self.face_ids) else 0

    @cached_property
    def face_normals(self) -> np.ndarray:
        """(n_faces, 3): area-weighted unit normal of each merged face."""
        normals = np.zeros((self.n_faces, 3))
        np.add.at(normals, self.face_ids, self.triangle_normals * self.triangle_areas[:, None])
        return readonly(normals / np.linalg.norm(normals, axis=1, keepdims=True).clip(1e-300))

    @cached_property
    def face_offsets(self) -> np.ndarray:
        """(n_faces,): plane offset d of each face, n.x = d, in the file's frame."""
        corners = self.vertices[self.triangles].mean(axis=1)
        along = np.einsum("ij,ij->i", corners, self.face_normals[self.face_ids])
        weights = self.triangle_areas
        total = np.bincount(self.face_ids, weights=weights, minlength=self.n_faces)
        d = np.bincount(self.face_ids, weights=along * weights, minlength=self.n_faces)
        return readonly(d / np.where(total > 0, total, 1.0))

    def summary(self) -> dict:
        return {"source": self.source, "triangles": self.n_triangles, "faces": self.n_faces,
                "volume": self.volume, "com": [float(x) for x in self.com]}
