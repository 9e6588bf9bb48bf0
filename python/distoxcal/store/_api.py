"""The store as one object: :class:`Store`, what the command line and a script use."""

from __future__ import annotations

import datetime as _dt
import os
from collections.abc import Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np

from distoxcal import grouping
from distoxcal import instruments as registry
from distoxcal.errors import OptionError, ParseError
from distoxcal.io import topodroid_db
from distoxcal.io._fields import short
from distoxcal.io.survey import RawChecks
from distoxcal.result import CalibrationResult
from distoxcal.shots import DELETED, NORMAL, Shots
from distoxcal.store import _backups as backups
from distoxcal.store import _calibrations as calibrations
from distoxcal.store import _checks as checks
from distoxcal.store import _downloads as downloads
from distoxcal.store import _instruments as instruments
from distoxcal.store import _journal as journal
from distoxcal.store import _results as results
from distoxcal.store import _shots as stored_shots
from distoxcal.store import _topodroid as topodroid
from distoxcal.store._backups import Backup
from distoxcal.store._calibrations import Calibration
from distoxcal.store._checks import FirmwareSeen, StoredCheck
from distoxcal.store._database import BUSY_TIMEOUT, Database
from distoxcal.store._errors import NotFoundError, StoreInputError
from distoxcal.store._instruments import Instrument
from distoxcal.store._results import StoredResult
from distoxcal.store._shots import Progress, ShotTable
from distoxcal.text import check_date, check_text

__all__ = ["Store"]

InstrumentRef = str | int | Instrument
"""An instrument by name (ignoring case), by id (an int), or as the object."""
CalibrationRef = str | int | Calibration
"""A calibration by name (ignoring case), by id (an int), or as the object."""


