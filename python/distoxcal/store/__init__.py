"""The calibration store: instruments, calibrations, shots and results in one SQLite file.

:class:`Store` is the whole of it as one object, and the only door to the database: the command
line, the workbench and scripts use it and the value types below, never the private modules
(``_database``, ``_schema``, ...). The file is ``--db PATH``, else ``$DISTOXCAL_DB``, else
``calibrations.sqlite`` in the user's data folder. The grouping policies are those of
:mod:`distoxcal.grouping`.
"""

from distoxcal.grouping import DEFAULT_TOLERANCE, GROUP_POLICIES
from distoxcal.store._api import Store
from distoxcal.store._backups import Backup
from distoxcal.store._calibrations import ALGORITHM_CHOICES, Calibration
from distoxcal.store._checks import CHECK_LEVELS, FirmwareSeen, StoredCheck
from distoxcal.store._database import StoreBusyError, StoreUnwritableError
from distoxcal.store._errors import (
    AmbiguousNameError,
    DuplicateNameError,
    NotEmptyError,
    NotFoundError,
    SchemaError,
    StoreError,
    StoreInputError,
)
from distoxcal.store._instruments import Instrument
from distoxcal.store._journal import (
    JournalEntry,
    UnfinishedWriteError,
    WriteClaim,
    WriterBusyError,
    instrument_key,
)
from distoxcal.store._jsonable import FORMAT_VERSION, finite
from distoxcal.store._paths import default_path, resolve_path
from distoxcal.store._results import FIGURES, StoredResult, export_options
from distoxcal.store._shots import ShotTable
from distoxcal.store._topodroid import ImportReport

__all__ = [
    "ALGORITHM_CHOICES",
    "CHECK_LEVELS",
    "DEFAULT_TOLERANCE",
    "FIGURES",
    "FORMAT_VERSION",
    "GROUP_POLICIES",
    "AmbiguousNameError",
    "Backup",
    "Calibration",
    "DuplicateNameError",
    "FirmwareSeen",
    "ImportReport",
    "Instrument",
    "JournalEntry",
    "NotEmptyError",
    "NotFoundError",
    "SchemaError",
    "ShotTable",
    "Store",
    "StoreBusyError",
    "StoreError",
    "StoreInputError",
    "StoreUnwritableError",
    "StoredCheck",
    "StoredResult",
    "UnfinishedWriteError",
    "WriteClaim",
    "WriterBusyError",
    "default_path",
    "export_options",
    "finite",
    "instrument_key",
    "resolve_path",
]
