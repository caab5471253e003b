"""Fonts of the PDF report: DejaVu embedded when installed, the PDF base fonts otherwise."""
from __future__ import annotations

import os

__all__ = ["Fonts"]

_FONT_DIRS = ("/usr/share/fonts/truetype/dejavu", "/usr/share/fonts/dejavu",
              "/usr/share/fonts/TTF", "/usr/local/share/fonts")


# ---------------------------------------------------------------------------
# Fonts and symbols
# ---------------------------------------------------------------------------

class Fonts:
    """Registered font names, and symbols the fonts can show.

    DejaVu (embedded as a subset) has the Greek letters and arrows; without it
    the standard PDF fonts are used and the text falls back to ASCII words.
    """

    def __init__(self):
        from reportlab.pdfbase import pdfmetrics
        from reportlab.pdfbase.ttfonts import TTFont
        files = {"PF-Sans": "DejaVuSans.ttf", "PF-Sans-Bold": "DejaVuSans-Bold.ttf",
                 "PF-Cond": "DejaVuSansCondensed.ttf", "PF-Cond-Bold": "DejaVuSansCondensed-Bold.ttf"}
        found = {}
        for name, fname in files.items():
            for folder in _FONT_DIRS:
                path = os.path.join(folder, fname)
                if os.path.isfile(path):
                    found[name] = path
                    break
        self.unicode = len(found) == len(files)
        if self.unicode:
            for name, path in found.items():
                if name not in pdfmetrics.getRegisteredFontNames():
                    pdfmetrics.registerFont(TTFont(name, path))
            self.regular, self.bold = "PF-Sans", "PF-Sans-Bold"
            self.cond, self.cond_bold = "PF-Cond", "PF-Cond-Bold"
        else:
            self.regular, self.bold = "Helvetica", "Helvetica-Bold"
            self.cond, self.cond_bold = "Helvetica", "Helvetica-Bold"
        u = self.unicode
        self.mu = "μ" if u else "mu"
        self.lam = "λ" if u else "lambda"
        self.arrow = "→" if u else "->"
        self.ge = "≥" if u else ">="
        self.deg = "°" if u else " deg"
        self.times = "×" if u else "x"
        self.dash = "–" if u else "-"
        self.minus = "−" if u else "-"
