"""Coefficient blocks read from an instrument: backups taken before a write, or reads on request.

A backup is what it is: the bytes an instrument held at a time. It is never a computed result,
and never a calibration's latest result; a calibration it was read for is kept only to find it
again.
"""

from __future__ import annotations

import datetime as _dt
import sqlite3
from dataclasses import dataclass
from typing import Any

from distoxcal.errors import OptionError
from distoxcal.store._database import Database
from distoxcal.store._errors import NotFoundError
from distoxcal.store._instruments import now
from distoxcal.store._jsonable import FORMAT_VERSION

__all__ = ["Backup", "add", "get", "list_for", "read_time"]


@dataclass(frozen=True)
class Backup:
    """A block read from an instrument: when (``read_at``), where from (``origin``), the bytes."""

    id: int
    instrument_id: int
    calibration_id: int | None
    read_at: str
    created: str
    origin: str
    block: bytes

    @property
    def coeff_hex(self) -> str:
        """The block in hex."""
        return self.block.hex()

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict, the same for ``--json`` and the web API."""
        return {"format_version": FORMAT_VERSION, "id": self.id,
                "instrument_id": self.instrument_id, "calibration_id": self.calibration_id,
                "read_at": self.read_at, "created": self.created, "origin": self.origin,
                "coeff_hex": self.coeff_hex}


def read_time(when: str | float | _dt.datetime | None) -> str:
    """``when`` as UTC ISO 8601 to the second: a datetime, seconds since the epoch, or text."""
    if when is None:
        return now()
    if isinstance(when, _dt.datetime):
        if when.tzinfo is None:
            when = when.replace(tzinfo=_dt.UTC)
        return when.astimezone(_dt.UTC).isoformat(timespec="seconds")
    if isinstance(when, (int, float)) and not isinstance(when, bool):
        try:
            return _dt.datetime.fromtimestamp(float(when), _dt.UTC).isoformat(timespec="seconds")
        except (OverflowError, OSError, ValueError):
            raise OptionError("read_at", when, "a time (seconds since the epoch)") from None
    if isinstance(when, str) and when.strip():
        return when.strip()
    raise OptionError("read_at", when, "a time")


def _row(r: sqlite3.Row) -> Backup:
    return Backup(id=r["id"], instrument_id=r["instrument_id"],
                  calibration_id=r["calibration_id"], read_at=r["read_at"],
                  created=r["created"], origin=r["origin"], block=bytes(r["block"]))


def add(db: Database, instrument_id: int, block: bytes, *, calibration_id: int | None,
        origin: str, read_at: str | float | _dt.datetime | None) -> Backup:
    """Keep a block read from instrument ``instrument_id``."""
    if not isinstance(block, (bytes, bytearray)) or len(block) not in (52, 104):
        raise OptionError("block", len(block) if isinstance(block, (bytes, bytearray))
                          else block, "52 or 104 bytes")
    when = read_time(read_at)
    with db.atomic() as c:
        cur = c.execute("INSERT INTO backups (instrument_id, calibration_id, read_at, created, "
                        "origin, block) VALUES (?, ?, ?, ?, ?, ?)",
                        (instrument_id, calibration_id, when, now(), str(origin or ""),
                         bytes(block)))
        return get(db, int(cur.lastrowid or 0))


def get(db: Database, backup_id: int) -> Backup:
    """The backup with that id."""
    r = db.conn.execute("SELECT * FROM backups WHERE id = ?", (backup_id,)).fetchone()
    if r is None:
        raise NotFoundError("backup", backup_id)
    return _row(r)


def list_for(db: Database, *, instrument_id: int | None = None,
             calibration_id: int | None = None) -> list[Backup]:
    """Backups of an instrument and/or read for a calibration, oldest first."""
    where, args = [], []
    if instrument_id is not None:
        where.append("instrument_id = ?")
        args.append(instrument_id)
    if calibration_id is not None:
        where.append("calibration_id = ?")
        args.append(calibration_id)
    sql = "SELECT * FROM backups" + (f" WHERE {' AND '.join(where)}" if where else "")
    return [_row(r) for r in db.conn.execute(sql + " ORDER BY id", args)]
