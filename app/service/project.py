"""Project files: a base part, its edit history and the planning options, in one zip.

A ``.pivotfeed`` file is a zip holding ``project.json`` and the meshes:
``meshes/base.ply`` (binary PLY of the base part) and each tool mesh under
``meshes/<sha256>`` (the tool file's original bytes). ``project.json``::

    {"format": "pivotfeed.project/1", "app_version": "0.1.0",
     "base_mesh": "meshes/base.ply", "source": "bracket.stl", "com": null,
     "options": {"max_opening": null, "min_height": null, "edge_margin": null,
                 "min_tip_angle": null},
     "mu": 0.5, "edits": [...], "undo_index": 2, "units": "mm",
     "pose_numbers": [[1, [0.0, 0.0, -1.0]], [2, [0.0, 0.0, 1.0]], ...]}

``units`` (``"mm"``, ``"cm"``, ``"m"``, ``"inch"``) labels the part file's numbers
as the user chose or confirmed them; absent in older projects (then the units are
not stated). ``edits`` may hold ``{"op": "set_com", "com": [x, y, z] | null}``
entries (:data:`app.editing.COM_OP`) beside the booleans.

``pose_numbers`` are the pose numbers the window showed (every number it ever
gave, with its resting normal: :class:`planner.identity.PoseNumbering`), so the
window, the command line and every export of the project number its poses
alike; a project without them (older files) numbers them in the planner's order.

Project files come from other people: nothing is pickled or evaluated, the zip
is checked against bombs and path tricks before anything is read, and every
field, mesh and edit is validated. Every failure is a :class:`ProjectError`.
Writes are atomic: a temporary file in the same folder, fsync, ``os.replace``.
Nothing here imports Qt.
"""
from __future__ import annotations

import hashlib
import io
import json
import math
import warnings
import zipfile
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath
from typing import Mapping

import numpy as np

from planner import GripperOptions, Part, PartError, make_part
from planner.fileio import atomic_write
from planner.types import DEFAULT_MU, UserError
from planner.units import detect_units, parse_units

from app import plugins
from app.editing import EditError, apply_edit, validate_edit

__all__ = ["FORMAT", "SUFFIX", "EXPORT_FORMATS", "ProjectError", "Project", "save_project",
           "load_project", "load_input", "export_mesh", "atomic_write", "app_version"]

FORMAT = "pivotfeed.project/1"
SUFFIX = ".pivotfeed"
EXPORT_FORMATS = (".stl", ".3mf", ".ply", ".obj")
BASE_MESH = "meshes/base.ply"

MAX_TOTAL_BYTES = 512 * 1024 ** 2  # uncompressed, all members together
MAX_MEMBERS = 1000
MAX_JSON_BYTES = 16 * 1024 ** 2
MAX_EDITS = 10_000

_TOP_KEYS = {"format", "app_version", "base_mesh", "source", "com", "options", "mu",
             "edits", "undo_index", "units", "pose_numbers"}
MAX_POSE_NUMBERS = 100_000
_DAMAGED = "The file may be damaged or not a PivotFeed project; open the part file itself instead."


class ProjectError(UserError):
    """A project file that cannot be read or written: what is wrong and what to do."""


def app_version() -> str:
    """The installed PivotFeed version, or ``"unknown"``."""
    try:
        from importlib.metadata import version
        return version("pivotfeed")
    except Exception:
        return "unknown"


