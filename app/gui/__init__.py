"""The Qt window: the only floor that imports PySide6."""
