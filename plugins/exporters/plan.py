"""Plan data exporters: the ``pivotfeed.plan/1`` JSON report and the CSV matrix."""
from __future__ import annotations

from pathlib import Path

__all__ = ["JsonExporter", "CsvExporter"]


class JsonExporter:
    """The plan report of ``CONTRACT-plan-json.md`` (:func:`planner.report.write_json`)."""

    def __init__(self):
        self.id = "json"
        self.name = "Plan report, pivotfeed.plan/1"
        self.suffixes = (".json",)
        self.subject = "plan"

    def export(self, matrix, path: Path, *, mu=None, **options) -> None:
        from planner.report import write_json
        write_json(matrix, mu, path)


class CsvExporter:
    """The matrix of minimum friction (:func:`planner.report.write_csv`)."""

    def __init__(self):
        self.id = "csv"
        self.name = "Matrix of minimum friction"
        self.suffixes = (".csv",)
        self.subject = "plan"

    def export(self, matrix, path: Path, *, mu=None, **options) -> None:
        from planner.report import write_csv
        write_csv(matrix, path)
