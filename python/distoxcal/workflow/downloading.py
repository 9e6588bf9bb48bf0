"""The one download loop into the store: each shot stored once, in order, as it arrives.

The resume state (the last packet taken, a G waiting for its M) is written in the same
transaction as each shot (:meth:`distoxcal.store.Store.add_downloaded_shots`), so a download
stopped at any moment resumes exactly where it stopped: the instrument sends again what it was
not acknowledged for, and the state recognises the repeat by its sequence bit.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from distoxcal.device import (
    CalibrationShot,
    Device,
    DisconnectedError,
    DownloadState,
    download,
)
from distoxcal.device.identity import Identity
from distoxcal.errors import OptionError
from distoxcal.shots import Shots
from distoxcal.store import DuplicateNameError, NotFoundError, Store, StoreInputError
from distoxcal.workflow.linking import keep_address
from distoxcal.workflow.matching import check_family, match_instrument

__all__ = ["DownloadOutcome", "download_into", "open_calibration", "unused_calibration_name"]


@dataclass
class DownloadOutcome:
    """How a download into a calibration ended."""

    calibration: str
    instrument: str
    downloaded: int
    total: int
    reason: str
    """``count``, ``idle``, ``stopped`` or ``interrupted``."""
    rejected: int = 0
    """Bursts rejected as damaged on the way."""
    events: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    """What the user should be told beside the count (a lossy link, a reset state)."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"calibration": self.calibration, "instrument": self.instrument,
                "downloaded": self.downloaded, "shots": self.total, "reason": self.reason,
                "rejected": self.rejected, "events": self.events, "notes": self.notes}


def unused_calibration_name(st: Store, base: str) -> str:
    """``base``, or ``base-2``, ``base-3``, ... : the first name no calibration has."""
    for k in range(1, 10_000):
        name = base if k == 1 else f"{base}-{k}"
        try:
            st.calibration(name)
        except NotFoundError:
            return name
        except StoreInputError:  # on several instruments: taken
            continue
    raise DuplicateNameError("calibration", base, "(and 9,999 more after it)")


def open_calibration(st: Store, identity: Identity, name: str, *,
                     instrument: str | None = None, address: str | None = None,
                     add_instrument: bool = False, create: bool = True,
                     fallback_name: str | None = None, new: bool = False
                     ) -> tuple[Any, Any, bool, bool]:
    """The calibration to download into: (calibration, instrument, made now, instrument made).

    An existing calibration keeps its instrument (which must be the family connected); a new one
    (``create``) goes on the instrument that matches, made only with ``add_instrument`` (named
    ``instrument``, else after its serial, its address, or ``fallback_name``). With ``new``, a
    calibration of that name that exists is refused (:class:`DuplicateNameError`) rather than
    gone on with.
    """
    try:
        cal = st.calibration(name, instrument=instrument)
    except NotFoundError:
        if not create:
            raise
        cal = None
    if cal is not None and new:
        raise DuplicateNameError("calibration", cal.name, f"on {cal.instrument}: choose it to "
                                 "go on with it, or name a new one otherwise")
    if cal is not None:
        inst = st.instrument(cal.instrument)
        check_family(inst, identity.family)
        return cal, keep_address(st, inst, address), False, False
    inst, made = match_instrument(st, identity, name=instrument, address=address,
                                  create=add_instrument, fallback_name=fallback_name)
    cal = st.new_calibration(name, instrument=inst.name, algorithm="auto",
                             sensors=identity.family.sensor_sets)
    return cal, inst, True, made


def _empty(sensors: int) -> Shots:
    raw = np.empty((0, 6), dtype=np.int64)
    return Shots.from_arrays(raw, raw2=raw.copy() if sensors == 2 else None)


def download_into(
    st: Store,
    device: Device,
    cal: Any,
    *,
    count: int | None = None,
    idle: float = 10.0,
    should_stop: Callable[[], bool] | None = None,
    on_shot: Callable[[CalibrationShot, int], None] | None = None,
) -> DownloadOutcome:
    """Download calibration shots into ``cal``, resuming where the last download stopped.

    ``on_shot(shot, seq)`` is told of each shot once it is stored.
    """
    notes: list[str] = []
    state: DownloadState | None = None
    saved = st.download_state(cal)
    if saved is not None:
        try:
            state = DownloadState.from_dict(saved)
        except OptionError:
            notes.append("the stored resume state was unreadable and was started afresh")
    sensors = int(cal.sensors)
    total = int(st.calibration(cal).n_shots)
    taken = 0

    def sink(shot: CalibrationShot | None, s: DownloadState) -> None:
        nonlocal total, taken
        if shot is None:
            st.add_downloaded_shots(cal, _empty(sensors), [], s.to_dict())
            return
        one = Shots.from_arrays([shot.raw], raw2=None if shot.raw2 is None else [shot.raw2])
        seq = st.add_downloaded_shots(cal, one, [shot.received], s.to_dict())[0]
        total += 1
        taken += 1
        if on_shot is not None:
            on_shot(shot, seq)

    rejected0 = device.stats.rejected
    try:
        report = download(device, sink, state=state, count=count, idle=idle,
                          should_stop=should_stop)
        reason, events = report.reason, list(report.events)
    except KeyboardInterrupt:
        reason, events = "interrupted", []
    except DisconnectedError as e:
        # the shots that came are stored, each once: say how many, and how to go on
        raise DisconnectedError(f"{e}; {taken} shot(s) of this download were stored in "
                                f"{cal.name} ({total} in all), none lost: download again to "
                                "resume where it stopped") from e
    rejected = device.stats.rejected - rejected0
    if rejected:
        lossy = (f"{rejected} damaged packet(s) were rejected on the way"
                 + (": the link is too lossy to deliver a shot; move the instrument closer, "
                    "or reconnect" if taken == 0 else " (each came again whole)"))
        notes.append(lossy)
    return DownloadOutcome(cal.name, cal.instrument, taken, total, reason, rejected, events,
                           notes)
