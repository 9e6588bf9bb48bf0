"""An instrument's life besides its calibrations: the checks it was put to, the firmware it
reported over time, and every write the journal holds of it.

A check is kept as it was judged (:meth:`distoxcal.CheckResult.to_dict`, as JSON), with the
result it was judged under and, where it had them, its raw shots (so that it can be judged
again under another calibration). The store stores; it never judges.
"""

from __future__ import annotations

import datetime as _dt
import json
import sqlite3
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

import numpy as np

from distoxcal.errors import OptionError
from distoxcal.io.survey import RawChecks
from distoxcal.shots import Shots
from distoxcal.store._backups import read_time
from distoxcal.store._database import Database
from distoxcal.store._errors import NotFoundError, StoreError
from distoxcal.store._instruments import now
from distoxcal.store._journal import JournalEntry
from distoxcal.store._journal import _row as _journal_row
from distoxcal.store._jsonable import FORMAT_VERSION, finite

__all__ = ["CHECK_LEVELS", "FirmwareSeen", "StoredCheck", "add", "firmware_seen", "get",
           "list_for", "note_firmware", "writes"]

CHECK_LEVELS = ("pass", "doubtful", "fail")
"""The levels a check's judgement takes (as :data:`distoxcal.instrument_check.CHECK_LEVELS`)."""


@dataclass(frozen=True, eq=False)
class StoredCheck:
    """A check as stored: whose, judged under which result, when, from where, and the
    judgement (``data``: :meth:`~distoxcal.CheckResult.to_dict`); ``shots`` are its raw
    readings, when it had them."""

    id: int
    instrument_id: int
    result_id: int | None
    taken_at: str
    created: str
    origin: str
    protocol: str
    level: str
    data: Mapping[str, Any]
    shots: RawChecks | None

    def to_dict(self, *, shots: bool = False) -> dict[str, Any]:
        """A JSON-ready dict, the same for ``--json`` and the web API (with ``shots``, the raw
        readings: ``raw`` rows gx..mz, ``legs``, ``back``)."""
        d: dict[str, Any] = {
            "format_version": FORMAT_VERSION, "id": self.id,
            "instrument_id": self.instrument_id, "result_id": self.result_id,
            "taken_at": self.taken_at, "created": self.created, "origin": self.origin,
            "protocol": self.protocol, "level": self.level, "check": dict(self.data),
            "raw_shots": 0 if self.shots is None else len(self.shots.legs)}
        if shots:
            d["shots"] = None if self.shots is None else _shots_json(self.shots)
        out: dict[str, Any] = finite(d)
        return out


@dataclass(frozen=True)
class FirmwareSeen:
    """A firmware an instrument reported: first and last seen while it kept reporting it."""

    id: int
    instrument_id: int
    firmware: str
    hardware: str | None
    first_seen: str
    last_seen: str
    origin: str

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"id": self.id, "instrument_id": self.instrument_id, "firmware": self.firmware,
                "hardware": self.hardware, "first_seen": self.first_seen,
                "last_seen": self.last_seen, "origin": self.origin}


def _shots_json(shots: RawChecks) -> dict[str, Any]:
    return {"raw": np.asarray(shots.shots.raw, dtype=np.int64).tolist(),
            "legs": list(shots.legs), "back": [bool(b) for b in shots.back]}


def _shots_from(text: str | None) -> RawChecks | None:
    if not text:
        return None
    d = json.loads(text)
    raw = np.asarray(d["raw"], dtype=np.int64).reshape(-1, 6)
    return RawChecks(Shots.from_arrays(raw), tuple(str(x) for x in d["legs"]),
                     tuple(bool(x) for x in d["back"]))


def _check_row(r: sqlite3.Row) -> StoredCheck:
    try:
        return StoredCheck(
            id=int(r["id"]), instrument_id=int(r["instrument_id"]),
            result_id=None if r["result_id"] is None else int(r["result_id"]),
            taken_at=str(r["taken_at"]), created=str(r["created"]), origin=str(r["origin"]),
            protocol=str(r["protocol"]), level=str(r["level"]),
            data=MappingProxyType(json.loads(r["data"])), shots=_shots_from(r["shots"]))
    except (TypeError, ValueError, KeyError, RecursionError) as e:
        raise StoreError(f"check {r['id']}: a stored value is damaged ({e})") from None


def _check_shots(shots: RawChecks | None) -> str | None:
    if shots is None:
        return None
    if not isinstance(shots, RawChecks):
        raise OptionError("shots", type(shots).__name__, "raw check shots (RawChecks) or None")
    n = len(shots.shots)
    if len(shots.legs) != n or len(shots.back) != n or n == 0:
        raise OptionError("shots", n, "as many legs and back flags as shots, at least one")
    return json.dumps(_shots_json(shots))


