"""The package version (one place; the package root, the CLI and stored studies read it)."""

__version__ = "0.1.0"