@dataclass
class Project:
    """What a project file holds.

    Attributes
    ----------
    base : Part
        The part as loaded, before any edit (its COG is the user's if ``base.com_given``).
    edits : list of dict
        Edits, oldest first (see :mod:`planner.editing`); normalised with
        ``validate_edit`` on construction, which raises ``EditError``.
    undo_index : int or None
        How many of ``edits`` are applied (the rest were undone); None means all.
    options : GripperOptions
    mu : float or None
        Friction coefficient; None means infinite.
    source : str
        The part's original file name (defaults to ``base.source``).
    meshes : dict
        Tool mesh bytes by sha256, for the ``mesh`` edits.
    app_version : str
        The version that wrote the file (on load) or writes it.
    units : str or None
        The units of the part file's numbers (:mod:`planner.units`), as the user
        chose or confirmed them; None: not stated (a project of an older version).
        On load, ``base`` carries them (``"mm"`` when None).
    pose_numbers : dict
        ``{number: (3,) normal}``: every pose number the window gave
        (:meth:`planner.identity.PoseNumbering.numbers`); empty: the planner's order.
    """

    base: Part
    edits: list = field(default_factory=list)
    undo_index: int | None = None
    options: GripperOptions = field(default_factory=GripperOptions)
    mu: float | None = DEFAULT_MU
    source: str = ""
    meshes: dict = field(default_factory=dict)
    app_version: str = field(default_factory=app_version)
    units: str | None = None
    pose_numbers: dict = field(default_factory=dict)

    def __post_init__(self):
        self.edits = [validate_edit(e) for e in self.edits]  # raises EditError
        if self.undo_index is None:
            self.undo_index = len(self.edits)
        if not self.source:
            self.source = self.base.source

    def part(self, n_edits: int | None = None) -> Part:
        """The part after the first ``n_edits`` edits (default ``undo_index``).

        Parts already computed are reused, so asking for ``part(1)``, ``part(2)``,
        ... replays each edit once.

        Raises
        ------
        EditError
        """
        n = self.undo_index if n_edits is None else n_edits
        if not 0 <= n <= len(self.edits):
            raise IndexError(f"the project has {len(self.edits)} edits, not {n}")
        wanted = [self.base.key] + [json.dumps(e, sort_keys=True) for e in self.edits[:n]]
        chain = self.__dict__.setdefault("_chain", [])  # parts, and what each came from
        k = 0
        while k < min(len(chain), len(wanted)) and chain[k][0] == wanted[k]:
            k += 1
        if k < min(len(chain), len(wanted)):
            del chain[k:]  # the base or an edit was replaced since
        if not chain:
            chain.append((wanted[0], self.base))
        while len(chain) <= n:
            i = len(chain)
            chain.append((wanted[i], apply_edit(chain[-1][1], self.edits[i - 1], self.meshes)))
        return chain[n][1]

    def parts(self) -> list[Part]:
        """The base part and the part after each edit: ``len(edits) + 1`` parts.

        Raises
        ------
        EditError
        """
        return [self.part(k) for k in range(len(self.edits) + 1)]

    def numbering(self):
        """A :class:`planner.identity.PoseNumbering` that starts from :attr:`pose_numbers`."""
        from planner.identity import PoseNumbering

        numbering = PoseNumbering()
        numbering.restore(self.pose_numbers)
        return numbering

    def relabel(self, matrix):
        """``matrix`` (of this project's part) with the poses numbered as the window shows
        them (:func:`planner.identity.relabel`)."""
        return self.numbering().relabel(matrix)


# --------------------------------------------------------------------------- writing

def _project_json(project: Project) -> dict:
    edits = [validate_edit(e) for e in project.edits]
    if not (isinstance(project.undo_index, int) and 0 <= project.undo_index <= len(edits)):
        raise ProjectError(f"The undo index {project.undo_index!r} is outside the history of "
                           f"{len(edits)} edits.", "This is a bug of PivotFeed; please report it.")
    base = project.base
    return {"format": FORMAT, "app_version": project.app_version or app_version(),
            "base_mesh": BASE_MESH, "source": project.source or base.source,
            "com": [float(x) for x in base.com] if base.com_given else None,
            "options": project.options.as_dict(), "mu": project.mu,
            "edits": edits, "undo_index": project.undo_index, "units": project.units,
            "pose_numbers": [[int(n), [float(x) for x in v]]
                             for n, v in sorted(project.pose_numbers.items())]}


def save_project(path, project: Project) -> None:
    """Write a project file atomically; a failure leaves any previous file intact.

    Raises
    ------
    ProjectError
        If the project is inconsistent (a tool mesh missing) or the file cannot be written.
    """
    path = Path(path)
    try:
        doc = _project_json(project)
    except EditError as err:
        raise ProjectError(f"An edit of the project is invalid: {err.message}", err.hint) from err
    tools = {}
    for edit in doc["edits"]:
        if edit.get("tool", {}).get("kind") == "mesh":
            sha = edit["tool"]["sha256"]
            data = project.meshes.get(sha)
            if data is None or hashlib.sha256(data).hexdigest() != sha:
                raise ProjectError(f"The tool mesh {edit['tool']['name']} is missing from the "
                                   "project.", "Load the tool file again before saving.")
            tools[sha] = data
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("project.json", json.dumps(doc, indent=1, allow_nan=False))
        zf.writestr(BASE_MESH, _ply_bytes(project.base))
        for sha, data in tools.items():
            zf.writestr(f"meshes/{sha}", data)
    try:
        atomic_write(path, buffer.getvalue())
    except OSError as err:
        raise ProjectError(f"{path.name} could not be saved ({err.strerror or err}).",
                           "Check that the folder exists, that you may write to it and that "
                           "the disk is not full.") from err


