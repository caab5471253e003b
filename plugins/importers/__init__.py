"""Built-in importers: the mesh formats :func:`planner.load_part` reads."""