class Store:
    """A calibration store: instruments, their calibrations, shots and results.

    Every method that writes is one transaction; group several in :meth:`atomic`. A calibration
    is named by its name, unique per instrument ignoring case; give ``instrument`` where two
    instruments have one of that name.

    Parameters
    ----------
    path : path-like, optional
        The database file; default ``$DISTOXCAL_DB``, else ``calibrations.sqlite`` in the
        user's data folder. Made, with its folder, when missing.

    Examples
    --------
    >>> import distoxcal
    >>> from distoxcal.store import Store
    >>> st = Store(":memory:")
    >>> _ = st.add_instrument("X310-1", family="X310")
    >>> cal = st.import_shots(distoxcal.load("tests/data/real/distox2-a.csv"), name="jan",
    ...                       instrument="X310-1")
    >>> from distoxcal.workflow import compute
    >>> stored = compute(st, "jan", groups="four")
    >>> stored.figures["iterations"], len(stored.block)
    (37, 52)
    >>> st.close()

    """

    def __init__(self, path: str | os.PathLike[str] | None = None, *,
                 timeout: float = BUSY_TIMEOUT) -> None:
        self._db = Database(path, timeout=timeout)

    @property
    def path(self) -> str:
        """The database file."""
        return os.fspath(self._db.path)

    @property
    def created(self) -> bool:
        """Whether this opening made the file: a new, empty store."""
        return self._db.created

    def close(self) -> None:
        """Close the database."""
        self._db.close()

    def __enter__(self) -> Store:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<Store {self.path!r}>"

    @contextmanager
    def atomic(self) -> Iterator[Store]:
        """Group several changes into one transaction (nested: a savepoint)."""
        with self._db.atomic():
            yield self

    # -- instruments ---------------------------------------------------------------------------
    def add_instrument(self, name: str, *, family: str = "other", address: str | None = None,
                       firmware: str | None = None, comment: str = "", axes: str | None = None,
                       axes2: str | None = None) -> Instrument:
        """Add an instrument; ``family`` is a key, name or alias of the registry's families
        (:data:`distoxcal.instruments.FAMILIES`), stored as its key. ``axes`` and ``axes2``
        are axis maps (:class:`distoxcal.axes.Axes`) that every computation of its
        calibrations applies unless given its own."""
        return instruments.add(self._db, name, family=family, address=address,
                               firmware=firmware, comment=comment, axes=axes, axes2=axes2)

    def instruments(self) -> list[Instrument]:
        """Every instrument, by name."""
        return instruments.list_all(self._db)

    def instrument(self, name_or_id: InstrumentRef) -> Instrument:
        """The instrument of that name (ignoring case), or with that id (an int)."""
        return instruments.lookup(self._db, name_or_id)

    def instrument_dict(self, name_or_id: InstrumentRef) -> dict[str, Any]:
        """:meth:`Instrument.to_dict` with ``calibrations``, how many it has: what ``--json``
        and the web API show of an instrument."""
        inst = self.instrument(name_or_id)
        return {**inst.to_dict(), "calibrations": instruments.count_calibrations(self._db,
                                                                                 inst.id),
                "backups": instruments.count_backups(self._db, inst.id)}

    def instrument_by_address(self, address: str) -> Instrument | None:
        """The first instrument with that Bluetooth address (ignoring case), or None."""
        return instruments.find_by_address(self._db, address)

    def calibrate_options(self, instrument: InstrumentRef) -> dict[str, Any]:
        """``family`` and ``firmware`` of an instrument, as :func:`distoxcal.calibrate` takes
        them: what restricts ``auto`` to the algorithms the instrument accepts."""
        inst = self.instrument(instrument)
        fw = registry.Version.parse(inst.firmware)
        out: dict[str, Any] = {"family": None if inst.family == "other" else inst.family,
                               "firmware": None if fw is None else fw.short}
        # The instrument's axis maps, where it has them.
        out.update({k: v for k, v in (("axes", inst.axes), ("axes2", inst.axes2)) if v})
        return out

    def rename_instrument(self, name: InstrumentRef, new: str) -> Instrument:
        """Rename an instrument."""
        return instruments.rename(self._db, self.instrument(name).name, new)

    def update_instrument(self, name: InstrumentRef, *, family: str | None = None,
                          address: str | None = None, firmware: str | None = None,
                          comment: str | None = None, axes: str | None = None,
                          axes2: str | None = None) -> Instrument:
        """Change an instrument's family, address, firmware, comment or axis maps (None:
        unchanged; a map "" or "none" removes it)."""
        return instruments.update(self._db, self.instrument(name).name, family=family,
                                  address=address, firmware=firmware, comment=comment,
                                  axes=axes, axes2=axes2)

    def delete_instrument(self, name: InstrumentRef, *, force: bool = False) -> int:
        """Delete an instrument; one with calibrations or coefficient backups only with
        ``force``, which deletes them too (returns how many calibrations)."""
        return instruments.delete(self._db, self.instrument(name).name, force=force)

    # -- calibrations --------------------------------------------------------------------------
    def calibration(self, name_or_id: CalibrationRef, *,
                    instrument: str | int | None = None) -> Calibration:
        """The calibration of that name (on ``instrument``) or with that id, fresh from the
        database."""
        return calibrations.lookup(self._db, name_or_id, instrument=instrument)

    def calibration_dict(self, name_or_id: CalibrationRef, *,
                         instrument: str | int | None = None) -> dict[str, Any]:
        """:meth:`Calibration.to_dict` with ``latest_result``, the summary of its latest result
        (:meth:`StoredResult.to_dict` without sets) or None: what ``--json`` and the web API
        show of a calibration."""
        cal = self.calibration(name_or_id, instrument=instrument)
        latest = results.latest(self._db, cal)
        return {**cal.to_dict(),
                "latest_result": None if latest is None else latest.to_dict(sets=False)}

    def calibrations(self, *, instrument: str | int | None = None) -> list[Calibration]:
        """Every calibration, of ``instrument`` if given."""
        return calibrations.list_all(self._db, instrument=instrument)

    def new_calibration(self, name: str, *, instrument: str | int, date: str | None = None,
                        comment: str = "", algorithm: str = "auto", sensors: int = 1,
                        settings: Mapping[str, Any] | None = None) -> Calibration:
        """Create an empty calibration; see :func:`distoxcal.store._calibrations.new`."""
        return calibrations.new(self._db, name, instrument=instrument, date=date,
                                comment=comment, algorithm=algorithm, sensors=sensors,
                                settings=settings)

    def rename_calibration(self, name: CalibrationRef, new: str, *,
                           instrument: str | int | None = None) -> Calibration:
        """Rename a calibration."""
        return calibrations.rename(self._db, self.calibration(name, instrument=instrument), new)

    def update_calibration(self, name: CalibrationRef, *, instrument: str | int | None = None,
                           **changes: Any) -> Calibration:
        """Change ``algorithm``, ``comment``, ``date``, ``settings`` or ``site`` of a calibration
        (the site as ``LAT,LON[,ALT]``, "" or "none" to remove it)."""
        allowed = ("algorithm", "comment", "date", "settings", "site")
        for k in changes:
            if k not in allowed:
                raise OptionError(k, changes[k], allowed)
        return calibrations.set_settings(self._db, self.calibration(name, instrument=instrument),
                                         **changes)

    def delete_calibration(self, name: CalibrationRef, *,
                           instrument: str | int | None = None) -> None:
        """Delete a calibration with its shots and results."""
        calibrations.delete(self._db, self.calibration(name, instrument=instrument))

    def import_shots(self, shots: Shots, *, name: str | None = None,
                     instrument: InstrumentRef | None = None, append: bool = False,
                     algorithm: str | None = None, progress: Progress | None = None,
                     create_instrument: bool = False, force: bool = False) -> Calibration:
        """Store shots read from a file as a new calibration, or append them, in one transaction.

        Appending shots that are all in the calibration already (the same file imported twice)
        is refused unless ``force``. The file's date and comment are checked (a real day, no
        control characters): a bad one is a ParseError naming the file.

        Parameters
        ----------
        shots : Shots
            As :func:`distoxcal.load` gives them; ``meta`` supplies the name, date, device and
            comment where the file has them.
        name : str, optional
            The calibration's name; default the file's, else the file name's stem.
        instrument : str, optional
            Default: the instrument with the file's device address, else the only instrument.
        append : bool
            Add the shots to the calibration of that name if it exists.
        algorithm : {"auto", "linear", "nonlinear"}, optional
            A new calibration's algorithm; default the file's (TopoDroid's algo line), else
            auto.
        create_instrument : bool
            Make the instrument (named ``instrument``, or after the file's device address) when
            no instrument fits; without it, an instrument the store does not have is refused
            (a typo in its name never makes one).
        force : bool
            Append shots even when every one is in the calibration already.
        progress : callable, optional
            ``progress(done, total)`` after each batch of shots written.

        """
        meta = shots.meta
        file_text(shots)
        nm = name or meta.get("name") or (
            os.path.splitext(os.path.basename(shots.source))[0] if shots.source else None)
        if not nm:
            raise OptionError("name", name, "a calibration name (the file has none)")
        algo = algorithm
        if algo is None:
            algo = {1: "linear", 2: "nonlinear"}.get(int(meta.get("topodroid:algo", 0)), "auto")
        calibrations.check_algorithm(algo)
        with self._db.atomic():
            inst = self._instrument_for(instrument, meta.get("device") or None,
                                        shots.sensor_sets, create_instrument)
            cal: Calibration | None = None
            if append:
                try:
                    cal = calibrations.find(self._db, nm, instrument=inst.id)
                except NotFoundError:
                    cal = None
                if cal is not None and not force:
                    stored_shots.refuse_repeats(self._db, cal, shots)
            if cal is None:
                cal = calibrations.new(self._db, nm, instrument=inst.id,
                                       date=check_date(meta.get("date") or None),
                                       comment=str(meta.get("comment", "")), algorithm=algo,
                                       sensors=shots.sensor_sets,
                                       origin=f"file:{shots.source}" if shots.source else "")
                stored_shots.keep_file_meta(self._db, cal, shots.meta)
            stored_shots.add(self._db, cal, shots, progress=progress)
            return calibrations.get(self._db, cal.id)

    def _instrument_for(self, name: InstrumentRef | None, address: str | None, sensors: int,
                        create: bool) -> Instrument:
        if name is not None:
            try:
                return instruments.lookup(self._db, name)
            except NotFoundError as e:
                if not create or not isinstance(name, str):
                    raise NotFoundError("instrument", name, "in the store: add it with "
                                        "--add-instrument (or distoxcal instrument add)",
                                        known=[i.name for i in self.instruments()]) from e
                return instruments.add(self._db, name, address=address,
                                       family="cavway" if sensors == 2 else "other")
        if address:
            found = instruments.find_by_address(self._db, address)
            if found is not None:
                return found
        every = instruments.list_all(self._db)
        if len(every) == 1 and not address:
            return every[0]
        if address and create:
            return instruments.add(self._db, address, address=address,
                                   family="cavway" if sensors == 2 else "other")
        if address and not every:
            raise StoreInputError(f"the file's instrument ({address}) is not in the store: add "
                                  "it with --add-instrument, or say which instrument the shots "
                                  "are of (--instrument)")
        raise StoreInputError("say which instrument the shots are of (--instrument)"
                              + ("" if every else "; there is none yet"))

    def import_topodroid(self, path: str | os.PathLike[str] | bytes, *,
                         skip_existing: bool = False,
                         name: str | None = None) -> topodroid.ImportReport:
        """Import every instrument and calibration of a TopoDroid device database (a path, or
        the file's bytes with a ``name`` for messages)."""
        return topodroid.import_database(self._db, topodroid_db.read(path, name=name),
                                         skip_existing=skip_existing)

    # -- shots ---------------------------------------------------------------------------------
    def shots(self, name: CalibrationRef, *, instrument: str | int | None = None,
              deleted: bool = True) -> ShotTable:
        """The calibration's shots as stored; without ``deleted``, normal ones only."""
        return stored_shots.load(self._db, self.calibration(name, instrument=instrument),
                                 deleted=deleted)

    def add_shots(self, name: CalibrationRef, shots: Shots, *,
                  instrument: str | int | None = None,
                  times: Iterable[float | None] | None = None,
                  progress: Progress | None = None) -> list[int]:
        """Append shots to a calibration (``times``: seconds since the epoch, per shot);
        returns their sequence numbers."""
        cal = self.calibration(name, instrument=instrument)
        t = None if times is None else [np.nan if x is None else float(x) for x in times]
        return stored_shots.add(self._db, cal, shots, times=t, progress=progress)

    def shot_numbers(self, name: CalibrationRef, *,
                     instrument: str | int | None = None) -> list[int]:
        """The sequence numbers of the calibration's shots (deleted ones too), in order."""
        return stored_shots.numbers(self._db, self.calibration(name, instrument=instrument))

    def dump(self) -> list[str]:
        """The whole database as SQL statements (to compare two states of it)."""
        return list(self._db.conn.iterdump())

    def delete_shots(self, name: CalibrationRef, seqs: Iterable[int], *,
                     instrument: str | int | None = None) -> int:
        """Delete shots, recoverably (status 1); returns how many changed."""
        cal = self.calibration(name, instrument=instrument)
        return stored_shots.set_status(self._db, cal, seqs, DELETED)

    def undelete_shots(self, name: CalibrationRef, seqs: Iterable[int], *,
                       instrument: str | int | None = None) -> int:
        """Bring deleted shots back (status 0); returns how many changed."""
        cal = self.calibration(name, instrument=instrument)
        return stored_shots.set_status(self._db, cal, seqs, NORMAL)

    def set_groups(self, name: CalibrationRef, groups: Mapping[int, int], *,
                   instrument: str | int | None = None) -> int:
        """Set groups of shots by sequence number; returns how many changed."""
        cal = self.calibration(name, instrument=instrument)
        return stored_shots.set_groups(self._db, cal, groups)

    def regroup(self, name: CalibrationRef, policy: str = "four", *,
                instrument: str | int | None = None, start: int | None = None,
                tolerance: float = grouping.DEFAULT_TOLERANCE) -> int:
        """Assign groups by ``policy`` ("four", "first16", "angle"), or from shot ``start`` on.

        ``start`` is a sequence number: that shot keeps its group, which continues, and later
        shots are renumbered, keeping negative groups (shots left out by hand stay out). Returns
        how many shots changed group.
        """
        if policy not in grouping.GROUP_POLICIES:
            raise OptionError("policy", policy, grouping.GROUP_POLICIES)
        grouping.check_tolerance(tolerance)
        with self._db.atomic():
            cal = self.calibration(name, instrument=instrument)
            table = stored_shots.load(self._db, cal)
            idx = None if start is None else int(table.index([start])[0])
            new = grouping.regroup(table.shots, policy, start=idx, tolerance=tolerance)
            return stored_shots.set_groups(self._db, cal, dict(zip(table.seq.tolist(),
                                                                  new.tolist(), strict=True)))

    def reset_groups(self, name: CalibrationRef, *, instrument: str | int | None = None) -> int:
        """Set the group of every normal shot to 0; returns how many changed."""
        with self._db.atomic():
            cal = self.calibration(name, instrument=instrument)
            table = stored_shots.load(self._db, cal, deleted=False)
            return stored_shots.set_groups(self._db, cal, dict.fromkeys(table.seq.tolist(), 0))

    def search(self, name: CalibrationRef, min_error_deg: float = 1.0, *,
               instrument: str | int | None = None) -> list[tuple[int, int, float]]:
        """Grouped normal shots with an error of at least ``min_error_deg``, worst first."""
        return stored_shots.search(self._db, self.calibration(name, instrument=instrument),
                                   min_error_deg)

    # -- results -------------------------------------------------------------------------------
    def add_computed(self, name: CalibrationRef, computed: Sequence[CalibrationResult],
                     shot_seqs: Sequence[int], *,
                     instrument: str | int | None = None) -> StoredResult:
        """Store a computation of the calibration, in one transaction: its results (one, or one
        per sensor set, set 1 first) from the shots ``shot_seqs`` (in the results' order), and
        each shot's error in it (the mean of the two sets' when both). The store computes
        nothing: :func:`distoxcal.workflow.compute` does, and calls this."""
        with self._db.atomic():
            cal = self.calibration(name, instrument=instrument)
            stored = results.add(self._db, cal, computed, list(shot_seqs))
            errs = np.vstack([r.figures.shot_errors_deg for r in computed])
            have = ~np.isnan(errs)
            count = have.sum(axis=0)
            total = np.where(have, errs, 0.0).sum(axis=0)
            mean = np.where(count > 0, total / np.maximum(count, 1), np.nan)
            stored_shots.set_errors(self._db, cal, dict(zip(list(shot_seqs), mean.tolist(),
                                                           strict=True)))
            return stored

    def results(self, name: CalibrationRef, *,
                instrument: str | int | None = None) -> list[StoredResult]:
        """Every stored result of the calibration, oldest first."""
        return results.list_for(self._db, self.calibration(name, instrument=instrument))

    def result(self, result_id: int, *,
               calibration: CalibrationRef | None = None) -> StoredResult:
        """The stored result with that id (of ``calibration``, if given)."""
        cal = None if calibration is None else self.calibration(calibration)
        return results.get(self._db, result_id, calibration=cal)

    def latest_result(self, name: CalibrationRef, *, instrument: str | int | None = None,
                      computed: bool = False) -> StoredResult | None:
        """The calibration's latest result (with ``computed``, the latest computed here), or
        None. A block read from an instrument is a :class:`Backup`, never a result."""
        return results.latest(self._db, self.calibration(name, instrument=instrument),
                              computed=computed)

    # -- backups -------------------------------------------------------------------------------
    def add_backup(self, instrument: InstrumentRef, block: bytes, *,
                   calibration: CalibrationRef | None = None, origin: str,
                   read_at: str | float | _dt.datetime | None = None) -> Backup:
        """Keep a coefficient block read from an instrument (before a write, or on request).

        ``read_at`` is when it was read (a datetime, seconds since the epoch, or ISO text;
        default now); ``calibration`` the one it was read for, if any. A backup is never a
        result of the calibration.
        """
        with self._db.atomic():
            inst = self.instrument(instrument)
            cal = None if calibration is None else self.calibration(calibration,
                                                                    instrument=inst.id)
            return backups.add(self._db, inst.id, block, calibration_id=None if cal is None
                               else cal.id, origin=origin, read_at=read_at)

    def backups(self, *, instrument: InstrumentRef | None = None,
                calibration: CalibrationRef | None = None) -> list[Backup]:
        """Backups of an instrument, or read for a calibration (or every one), oldest first."""
        inst = None if instrument is None else self.instrument(instrument)
        cal = None if calibration is None else self.calibration(
            calibration, instrument=None if inst is None else inst.id)
        return backups.list_for(self._db, instrument_id=None if inst is None else inst.id,
                                calibration_id=None if cal is None else cal.id)

    def backup(self, backup_id: int) -> Backup:
        """The backup with that id."""
        return backups.get(self._db, backup_id)

    # -- the write journal ---------------------------------------------------------------------
    def claim_instrument(self, key: str, *, instrument: InstrumentRef | None, family: str,
                         link: str, writer: str) -> journal.WriteClaim:
        """Take the write lock of the instrument ``key`` (:func:`~distoxcal.store._journal.
        instrument_key`) for a coefficient write by ``writer`` (its name in messages).

        The claim's ``unfinished`` lists the writes of that instrument left open by writers now
        gone. Raises :class:`~distoxcal.store.WriterBusyError`, naming the writer, when another
        one holds the instrument.
        """
        inst = None if instrument is None else self.instrument(instrument)
        return journal.claim(self._db, key=key, instrument_id=None if inst is None else inst.id,
                             family=family, link=link, writer=writer)

    def open_writes(self, *, key: str | None = None,
                    instrument: InstrumentRef | None = None) -> list[journal.JournalEntry]:
        """Journaled writes not closed: under way, or unfinished (their writer gone)."""
        inst = None if instrument is None else self.instrument(instrument)
        return journal.open_entries(self._db, key=key,
                                    instrument_id=None if inst is None else inst.id)

    def writes(self, *, instrument: InstrumentRef) -> list[journal.JournalEntry]:
        """Every journaled write to an instrument, closed or not, oldest first."""
        return checks.writes(self._db, self.instrument(instrument).id)

    # -- the instrument's life: checks and firmware seen (store/_checks.py) -------------------
    def add_check(self, instrument: InstrumentRef, result: Mapping[str, Any], *,
                  shots: RawChecks | None = None, result_id: int | None = None,
                  taken_at: str | float | _dt.datetime | None = None,
                  origin: str = "") -> int:
        """Keep a judged check (``result``: :meth:`~distoxcal.CheckResult.to_dict`) of an
        instrument, judged under stored result ``result_id``, with its raw ``shots`` where it
        had them; returns its id. :func:`distoxcal.workflow.store_check` judges, and calls
        this."""
        inst = self.instrument(instrument)
        return checks.add(self._db, inst.id, result, shots=shots, result_id=result_id,
                          taken_at=taken_at, origin=origin).id

    def checks(self, *, instrument: InstrumentRef | None = None) -> list[StoredCheck]:
        """Checks (of an instrument, if given), in the order taken."""
        inst = None if instrument is None else self.instrument(instrument)
        return checks.list_for(self._db, instrument_id=None if inst is None else inst.id)

    def check(self, check_id: int) -> StoredCheck:
        """The check with that id."""
        return checks.get(self._db, check_id)

    def note_firmware(self, instrument: InstrumentRef, firmware: str, *,
                      hardware: str | None = None,
                      seen_at: str | float | _dt.datetime | None = None,
                      origin: str = "") -> bool:
        """Record the firmware an instrument reported (a new entry when it changed); it becomes
        the instrument's firmware. Returns whether it was new."""
        return checks.note_firmware(self._db, self.instrument(instrument).id, firmware,
                                    hardware=hardware, seen_at=seen_at, origin=origin)

    def firmware_seen(self, instrument: InstrumentRef) -> list[FirmwareSeen]:
        """The firmware an instrument reported over time, in the order first seen."""
        return checks.firmware_seen(self._db, self.instrument(instrument).id)

    # -- downloads -----------------------------------------------------------------------------
    def add_downloaded_shots(self, cal: CalibrationRef, shots: Shots,
                             times: Iterable[float | None] | None,
                             state: Mapping[str, Any]) -> list[int]:
        """Append downloaded shots and remember where the download stands, in one transaction.

        Returns the shots' sequence numbers. ``state`` (a JSON-ready dict) is what
        :meth:`download_state` gives back; ``times`` are seconds since the epoch per shot.
        """
        t = None if times is None else [np.nan if x is None else float(x) for x in times]
        with self._db.atomic():
            c = self.calibration(cal)
            seqs = stored_shots.add(self._db, c, shots, times=t) if len(shots) else []
            downloads.put(self._db, c.id, state)
            return seqs

    def download_state(self, cal: CalibrationRef) -> dict[str, Any] | None:
        """Where the last download into the calibration stopped, or None."""
        return downloads.get(self._db, self.calibration(cal).id)


def file_text(shots: Shots) -> None:
    """The date and comment a file gives, checked before they are stored: a ParseError naming
    the file and the field (a date such as ``2026-13-45`` or ``yesterday``, an ESC in a
    comment)."""
    for key, check in (("date", check_date), ("comment", check_text)):
        v = shots.meta.get(key)
        if v is None or v == "":
            continue
        try:
            check(str(v), key)
        except OptionError as e:
            raise ParseError(f"the file's {key} {short(str(v))} is refused: expected "
                             f"{e.expected}",
                             path=shots.source or None, field=key, value=short(str(v))) from None
