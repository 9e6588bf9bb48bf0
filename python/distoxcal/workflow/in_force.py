"""What an instrument holds, as the store knows it, and what is kept of its life as it goes.

:func:`calibration_in_force` is the stored result a check is judged under: the one last written
to the instrument (the write journal's new image, matched to a result's block), else its latest
result. :func:`store_check` keeps a judged check; :func:`note_firmware` records the firmware the
door (:func:`~distoxcal.workflow.open_instrument`) reads from the instrument.
"""

from __future__ import annotations

import datetime as _dt
import re
from collections.abc import Mapping
from contextlib import suppress
from typing import TYPE_CHECKING, Any

from distoxcal.errors import OptionError
from distoxcal.io.survey import RawChecks
from distoxcal.shots import Shots
from distoxcal.store import Instrument, JournalEntry, Store, StoredCheck, StoredResult, StoreError

if TYPE_CHECKING:
    from distoxcal.device.identity import Identity

__all__ = ["HOLDS_NEW", "block_key", "calibration_in_force", "held_block",
           "instrument_results", "note_firmware", "store_check", "written_result"]

HOLDS_NEW = ("new", "found new", "finished")
"""The journal's outcomes after which the instrument held the write's new image."""

InstrumentRef = str | int | Instrument


def held_block(entry: JournalEntry) -> bytes | None:
    """The coefficient block a journaled write left in the instrument, or None when it left
    the old one (or nothing is known: never sent, unfinished, a mix)."""
    if entry.outcome not in HOLDS_NEW or entry.new_image is None:
        return None
    # The device layer (and asyncio with it) only where a write was journaled: the history of
    # ``calib list`` needs no more than the store.
    from distoxcal.device import image_to_block

    try:
        return image_to_block(entry.family, entry.new_image)
    except (OptionError, ValueError):
        return None


def instrument_results(store: Store, instrument: InstrumentRef) -> list[StoredResult]:
    """Every stored result of the instrument's calibrations, oldest first (by id)."""
    inst = store.instrument(instrument)
    out = [r for c in store.calibrations(instrument=inst.id) for r in store.results(c.id)]
    return sorted(out, key=lambda r: r.id)


def block_key(family: str, block: bytes) -> bytes:
    """What of a block an instrument of ``family`` holds (the A3 keeps no non-linear term)."""
    return block[:48] if family == "a3" else block


def written_result(entry: JournalEntry, results: list[StoredResult]) -> StoredResult | None:
    """The result whose block a journaled write left in the instrument, or None."""
    block = held_block(entry)
    if block is None:
        return None
    key = block_key(entry.family, block)
    found = [r for r in results if r.block is not None
             and block_key(entry.family, r.block) == key]
    # several results of one block (the same shots computed twice, or imported twice): the
    # one the write names (its source, "result N of NAME"), else the latest one before it
    named = re.match(r"result (\d+) ", entry.what)
    for r in found:
        if named is not None and r.id == int(named.group(1)):
            return r
    before = [r for r in found if r.created <= entry.started]
    return (before or found)[-1] if found else None


def calibration_in_force(store: Store, instrument: InstrumentRef
                         ) -> tuple[StoredResult, Shots] | None:
    """The stored result in force on the instrument, and the shots it was computed on.

    The result is the one whose block the latest journaled write left in the instrument (a
    write whose block is no stored result, such as a file written, is passed over for the one
    before it); when no write matches a result, the instrument's latest result with a block.
    The shots are those the result was computed on, grouped and marked as then
    (:meth:`~distoxcal.store.StoredResult.computed_shots`). None when the instrument has no
    result.
    """
    inst = store.instrument(instrument)
    every = [r for r in instrument_results(store, inst) if r.block is not None]
    if not every:
        return None
    chosen: StoredResult | None = None
    for entry in reversed(store.writes(instrument=inst.id)):
        chosen = written_result(entry, every)
        if chosen is not None:
            break
    if chosen is None:
        chosen = every[-1]
    table = store.shots(chosen.calibration_id)
    _, shots = chosen.computed_shots(table)
    return chosen, shots


def store_check(store: Store, instrument: InstrumentRef, check_result: Any,
                shots: RawChecks | None, result_id: int | None, origin: str, *,
                taken_at: str | float | _dt.datetime | None = None) -> StoredCheck:
    """Keep a judged check of the instrument: ``check_result`` is a
    :class:`~distoxcal.CheckResult` (or its ``to_dict()``), judged under the stored result
    ``result_id``; ``shots`` its raw readings (None for a check of angles only); ``origin``
    where it came from (``file:PATH``, ``device:LINK``)."""
    d = check_result.to_dict() if hasattr(check_result, "to_dict") else check_result
    if not isinstance(d, Mapping):
        raise OptionError("check_result", type(check_result).__name__,
                          "a CheckResult or its to_dict()")
    cid = store.add_check(instrument, d, shots=shots, result_id=result_id, taken_at=taken_at,
                          origin=origin)
    return store.check(cid)


def note_firmware(store: Store, instrument: InstrumentRef, identity: Identity,
                  origin: str) -> None:
    """Record the firmware the instrument told (never fails a connection: a store that cannot
    be written now only misses the entry)."""
    with suppress(StoreError):
        store.note_firmware(instrument, identity.firmware.short,
                            hardware=str(identity.hardware), origin=origin)
