"""The one place the project version is written (read by pyproject and the packages)."""
__version__ = "0.2.0"
