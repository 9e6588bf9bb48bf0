"""The instrument service that the command line and the workbench both call.

One download loop into the store (:mod:`~distoxcal.workflow.downloading`: each shot stored once,
in order, with the resume state in the same transaction), one way to find the instrument a
command means (:mod:`~distoxcal.workflow.matching`: from the calibration, the name, the serial or
the address; never made unless asked) and one coefficient write (:mod:`~distoxcal.workflow.
writing`: one pre-flight with the same checks and warnings everywhere, a backup kept as a block
read from the instrument, the write, the read-back and the restore). This package may import the
store and the device layer; neither imports it.
"""

from distoxcal.workflow.downloading import (
    DownloadOutcome,
    download_into,
    open_calibration,
    unused_calibration_name,
)
from distoxcal.workflow.matching import known_family, match_instrument
from distoxcal.workflow.writing import (
    MEAN_ERROR_WARNING_DEG,
    Preflight,
    WriteOutcome,
    WriteRefusedError,
    WriteSource,
    preflight,
    source_from_backup,
    source_from_file,
    source_from_store,
    write,
)

__all__ = [
    "MEAN_ERROR_WARNING_DEG",
    "DownloadOutcome",
    "Preflight",
    "WriteOutcome",
    "WriteRefusedError",
    "WriteSource",
    "download_into",
    "known_family",
    "match_instrument",
    "open_calibration",
    "preflight",
    "source_from_backup",
    "source_from_file",
    "source_from_store",
    "unused_calibration_name",
    "write",
]
