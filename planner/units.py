"""Length units of a part: what a file states, what its name says, what its size suggests.

An STL says nothing about units, a 3MF states them in its XML, glTF is in
metres by specification; CAD users often put them in the file name
(``counter.unitsmm.STL``). :func:`detect_units` reads what is stated and,
where nothing is, assumes millimetres and says so; a size that would be
implausible in those units gives a *suggestion*, never a silent conversion.

Units are a label: the planner computes in the file's own numbers, and
relabelling a part (``Part.with_units``) never rescales its geometry (as a CAD
importer's "file units" choice; frictions and angles do not depend on units,
lengths are printed with the label). Pure Python: no numpy at import.
"""
from __future__ import annotations

import math
import re
import zipfile
from dataclasses import dataclass
from pathlib import Path

from .types import UserError

__all__ = ["UNITS", "DEFAULT_UNITS", "MM_PER_UNIT", "UNIT_NAMES", "UnitsGuess", "parse_units",
           "detect_units", "suggest_units", "units_from_name", "units_in_text", "length",
           "volume_unit"]

UNITS = ("mm", "cm", "m", "inch")
"""The labels a part may carry (the window's choice, ``--units``)."""
DEFAULT_UNITS = "mm"
MM_PER_UNIT = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "inch": 25.4}
UNIT_NAMES = {"mm": "millimetres", "cm": "centimetres", "m": "metres", "inch": "inches"}

# Plausible sizes of a part a SCARA robot feeds, largest side, in millimetres,
# and the size a suggestion aims for (the middle, on a log scale, of usual parts).
PLAUSIBLE_MM = (1.0, 2000.0)
TYPICAL_MM = 50.0

_ALIASES = {
    "mm": "mm", "millimeter": "mm", "millimeters": "mm", "millimetre": "mm",
    "millimetres": "mm",
    "cm": "cm", "centimeter": "cm", "centimeters": "cm", "centimetre": "cm",
    "centimetres": "cm",
    "m": "m", "meter": "m", "meters": "m", "metre": "m", "metres": "m",
    "in": "inch", "inch": "inch", "inches": "inch", '"': "inch",
}
# Words that name a unit on their own in a name or a header ("m" and "in" only
# after "unit(s)": alone they are too common).
_WORDS = {k for k in _ALIASES if k not in ("m", "in", '"')}
_THREEMF = {"millimeter": "mm", "centimeter": "cm", "meter": "m", "inch": "inch"}
_UNIT_ALT = "|".join(sorted((re.escape(k) for k in _ALIASES if k != '"'), key=len,
                            reverse=True))
_STATED = re.compile(rf"\bunits?\s*[:=]?\s*[\"']?({_UNIT_ALT})\b", re.IGNORECASE)
_WORD = re.compile(r"\b(" + "|".join(sorted(_WORDS, key=len, reverse=True)) + r")\b",
                   re.IGNORECASE)


def parse_units(text) -> str:
    """``"mm"``, ``"cm"``, ``"m"`` or ``"inch"`` from what a user types.

    Raises
    ------
    UserError
        For anything else.
    """
    units = _ALIASES.get(str(text).strip().lower())
    if units is None:
        raise UserError(f"{str(text)[:40]!r} is not a length unit PivotFeed knows.",
                        "Use mm, cm, m or inch.")
    return units


