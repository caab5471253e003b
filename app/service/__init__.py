"""The planner's process, its protocol, projects and autosave: no Qt, no renderer."""
