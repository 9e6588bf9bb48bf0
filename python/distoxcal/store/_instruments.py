"""Instruments: name (unique ignoring case), family, Bluetooth address, firmware, comment."""

from __future__ import annotations

import datetime as _dt
import sqlite3
from dataclasses import dataclass
from typing import Any

from distoxcal import instruments as registry
from distoxcal.errors import OptionError
from distoxcal.store._database import Database
from distoxcal.store._errors import DuplicateNameError, NotEmptyError, NotFoundError, StoreError
from distoxcal.store._jsonable import FORMAT_VERSION
from distoxcal.text import check_text, unsafe

__all__ = ["Instrument", "add", "delete", "find", "find_by_address", "get", "list_all",
           "lookup", "rename", "update"]


@dataclass(frozen=True)
class Instrument:
    """An instrument of the store; ``family`` is a key of :data:`distoxcal.instruments.FAMILIES`."""

    id: int
    name: str
    family: str
    address: str | None
    firmware: str | None
    comment: str
    created: str
    axes: str | None = None
    axes2: str | None = None

    @property
    def family_title(self) -> str:
        """The family's name as a caver knows it (``DistoX2 (X310)``)."""
        f = registry.FAMILIES.get(self.family)
        return self.family if f is None else f.title

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict, the same for ``--json`` and the web API."""
        return {"format_version": FORMAT_VERSION, "id": self.id, "name": self.name,
                "family": self.family, "family_title": self.family_title,
                "address": self.address, "firmware": self.firmware, "comment": self.comment,
                "created": self.created, "axes": self.axes, "axes2": self.axes2}


def now() -> str:
    """The time now, UTC, ISO 8601 to the second."""
    return _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")


def check_family(family: str) -> str:
    """The registry's key for ``family`` (a key, name or alias); raises OptionError if unknown."""
    return registry.family(family).key


def check_name(name: str, what: str = "name") -> str:
    """``name`` stripped; raises OptionError when it is empty or holds control characters."""
    if not isinstance(name, str) or not name.strip():
        raise OptionError(what, name, "a non-empty name")
    if unsafe(name) is not None:
        raise OptionError(what, name, "a name without control or invisible characters (NUL, "
                                      "tab, newline, U+202E, U+200B)")
    return name.strip()


def check_axes(axes: str | None, option: str = "axes") -> str | None:
    """An axis map in its canonical text, or None for none (None, "" or "none")."""
    if axes is None or axes.strip().lower() in ("", "none"):
        return None
    from distoxcal.axes import Axes

    a = Axes.parse(axes, option=option)
    return None if a.is_identity else str(a)


def _stored_axes(r: sqlite3.Row, key: str) -> str | None:
    # A store of an older schema, while it is migrated, has no such column yet (``in`` on a
    # row looks at its values, not its keys).
    v = r[key] if key in r.keys() else None  # noqa: SIM118
    if v is None:
        return None
    try:
        return check_axes(str(v), key)
    except OptionError:
        raise StoreError(f"instrument {r['name']!r}: its stored {key} map {v!r} is damaged; "
                         f"set it again with instrument set --{key}") from None


def _row(r: sqlite3.Row) -> Instrument:
    try:
        return Instrument(id=int(r["id"]), name=str(r["name"]), family=str(r["family"]),
                          address=None if r["address"] is None else str(r["address"]),
                          firmware=None if r["firmware"] is None else str(r["firmware"]),
                          comment=str(r["comment"]), created=str(r["created"]),
                          axes=_stored_axes(r, "axes"), axes2=_stored_axes(r, "axes2"))
    except (TypeError, ValueError) as e:
        raise StoreError(f"instrument {r['name']!r}: a stored value is damaged ({e})") from None


def add(db: Database, name: str, *, family: str = "other", address: str | None = None,
        firmware: str | None = None, comment: str = "", axes: str | None = None,
        axes2: str | None = None) -> Instrument:
    """Add an instrument; raises DuplicateNameError when the name is taken (ignoring case)."""
    name = check_name(name)
    family = check_family(family)
    maps = (check_axes(axes, "axes"), check_axes(axes2, "axes2"))
    address, firmware = check_text(address, "address"), check_text(firmware, "firmware")
    comment = check_text(comment, "comment") or ""
    with db.atomic() as c:
        if c.execute("SELECT 1 FROM instruments WHERE name = ?", (name,)).fetchone():
            raise DuplicateNameError("instrument", name)
        cur = c.execute(
            "INSERT INTO instruments (name, family, address, firmware, comment, created, axes, "
            "axes2) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
            (name, family, address or None, firmware or None, comment or "", now(), *maps))
        return get(db, int(cur.lastrowid or 0))