def _trimesh(part: Part):
    """The part as a trimesh mesh, for trimesh's writers.

    trimesh is imported here, not with the module: the command line reaches
    :func:`load_input` through this module, and planning a part needs no writer.
    """
    import trimesh

    return trimesh.Trimesh(np.array(part.vertices), np.array(part.triangles), process=False,
                           validate=False)


def _ply_bytes(part: Part) -> bytes:
    return _trimesh(part).export(file_type="ply", encoding="binary")


def export_mesh(part: Part, path) -> None:
    """Write a part as STL, 3MF, PLY, OBJ or a plugin's format (by suffix), atomically.

    Raises
    ------
    ProjectError
        For another suffix or a write failure.
    """
    path = Path(path)
    try:
        # The registry's mesh exporters (the built-ins write EXPORT_FORMATS).
        plugins.exporter_for(path, "mesh").export(part, path)
    except ProjectError:
        raise
    except UserError as err:
        raise ProjectError(err.message, err.hint) from err


# --------------------------------------------------------------------------- reading

def load_project(path) -> Project:
    """Open and validate a project file.

    Raises
    ------
    ProjectError
        With a message for the user, for any problem with the file.
    """
    path = Path(path)
    name = path.name
    if not path.is_file():
        what = "is a folder, not a file" if path.is_dir() else "does not exist"
        raise ProjectError(f"{path} {what}.", "Check the path and choose the project again.")
    try:
        with open(path, "rb") as f:
            zf = zipfile.ZipFile(f)
            with zf:
                members = _check_members(zf, name)
                return _read(zf, members, name)
    except ProjectError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError) as err:
        raise ProjectError(f"{name} is not a PivotFeed project (not a valid zip file).",
                           _DAMAGED) from err
    except OSError as err:
        raise ProjectError(f"{name} could not be read ({err.strerror or err}).",
                           "Check that the file exists and that you may read it.") from err
    except Exception as err:  # zipfile/zlib raise a zoo of errors on crafted input
        raise ProjectError(f"{name} could not be read: it is damaged ({type(err).__name__}).",
                           _DAMAGED) from err


def _check_members(zf: zipfile.ZipFile, name: str) -> dict[str, zipfile.ZipInfo]:
    """The zip's members by name, after checks for bombs, path tricks and duplicates."""
    infos = zf.infolist()
    if len(infos) > MAX_MEMBERS:
        raise ProjectError(f"{name} holds {len(infos)} files, more than a project can "
                           f"({MAX_MEMBERS}).", _DAMAGED)
    total = sum(i.file_size for i in infos)
    if total > MAX_TOTAL_BYTES:
        raise ProjectError(f"{name} would unpack to {total / 1024 ** 2:.0f} MB, more than the "
                           f"{MAX_TOTAL_BYTES // 1024 ** 2} MB a project may hold.",
                           "The file is damaged or not a PivotFeed project; it was not opened.")
    members = {}
    for info in infos:
        member = info.filename
        parts = PurePosixPath(member.replace("\\", "/")).parts
        if (member.startswith(("/", "\\")) or ".." in parts or ":" in member
                or "\x00" in member):
            raise ProjectError(f"{name} holds a file with an unsafe name ({member!r:.80}).",
                               "The file was not opened: it may have been made to harm your "
                               "computer. Open only projects from people you trust.")
        if member in members:
            raise ProjectError(f"{name} holds {member!r:.80} twice.", _DAMAGED)
        if info.flag_bits & 0x1:
            raise ProjectError(f"{name} is encrypted.", "Save the project again without a "
                               "password.")
        members[member] = info
    return members


def _read_member(zf, members, member: str, name: str, limit: int = MAX_TOTAL_BYTES) -> bytes:
    info = members.get(member)
    if info is None:
        raise ProjectError(f"{name} has no {member}.", _DAMAGED)
    if info.file_size > limit:
        raise ProjectError(f"{member} in {name} is too large ({info.file_size} bytes).", _DAMAGED)
    # ZipExtFile stops at the declared size and checks the CRC: a lying header cannot
    # make us read more than the caps checked above.
    with zf.open(info) as f:
        return f.read(limit + 1)


