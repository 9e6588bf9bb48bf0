"""The instrument service that the command line and the workbench both call.

One download loop into the store (:mod:`~distoxcal.workflow.downloading`: each shot stored once,
in order, with the resume state in the same transaction), one way to find the instrument a
command means (:mod:`~distoxcal.workflow.matching`: from the calibration, the name, the serial or
the address; never made unless asked) and one coefficient write (:mod:`~distoxcal.workflow.
writing`: one pre-flight with the same checks and warnings everywhere, a backup kept as a block
read from the instrument, the write, the read-back and the restore). One door opens the instrument
(:mod:`~distoxcal.workflow.connecting`: the family, the link and the identity, checked against the
store), one computation stores a result (:mod:`~distoxcal.workflow.computing`: the store
stores, the API computes) and one reading keeps a backup (:mod:`~distoxcal.workflow.backups`).
This package may import the store and the device layer; neither imports it. What the front ends
need of the device layer (its settings, families, errors and coefficient images) is re-exported
here: the command line and the workbench never import ``distoxcal.device`` (its simulator aside).

The names are imported when first used (as :mod:`distoxcal` does), so that a command that
needs only one room (``calib list`` the history) does not load the device layer and asyncio.
"""

from typing import TYPE_CHECKING as _TYPE_CHECKING
from typing import Any as _Any

if _TYPE_CHECKING:
    from distoxcal.device import (
        FAMILIES,
        CalibrationShot,
        Device,
        DeviceError,
        Settings,
        Version,
        decode_image,
        download,
        image_to_block,
        list_serial_ports,
        neutral_block,
        scan_ble,
        set_port_holder,
    )
    from distoxcal.device.ble_link import ClientFactory
    from distoxcal.device.coefficients import CAVWAY_RESET_INFO
    from distoxcal.device.family import get_family
    from distoxcal.device.identity import Identity, IdentityError
    from distoxcal.device.settings import CAVWAY_MODES
    from distoxcal.workflow.backups import CoefficientsRead, read_backup, restore_source
    from distoxcal.workflow.computing import compute, compute_options
    from distoxcal.workflow.connecting import (
        Connection,
        FamilyNeededError,
        Simulator,
        open_instrument,
    )
    from distoxcal.workflow.downloading import (
        DownloadOutcome,
        download_into,
        open_calibration,
        unused_calibration_name,
    )
    from distoxcal.workflow.in_force import calibration_in_force, store_check
    from distoxcal.workflow.linking import LinkChoice, LinkNotFoundError
    from distoxcal.workflow.matching import (
        KnownAsError,
        check_family,
        known_family,
        match_instrument,
    )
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

#: Where each name lives: imported when first used.
_HOMES = {
    "calibration_in_force": "distoxcal.workflow.in_force",
    "CalibrationShot": "distoxcal.device",
    "CAVWAY_MODES": "distoxcal.device.settings",
    "CAVWAY_RESET_INFO": "distoxcal.device.coefficients",
    "check_family": "distoxcal.workflow.matching",
    "ClientFactory": "distoxcal.device.ble_link",
    "CoefficientsRead": "distoxcal.workflow.backups",
    "compute": "distoxcal.workflow.computing",
    "compute_options": "distoxcal.workflow.computing",
    "Connection": "distoxcal.workflow.connecting",
    "decode_image": "distoxcal.device",
    "Device": "distoxcal.device",
    "DeviceError": "distoxcal.device",
    "download": "distoxcal.device",
    "download_into": "distoxcal.workflow.downloading",
    "DownloadOutcome": "distoxcal.workflow.downloading",
    "FAMILIES": "distoxcal.device",
    "FamilyNeededError": "distoxcal.workflow.connecting",
    "get_family": "distoxcal.device.family",
    "Identity": "distoxcal.device.identity",
    "IdentityError": "distoxcal.device.identity",
    "image_to_block": "distoxcal.device",
    "known_family": "distoxcal.workflow.matching",
    "KnownAsError": "distoxcal.workflow.matching",
    "LinkChoice": "distoxcal.workflow.linking",
    "LinkNotFoundError": "distoxcal.workflow.linking",
    "list_serial_ports": "distoxcal.device",
    "match_instrument": "distoxcal.workflow.matching",
    "MEAN_ERROR_WARNING_DEG": "distoxcal.workflow.writing",
    "neutral_block": "distoxcal.device",
    "open_calibration": "distoxcal.workflow.downloading",
    "open_instrument": "distoxcal.workflow.connecting",
    "Preflight": "distoxcal.workflow.writing",
    "preflight": "distoxcal.workflow.writing",
    "read_backup": "distoxcal.workflow.backups",
    "restore_source": "distoxcal.workflow.backups",
    "scan_ble": "distoxcal.device",
    "set_port_holder": "distoxcal.device",
    "Settings": "distoxcal.device",
    "Simulator": "distoxcal.workflow.connecting",
    "source_from_backup": "distoxcal.workflow.writing",
    "source_from_file": "distoxcal.workflow.writing",
    "source_from_store": "distoxcal.workflow.writing",
    "store_check": "distoxcal.workflow.in_force",
    "unused_calibration_name": "distoxcal.workflow.downloading",
    "Version": "distoxcal.device",
    "write": "distoxcal.workflow.writing",
    "WriteOutcome": "distoxcal.workflow.writing",
    "WriteRefusedError": "distoxcal.workflow.writing",
    "WriteSource": "distoxcal.workflow.writing",
}


if not _TYPE_CHECKING:  # for mypy, the names are the imports above

    def __getattr__(name: str) -> _Any:
        home = _HOMES.get(name)
        if home is None:
            raise AttributeError(f"module 'distoxcal.workflow' has no attribute {name!r}")
        import importlib

        value = getattr(importlib.import_module(home), name)
        globals()[name] = value
        return value


def __dir__() -> list[str]:
    return sorted({*__all__, *(k for k in globals() if k.startswith("__"))})


__all__ = [
    "CAVWAY_MODES",
    "CAVWAY_RESET_INFO",
    "FAMILIES",
    "MEAN_ERROR_WARNING_DEG",
    "CalibrationShot",
    "ClientFactory",
    "CoefficientsRead",
    "Connection",
    "Device",
    "DeviceError",
    "DownloadOutcome",
    "FamilyNeededError",
    "Identity",
    "IdentityError",
    "KnownAsError",
    "LinkChoice",
    "LinkNotFoundError",
    "Preflight",
    "Settings",
    "Simulator",
    "Version",
    "WriteOutcome",
    "WriteRefusedError",
    "WriteSource",
    "calibration_in_force",
    "check_family",
    "compute",
    "compute_options",
    "decode_image",
    "download",
    "download_into",
    "get_family",
    "image_to_block",
    "known_family",
    "list_serial_ports",
    "match_instrument",
    "neutral_block",
    "open_calibration",
    "open_instrument",
    "preflight",
    "read_backup",
    "restore_source",
    "scan_ble",
    "set_port_holder",
    "source_from_backup",
    "source_from_file",
    "source_from_store",
    "store_check",
    "unused_calibration_name",
    "write",
]
