"""PivotFeed's built-in plugins: the mesh importers, the exporters, the edit tools and the grasp criteria.

They are registered through the same entry points as third-party plugins (see
``pyproject.toml`` and :mod:`app.plugins`) and are the examples to copy. They
use ``planner`` and ``app.render``, never ``app.gui`` or ``app.service``.
"""
