"""Pure tests of the app logic (editing, project files, autosave): no Qt window."""
