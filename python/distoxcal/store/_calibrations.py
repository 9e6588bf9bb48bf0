"""Calibrations: name (unique per instrument, ignoring case), date, comment, algorithm, settings."""

from __future__ import annotations

import datetime as _dt
import json
import math
import sqlite3
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from distoxcal.errors import OptionError
from distoxcal.grouping import POLICIES
from distoxcal.store import _instruments as instruments
from distoxcal.store._database import Database
from distoxcal.store._errors import (
    AmbiguousNameError,
    DuplicateNameError,
    NotFoundError,
    StoreError,
)
from distoxcal.store._jsonable import FORMAT_VERSION, finite
from distoxcal.text import check_date, check_text

__all__ = ["ALGORITHM_CHOICES", "SETTINGS", "Calibration", "check_settings", "delete", "find",
           "get", "list_all", "new", "rename", "set_settings"]

ALGORITHM_CHOICES = ("auto", "linear", "nonlinear")
"""A calibration's algorithm: TopoDroid's Auto (0), Linear (1) and Non-linear (2)."""
SETTINGS = ("groups", "eps", "max_iterations")
"""Keys of a calibration's settings: the defaults of its computations."""

_SELECT = """SELECT c.*, i.name AS instrument,
    (SELECT count(*) FROM shots s WHERE s.calibration_id = c.id) AS n_shots,
    (SELECT count(*) FROM shots s WHERE s.calibration_id = c.id AND s.status = 1) AS n_deleted
    FROM calibrations c JOIN instruments i ON i.id = c.instrument_id"""


@dataclass(frozen=True)
class Calibration:
    """A calibration of the store, with its instrument's name and its shot counts."""

    id: int
    instrument_id: int
    instrument: str
    name: str
    date: str
    comment: str
    algorithm: str
    sensors: int
    settings: Mapping[str, Any] = field(default_factory=dict)
    origin: str = ""
    created: str = ""
    n_shots: int = 0
    n_deleted: int = 0
    site: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict, the same for ``--json`` and the web API."""
        return {"format_version": FORMAT_VERSION, "id": self.id, "name": self.name,
                "instrument_id": self.instrument_id, "instrument": self.instrument,
                "date": self.date, "comment": self.comment, "algorithm": self.algorithm,
                "sensors": self.sensors, "settings": finite(dict(self.settings)),
                "origin": self.origin, "created": self.created, "shots": self.n_shots,
                "deleted": self.n_deleted, "site": self.site}


def _settings(r: sqlite3.Row) -> Mapping[str, Any]:
    try:
        s = json.loads(r["settings"] or "{}")
    except (TypeError, ValueError, RecursionError):
        s = None
    if not isinstance(s, dict):
        raise StoreError(f"calibration {r['name']!r} (id {r['id']}): its stored settings are "
                         "damaged (not a JSON object)")
    return MappingProxyType(s)


def _row(r: sqlite3.Row) -> Calibration:
    try:
        return Calibration(
            id=int(r["id"]), instrument_id=int(r["instrument_id"]),
            instrument=str(r["instrument"]), name=str(r["name"]), date=str(r["day"]),
            comment=str(r["comment"]), algorithm=str(r["algorithm"]),
            sensors=int(r["sensors"]), settings=_settings(r), origin=str(r["origin"]),
            created=str(r["created"]), n_shots=int(r["n_shots"]),
            n_deleted=int(r["n_deleted"]),
            # A store of an older schema, while it is migrated, has no site column yet.
            site=None if "site" not in r.keys() or r["site"] is None  # noqa: SIM118
            else str(r["site"]))
    except (TypeError, ValueError) as e:
        raise StoreError(f"calibration {r['name']!r}: a stored value is damaged ({e})") from None


def check_settings(settings: Mapping[str, Any]) -> dict[str, Any]:
    """``settings`` checked: ``groups`` a policy, ``eps`` > 0, ``max_iterations`` >= 1."""
    out = dict(settings)
    for k in out:
        if k not in SETTINGS:
            raise OptionError("settings", k, SETTINGS)
    if "groups" in out and out["groups"] not in POLICIES:
        raise OptionError("groups", out["groups"], POLICIES)
    if "eps" in out:
        e = out["eps"]
        if not isinstance(e, (int, float)) or isinstance(e, bool) or not math.isfinite(e) \
                or e <= 0:
            raise OptionError("eps", e, "a positive number")
    if "max_iterations" in out:
        m = out["max_iterations"]
        if not isinstance(m, int) or isinstance(m, bool) or m < 1:
            raise OptionError("max_iterations", m, "a positive integer")
    return out


def check_algorithm(algorithm: str) -> str:
    """``algorithm`` if it is one of :data:`ALGORITHM_CHOICES`, else OptionError."""
    if algorithm not in ALGORITHM_CHOICES:
        raise OptionError("algorithm", algorithm, ALGORITHM_CHOICES)
    return algorithm


def get(db: Database, calibration_id: int) -> Calibration:
    """The calibration with that id."""
    r = db.conn.execute(f"{_SELECT} WHERE c.id = ?", (calibration_id,)).fetchone()
    if r is None:
        raise NotFoundError("calibration", calibration_id)
    return _row(r)


def lookup(db: Database, name_or_id: str | int | Calibration, *,
           instrument: str | int | None = None) -> Calibration:
    """The calibration with that id (an int), or of that name (on ``instrument`` if given)."""
    if isinstance(name_or_id, Calibration):
        return get(db, name_or_id.id)
    if isinstance(name_or_id, bool) or not isinstance(name_or_id, (int, str)):
        raise OptionError("calibration", name_or_id, "a name or an id")
    if isinstance(name_or_id, int):
        cal = get(db, name_or_id)
        if instrument is not None and instruments.lookup(db, instrument).id != cal.instrument_id:
            raise NotFoundError("calibration", name_or_id, f"on instrument {instrument!r}")
        return cal
    return find(db, name_or_id, instrument=instrument)


def _names(db: Database, instrument_id: int | None = None) -> list[str]:
    """The calibrations' names (of one instrument), for "did you mean"."""
    if instrument_id is None:
        return [r[0] for r in db.conn.execute("SELECT name FROM calibrations")]
    return [r[0] for r in db.conn.execute("SELECT name FROM calibrations WHERE instrument_id = ?",
                                          (instrument_id,))]


