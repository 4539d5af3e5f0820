"""The package version (its own module, so nothing needs to import the package face)."""

__version__ = "0.1.0"
