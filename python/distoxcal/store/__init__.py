"""The calibration store: instruments, calibrations, shots and results in one SQLite file.

:class:`Store` is the whole of it as one object. The file is ``--db PATH``, else
``$DISTOXCAL_DB``, else ``calibrations.sqlite`` in the user's data folder. The modules are small:
``paths`` (where), ``database`` (connection and :meth:`~Database.atomic` transactions),
``schema`` (migrations), ``instruments``, ``calibrations``, ``shots``, ``results``, ``grouping``
(``shot group``'s policies and the far-from-group flag) and ``topodroid`` (importing TopoDroid's
device database).
"""

from distoxcal.store.api import Store
from distoxcal.store.backups import Backup
from distoxcal.store.calibrations import Calibration
from distoxcal.store.database import Database
from distoxcal.store.errors import (
    AmbiguousNameError,
    DuplicateNameError,
    NotEmptyError,
    NotFoundError,
    SchemaError,
    StoreError,
    StoreInputError,
)
from distoxcal.store.instruments import Instrument
from distoxcal.store.paths import default_path, resolve_path
from distoxcal.store.results import StoredResult
from distoxcal.store.shots import ShotTable

__all__ = [
    "AmbiguousNameError",
    "Backup",
    "Calibration",
    "Database",
    "DuplicateNameError",
    "Instrument",
    "NotEmptyError",
    "NotFoundError",
    "SchemaError",
    "ShotTable",
    "Store",
    "StoreError",
    "StoreInputError",
    "StoredResult",
    "default_path",
    "resolve_path",
]
