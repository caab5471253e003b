"""The plugin registry: importers, exporters, grasp criteria and edit tools.

Plugins are found through four entry-point groups (see
:data:`planner.plugin_api.GROUPS`), loaded on first use and cached. The
built-ins in ``plugins/`` are registered through the same entry points by the
``pivotfeed`` distribution itself.

A plugin that fails to import, raises on construction or lacks an attribute of
its protocol is logged, recorded as ``"failed"`` with its error (see
:func:`records`) and skipped: a broken plugin never takes down the window, the
planner's process or a command-line run.

Duplicates (two importers for one suffix, two edit tools of one kind, two
criteria with one id, two exporters for one suffix and subject): **the built-in
always wins**, so installing a plugin never changes how the formats PivotFeed
ships with behave; among third-party plugins the first in (distribution name,
entry-point name) order wins. The loser is recorded as ``"shadowed"``, with the
name of the winner as its error text, and is not used.

Nothing here imports Qt.
"""
from __future__ import annotations

import importlib
import inspect
import logging
import threading
import traceback
from dataclasses import dataclass
from importlib.metadata import entry_points
from pathlib import Path
from typing import Any

from planner.plugin_api import GROUPS, EditTool, Exporter, GraspCriterion, Importer, _check
from planner.types import UserError

__all__ = ["PluginRecord", "Registry", "records", "importers", "importer_for", "load_part",
           "exporters", "exporter_for", "edit_tools", "grasp_criteria", "mesh_suffixes",
           "clear_cache", "BUILTIN_DISTRIBUTION", "SUBJECTS"]

log = logging.getLogger(__name__)

BUILTIN_DISTRIBUTION = "pivotfeed"
"""Plugins of this distribution are the built-ins (they win duplicates)."""

SUBJECTS = ("mesh", "plan", "report")
"""What an exporter writes (:class:`planner.plugin_api.Exporter`)."""

_PROTOCOLS = {"importers": Importer, "exporters": Exporter,
              "grasp_criteria": GraspCriterion, "edit_tools": EditTool}
_KEYS = {  # extension point -> the keys a plugin claims (duplicates are resolved on them)
    "importers": lambda p: [s.lower() for s in p.suffixes],
    "exporters": lambda p: [(p.subject, s.lower()) for s in p.suffixes],
    "grasp_criteria": lambda p: [p.id],
    "edit_tools": lambda p: [p.kind],
}


@dataclass(frozen=True)
class PluginRecord:
    """What the registry knows of one entry point (for Help → Plugins and logs).

    ``status`` is ``"loaded"``, ``"failed"`` (``error`` says why) or
    ``"shadowed"`` (a duplicate; ``error`` names the plugin used instead).
    """

    name: str
    group: str  # the extension point: "importers", "exporters", ...
    value: str  # "module:attribute"
    distribution: str
    version: str
    status: str
    error: str = ""

    @property
    def builtin(self) -> bool:
        return self.distribution == BUILTIN_DISTRIBUTION


