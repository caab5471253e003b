"""Built-in exporters: meshes (STL, 3MF, PLY, OBJ), plan data (JSON, CSV), the PDF report."""