def find(db: Database, name: str, *, instrument: str | int | None = None) -> Calibration:
    """The calibration of that name (ignoring case), on ``instrument`` if given.

    Raises
    ------
    NotFoundError
        No such calibration (or instrument).
    AmbiguousNameError
        Several instruments have a calibration of that name, and ``instrument`` is not given.

    """
    if instrument is not None:
        inst = instruments.lookup(db, instrument)
        r = db.conn.execute(f"{_SELECT} WHERE c.name = ? AND c.instrument_id = ?",
                            (name, inst.id)).fetchone()
        if r is None:
            raise NotFoundError("calibration", name, f"on instrument {inst.name!r}",
                                known=_names(db, inst.id))
        return _row(r)
    rows = db.conn.execute(f"{_SELECT} WHERE c.name = ? ORDER BY i.name", (name,)).fetchall()
    if not rows:
        raise NotFoundError("calibration", name, known=_names(db))
    if len(rows) > 1:
        raise AmbiguousNameError(name, [r["instrument"] for r in rows])
    return _row(rows[0])


def list_all(db: Database, *, instrument: str | int | None = None) -> list[Calibration]:
    """Every calibration, of ``instrument`` if given, by instrument then date then name."""
    if instrument is None:
        rows = db.conn.execute(f"{_SELECT} ORDER BY i.name, c.day, c.name").fetchall()
    else:
        inst = instruments.lookup(db, instrument)
        rows = db.conn.execute(f"{_SELECT} WHERE c.instrument_id = ? ORDER BY c.day, c.name",
                               (inst.id,)).fetchall()
    return [_row(r) for r in rows]