def get(db: Database, instrument_id: int) -> Instrument:
    """The instrument with that id."""
    r = db.conn.execute("SELECT * FROM instruments WHERE id = ?", (instrument_id,)).fetchone()
    if r is None:
        raise NotFoundError("instrument", instrument_id)
    return _row(r)


def lookup(db: Database, name_or_id: str | int | Instrument) -> Instrument:
    """The instrument with that id (an int), or of that name (ignoring case)."""
    if isinstance(name_or_id, Instrument):
        return get(db, name_or_id.id)
    if isinstance(name_or_id, bool) or not isinstance(name_or_id, (int, str)):
        raise OptionError("instrument", name_or_id, "a name or an id")
    if isinstance(name_or_id, int):
        return get(db, name_or_id)
    return find(db, name_or_id)


def find(db: Database, name: str) -> Instrument:
    """The instrument of that name (ignoring case); raises NotFoundError."""
    r = db.conn.execute("SELECT * FROM instruments WHERE name = ?", (name,)).fetchone()
    if r is None:
        raise NotFoundError("instrument", name,
                            known=[k[0] for k in db.conn.execute("SELECT name FROM instruments")])
    return _row(r)


def count_calibrations(db: Database, instrument_id: int) -> int:
    """How many calibrations the instrument has."""
    return int(db.conn.execute("SELECT count(*) FROM calibrations WHERE instrument_id = ?",
                               (instrument_id,)).fetchone()[0])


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
           firmware: str | None = None, comment: str | None = None, axes: str | None = None,
           axes2: str | None = None) -> Instrument:
    """Change an instrument's family, address, firmware, comment or axis maps (None: unchanged;
    an axis map of "" or "none" removes it)."""
    fam = None if family is None else check_family(family)
    address, firmware, comment = (check_text(v, k) for k, v in (
        ("address", address), ("firmware", firmware), ("comment", comment)))
    maps = {k: check_axes(v, k) for k, v in (("axes", axes), ("axes2", axes2)) if v is not None}
    with db.atomic() as c:
        inst = find(db, name)
        c.execute("UPDATE instruments SET family = coalesce(?, family), "
                  "address = coalesce(?, address), firmware = coalesce(?, firmware), "
                  "comment = coalesce(?, comment) WHERE id = ?",
                  (fam, address, firmware, comment, inst.id))
        for k, v in maps.items():
            c.execute(f"UPDATE instruments SET {k} = ? WHERE id = ?", (v, inst.id))
        return get(db, inst.id)


def delete(db: Database, name: str, *, force: bool = False) -> int:
    """Delete an instrument; with ``force`` its calibrations, coefficient backups and checks
    too.
    Returns how many calibrations went with it.

    Raises
    ------
    NotEmptyError
        The instrument has calibrations, backups or checks (named) and ``force`` is not set.

    """
    with db.atomic() as c:
        inst = find(db, name)
        n = c.execute("SELECT count(*) FROM calibrations WHERE instrument_id = ?",
                      (inst.id,)).fetchone()[0]
        kept = [int(r[0]) for r in c.execute(
            "SELECT id FROM backups WHERE instrument_id = ? ORDER BY id", (inst.id,))]
        checks = c.execute("SELECT count(*) FROM checks WHERE instrument_id = ?",
                           (inst.id,)).fetchone()[0]
        if (n or kept or checks) and not force:
            what = [f"{n} calibration(s)"] if n else []
            if kept:
                what.append(f"{len(kept)} coefficient backup(s) ({_ids(kept)}: the blocks it "
                            "held before writes, kept nowhere else; distoxcal instrument "
                            f"backups {inst.name} lists them)")
            if checks:
                what.append(f"{checks} check(s) (distoxcal instrument history {inst.name} "
                            "shows them)")
            raise NotEmptyError(f"instrument {inst.name!r} has " + " and ".join(what)
                                + "; delete them first, or force it (--force), which deletes "
                                  "them too")
        c.execute("DELETE FROM instruments WHERE id = ?", (inst.id,))
        return int(n)


def _ids(ids: list[int]) -> str:
    shown = ", ".join(map(str, ids[:10]))
    return ("backup " if len(ids) == 1 else "backups ") + shown + (
        f" and {len(ids) - 10} more" if len(ids) > 10 else "")


def count_backups(db: Database, instrument_id: int) -> int:
    """How many coefficient backups the instrument has."""
    return int(db.conn.execute("SELECT count(*) FROM backups WHERE instrument_id = ?",
                               (instrument_id,)).fetchone()[0])