class Registry:
    """Plugins of the four extension points, each group loaded on first use.

    Parameters
    ----------
    eps : callable, optional
        ``eps(group) -> iterable of EntryPoint``; default
        ``importlib.metadata.entry_points(group=...)``. Tests pass their own.
    """

    def __init__(self, eps=None):
        self._eps = eps or (lambda group: entry_points(group=group))
        self._lock = threading.RLock()  # the planner's process loads from worker threads
        self._plugins: dict[str, dict[Any, Any]] = {}  # point -> key -> plugin
        self._records: dict[str, list[PluginRecord]] = {}

    # ------------------------------------------------------------------ loading
    def _group(self, point: str) -> dict:
        with self._lock:
            if point not in self._plugins:
                self._plugins[point], self._records[point] = self._load(point)
            return self._plugins[point]

    def _load(self, point: str):
        found = []
        for ep in self._eps(GROUPS[point]):
            dist = getattr(ep, "dist", None)
            name = _normalise(dist.metadata["Name"] or "") if dist is not None else ""
            version = dist.version if dist is not None else ""
            found.append((name != BUILTIN_DISTRIBUTION, name or "", ep.name, ep, version))
        # Built-ins first (they win duplicates), then by distribution and name:
        # the same order on every machine, whatever sys.path's order.
        found.sort(key=lambda f: f[:3])
        plugins, records, owners = {}, [], {}
        for _, dist, name, ep, version in found:
            record = dict(name=name, group=point, value=ep.value, distribution=dist,
                          version=version)
            try:
                plugin = self._instantiate(ep, point)
            except Exception as err:  # anything a third-party import can raise
                # One line for the user (Help → Plugins has the details); the
                # traceback only for whoever turns on debug logging.
                log.warning("plugin %s (%s, %s %s) failed and is skipped: %s", name, point,
                            dist, version, _error_text(err))
                log.debug("plugin %s failed", name, exc_info=not isinstance(err, _Incomplete))
                records.append(PluginRecord(**record, status="failed",
                                            error=_error_text(err)))
                continue
            keys = _KEYS[point](plugin)
            taken = [owners[k] for k in keys if k in owners]
            if taken and len(taken) == len(keys):
                log.info("plugin %s (%s) is shadowed by %s", name, point, taken[0])
                records.append(PluginRecord(**record, status="shadowed",
                                            error=f"shadowed by {taken[0]}"))
                continue
            lost = [_key_text(k) for k in keys if k in owners]
            for k in keys:
                if k not in owners:  # a partial overlap keeps the keys nobody else has
                    owners[k] = f"{name} ({dist})"
                    plugins[k] = plugin
            records.append(PluginRecord(**record, status="loaded", error=(
                f"shadowed for {', '.join(lost)}" if lost else "")))
        return plugins, records

    @staticmethod
    def _instantiate(ep, point: str):
        obj = ep.load()
        if inspect.isclass(obj):
            obj = obj()  # a class registers its default instance
        missing = _check(obj, _PROTOCOLS[point])
        if missing:
            raise _Incomplete(f"{type(obj).__name__} is not a {_PROTOCOLS[point].__name__}: "
                              f"it has no {', '.join(missing)}")
        if point in ("importers", "exporters"):
            suffixes = obj.suffixes
            if isinstance(suffixes, str) or not all(
                    isinstance(s, str) and s.startswith(".") for s in suffixes):
                raise _Incomplete(f"{type(obj).__name__}.suffixes must be a tuple of "
                                  f"suffixes with the dot, such as ('.stl',)")
        if point == "exporters" and obj.subject not in SUBJECTS:
            raise _Incomplete(f"{type(obj).__name__}.subject must be one of "
                              f"{', '.join(SUBJECTS)}, not {obj.subject!r}")
        return obj

    # ------------------------------------------------------------------ queries
    def records(self) -> list[PluginRecord]:
        """Every entry point of every group, loaded or not (loads all groups)."""
        for point in GROUPS:
            self._group(point)
        with self._lock:
            return [r for point in GROUPS for r in self._records[point]]

    def importers(self) -> dict[str, Importer]:
        """Suffix (lower case, with the dot) -> importer."""
        return dict(self._group("importers"))

    def mesh_suffixes(self) -> tuple[str, ...]:
        """Every suffix an importer reads, for file dialogs."""
        return tuple(self._group("importers"))

    def importer_for(self, path) -> Importer:
        """The importer of ``path``'s suffix.

        Raises
        ------
        planner.PartError
            For a suffix no importer reads: the message lists the formats.
        """
        from planner.loading import PartError  # trimesh: only when a part is read

        path = Path(path)
        importer = self._group("importers").get(path.suffix.lower())
        if importer is None:
            raise PartError(f"{path.name} is not a mesh file PivotFeed can read.",
                            f"Supported formats: {_formats(self.importers())}. A plugin can "
                            f"add more (Help → Plugins lists the installed ones).")
        return importer

    def load_part(self, path, com=None):
        """Read a part with the importer of its suffix (see :meth:`importer_for`)."""
        from planner.loading import PartError

        path = Path(path)
        if not path.exists():
            raise PartError(f"{path} does not exist.", "Check the path and choose the part "
                            "file again.")
        return self.importer_for(path).load(path, com=com)

    def exporters(self, subject: str | None = None) -> dict[str, Exporter]:
        """Suffix -> exporter, of one ``subject`` (``"mesh"``, ``"plan"``, ``"report"``).

        With no subject, every exporter (a suffix two subjects share goes to the
        first subject of :data:`SUBJECTS`).
        """
        out = {}
        for subj in SUBJECTS if subject is None else (subject,):
            for (s, suffix), exporter in self._group("exporters").items():
                if s == subj:
                    out.setdefault(suffix, exporter)
        return out

    def exporter_for(self, path, subject: str | None = None) -> Exporter:
        """The exporter of ``path``'s suffix (and ``subject``, if given).

        Raises
        ------
        planner.types.UserError
            For a suffix no exporter writes: the message lists those that do.
        """
        path = Path(path)
        choices = self.exporters(subject)
        exporter = choices.get(path.suffix.lower())
        if exporter is None:
            what = {"mesh": "a mesh", "plan": "plan data", "report": "a report"}.get(
                subject, "anything")
            raise UserError(f"PivotFeed cannot export {what} as "
                            f"{path.suffix or 'a file without a suffix'} ({path.name}).",
                            f"Choose a name ending in {', '.join(choices) or '(none)'}; a "
                            f"plugin can add more.")
        return exporter

    def edit_tools(self) -> dict[str, EditTool]:
        """Tool kind -> edit tool, built-ins first."""
        return dict(self._group("edit_tools"))

    def grasp_criteria(self) -> dict[str, GraspCriterion]:
        """Criterion id -> criterion."""
        return dict(self._group("grasp_criteria"))