@dataclass(frozen=True)
class UnitsGuess:
    """The units of a part and why.

    Attributes
    ----------
    units : str
        One of :data:`UNITS`.
    source : str
        ``"chosen"`` (the user), ``"file"`` (its contents or format), ``"name"``
        (its file name) or ``"default"`` (nothing stated: mm assumed).
    reason : str
        Why, in words ("stated in the file name (unitsmm)").
    suggestion : str or None
        Other units the part's size suggests, when the size would be
        implausible in ``units``; None otherwise.
    suggestion_reason : str
        Why ("the part is 0.1 mm across: it looks like metres").
    """

    units: str = DEFAULT_UNITS
    source: str = "default"
    reason: str = "not stated in the file; mm assumed"
    suggestion: str | None = None
    suggestion_reason: str = ""

    @property
    def stated(self) -> bool:
        """Whether the units came from the user or the file (nothing to ask)."""
        return self.source != "default"

    def note(self, how_to_change: str = "pass --units") -> str:
        """A note for a part whose units need the user's attention, else ``""``."""
        if self.stated and self.suggestion is None:
            return ""
        text = f"Units {self.units}: {self.reason}."
        if self.suggestion is not None:
            text += (f" {self.suggestion_reason[:1].upper()}{self.suggestion_reason[1:]}; "
                     f"if so, {how_to_change} {self.suggestion} (relabels, never rescales).")
        else:
            text += f" If the file is in other units, {how_to_change} mm|cm|m|inch."
        return text


def units_from_name(name: str) -> tuple[str, str] | None:
    """``(units, the hint)`` from a file name such as ``counter.unitsmm.STL``, or None."""
    stem = Path(str(name)).name
    stem = stem[: -len(Path(stem).suffix)] if Path(stem).suffix else stem
    tokens = [t for t in re.split(r"[._\-\s()\[\]]+", stem.lower()) if t]
    for i, token in enumerate(tokens):
        m = re.fullmatch(r"units?([a-z]+)", token)
        if m and m.group(1) in _ALIASES:
            return _ALIASES[m.group(1)], token
        if token in ("unit", "units") and i + 1 < len(tokens) and tokens[i + 1] in _ALIASES:
            return _ALIASES[tokens[i + 1]], f"{token} {tokens[i + 1]}"
        if token in _WORDS:
            return _ALIASES[token], token
    return None


def units_in_text(text: str) -> tuple[str, str] | None:
    """``(units, the words)`` stated in a header or comment ("units: mm", "inches"), or None."""
    m = _STATED.search(text) or _WORD.search(text)
    if m is None:
        return None
    return _ALIASES[m.group(1).lower()], m.group(0).strip()


def _threemf_unit(path: Path) -> tuple[str | None, str] | None:
    """The ``unit`` of a 3MF's model: ``(units or None, the file's word)``; None if unreadable."""
    try:
        with zipfile.ZipFile(path) as zf:
            names = {n.lower(): n for n in zf.namelist()}
            model = None
            rels = names.get("_rels/.rels")
            if rels is not None:
                m = re.search(rb"Target\s*=\s*[\"']/?([^\"']+\.model)[\"']",
                              zf.read(rels)[:65536], re.IGNORECASE)
                if m:
                    model = names.get(m.group(1).decode("utf-8", "replace").lower())
            model = model or names.get("3d/3dmodel.model")
            if model is None:
                return None
            with zf.open(model) as f:
                head = f.read(8192).decode("utf-8", "replace")
    except (OSError, zipfile.BadZipFile, KeyError, RuntimeError, ValueError):
        return None
    tag = re.search(r"<(?:\w+:)?model\b[^>]*>", head)
    if tag is None:
        return None
    m = re.search(r"\bunit\s*=\s*[\"']([A-Za-z]+)[\"']", tag.group(0))
    word = m.group(1).lower() if m else "millimeter"  # the 3MF specification's default
    return _THREEMF.get(word), word if m else "no unit, millimeter by the 3MF specification"


def _header_text(path: Path, suffix: str) -> str:
    """The part of a mesh file where exporters state units: STL header, OBJ/PLY/OFF comments."""
    try:
        with open(path, "rb") as f:
            head = f.read(4096)
    except OSError:
        return ""
    if suffix == ".stl":
        # A binary STL's 80-byte header, or an ASCII STL's "solid ..." line.
        first = head.split(b"\n", 1)[0] if head.lstrip()[:5].lower() == b"solid" else head[:80]
        return first.decode("latin-1").replace("\x00", " ")
    lines = head.decode("latin-1").splitlines()[:-1] or head.decode("latin-1").splitlines()
    mark = "comment" if suffix == ".ply" else "#"
    return "\n".join(line.strip()[len(mark):] for line in lines
                     if line.strip().lower().startswith(mark))


