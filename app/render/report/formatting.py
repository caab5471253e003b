"""Numbers and text as the report prints them."""
from __future__ import annotations

import math

__all__ = ["fmt_mu", "decimals", "vec", "unit_vector", "hex_color", "tint", "ranges", "esc",
           "length", "volume", "percent"]


def fmt_mu(value) -> str:
    """Friction numbers as the planner's tables print them (3 decimals)."""
    return "-" if value is None or not math.isfinite(value) else f"{value:.3f}"


def decimals(scale: float) -> int:
    """Decimals for lengths: about 1e-5 of the part size, 2 to 6 of them
    (0.01 mm on a 400 mm part, 0.0001 in on a 6 in part): enough to teach a
    robot from the page."""
    if not (scale > 0 and math.isfinite(scale)):
        return 3
    return int(min(6, max(2, 5 - math.ceil(math.log10(scale)))))


def length(value, d: int, units: str) -> str:
    """``"12.500 mm"``: a length with ``d`` decimals and its unit (the part's label)."""
    return f"{float(value):.{d}f} {units}"


def volume(value, units: str) -> str:
    """``"1234.57 mm³"``: a volume, 6 significant digits, in the part's units cubed."""
    return f"{float(value):.6g} {units}³"


def percent(share) -> str:
    """``"27.2%"``: a share (0..1) with one decimal; ``"<0.1%"`` for a tiny nonzero one."""
    if share is None or not math.isfinite(share):
        return "-"
    value = 100.0 * float(share)
    if 0.0 < value < 0.05:
        return "<0.1%"
    return f"{value:.1f}%"


def vec(v, d: int) -> str:
    return ", ".join(f"{float(x):.{d}f}" for x in v)


def unit_vector(v, d: int = 4) -> str:
    """A unit vector with signs; -0 printed as +0 (rounding noise, not a direction)."""
    out = []
    for x in v:
        x = float(x)
        if abs(x) < 0.5 * 10 ** -d:
            x = 0.0
        out.append(f"{x:+.{d}f}")
    return ", ".join(out)


def hex_color(rgb) -> str:
    return "#%02x%02x%02x" % tuple(int(round(255 * float(c))) for c in rgb[:3])


def tint(rgb, w: float = 0.6):
    """``rgb`` mixed with white (weight ``w`` of white)."""
    return tuple((1 - w) * float(c) + w for c in rgb)


def ranges(ids) -> str:
    """[1, 2, 3, 7] -> '1-3, 7' (compact lists of pose ids)."""
    ids = sorted(ids)
    out, start, prev = [], None, None
    for i in ids:
        if start is None:
            start = prev = i
        elif i == prev + 1:
            prev = i
        else:
            out.append(f"{start}" if start == prev else f"{start}-{prev}")
            start = prev = i
    if start is not None:
        out.append(f"{start}" if start == prev else f"{start}-{prev}")
    return ", ".join(out)


def esc(text) -> str:
    """Escape text for a reportlab Paragraph (its mini-markup is XML)."""
    return (str(text).replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;"))


def mu_cell(value, feasible: bool, dash: str) -> tuple[str, tuple]:
    """A matrix cell's text and colour: the friction it needs (``dash`` where none),
    starred and paler where the report's friction is not enough."""
    from .. import scene

    finite = math.isfinite(value)
    rgb = scene.friction_color(value if finite else None)
    text = fmt_mu(value) if finite else dash
    if finite and not feasible:
        text += "*"
        rgb = tint(rgb)
    return text, rgb
