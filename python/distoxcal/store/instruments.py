"""Instruments: name (unique ignoring case), family, Bluetooth address, firmware, comment."""

from __future__ import annotations

import datetime as _dt
import sqlite3
from dataclasses import dataclass

from distoxcal.errors import OptionError
from distoxcal.store.database import Database
from distoxcal.store.errors import DuplicateNameError, NotEmptyError, NotFoundError

__all__ = ["FAMILIES", "Instrument", "add", "delete", "family_of_model", "find", "find_by_address",
           "get", "list_all", "rename", "update"]

FAMILIES = ("A3", "X310", "BLE", "Cavway", "BRIC", "SAP", "other")
"""Instrument families: DistoX A3, DistoX2 (X310), DistoX BLE, Cavway X1, BRIC, SAP, other."""


@dataclass(frozen=True)
class Instrument:
    """An instrument of the store."""

    id: int
    name: str
    family: str
    address: str | None
    firmware: str | None
    comment: str
    created: str


def now() -> str:
    """The time now, UTC, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def check_family(family: str) -> str:
    """The canonical spelling of ``family`` (any case); raises OptionError if unknown."""
    for f in FAMILIES:
        if isinstance(family, str) and family.lower() == f.lower():
            return f
    raise OptionError("family", family, FAMILIES)


def family_of_model(model: str) -> str:
    """The family of a TopoDroid model name (``DistoX``, ``DistoX2``, ``DistoXBLE``, ...).

    Examples
    --------
    >>> family_of_model("DistoX2"), family_of_model("CavwayX1"), family_of_model("DistoX")
    ('X310', 'Cavway', 'A3')

    """
    m = model.strip().lower().replace("_", "").replace("-", "").replace(" ", "")
    if m.startswith("cavway"):
        return "Cavway"
    if "ble" in m:
        return "BLE"
    if m in ("distox2", "x310", "distoxx310") or m.endswith("x310"):
        return "X310"
    if m in ("distox", "a3", "distoxa3", "distox1"):
        return "A3"
    if m.startswith("bric"):
        return "BRIC"
    if m.startswith("sap"):
        return "SAP"
    return "other"


def check_name(name: str, what: str = "name") -> str:
    """``name`` stripped; raises OptionError when it is empty."""
    if not isinstance(name, str) or not name.strip():
        raise OptionError(what, name, "a non-empty name")
    return name.strip()


def _row(r: sqlite3.Row) -> Instrument:
    return Instrument(id=r["id"], name=r["name"], family=r["family"], address=r["address"],
                      firmware=r["firmware"], comment=r["comment"], created=r["created"])


def add(db: Database, name: str, *, family: str = "other", address: str | None = None,
        firmware: str | None = None, comment: str = "") -> Instrument:
    """Add an instrument; raises DuplicateNameError when the name is taken (ignoring case)."""
    name = check_name(name)
    family = check_family(family)
    with db.atomic() as c:
        if c.execute("SELECT 1 FROM instruments WHERE name = ?", (name,)).fetchone():
            raise DuplicateNameError("instrument", name)
        cur = c.execute(
            "INSERT INTO instruments (name, family, address, firmware, comment, created) "
            "VALUES (?, ?, ?, ?, ?, ?)", (name, family, address or None, firmware or None,
                                          comment or "", now()))
        return get(db, int(cur.lastrowid or 0))


def get(db: Database, instrument_id: int) -> Instrument:
    """The instrument with that id."""
    r = db.conn.execute("SELECT * FROM instruments WHERE id = ?", (instrument_id,)).fetchone()
    if r is None:
        raise NotFoundError("instrument", instrument_id)
    return _row(r)


def find(db: Database, name: str) -> Instrument:
    """The instrument of that name (ignoring case); raises NotFoundError."""
    r = db.conn.execute("SELECT * FROM instruments WHERE name = ?", (name,)).fetchone()
    if r is None:
        raise NotFoundError("instrument", name)
    return _row(r)


def find_by_address(db: Database, address: str) -> Instrument | None:
    """The first instrument with that Bluetooth address (ignoring case), or None."""
    r = db.conn.execute("SELECT * FROM instruments WHERE address = ? COLLATE NOCASE "
                        "ORDER BY id LIMIT 1", (address,)).fetchone()
    return None if r is None else _row(r)


def list_all(db: Database) -> list[Instrument]:
    """Every instrument, by name."""
    return [_row(r) for r in db.conn.execute("SELECT * FROM instruments ORDER BY name, id")]


def rename(db: Database, name: str, new: str) -> Instrument:
    """Rename an instrument; a change of case only is allowed."""
    new = check_name(new, "new name")
    with db.atomic() as c:
        inst = find(db, name)
        other = c.execute("SELECT id FROM instruments WHERE name = ?", (new,)).fetchone()
        if other is not None and other[0] != inst.id:
            raise DuplicateNameError("instrument", new)
        c.execute("UPDATE instruments SET name = ? WHERE id = ?", (new, inst.id))
        return get(db, inst.id)


def update(db: Database, name: str, *, family: str | None = None, address: str | None = None,
           firmware: str | None = None, comment: str | None = None) -> Instrument:
    """Change an instrument's family, address, firmware or comment (None: unchanged)."""
    fam = None if family is None else check_family(family)
    with db.atomic() as c:
        inst = find(db, name)
        c.execute("UPDATE instruments SET family = coalesce(?, family), "
                  "address = coalesce(?, address), firmware = coalesce(?, firmware), "
                  "comment = coalesce(?, comment) WHERE id = ?",
                  (fam, address, firmware, comment, inst.id))
        return get(db, inst.id)


def delete(db: Database, name: str, *, force: bool = False) -> int:
    """Delete an instrument; with ``force`` its calibrations too. Returns how many went with it.

    Raises
    ------
    NotEmptyError
        The instrument has calibrations and ``force`` is not set.

    """
    with db.atomic() as c:
        inst = find(db, name)
        n = c.execute("SELECT count(*) FROM calibrations WHERE instrument_id = ?",
                      (inst.id,)).fetchone()[0]
        if n and not force:
            raise NotEmptyError(f"instrument {inst.name!r} has {n} calibration(s); "
                                "delete them first, or force it (--force)")
        c.execute("DELETE FROM instruments WHERE id = ?", (inst.id,))
        return int(n)