def suggest_units(extent, units: str = DEFAULT_UNITS) -> tuple[str | None, str]:
    """Other units that the part's size suggests, when it is implausible in ``units``.

    Parameters
    ----------
    extent : (3,) float
        Size of the part's bounding box, in the file's numbers.
    units : str

    Returns
    -------
    suggestion : str or None
    reason : str
        ``""`` when there is no suggestion.
    """
    size = max((float(x) for x in extent), default=0.0)
    if not (size > 0 and math.isfinite(size)):
        return None, ""
    lo, hi = PLAUSIBLE_MM
    if lo <= size * MM_PER_UNIT[units] <= hi:
        return None, ""
    plausible = [u for u in UNITS if lo <= size * MM_PER_UNIT[u] <= hi and u != units]
    if not plausible:
        return None, ""
    best = min(plausible, key=lambda u: abs(math.log(size * MM_PER_UNIT[u] / TYPICAL_MM)))
    return best, (f"the part is {size:.3g} {units} across, {size * MM_PER_UNIT[best]:.3g} mm "
                  f"if the numbers are {UNIT_NAMES[best]}: it looks like {UNIT_NAMES[best]}")


def detect_units(path, extent=None, *, chosen: str | None = None,
                 read_file: bool = True) -> UnitsGuess:
    """The units of a part file: the user's choice, else what the file or its name states.

    Parameters
    ----------
    path : str or Path
        The part file (read for a 3MF's unit, an STL header, OBJ/PLY/OFF comments).
    extent : (3,) float, optional
        The part's bounding box size, for a suggestion when the size is implausible.
    chosen : str, optional
        The user's choice (``--units``, the window): it wins, without a suggestion.
    read_file : bool
        False: only the name (a project's record of its source file).

    Raises
    ------
    UserError
        If ``chosen`` is not a unit.
    """
    if chosen is not None:
        return UnitsGuess(parse_units(chosen), "chosen", "chosen by the user")
    path = Path(path)
    suffix = path.suffix.lower()
    guess = None
    if not read_file:
        pass
    elif suffix == ".3mf":
        stated = _threemf_unit(path)
        if stated is not None and stated[0] is not None:
            guess = UnitsGuess(stated[0], "file", f"stated in the 3MF file (unit: {stated[1]})")
        elif stated is not None:
            guess = UnitsGuess(reason=f"the 3MF file states {stated[1]}, which PivotFeed does "
                                      "not label; mm assumed")
    elif suffix in (".glb", ".gltf"):
        guess = UnitsGuess("m", "file", "glTF files are in metres (the glTF specification)")
    elif suffix in (".stl", ".obj", ".ply", ".off"):
        stated = units_in_text(_header_text(path, suffix))
        if stated is not None:
            guess = UnitsGuess(stated[0], "file", f"stated in the file's header ({stated[1]!r})")
    if guess is None:
        hint = units_from_name(path.name)
        if hint is not None:
            guess = UnitsGuess(hint[0], "name", f"stated in the file name ({hint[1]})")
    guess = guess or UnitsGuess()
    if extent is not None:
        suggestion, why = suggest_units(extent, guess.units)
        if suggestion is not None:
            guess = UnitsGuess(guess.units, guess.source, guess.reason, suggestion, why)
    return guess


def length(value: float, units: str, digits: int = 4, *, fixed: bool = False) -> str:
    """``"12.5 mm"``: a length with its unit (``fixed``: ``digits`` decimals, else significant)."""
    text = f"{value:.{digits}f}" if fixed else f"{value:.{digits}g}"
    return f"{text} {units}"


def volume_unit(units: str) -> str:
    """``"mm³"``."""
    return f"{units}³"