def add(db: Database, instrument_id: int, result: Mapping[str, Any], *,
        shots: RawChecks | None, result_id: int | None, taken_at: str | float | _dt.datetime
        | None, origin: str) -> StoredCheck:
    """Keep a judged check of instrument ``instrument_id`` (``result`` as
    :meth:`~distoxcal.CheckResult.to_dict` gives it), judged under stored result
    ``result_id`` (which must be of one of its calibrations)."""
    if not isinstance(result, Mapping):
        raise OptionError("result", type(result).__name__, "a check's judgement as a dict")
    level = result.get("level")
    if level not in CHECK_LEVELS:
        raise OptionError("level", level, CHECK_LEVELS)
    protocol = str(result.get("protocol") or "")
    data = json.dumps(finite(dict(result)), allow_nan=False)
    raw = _check_shots(shots)
    when = read_time(taken_at)
    with db.atomic() as c:
        if result_id is not None:
            r = c.execute("SELECT c.instrument_id FROM results r JOIN calibrations c ON "
                          "c.id = r.calibration_id WHERE r.id = ?", (result_id,)).fetchone()
            if r is None or int(r[0]) != instrument_id:
                raise NotFoundError("result", result_id, "of a calibration of this instrument")
        cur = c.execute(
            "INSERT INTO checks (instrument_id, result_id, taken_at, created, origin, protocol, "
            "level, data, shots) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (instrument_id, result_id, when, now(), str(origin or ""), protocol, level, data,
             raw))
        return get(db, int(cur.lastrowid or 0))


def get(db: Database, check_id: int) -> StoredCheck:
    """The check with that id."""
    r = db.conn.execute("SELECT * FROM checks WHERE id = ?", (check_id,)).fetchone()
    if r is None:
        raise NotFoundError("check", check_id)
    return _check_row(r)


def list_for(db: Database, *, instrument_id: int | None = None) -> list[StoredCheck]:
    """Checks (of an instrument, if given), in the order taken."""
    sql, args = "SELECT * FROM checks", []
    if instrument_id is not None:
        sql += " WHERE instrument_id = ?"
        args.append(instrument_id)
    return [_check_row(r) for r in db.conn.execute(sql + " ORDER BY taken_at, id", args)]


def _fw_row(r: sqlite3.Row) -> FirmwareSeen:
    return FirmwareSeen(id=int(r["id"]), instrument_id=int(r["instrument_id"]),
                        firmware=str(r["firmware"]),
                        hardware=None if r["hardware"] is None else str(r["hardware"]),
                        first_seen=str(r["first_seen"]), last_seen=str(r["last_seen"]),
                        origin=str(r["origin"]))


def note_firmware(db: Database, instrument_id: int, firmware: str, *, hardware: str | None,
                  seen_at: str | float | _dt.datetime | None, origin: str) -> bool:
    """Record that the instrument reported ``firmware`` (and ``hardware``): a new row when it
    differs from the last one seen, else that row's ``last_seen`` moves on. The instrument's
    own firmware becomes the one seen. Returns whether it was new."""
    fw = str(firmware).strip()
    if not fw:
        raise OptionError("firmware", firmware, "a firmware version")
    hw = None if hardware is None or not str(hardware).strip() else str(hardware).strip()
    when = read_time(seen_at)
    with db.atomic() as c:
        last = c.execute("SELECT * FROM firmware_seen WHERE instrument_id = ? ORDER BY id DESC "
                         "LIMIT 1", (instrument_id,)).fetchone()
        new = last is None or last["firmware"] != fw or (hw is not None
                                                          and last["hardware"] not in (None, hw))
        if new:
            c.execute("INSERT INTO firmware_seen (instrument_id, firmware, hardware, first_seen, "
                      "last_seen, origin) VALUES (?, ?, ?, ?, ?, ?)",
                      (instrument_id, fw, hw, when, when, str(origin or "")))
        else:
            c.execute("UPDATE firmware_seen SET last_seen = ?, hardware = coalesce(hardware, ?) "
                      "WHERE id = ?", (when, hw, last["id"]))
        c.execute("UPDATE instruments SET firmware = ? WHERE id = ? AND "
                  "coalesce(firmware, '') <> ?", (fw, instrument_id, fw))
    return new


def firmware_seen(db: Database, instrument_id: int) -> list[FirmwareSeen]:
    """The firmware an instrument reported, in the order first seen."""
    return [_fw_row(r) for r in db.conn.execute(
        "SELECT * FROM firmware_seen WHERE instrument_id = ? ORDER BY id", (instrument_id,))]


def writes(db: Database, instrument_id: int) -> list[JournalEntry]:
    """Every journaled write to an instrument (closed or not), oldest first."""
    return [_journal_row(r) for r in db.conn.execute(
        "SELECT w.*, i.name AS instrument FROM writes w LEFT JOIN instruments i ON "
        "i.id = w.instrument_id WHERE w.instrument_id = ? ORDER BY w.id", (instrument_id,))]
