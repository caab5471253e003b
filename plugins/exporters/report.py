"""The PDF grasp report (:func:`app.render.report.build_report`)."""
from __future__ import annotations

from pathlib import Path

__all__ = ["PdfExporter"]


class PdfExporter:
    """The PDF report; ``export`` returns ``build_report``'s facts (pages, pictures)."""

    def __init__(self):
        self.id = "pdf"
        self.name = "PDF grasp report"
        self.suffixes = (".pdf",)
        self.subject = "report"

    def export(self, matrix, path: Path, *, mu=None, **options) -> dict:
        """``options``: ``part_name``, ``progress``, ``paper``, ``pictures``, ``max_pictures``,
        ``renderer``, ``capturing``."""
        # Imported here: the renderer (VTK, reportlab) costs seconds and most
        # runs never write a report.
        from app.render.report import build_report
        return build_report(matrix, mu, Path(path), **options)