def _reject_constant(value):
    raise ValueError(f"{value} is not allowed")


def _read(zf, members, name: str) -> Project:
    raw = _read_member(zf, members, "project.json", name, MAX_JSON_BYTES)
    try:
        doc = json.loads(raw.decode("utf-8"), parse_constant=_reject_constant)
    except (UnicodeDecodeError, ValueError) as err:
        raise ProjectError(f"The project.json in {name} is not valid JSON ({err}).",
                           _DAMAGED) from err
    if not isinstance(doc, dict):
        raise ProjectError(f"The project.json in {name} is not a JSON object.", _DAMAGED)
    fmt = doc.get("format")
    if fmt != FORMAT:
        if isinstance(fmt, str) and fmt.startswith("pivotfeed.project/"):
            raise ProjectError(f"{name} is a project of a newer format ({fmt}).",
                               "Open it with a newer PivotFeed.")
        raise ProjectError(f"{name} is not a PivotFeed project (format {fmt!r:.60}).", _DAMAGED)
    extra = sorted(set(doc) - _TOP_KEYS)
    if extra:
        raise ProjectError(f"The project.json in {name} has an unknown field {extra[0]!r:.60}.",
                           _DAMAGED)

    base_mesh = doc.get("base_mesh", BASE_MESH)
    if not isinstance(base_mesh, str) or not base_mesh.startswith("meshes/"):
        raise ProjectError(f"The project's base mesh name {base_mesh!r:.60} is invalid.",
                           _DAMAGED)
    source = _field(doc, "source", str, name)
    com = doc.get("com")
    if com is not None and not (isinstance(com, list) and len(com) == 3 and all(
            _is_number(x) and math.isfinite(x) for x in com)):
        raise ProjectError(f"The project's centre of gravity {com!r:.60} is not three numbers.",
                           _DAMAGED)
    options = _options(doc.get("options", {}), name)
    mu = doc.get("mu", DEFAULT_MU)  # null: infinite friction (the window's ∞)
    if mu is not None and not (_is_number(mu) and math.isfinite(mu) and mu >= 0):
        raise ProjectError(f"The project's friction coefficient {mu!r:.60} is not a "
                           "non-negative number.", _DAMAGED)

    units = doc.get("units")
    if units is not None:
        try:
            units = parse_units(units) if isinstance(units, str) else parse_units(repr(units))
        except UserError as err:
            raise ProjectError(f"The project's units {units!r:.40} are unknown.",
                               _DAMAGED) from err

    edits_raw = _field(doc, "edits", list, name)
    if len(edits_raw) > MAX_EDITS:
        raise ProjectError(f"The project holds {len(edits_raw)} edits, more than "
                           f"{MAX_EDITS}.", _DAMAGED)
    edits = []
    for i, edit in enumerate(edits_raw, 1):
        try:
            edits.append(validate_edit(edit))
        except EditError as err:
            raise ProjectError(f"Edit {i} of the project is invalid: {err.message}",
                               _DAMAGED) from err
    undo_index = doc.get("undo_index", len(edits))
    if not (type(undo_index) is int and 0 <= undo_index <= len(edits)):
        raise ProjectError(f"The project's undo index {undo_index!r:.60} does not fit its "
                           f"{len(edits)} edits.", _DAMAGED)

    base = _mesh_part(_read_member(zf, members, base_mesh, name), "ply", com,
                      source or "part", f"The part in {name}").with_units(units or "mm")
    meshes = {}
    for edit in edits:
        tool = edit.get("tool", {})
        if tool.get("kind") != "mesh" or tool["sha256"] in meshes:
            continue
        sha = tool["sha256"]
        data = _read_member(zf, members, f"meshes/{sha}", name)
        if hashlib.sha256(data).hexdigest() != sha:
            raise ProjectError(f"The tool mesh {tool['name']} in {name} does not match its "
                               "checksum.", _DAMAGED)
        suffix = Path(tool["name"]).suffix.lower().lstrip(".") or "stl"
        _mesh_part(data, suffix, None, tool["name"], f"The tool mesh {tool['name']} in {name}")
        meshes[sha] = data
    return Project(base=base, edits=edits, undo_index=undo_index, options=options, mu=mu,
                   source=source or base.source, meshes=meshes,
                   app_version=str(doc.get("app_version", "unknown"))[:100], units=units,
                   pose_numbers=_pose_numbers(doc.get("pose_numbers", []), name))


