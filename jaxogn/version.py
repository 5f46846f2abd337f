"""The package version (read by pyproject and written into run directories and exports)."""

__version__ = "0.2.0"
