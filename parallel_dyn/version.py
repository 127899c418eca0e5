"""The package version (one place; the face and the environment records read it)."""
__version__ = "0.1.0"
