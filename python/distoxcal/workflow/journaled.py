"""Unfinished writes: finding them, saying what the instrument holds, finishing or restoring.

Every coefficient write is journaled in the store (:mod:`distoxcal.store._journal`) before its
first memory write. A write whose process died (``kill -9``, a power cut, a closed lid) leaves
its row open, and the instrument may hold part of the old image and part of the new one. Every
front end, before it does anything else with an instrument, asks :func:`claim_for` for the
writes of that instrument left open; :func:`settle` then reads the instrument and

- closes the row when the instrument holds one whole image (the old one: nothing of the write
  stayed; the new one: the write had ended);
- else writes, region by region, the image the caver chose (``restore``: the old one, the
  journal's, which is the backup the write kept; ``finish``: the new one), reads it back, and
  closes the row only when the instrument holds it whole.

No backup is ever taken from what an unfinished write left: the block read is only compared.
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass

from distoxcal.device import Device, DeviceError, DisconnectedError, image_to_block
from distoxcal.device.coefficients import describe_image, read_coefficients
from distoxcal.device.identity import Identity, identify
from distoxcal.errors import OptionError
from distoxcal.store import JournalEntry, Store, UnfinishedWriteError, WriteClaim, instrument_key

__all__ = ["ACTIONS", "Settled", "claim_for", "device_key", "settle", "unfinished_message"]

ACTIONS = ("restore", "finish")
"""What can be done with an unfinished write: write the old image back, or the new one."""


def device_key(device: Device, identity: Identity | None = None) -> str:
    """The journal's key of the instrument on ``device`` (asked for its serial if need be)."""
    ident = identity if identity is not None else identify(device)
    return instrument_key(device.family.key, ident.serial, device.link.name)


@contextmanager
def claim_for(store: Store, device: Device, identity: Identity | None = None, *,
              instrument: int | str | None = None, writer: str) -> Iterator[WriteClaim]:
    """Hold the instrument's write lock for the ``with`` block; the claim lists the writes
    its writers left unfinished. Raises :class:`~distoxcal.store.WriterBusyError` naming the
    writer that holds it now."""
    c = store.claim_instrument(device_key(device, identity), instrument=instrument,
                               family=device.family.key, link=device.link.name, writer=writer)
    try:
        yield c
    finally:
        c.release()


def _holds(entry: JournalEntry, image: bytes) -> str:
    if entry.old_image is None or image == entry.old_image:
        return "old"
    return "new" if image == entry.new_image else "mixed"


def unfinished_message(entry: JournalEntry, image: bytes | None) -> str:
    """An unfinished write and what the instrument holds now, in words."""
    head = f"an unfinished coefficient write: {entry.describe()}, never ended"
    if entry.old_image is None or entry.new_image is None:
        return head + " (stopped before anything was sent)"
    if image is None:
        return head
    fam = entry.family
    return head + ": " + describe_image(fam, image, entry.new_image, entry.old_image)


@dataclass(frozen=True)
class Settled:
    """How an unfinished write was settled: ``holds`` ``old`` or ``new``; ``wrote``
    whether anything was written now; ``message`` in words."""

    entry: JournalEntry
    holds: str
    wrote: bool
    message: str

    def to_dict(self) -> dict[str, object]:
        """A JSON-ready dict."""
        return {"write": self.entry.to_dict(), "holds": self.holds, "wrote": self.wrote,
                "message": self.message}


def needs_choice(entry: JournalEntry, image: bytes) -> bool:
    """Whether the instrument holds a mix, so that the caver must choose what to write."""
    return _holds(entry, image) == "mixed"


def settle(device: Device, claim: WriteClaim, entry: JournalEntry, action: str | None, *,
           image: bytes | None = None, window: float | None = None) -> Settled:
    """Settle one unfinished write (see the module): ``action`` is ``restore``, ``finish``, or
    None (allowed only when the instrument holds one whole image).

    Raises
    ------
    UnfinishedWriteError
        The instrument holds a mix and no ``action`` was given (nothing was written).
    DeviceError
        The image could not be written whole within the window: the row stays open.

    """
    if action is not None and action not in ACTIONS:
        raise OptionError("unfinished", action, ACTIONS)
    if entry.family != device.family.key:
        raise OptionError("family", device.family.key, f"the journaled write's {entry.family}")
    if image is None:
        image = read_coefficients(device)
    holds = _holds(entry, image)
    what = entry.describe()
    if holds != "mixed":
        claim.settle(entry, f"found {holds}")
        why = ("nothing was sent before it stopped" if entry.old_image is None else
               "nothing of it stayed" if holds == "old" else "all of it had arrived")
        return Settled(entry, holds, False,
                       f"the unfinished write ({what}) is settled: {why}, and the instrument "
                       f"holds the {holds} block whole")
    if action is None:
        raise UnfinishedWriteError(entry, unfinished_message(entry, image))
    assert entry.old_image is not None and entry.new_image is not None
    target = entry.old_image if action == "restore" else entry.new_image
    _write_whole(device, target, image, window)
    outcome = "restored" if action == "restore" else "finished"
    claim.settle(entry, outcome)
    block = image_to_block(device.family, target).hex()
    return Settled(entry, "old" if action == "restore" else "new", True,
                   f"the unfinished write ({what}) is {outcome}: the instrument holds the "
                   f"{'old' if action == 'restore' else 'new'} block whole, read back "
                   f"({block})")


def _write_whole(device: Device, target: bytes, seen: bytes, window: float | None) -> None:
    """Write the regions of ``target`` that differ from what was seen, and read back, until the
    instrument holds ``target`` or the window has passed. Never restores what was seen."""
    fam = device.family
    span = device.settings.restore_window if window is None else window
    deadline = time.monotonic() + span
    last = ""
    tries = 0
    current: bytes | None = seen
    while tries < 3 or time.monotonic() < deadline:
        tries += 1
        try:
            if not device.link.is_open:
                device.reconnect()
            if current is None:
                current = device.read_image()
            if current == target:
                return
            i = 0
            for address, n in fam.coefficient_regions:
                if current[i:i + n] != target[i:i + n]:
                    device.write_memory(address, target[i:i + n])
                i += n
            current = device.read_image()
            if current == target:
                return
        except DisconnectedError as e:
            last, current = str(e), None
            time.sleep(min(device.settings.reconnect_delay, 0.2))
        except DeviceError as e:
            last, current = str(e), None
    raise DeviceError(f"the instrument could not be brought to one whole block ({last}); the "
                      "unfinished write stays in the journal: run the command again when the "
                      "link is back")