def new(db: Database, name: str, *, instrument: str | int, date: str | None = None,
        comment: str = "", algorithm: str = "auto", sensors: int = 1,
        settings: Mapping[str, Any] | None = None, origin: str = "") -> Calibration:
    """Create an empty calibration on ``instrument``.

    Parameters
    ----------
    db : Database
        The store.
    name : str
        Unique on the instrument, ignoring case.
    instrument : str
        The instrument's name.
    date : str, optional
        As the user writes it; default today (``YYYY-MM-DD``).
    algorithm : {"auto", "linear", "nonlinear"}
        The algorithm its computations use by default; ``auto`` is :func:`distoxcal.calibrate`'s
        cross-validated choice among the algorithms the instrument accepts.
    sensors : {1, 2}
        Sensor sets of its shots.
    comment : str
        Free text.
    settings : mapping, optional
        Defaults of its computations: ``groups``, ``eps``, ``max_iterations``.
    origin : str
        Where it was imported from (a file, a TopoDroid database).

    Raises
    ------
    DuplicateNameError
        The instrument has a calibration of that name.

    """
    name = instruments.check_name(name)
    check_algorithm(algorithm)
    if sensors not in (1, 2) or isinstance(sensors, bool):
        raise OptionError("sensors", sensors, "1 or 2")
    s = check_settings(settings or {})
    comment = check_text(comment, "comment") or ""
    day = check_date(date) if date is not None else _dt.date.today().isoformat()
    with db.atomic() as c:
        inst = instruments.lookup(db, instrument)
        if c.execute("SELECT 1 FROM calibrations WHERE instrument_id = ? AND name = ?",
                     (inst.id, name)).fetchone():
            raise DuplicateNameError("calibration", name, f"on instrument {inst.name!r}")
        cur = c.execute(
            "INSERT INTO calibrations (instrument_id, name, day, comment, algorithm, sensors, "
            "settings, origin, created) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (inst.id, name, day, comment or "", algorithm, sensors, json.dumps(s), origin,
             instruments.now()))
        return get(db, int(cur.lastrowid or 0))


def rename(db: Database, cal: Calibration, new_name: str) -> Calibration:
    """Rename a calibration; the name stays unique on its instrument (ignoring case)."""
    new_name = instruments.check_name(new_name, "new name")
    with db.atomic() as c:
        other = c.execute("SELECT id FROM calibrations WHERE instrument_id = ? AND name = ?",
                          (cal.instrument_id, new_name)).fetchone()
        if other is not None and other[0] != cal.id:
            raise DuplicateNameError("calibration", new_name,
                                     f"on instrument {cal.instrument!r}")
        c.execute("UPDATE calibrations SET name = ? WHERE id = ?", (new_name, cal.id))
        return get(db, cal.id)


def set_settings(db: Database, cal: Calibration, *, algorithm: str | None = None,
                 comment: str | None = None, date: str | None = None,
                 settings: Mapping[str, Any] | None = None,
                 site: str | None = None) -> Calibration:
    """Change a calibration's algorithm, comment, date, settings (merged into the old) or site
    (``LAT,LON[,ALT]``; "" or "none" removes it)."""
    if algorithm is not None:
        check_algorithm(algorithm)
    comment, date = check_text(comment, "comment"), check_date(date)
    merged = check_settings({**cal.settings, **(settings or {})})
    where = None
    if site is not None and site.strip().lower() not in ("", "none"):
        from distoxcal.site import Site

        where = str(Site.parse(site))
    with db.atomic() as c:
        c.execute("UPDATE calibrations SET algorithm = coalesce(?, algorithm), "
                  "comment = coalesce(?, comment), day = coalesce(?, day), settings = ? "
                  "WHERE id = ?", (algorithm, comment, date, json.dumps(merged), cal.id))
        if site is not None:
            c.execute("UPDATE calibrations SET site = ? WHERE id = ?", (where, cal.id))
        return get(db, cal.id)


def delete(db: Database, cal: Calibration) -> None:
    """Delete a calibration with its shots and results (not recoverable)."""
    with db.atomic() as c:
        c.execute("DELETE FROM calibrations WHERE id = ?", (cal.id,))
