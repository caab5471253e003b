"""The immutable part model: a closed triangle mesh, its COG and its faces.

Validation and repair of user files live in :mod:`planner.loading`; a
:class:`Part` is only ever built from a mesh that passed it.
"""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np

from .tolerances import TOL, Tolerances
from .types import readonly
from .units import DEFAULT_UNITS, UNITS

if TYPE_CHECKING:  # trimesh loads where it is used: ``import planner`` stays light
    import trimesh

__all__ = ["Part", "merge_coplanar", "edge_adjacency", "feature_edges"]


def argsort_stable(key):
    """``np.argsort(key, kind="stable")`` of integer keys, faster.

    numpy's stable sort of int64 is a timsort; made unique by the index
    (``key * n + index``), non-negative keys sort with the default sort to the
    same order, about twice as fast. Keys that could overflow so take the
    stable sort.
    """
    key, n = np.asarray(key, np.int64), len(key)
    if not n or int(key.min()) < 0 or int(key.max()) >= (2 ** 63 - 1) // n - 1:
        return np.argsort(key, kind="stable")
    return np.sort(key * n + np.arange(n)) % n


def edge_adjacency(triangles, n_vertices, *, edges: bool = False):
    """Pairs of triangles sharing an edge, and each one's vertex off that edge.

    Leaner than trimesh's face adjacency (one int64 key per edge, one sort):
    at 1M triangles it needs about half the memory and time.

    Returns
    -------
    pairs : (k, 2) int
    far : (k, 2) int
        The vertex of ``pairs[:, i]`` not on the shared edge.
    shared : (k, 2) int
        Only with ``edges=True``: the two vertices of the shared edge.
    """
    tri = np.asarray(triangles, np.int64)
    nxt = np.roll(tri, -1, axis=1)
    key = (np.minimum(tri, nxt) * np.int64(n_vertices) + np.maximum(tri, nxt)).ravel()
    order = argsort_stable(key)
    same = key[order[1:]] == key[order[:-1]]
    e0, e1 = order[:-1][same], order[1:][same]
    # Edge e of triangle t = e // 3 runs from corner e % 3 to the next; the far
    # corner is the one after that.
    pairs = np.stack([e0 // 3, e1 // 3], axis=1)
    far = np.stack([tri[e0 // 3, (e0 % 3 + 2) % 3], tri[e1 // 3, (e1 % 3 + 2) % 3]], axis=1)
    if edges:
        shared = np.stack([tri[e0 // 3, e0 % 3], tri[e0 // 3, (e0 % 3 + 1) % 3]], axis=1)
        return pairs, far, shared
    return pairs, far


def feature_edges(part: "Part", angle_deg: float = 8.0) -> np.ndarray:
    """Edges where the surface bends by more than ``angle_deg``: a CAD-style outline.

    The edges of a drawing: face outlines and sharp creases, not the facets of
    a finely tessellated curved surface. Returns (k, 2) vertex ids.
    """
    pairs, _, shared = part.adjacency
    normals = part.triangle_normals
    cos = np.einsum("ij,ij->i", normals[pairs[:, 0]], normals[pairs[:, 1]])
    return shared[cos < np.cos(np.radians(angle_deg))]


def _triangle_frame(vertices, triangles):
    """Unit normals, doubled areas and longest side of each triangle (one gather)."""
    corners = vertices[triangles]
    e01 = corners[:, 1] - corners[:, 0]
    e02 = corners[:, 2] - corners[:, 0]
    e12 = corners[:, 2] - corners[:, 1]
    cross = np.cross(e01, e02)
    double_area = np.sqrt(np.einsum("ij,ij->i", cross, cross))
    normals = cross / np.where(double_area > 0, double_area, 1.0)[:, None]
    longest = np.sqrt(np.maximum(np.maximum(np.einsum("ij,ij->i", e01, e01),
                                            np.einsum("ij,ij->i", e02, e02)),
                                 np.einsum("ij,ij->i", e12, e12)))
    return normals, double_area, longest


def merge_coplanar(vertices, triangles, *, angle, planar, adjacency=None, frame=None):
    """Group adjacent triangles into planar faces.

    Two adjacent triangles join when the smaller one's far vertex lies within
    ``planar`` of the larger one's plane *and* their normals are within
    ``angle``: distance alone would fuse the fine facets of a hole wall. A
    sliver's normal is only known to about ``planar / height``, so the angle
    test allows that much for slivers. Groups are then checked against their
    own mean normal, so a slowly curving surface cannot creep into one face.

    Parameters
    ----------
    vertices : (n_vertices, 3) float
    triangles : (n, 3) int
        Closed, consistently wound.
    angle : float
        Radians.
    planar : float
        Absolute distance.
    adjacency : tuple, optional
        ``edge_adjacency(triangles, len(vertices))`` if already known.
    frame : tuple, optional
        ``_triangle_frame(vertices, triangles)`` if already known.

    Returns
    -------
    labels : (n,) int
        Face id of each triangle, numbered in order of first triangle.
    """
    vertices = np.asarray(vertices, float)
    triangles = np.asarray(triangles, np.int64)
    n = len(triangles)
    normals, double_area, longest = (_triangle_frame(vertices, triangles) if frame is None
                                     else frame)
    # Smallest altitude of each triangle: how well its normal is defined.
    height = double_area / longest.clip(1e-300)
    slack = np.maximum(angle, np.arctan(planar / height.clip(1e-300)))
    adjacency, far_corner = (edge_adjacency(triangles, len(vertices)) if adjacency is None
                             else adjacency[:2])
    if len(adjacency):
        big_side = (double_area[adjacency[:, 1]] > double_area[adjacency[:, 0]]).astype(int)
        rows = np.arange(len(adjacency))
        big = adjacency[rows, big_side]
        far = far_corner[rows, 1 - big_side]
        origin = vertices[triangles[big, 0]]
        distance = np.abs(np.einsum("ij,ij->i", vertices[far] - origin, normals[big]))
        cos = np.einsum("ij,ij->i", normals[adjacency[:, 0]], normals[adjacency[:, 1]])
        limit = np.minimum(np.maximum(slack[adjacency[:, 0]], slack[adjacency[:, 1]]), np.pi / 2)
        join = (distance <= planar) & (cos >= np.cos(limit))
        pairs = adjacency[join]
    else:
        pairs = np.empty((0, 2), int)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    labels = _split_drifting(labels, normals, pairs, np.minimum(slack, np.pi / 2))
    # Renumber by first occurrence so ids follow the file's triangle order
    # (connected_components already numbers so unless groups were split).
    seen = np.maximum.accumulate(labels)
    if len(labels) and labels[0] == 0 and (np.diff(seen) <= 1).all() and (
            labels <= seen).all():
        return labels
    _, inverse = np.unique(labels, return_inverse=True)
    _, first = np.unique(inverse, return_index=True)
    rank = np.empty(len(first), int)
    rank[np.argsort(first)] = np.arange(len(first))
    return rank[inverse]


def _split_drifting(labels, normals, pairs, slack):
    """Split groups whose triangles stray from the group's mean normal."""
    n_groups = labels.max() + 1 if len(labels) else 0
    mean = np.stack([np.bincount(labels, weights=normals[:, j], minlength=n_groups)
                     for j in range(3)], axis=1)
    mean /= np.linalg.norm(mean, axis=1, keepdims=True).clip(1e-300)
    stray = np.einsum("ij,ij->i", normals, mean[labels]) < np.cos(slack)
    bad = np.unique(labels[stray])
    if not len(bad):
        return labels
    # Rare: grow regions against each seed's own normal instead.
    labels = labels.copy()
    next_label = n_groups
    neighbours = {}
    # Only the pairs inside the groups to split (a pair never joins two groups),
    # as Python ints: a loop over all numpy rows cost more than the regrowing.
    for a, b in pairs[np.isin(labels[pairs[:, 0]], bad)].tolist():
        neighbours.setdefault(a, []).append(b)
        neighbours.setdefault(b, []).append(a)
    for group_members in _members(labels, bad):
        members = set(group_members.tolist())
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


def _members(labels, groups):
    """The triangles of each of the sorted ``groups``, in one pass over ``labels``."""
    inside = np.flatnonzero(np.isin(labels, groups))
    inside = inside[np.argsort(labels[inside], kind="stable")]
    return np.split(inside, np.searchsorted(labels[inside], groups[1:]))


@dataclass(frozen=True, eq=False)
class Part:
    """A closed, consistently wound triangle mesh with its centre of gravity.

    Arrays are read-only, so a part can be shared between threads and used as
    a cache key (:attr:`key`). Coordinates are in the file's own frame.

    ``units`` (``"mm"``, ``"cm"``, ``"m"`` or ``"inch"``; :mod:`planner.units`)
    is a label of the file's numbers: nothing the planner computes depends on
    it, so it is not part of :attr:`key`, and :meth:`with_units` relabels
    without rescaling.
    """

    vertices: np.ndarray
    triangles: np.ndarray
    com: np.ndarray
    source: str = ""
    com_given: bool = False
    notes: tuple[str, ...] = ()
    tol: Tolerances = field(default=TOL)
    units: str = DEFAULT_UNITS

    def __post_init__(self):
        if self.units not in UNITS:
            raise ValueError(f"units must be one of {', '.join(UNITS)}, not {self.units!r}")
        object.__setattr__(self, "vertices", readonly(self.vertices, float))
        object.__setattr__(self, "triangles", readonly(self.triangles, np.int64))
        object.__setattr__(self, "com", readonly(self.com, float))

    def with_units(self, units: str, note: str = "") -> "Part":
        """The same part labelled with other ``units``: its numbers are not rescaled.

        Shares the arrays and everything computed so far (nothing derived
        depends on units, and :attr:`key` is the same). ``note`` is added to
        :attr:`notes` (why these units, when the file did not say).
        """
        if units == self.units and not note:
            return self
        part = replace(self, units=units, notes=self.notes + ((note,) if note else ()))
        names = {f.name for f in fields(self)}
        part.__dict__.update({k: v for k, v in self.__dict__.items() if k not in names})
        return part

    @cached_property
    def key(self) -> str:
        """Content hash of geometry, COG and tolerances (not of the units label)."""
        h = hashlib.blake2b(digest_size=16)
        for array in (self.vertices, self.triangles, self.com):
            h.update(array.tobytes())
        h.update(repr(self.tol).encode())
        return h.hexdigest()

    @cached_property
    def mesh(self) -> "trimesh.Trimesh":
        import trimesh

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
    def _frame(self) -> tuple:
        """(normals, doubled areas, longest sides) of the triangles, computed once."""
        return tuple(readonly(a) for a in _triangle_frame(self.vertices, self.triangles))

    @property
    def triangle_normals(self) -> np.ndarray:
        return self._frame[0]

    @cached_property
    def triangle_areas(self) -> np.ndarray:
        return readonly(0.5 * self._frame[1])

    @cached_property
    def adjacency(self) -> tuple:
        """``edge_adjacency(..., edges=True)``: neighbour pairs, far corners, shared edges.

        int32 where the vertex count allows (half the memory of a 1M-triangle part).
        """
        out = edge_adjacency(self.triangles, len(self.vertices), edges=True)
        dtype = np.int32 if len(self.vertices) < 2**31 else np.int64
        return tuple(readonly(a, dtype) for a in out)

    @cached_property
    def face_ids(self) -> np.ndarray:
        """(n_triangles,) int: the planar face each triangle belongs to."""
        from .hull import merge_faces  # the same merge as the hull's faces

        return readonly(merge_faces(self.vertices, self.triangles, scale=self.scale,
                                    tol=self.tol, adjacency=self.adjacency, frame=self._frame))

    @property
    def n_faces(self) -> int:
        return int(self.face_ids.max()) + 1 if len(self.face_ids) else 0

    @cached_property
    def face_normals(self) -> np.ndarray:
        """(n_faces, 3): area-weighted unit normal of each merged face."""
        weighted = self.triangle_normals * self.triangle_areas[:, None]
        normals = np.stack([np.bincount(self.face_ids, weights=weighted[:, j],
                                        minlength=self.n_faces) for j in range(3)], axis=1)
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

    def cached(self, name: str):
        """The lazily computed property ``name`` if it is computed already, else None.

        Never computes: for callers that must not stall (the GUI thread shows
        "…" until the planner's process has computed, say, ``face_ids``).

        Parameters
        ----------
        name : str
            Name of a ``cached_property`` of :class:`Part` (``"face_ids"``,
            ``"volume"``, ``"adjacency"``...).

        Raises
        ------
        AttributeError
            ``name`` is not a cached property (a typo would otherwise read as
            "not computed yet" forever).
        """
        if not isinstance(getattr(type(self), name, None), cached_property):
            raise AttributeError(f"Part has no cached property {name!r}")
        return self.__dict__.get(name)

    _PRIMABLE = ("face_ids", "volume")

    def prime_cache(self, **derived) -> None:
        """Fill lazily computed properties with values computed elsewhere.

        For results of another process that computed them from this same
        content (``face_ids``, ``volume``), so they are not computed twice.
        Values already known are kept.
        """
        for name, value in derived.items():
            if name not in self._PRIMABLE:
                raise ValueError(f"{name} is not a primable property of Part")
            if name in self.__dict__:
                continue
            if name == "face_ids":
                value = readonly(value, np.int64)
                if value.shape != (self.n_triangles,):
                    raise ValueError("face_ids must have one entry per triangle")
            else:
                value = float(value)
            self.__dict__[name] = value

    def summary(self) -> dict:
        return {"source": self.source, "triangles": self.n_triangles, "faces": self.n_faces,
                "volume": self.volume, "com": [float(x) for x in self.com],
                "units": self.units}
