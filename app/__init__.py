"""PivotFeed desktop app (PySide6 + pyvista) and the reports built on it.

Importing this package imports no Qt: the GUI loads only for ``pivotfeed gui``.
"""
