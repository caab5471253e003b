"""Built-in PivotFeed plugins, registered through entry points like any other."""
