"""Built-in edit tools: box, cylinder, sphere, prism and mesh.

Each tool kind is one object (:class:`planner.plugin_api.EditTool`) that owns
its fields, their validation, its manifold3d solid, the viewport's preview (the
solid's own mesh) and its history text. Lengths are in the part's units,
angles in degrees; rotations are Euler angles about the global X, then Y, then
Z axis, applied about the tool's centre:

- ``box``: ``size`` (3,), ``center`` (3,), ``rotation`` (3,)
- ``cylinder``: ``radius``, ``height``, ``center``, ``rotation``, ``segments``
  (along Z before rotation; default 64)
- ``sphere``: ``radius``, ``center``, ``segments`` (default 48)
- ``prism``: ``sides``, ``radius`` (circumradius), ``height``, ``center``,
  ``rotation`` (a regular polygon extruded along Z, first corner on +X)
- ``mesh``: ``name`` (file name, its suffix gives the format), ``sha256`` (of
  the file's bytes, which are passed separately), ``rotation`` (about the
  tool's bounding-box centre) and optionally ``center``: where the bounding-box
  centre goes; omitted or null keeps the file's placement.

``rotation`` defaults to ``[0, 0, 0]``.
"""