class _Incomplete(TypeError):
    """A plugin object that does not implement its protocol."""


def _error_text(err: BaseException) -> str:
    if isinstance(err, _Incomplete):
        return str(err)
    where = traceback.extract_tb(err.__traceback__)[-1:] if err.__traceback__ else []
    at = f" ({Path(where[0].filename).name}:{where[0].lineno})" if where else ""
    return f"{type(err).__name__}: {err}{at}"


def _normalise(name: str) -> str:
    return name.lower().replace("_", "-").replace(".", "-")


def _key_text(key) -> str:
    return key[1] if isinstance(key, tuple) else str(key)


def _formats(importers: dict) -> str:
    families: dict[int, list[str]] = {}
    names = {}
    for suffix, imp in importers.items():
        families.setdefault(id(imp), []).append(suffix)
        names[id(imp)] = imp.name
    return "; ".join(f"{names[k]} ({' '.join(v)})" for k, v in families.items())


# --------------------------------------------------------------------------- the default registry

_registry = Registry()
_registry_lock = threading.Lock()


def _default() -> Registry:
    with _registry_lock:
        return _registry


def clear_cache() -> None:
    """Forget what was loaded: the next query reads the entry points again.

    For tests that install a plugin, and after installing one at run time.
    """
    global _registry
    importlib.invalidate_caches()  # importlib.metadata caches each path's listing
    with _registry_lock:
        _registry = Registry()


def records() -> list[PluginRecord]:
    """See :meth:`Registry.records`."""
    return _default().records()


def importers() -> dict[str, Importer]:
    """See :meth:`Registry.importers`."""
    return _default().importers()


def importer_for(path) -> Importer:
    """See :meth:`Registry.importer_for`."""
    return _default().importer_for(path)


def load_part(path, com=None):
    """See :meth:`Registry.load_part`."""
    return _default().load_part(path, com=com)


def mesh_suffixes() -> tuple[str, ...]:
    """See :meth:`Registry.mesh_suffixes`."""
    return _default().mesh_suffixes()


def exporters(subject: str | None = None) -> dict[str, Exporter]:
    """See :meth:`Registry.exporters`."""
    return _default().exporters(subject)


def exporter_for(path, subject: str | None = None) -> Exporter:
    """See :meth:`Registry.exporter_for`."""
    return _default().exporter_for(path, subject)


def edit_tools() -> dict[str, EditTool]:
    """See :meth:`Registry.edit_tools`."""
    return _default().edit_tools()


def grasp_criteria() -> dict[str, GraspCriterion]:
    """See :meth:`Registry.grasp_criteria`."""
    return _default().grasp_criteria()


def grasp_criterion(criterion_id: str) -> GraspCriterion:
    """The installed criterion ``criterion_id``, or a :class:`UserError` naming the installed ones."""
    criteria = grasp_criteria()
    if criterion_id not in criteria:
        raise UserError(f"No grasp criterion {criterion_id!r} is installed.",
                        "Use one of " + ", ".join(criteria) + " (Help → Plugins lists them).")
    return criteria[criterion_id]
