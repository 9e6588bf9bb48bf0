"""Backups of an instrument: its block read and kept, and a kept one chosen to write back.

:func:`read_backup` reads the coefficients of the instrument connected and, given a store,
keeps them as a backup of the instrument that matches (a block read from it, with its time:
never a result). :func:`restore_source` is the backup to write back, checked to be the
connected instrument's. The command line (``device read-coeff``, ``write-coeff --restore``) and
the workbench (``GET /api/device/coefficients``, ``POST /api/device/restore``) both call them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

from distoxcal.device import Device, decode_image, image_to_block, read_coefficients
from distoxcal.device.identity import Identity
from distoxcal.store import Instrument, Store
from distoxcal.workflow.linking import check_not_other
from distoxcal.workflow.matching import check_family, match_instrument
from distoxcal.workflow.writing import WriteSource, source_from_backup

__all__ = ["CoefficientsRead", "read_backup", "restore_source"]


@dataclass(frozen=True)
class CoefficientsRead:
    """The coefficients read from an instrument, and the backup kept of them, if any."""

    family: str
    """The family's key (the image's layout)."""
    image: bytes
    """The coefficient memory as read."""
    backup_id: int | None = None
    instrument: Instrument | None = None
    """The instrument of the store the backup is of (None: not kept)."""
    instrument_added: bool = False

    @property
    def block(self) -> bytes:
        """The engine's block (52 bytes a sensor set) of the image."""
        return image_to_block(self.family, self.image)

    def sets(self) -> list[dict[str, Any]]:
        """Each sensor set's coefficients: ``aG``, ``bG``, ``aM``, ``bM``, ``nL`` (arrays)."""
        return [{k: v for k, v in s.items() if k != "block"}
                for s in decode_image(self.family, self.image)]

    def to_dict(self) -> dict[str, Any]:
        """As JSON: the image and block in hex, the sets as lists, the backup's id."""
        return {"family": self.family, "image_hex": self.image.hex(),
                "coeff_hex": self.block.hex(), "backup_id": self.backup_id,
                "sets": [{k: v.tolist() for k, v in s.items()} for s in self.sets()]}


def read_backup(device: Device, identity: Identity, store: Store | None = None, *,
                calibration: str | int | None = None, instrument: str | int | None = None,
                address: str | None = None, create: bool = False) -> CoefficientsRead:
    """Read the instrument's coefficients; with a ``store``, keep them as a backup.

    The backup is of the instrument that matches (:func:`~distoxcal.workflow.match_instrument`:
    ``instrument``, else the calibration's, else the serial's, else the ``address``'s; made only
    with ``create``), noted as read for ``calibration`` when given.
    """
    image = read_coefficients(device)
    read_at = time.time()
    out = CoefficientsRead(device.family.key, image)
    if store is None:
        return out
    cal = None if calibration is None else store.calibration(
        calibration, instrument=None if isinstance(calibration, int) else instrument)
    name = store.instrument(instrument).name if isinstance(instrument, int) else instrument
    inst, made = match_instrument(store, identity, name=name, calibration=cal, address=address,
                                  create=create)
    b = store.add_backup(inst.id, out.block, calibration=None if cal is None else cal.id,
                         origin=f"read from {device.link.name}", read_at=read_at)
    return CoefficientsRead(out.family, image, b.id, inst, made)


def restore_source(st: Store, backup_id: int, identity: Identity, where: str, *,
                   instrument: str | None = None) -> tuple[WriteSource, Instrument]:
    """The backup to write back into the instrument connected at ``where``, and its instrument.

    Refused when ``instrument`` is named and the backup is not its, when the store has the
    backup's instrument as another family than the one connected, and when the one connected
    is another instrument of the store (by its serial's name).
    """
    source = source_from_backup(st, backup_id, instrument=instrument)
    inst = st.instrument(st.backup(backup_id).instrument_id)
    check_family(inst, identity.family)
    check_not_other(st, inst, identity, where)
    return source, inst
