"""Pose identity across edits: which pose after an edit is which pose before it.

A pose is its resting normal; an edit that keeps a face keeps the pose, so the
numbers a designer has seen survive the edit. Nothing here imports Qt.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

__all__ = [
    "VISIBLE_MU",
    "PoseNumbering",
    "cell_changes",
    "changed_cells",
    "match_poses",
    "relabel",
    "relabel_capturing",
    "relabel_regions",
    "stable_order",
]


def _angles(a, b) -> np.ndarray:
    """(len(a), len(b)) angles between unit vectors; atan2 stays accurate near 0."""
    a = np.asarray(a, float).reshape(-1, 3)
    b = np.asarray(b, float).reshape(-1, 3)
    cross = np.linalg.norm(np.cross(a[:, None, :], b[None, :, :]), axis=2)
    return np.arctan2(cross, a @ b.T)


def _match(old_ids, old_normals, new_ids, new_normals, angle) -> dict[int, int]:
    """Greedy one-to-one matching, closest pairs first."""
    if not len(old_ids) or not len(new_ids):
        return {}
    angles = _angles(new_normals, old_normals)
    rows, cols = np.nonzero(angles <= angle)
    order = np.argsort(angles[rows, cols], kind="stable")
    mapping, used = {}, set()
    for r, c in zip(rows[order], cols[order]):
        if new_ids[r] not in mapping and old_ids[c] not in used:
            mapping[new_ids[r]] = old_ids[c]
            used.add(old_ids[c])
    return mapping


def match_poses(old_poses: Sequence, new_poses: Sequence, *, angle: float = 1e-6) -> dict[int, int]:
    """Map the poses after an edit to the poses before it that rest on the same normal.

    Parameters
    ----------
    old_poses, new_poses : sequence of Pose
        Anything with ``id`` and a (3,) unit ``normal``.
    angle : float
        Radians within which two normals are the same.

    Returns
    -------
    dict
        ``{new_id: old_id}`` for the new poses whose normal survived (one to one).
    """
    return _match([p.id for p in old_poses], [p.normal for p in old_poses],
                  [p.id for p in new_poses], [p.normal for p in new_poses], angle)


def stable_order(old_ids_by_normal, new_poses: Sequence, *, angle: float = 1e-6) -> list[int]:
    """Display numbers for the poses after an edit.

    Parameters
    ----------
    old_ids_by_normal : mapping or sequence
        The numbers shown before the edit: ``{number: normal}``, ``[(number,
        normal), ...]``, or a sequence of poses (numbered by ``id``).
    new_poses : sequence of Pose
    angle : float
        Radians.

    Returns
    -------
    list of int
        One number per new pose, in ``new_poses`` order: a surviving pose keeps
        its old number, a new pose gets the next number above all old ones (a
        vanished pose's number is not reused, so a number always means one face).
    """
    if isinstance(old_ids_by_normal, Mapping):
        items = list(old_ids_by_normal.items())
    else:
        items = [(p.id, p.normal) if hasattr(p, "normal") else tuple(p) for p in old_ids_by_normal]
    numbers = [int(n) for n, _ in items]
    mapping = _match(numbers, [np.asarray(v, float) for _, v in items],
                     list(range(len(new_poses))), [p.normal for p in new_poses], angle)
    next_free = max(numbers, default=0) + 1
    out = []
    for i in range(len(new_poses)):
        if i in mapping:
            out.append(mapping[i])
        else:
            out.append(next_free)
            next_free += 1
    return out


VISIBLE_MU = 5e-4
"""Friction changes below this do not count as changes: half the last of the three
decimals the window's tooltips, the PDF and the plan panel show. A boolean's float32
output moves frictions by ~1e-8 (0.26794917 -> 0.26794921); such noise must not
outline a cell as changed by the edit."""


def changed_cells(old_matrix, new_matrix, mapping: Mapping[int, int], *,
                  tol: float = VISIBLE_MU) -> set[tuple[int, int]]:
    """Cells whose minimum friction changed visibly in an edit, or that are new.

    Parameters
    ----------
    old_matrix, new_matrix : TransitionMatrix or (m, m) float
        ``min_mu`` in the order of its poses (an array: indexed by pose id - 1; inf: no
        grasp, nan: diagonal).
    mapping : dict
        ``{new_id: old_id}`` from :func:`match_poses`.
    tol : float
        Absolute friction difference that counts as a change (default: what a
        user can see, :data:`VISIBLE_MU`). A cell that gains or loses its grasp
        always counts.

    Returns
    -------
    set of (int, int)
        ``(source, target)`` in new pose ids; the diagonal is never included.
    """
    return set(cell_changes(old_matrix, new_matrix, mapping, tol=tol))


def cell_changes(old_matrix, new_matrix, mapping: Mapping[int, int], *,
                 tol: float = VISIBLE_MU) -> dict[tuple[int, int], tuple[float | None, float]]:
    """:func:`changed_cells` with what each was: ``{(source, target): (before, after)}``.

    ``before`` is None for a cell of a new pose; ``inf`` means no grasp.
    """
    old = np.asarray(getattr(old_matrix, "min_mu", old_matrix), float)
    new = np.asarray(getattr(new_matrix, "min_mu", new_matrix), float)
    n_old, n_new = len(old), len(new)
    # A matrix's rows follow its poses, whose ids may have gaps (the tip-angle filter).
    new_ids = [p.id for p in new_matrix.poses] if hasattr(new_matrix, "poses") else \
        list(range(1, n_new + 1))
    old_row = getattr(old_matrix, "index_of", None) or {i: i - 1 for i in range(1, n_old + 1)}
    # Old index of each new pose, -1 where the pose is new.
    back = np.array([old_row.get(mapping.get(i, 0), -1) for i in new_ids], int).reshape(-1)
    back[(back < 0) | (back >= n_old)] = -1
    known = (back[:, None] >= 0) & (back[None, :] >= 0)
    before = np.full((n_new, n_new), np.nan)
    rows, cols = np.nonzero(known)
    before[rows, cols] = old[back[rows], back[cols]]
    with np.errstate(invalid="ignore"):  # inf - inf
        same = (before == new) | (np.isfinite(before) & np.isfinite(new)
                                  & (np.abs(before - new) <= tol))
    changed = ~known | ~same
    np.fill_diagonal(changed, False)
    return {(new_ids[i], new_ids[j]): (None if not known[i, j] else float(before[i, j]),
                                       float(new[i, j]))
            for i, j in zip(*np.nonzero(changed))}



class PoseNumbering:
    """Display numbers of poses, kept across edits while a pose's normal survives.

    Every number ever given is remembered with its normal, so a pose that an
    edit removes and a later edit (or an undo) brings back gets its old number,
    and a number always means one face. :meth:`reset` forgets them (a newly
    opened part).

    Attributes
    ----------
    labels : dict
        ``{pose id: display number}`` of the poses numbered last.
    """

    def __init__(self, *, angle: float = 1e-6):
        self.angle = angle
        self.labels: dict[int, int] = {}
        self._normals: dict[int, np.ndarray] = {}  # every number given -> its normal

    def reset(self) -> None:
        self.labels = {}
        self._normals = {}

    def numbers(self) -> dict[int, tuple[float, float, float]]:
        """``{number: normal}`` of every number ever given (what a project saves)."""
        return {n: tuple(float(x) for x in v) for n, v in sorted(self._normals.items())}

    def restore(self, numbers: Mapping | None) -> None:
        """Start from the numbers of :meth:`numbers` (a project's); None: from none."""
        self.labels = {}
        self._normals = {int(n): np.array(v, float) for n, v in (numbers or {}).items()}

    def relabel(self, matrix):
        """``matrix`` with its poses' display numbers as ids (:func:`relabel`).

        Its poses are numbered here (by normal, not trusting that the poses
        numbered last were these: ids 1..m are every part's): the poses on
        screen get the numbers they show, since every number given is kept.
        """
        # The poses the tip-angle filter removed are numbered too: one number, one face.
        removed = tuple(matrix.removed_poses)
        return relabel(matrix, self.number(tuple(matrix.poses) + removed))

    def number(self, poses: Sequence) -> dict[int, int]:
        """Number ``poses`` (see :func:`stable_order`); also kept as :attr:`labels`.

        Returns
        -------
        dict
            ``{pose id: display number}``.
        """
        poses = list(poses)
        numbers = stable_order(list(self._normals.items()), poses, angle=self.angle)
        for pose, n in zip(poses, numbers):
            self._normals.setdefault(n, np.asarray(pose.normal, float))
        self.labels = {p.id: n for p, n in zip(poses, numbers)}
        return self.labels

    def pose(self, poses: Sequence, number: int | None):
        """The pose of ``poses`` shown as ``number``, or None."""
        for p in poses:
            if self.labels.get(p.id) == number:
                return p
        return None

    def ids(self) -> dict[int, int]:
        """``{display number: pose id}``."""
        return {v: k for k, v in self.labels.items()}


def relabel(matrix, labels: Mapping[int, int] | None):
    """The same matrix with each pose's ``id`` its display number: what every output shows.

    Poses are ordered by number, ``min_mu`` and ``values`` permuted to that
    order, cells re-keyed and their ``source`` / ``target`` renumbered, so any
    writer (JSON, CSV, the PDF, the terminal table) that prints ``pose.id``
    prints the numbers the window shows without knowing of them. Numbers
    may have gaps (a vanished pose's number is never reused); marginal poses
    keep the planner's ids (they are not planned).

    Parameters
    ----------
    matrix : TransitionMatrix
    labels : dict or None
        ``{planner pose id: display number}`` for every pose (one to one);
        None: ``matrix`` itself.

    Returns
    -------
    TransitionMatrix
    """
    import dataclasses
    import types as pytypes

    from .types import readonly

    if labels is None or (all(labels.get(p.id) == p.id for p in matrix.poses)
                          and all(labels.get(p.id, p.id) == p.id
                                  for p in matrix.removed_poses)):
        return matrix
    ids = [p.id for p in matrix.poses]
    missing = [i for i in ids if i not in labels]
    numbers = [int(labels[i]) for i in ids if i in labels]
    if missing or len(set(numbers)) != len(numbers):
        raise ValueError(f"labels {dict(labels)} do not number poses {ids} one to one")
    order = sorted(range(len(ids)), key=lambda k: numbers[k])
    poses = tuple(dataclasses.replace(matrix.poses[k], id=numbers[k]) for k in order)
    cells = {(labels[s], labels[t]): dataclasses.replace(c, source=labels[s], target=labels[t])
             for (s, t), c in matrix.cells.items()}
    grid = np.ix_(order, order)
    values = None if matrix.values is None else readonly(np.asarray(matrix.values)[grid])
    removed = tuple(dataclasses.replace(p, id=int(labels[p.id])) if p.id in labels else p
                    for p in matrix.removed_poses)
    return dataclasses.replace(matrix, poses=poses, cells=pytypes.MappingProxyType(cells),
                               min_mu=readonly(np.asarray(matrix.min_mu)[grid]), values=values,
                               removed_poses=removed)


def _check_labels(ids, labels) -> None:
    numbers = [int(labels[i]) for i in ids if i in labels]
    if len(numbers) != len(ids) or len(set(numbers)) != len(numbers):
        raise ValueError(f"labels {dict(labels)} do not number poses {list(ids)} one to one")


def relabel_capturing(capturing, labels: Mapping[int, int] | None):
    """A :class:`planner.capturing.CapturingMatrix` with its poses' display numbers as ids.

    As :func:`relabel` for the exact matrix (the same ``labels``: give both the
    numbers of one :class:`PoseNumbering`): poses ordered by number, cells
    re-keyed, their ``source`` / ``target`` renumbered. None: ``capturing`` itself.
    """
    import dataclasses

    if labels is None or all(labels.get(p.id, p.id) == p.id for p in capturing.poses):
        return capturing
    ids = [p.id for p in capturing.poses]
    _check_labels(ids, labels)
    poses = tuple(sorted((dataclasses.replace(p, id=int(labels[p.id])) for p in capturing.poses),
                         key=lambda p: p.id))
    cells = {(int(labels[s]), int(labels[t])): dataclasses.replace(
        c, source=int(labels[s]), target=int(labels[t])) for (s, t), c in capturing.cells.items()}
    return dataclasses.replace(capturing, poses=poses, cells=cells)


def relabel_regions(regions: Sequence, labels: Mapping[int, int] | None) -> list:
    """Capture regions (:func:`planner.capture.capture_regions`) with their ``pose`` a
    display number, ordered by it; a region of a pose ``labels`` does not number keeps
    its id. None: the regions as they are."""
    import dataclasses

    if labels is None:
        return list(regions)
    out = [dataclasses.replace(r, pose=int(labels.get(r.pose, r.pose))) for r in regions]
    if len({r.pose for r in out}) != len(out):
        raise ValueError(f"labels {dict(labels)} give two capture regions one number")
    return sorted(out, key=lambda r: r.pose)
