"""Where the store lives: ``--db PATH``, else ``$DISTOXCAL_DB``, else the user's data folder."""

from __future__ import annotations

import os
from pathlib import Path

import platformdirs

__all__ = ["DB_FILE", "ENV_VAR", "default_path", "resolve_path"]

ENV_VAR = "DISTOXCAL_DB"
"""Environment variable naming the database file."""
DB_FILE = "calibrations.sqlite"
"""The database's file name in the user's data folder."""


def default_path() -> Path:
    """The default database file, in the user's data folder (platformdirs)."""
    return Path(platformdirs.user_data_dir("distoxcal", appauthor=False)) / DB_FILE


def resolve_path(path: str | os.PathLike[str] | None = None) -> Path:
    """The database file to use: ``path`` if given, else ``$DISTOXCAL_DB``, else the default.

    Examples
    --------
    >>> str(resolve_path("/tmp/x.sqlite"))
    '/tmp/x.sqlite'

    """
    if path is not None and os.fspath(path) != "":
        return Path(path)
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    return default_path()
