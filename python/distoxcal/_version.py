"""The package's version, in a module of its own so that any layer can name it without
importing the whole API (``distoxcal/__init__``)."""

__version__ = "0.1.0"
"""distoxcal's version (``pyproject.toml``'s)."""