def _pose_numbers(raw, name) -> dict:
    """``{number: normal}`` from ``[[number, [nx, ny, nz]], ...]``, checked."""
    bad = ProjectError(f"The pose numbers in {name} are not a list of [number, normal] "
                       "pairs.", _DAMAGED)
    if not isinstance(raw, list) or len(raw) > MAX_POSE_NUMBERS:
        raise bad
    out = {}
    for item in raw:
        if not (isinstance(item, list) and len(item) == 2 and type(item[0]) is int
                and item[0] >= 1 and item[0] not in out and isinstance(item[1], list)
                and len(item[1]) == 3
                and all(_is_number(x) and math.isfinite(x) for x in item[1])):
            raise bad
        if abs(np.linalg.norm(item[1]) - 1.0) > 1e-6:  # a unit normal, kept as written
            raise bad
        out[item[0]] = tuple(float(x) for x in item[1])
    return out


def _is_number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _field(doc, key, kind, name):
    value = doc.get(key, kind())
    if not isinstance(value, kind):
        raise ProjectError(f"The project's {key!r} must be a {kind.__name__} in JSON terms, "
                           f"not {type(value).__name__}.", _DAMAGED)
    return value


def _options(raw, name) -> GripperOptions:
    if not isinstance(raw, Mapping):
        raise ProjectError(f"The gripper options in {name} are not a JSON object.", _DAMAGED)
    known = {"max_opening", "min_height", "edge_margin", "min_tip_angle"}
    extra = sorted(set(raw) - known)
    if extra:
        raise ProjectError(f"The gripper options in {name} have an unknown field "
                           f"{extra[0]!r:.60}.", _DAMAGED)
    for key, value in raw.items():
        if value is not None and not _is_number(value):
            raise ProjectError(f"The gripper option {key} in {name} is not a number "
                               f"({value!r:.60}).", _DAMAGED)
    try:
        return GripperOptions(**{k: None if v is None else float(v) for k, v in raw.items()})
    except ValueError as err:
        raise ProjectError(f"The gripper options in {name} are invalid: {err}.",
                           _DAMAGED) from err


def _mesh_part(data: bytes, file_type: str, com, source: str, what: str) -> Part:
    """A Part from mesh bytes, through the planner's validation."""
    import trimesh  # only projects need it here; see _trimesh

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            loaded = trimesh.load(io.BytesIO(data), file_type=file_type, process=False)
        if isinstance(loaded, trimesh.Scene):
            loaded = loaded.dump(concatenate=True)
        vertices = np.asarray(loaded.vertices, float)
        triangles = np.asarray(loaded.faces, np.int64)
    except Exception as err:
        raise ProjectError(f"{what} could not be read as {file_type.upper()}.",
                           _DAMAGED) from err
    try:
        return make_part(vertices, triangles, com, source=source)
    except PartError as err:
        raise ProjectError(f"{what} is not a valid part: {err.message}", err.hint) from err


def load_input(path, com=None, units=None):
    """A mesh file (any importer's suffix) or a project file, as the command line takes them.

    ``units`` (``--units``) labels the part's numbers; else a project's units, or
    what the file or its name states (:func:`planner.units.detect_units`), else mm,
    with a note on the part that says so (and what its size suggests).

    Returns
    -------
    part : Part
        For a project, the part after its applied edits (up to its undo index).
    project : Project or None

    Raises
    ------
    PartError, ProjectError
        Both carry ``message`` and ``hint``.
    """
    path = Path(path)
    if path.suffix.lower() == SUFFIX:
        if com is not None:
            raise ProjectError("--com cannot be combined with a project file.",
                               "A project keeps its own centre of gravity; set it in the app.")
        project = load_project(path)
        try:
            part = project.part()
        except EditError as err:
            raise ProjectError(f"{path.name}: an edit of the project fails: {err.message}",
                               err.hint or "Open the project in the app and undo that edit.") from err
        if units is not None or project.units is None:
            # An older project: its source file's name may say (the file itself is not here).
            guess = detect_units(project.source or path.name, np.ptp(part.vertices, axis=0),
                                 chosen=units, read_file=False)
            part = part.with_units(guess.units, guess.note())
        return part, project
    part = plugins.load_part(path, com=com)  # the importer of the suffix
    guess = detect_units(path, np.ptp(part.vertices, axis=0), chosen=units)
    return part.with_units(guess.units, guess.note()), None
