"""TopoDroid's device database (``device10.sqlite``, ``calibration.md`` 1.3), read-only.

:func:`read` returns plain data: the devices, and every calibration with all its shots (deleted
ones included, with their groups, errors and times) and its stored coefficient block as bytes (52,
or 104 for two sensor sets). Older schema versions lack columns that later ones added; a missing
column reads as the default TopoDroid gives it (``algo`` 1, ``dip`` 999, ``sensors`` 1, ``status``
0, ...).

The coefficient block is stored as text, one UTF-16 code unit per byte, sign-extended (bytes
0x80-0xFF become U+FF80-U+FFFF), in a BLOB column, and it may hold NUL characters: the whole
value is read as bytes, never through SQLite's text functions. A BLOB of the block's own bytes,
or its hex, as another program may store it, is read too.

Any problem with the file is a :class:`~distoxcal.errors.ParseError` naming the table, the row
and the column. Two kinds of damage are read as unknown instead, with a warning in
:attr:`Database.warnings`, so that the shots can still be imported and nothing non-finite leaves
the reader: a figure (``calibs.error``, ``gms.error``, ...) that is infinite or NaN reads as NaN,
and a shot time before 1970 or after the year 9999 reads as NaN.
"""

from __future__ import annotations

import itertools
import math
import os
import sqlite3
from array import array
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np

from distoxcal.errors import OptionError, ParseError
from distoxcal.io._fields import MAX_FILE, short
from distoxcal.shots import Shots
from distoxcal.text import check_date, unsafe

__all__ = ["CALIBS_DEFAULTS", "GMS_DEFAULTS", "Calibration", "Database", "Device", "decode_coeff",
           "read"]

CALIBS_DEFAULTS: Mapping[str, Any] = MappingProxyType({
    "day": "", "device": "", "comment": "", "error": 0.0, "max_error": 0.0, "iterations": 0,
    "coeff": None, "algo": 1, "stddev": 0.0, "delta_bh": 0.0, "dip": 999.0, "roll": 0.0,
    "sensors": 1,
})
"""What a missing ``calibs`` column reads as (``algo`` 1: TopoDroid's default for old tables)."""
GMS_DEFAULTS: Mapping[str, Any] = MappingProxyType({
    "error": 0.0, "status": 0, "gxt": 0, "gyt": 0, "gzt": 0, "mxt": 0, "myt": 0, "mzt": 0,
    "time": 0,
})
"""What a missing ``gms`` column reads as."""
DEVICES_DEFAULTS: Mapping[str, Any] = MappingProxyType({
    "model": "", "head": 0, "tail": 0, "name": "", "nickname": "",
})
"""What a missing ``devices`` column reads as."""

_RAW1 = ("gx", "gy", "gz", "mx", "my", "mz")
_RAW2 = ("gxt", "gyt", "gzt", "mxt", "myt", "mzt")
LIMIT = 32768
MAX_TIME = 253402300799
"""The last second of the year 9999: a later (or negative) ``gms.time`` reads as unknown."""


@dataclass(frozen=True)
class Device:
    """A row of ``devices``: Bluetooth address, model, name and nickname."""

    address: str
    model: str
    name: str
    nickname: str


@dataclass(frozen=True, eq=False)
class Calibration:
    """A calibration of TopoDroid's database with its shots and stored results.

    ``shots`` holds every row of ``gms`` in ``id`` order, deleted ones included; ``ids`` their
    TopoDroid ids, ``errors_rad`` their stored errors (radians), ``times`` their times (seconds
    since the epoch, float64). ``block`` is the stored coefficient block (52 or 104 bytes), or
    None. ``error``, ``max_error``, ``stddev``, ``dip`` and ``roll`` are degrees as TopoDroid
    stores them (``dip`` 999 means unknown). NaN in a figure, an error or a time means the
    database held no usable value there (see :attr:`Database.warnings`).
    """

    id: int
    name: str
    day: str
    device: str
    comment: str
    algo: int
    sensors: int
    error: float
    max_error: float
    iterations: int
    stddev: float
    delta_bh: float
    dip: float
    roll: float
    block: bytes | None
    shots: Shots
    ids: np.ndarray
    errors_rad: np.ndarray
    times: np.ndarray

    @property
    def coeff_hex(self) -> str | None:
        """The stored block in hex, or None."""
        return None if self.block is None else self.block.hex()


@dataclass(frozen=True)
class Database:
    """Everything read from one TopoDroid device database.

    ``warnings`` says which values were read as unknown (non-finite figures, impossible times).
    """

    path: str
    devices: tuple[Device, ...]
    calibrations: tuple[Calibration, ...]
    missing_columns: Mapping[str, tuple[str, ...]] = field(default_factory=dict)
    warnings: tuple[str, ...] = ()


def decode_coeff(value: bytes | str | None, *, stored_as: str = "text", path: str = "",
                 where: str = "") -> bytes | None:
    r"""The coefficient block from the stored value of ``calibs.coeff``.

    Parameters
    ----------
    value : bytes or str or None
        The column's whole value: the bytes SQLite holds (the UTF-8 of a text, or a BLOB's
        bytes), or the text itself.
    stored_as : {"text", "blob"}
        SQLite's type of the value (``typeof(coeff)``). A BLOB of 52 or 104 bytes is the block
        itself; any other value is TopoDroid's text form, or hex.
    path, where : str
        The file and the row, for messages.

    Examples
    --------
    >>> decode_coeff("\x01\uff80" * 26).hex()[:8]
    '01800180'
    >>> decode_coeff(bytes(range(52)), stored_as="blob")[-1]
    51

    """
    if value is None:
        return None
    if isinstance(value, bytes):
        if stored_as == "blob" and len(value) in (52, 104):
            return value
        text = _utf8(value, path, where)
    else:
        text = value
    if text == "":
        return None
    if len(text) in (104, 208) and all(c in "0123456789abcdefABCDEF" for c in text):
        return bytes.fromhex(text)
    if len(text) not in (52, 104):
        raise ParseError(f"a coefficient string has 52 or 104 code units, this one {len(text)}",
                         path=path, field=f"{where}coeff", value=len(text))
    out = bytearray()
    for c in text:
        u = ord(c)
        if u > 0xFFFF:
            raise ParseError(f"code point U+{u:X} is not one byte's code unit", path=path,
                             field=f"{where}coeff", value=u)
        out.append(u & 0xFF)
    return bytes(out)


def _utf8(b: bytes, path: str, where: str) -> str:
    # Java's "modified UTF-8" writes NUL as C0 80; accept it beside a plain NUL byte.
    try:
        return b.replace(b"\xc0\x80", b"\x00").decode("utf-8")
    except UnicodeDecodeError as e:
        raise ParseError(f"the coefficient string is not UTF-8 ({e.reason})", path=path,
                         field=f"{where}coeff", value=b[e.start:e.start + 4].hex()) from None


def _columns(conn: sqlite3.Connection, table: str) -> list[str]:
    return [r[1] for r in conn.execute(f"PRAGMA table_info({table})")]


def _select(cols_present: list[str], wanted: list[str], defaults: Mapping[str, Any],
            blob: tuple[str, ...] = ()) -> str:
    parts = []
    for c in wanted:
        if c in cols_present:
            parts.append(f"CAST({c} AS BLOB) AS {c}, typeof({c}) AS {c}_type" if c in blob
                         else c)
        elif c.endswith("_type"):
            continue
        else:
            d = defaults[c]
            parts.append(f"NULL AS {c}, 'null' AS {c}_type" if c in blob else
                         f"NULL AS {c}" if d is None or isinstance(d, str) else f"{d!r} AS {c}")
    return ", ".join(parts)


def _text(v: Any, default: str = "") -> str:
    if v is None:
        return default
    if isinstance(v, bytes):
        return v.decode("utf-8", errors="replace")
    return str(v)


def _num(v: Any, kind: type, default: Any, path: str, where: str, col: str) -> Any:
    if v is None:
        return default
    if isinstance(v, bytes):
        v = v.decode("utf-8", errors="replace")
    try:
        if kind is int:
            if isinstance(v, float) and not v.is_integer():
                raise ValueError
            i = int(v) if isinstance(v, float) else int(str(v).strip())
            if not -2**63 <= i < 2**63:
                raise ValueError
            return i
        f = float(v)
        return f
    except (ValueError, OverflowError):
        raise ParseError(f"{where}expected {'an integer' if kind is int else 'a number'}, "
                         f"got {short(v)}", path=path, field=col, value=short(v)) from None


def read(source: str | os.PathLike[str] | bytes, *, name: str | None = None) -> Database:
    """Read a TopoDroid device database (read-only; the file is not changed).

    ``source`` is the file's path or its bytes (an upload: read in memory, no file is written);
    ``name`` names it in messages and in :attr:`Database.path` (default: the path, or
    ``<bytes>``).

    Raises
    ------
    ParseError
        The file is not a SQLite database, lacks the ``calibs`` or ``gms`` table, or a value is
        wrong: the error names table, row and column.

    """
    if isinstance(source, (bytes, bytearray, memoryview)):
        p = name or "<bytes>"
        if len(source) > MAX_FILE:
            raise _too_large(len(source), p)
        data = bytearray(source)
        if data[18:20] == b"\x02\x02":  # WAL mode: SQLite opens the bytes in memory only as
            data[18:20] = b"\x01\x01"  # a rollback-journal database, the same pages else
        conn = sqlite3.connect(":memory:")
        try:
            conn.deserialize(bytes(data))
        except sqlite3.Error as e:
            conn.close()
            raise ParseError(f"cannot open as SQLite ({e})", path=p) from None
    else:
        p = name or os.fspath(source)
        path = os.fspath(source)
        if not Path(path).is_file():
            raise FileNotFoundError(2, "no such file", path)
        size = Path(path).stat().st_size
        if size > MAX_FILE:
            raise _too_large(size, p)
        # read-only, and immutable unless TopoDroid left a journal beside it: SQLite would
        # otherwise make -shm and -wal files beside the caver's file for a WAL database
        journal = any(Path(path + s).exists() for s in ("-wal", "-journal"))
        uri = Path(path).resolve().as_uri() + ("?mode=ro" if journal else "?mode=ro&immutable=1")
        try:
            conn = sqlite3.connect(uri, uri=True)
        except sqlite3.Error as e:
            raise ParseError(f"cannot open as SQLite ({e})", path=p) from None
    conn.text_factory = lambda b: b.decode("utf-8", errors="replace")
    conn.row_factory = sqlite3.Row
    try:
        return _read(conn, p)
    except (sqlite3.Error, UnicodeDecodeError) as e:
        # a damaged file can give SQLite an error message that is not UTF-8 itself
        raise ParseError(f"not a readable TopoDroid database ({e})", path=p) from None
    finally:
        conn.close()


def _too_large(size: int, path: str) -> ParseError:
    return ParseError(f"the database has {size} bytes: at most {MAX_FILE} ({MAX_FILE >> 20} MB) "
                      "are read; a device database of years of calibrations is a few MB",
                      path=path, value=size)


def _read(conn: sqlite3.Connection, p: str) -> Database:
    tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    for t in ("calibs", "gms"):
        if t not in tables:
            raise ParseError(f"no table {t!r}: not a TopoDroid device database", path=p, field=t)
    missing: dict[str, tuple[str, ...]] = {}
    devices: list[Device] = []
    if "devices" in tables:
        have = _columns(conn, "devices")
        if "address" not in have:
            raise ParseError("table devices has no column address", path=p, field="devices")
        want = ["address", "model", "name", "nickname"]
        missing["devices"] = tuple(c for c in want if c not in have)
        q = _select(have, want, {"address": None, **DEVICES_DEFAULTS})
        for r in conn.execute(f"SELECT {q} FROM devices ORDER BY rowid"):
            devices.append(Device(address=_text(r["address"]), model=_text(r["model"]),
                                  name=_text(r["name"]), nickname=_text(r["nickname"])))

    have_c = _columns(conn, "calibs")
    for c in ("id", "name"):
        if c not in have_c:
            raise ParseError(f"table calibs has no column {c}", path=p, field=f"calibs.{c}")
    want_c = ["id", "name", *CALIBS_DEFAULTS]
    missing["calibs"] = tuple(c for c in want_c if c not in have_c)
    have_g = _columns(conn, "gms")
    for c in ("calibId", "id", *_RAW1, "grp"):
        if c not in have_g:
            raise ParseError(f"table gms has no column {c}", path=p, field=f"gms.{c}")
    want_g = ["id", *_RAW1, "grp", *GMS_DEFAULTS]
    missing["gms"] = tuple(c for c in want_g if c not in have_g)
    qc = _select(have_c, want_c, CALIBS_DEFAULTS, blob=("coeff",))
    qg = _select(have_g, want_g, GMS_DEFAULTS)

    # one pass over gms for all calibrations (a query each would scan the table each time),
    # in calibId order, each calibration's rows turned into arrays as they come: nothing holds
    # more than one row as Python objects (134 MB of gms once took 3.9 GB)
    calib_rows = conn.execute(f"SELECT {qc} FROM calibs ORDER BY id").fetchall()
    heads: dict[int, tuple[int, str]] = {}  # calibs.id: its sensors and name, for the shots
    for r in calib_rows:
        cid = _num(r["id"], int, None, p, "calibs: ", "calibs.id")
        if cid is not None:
            heads[cid] = (_num(r["sensors"], int, 1, p, f"calibs id {cid}: ", "calibs.sensors"),
                          _text(r["name"]))
    notes: list[str] = []
    by_calib: dict[int, tuple[Shots, np.ndarray, np.ndarray, np.ndarray]] = {}
    rows = conn.execute(f"SELECT calibId AS calib_id_, {qg} FROM gms ORDER BY calibId, id")
    for key, group in itertools.groupby(rows, key=lambda r: r["calib_id_"]):
        if isinstance(key, (int, float)) and key in heads and int(key) not in by_calib:
            cid = int(key)  # rows of no calibration are left alone, as TopoDroid does
            by_calib[cid] = _shots(group, cid, heads[cid][0], p, heads[cid][1], notes)
    calibs: list[Calibration] = []
    for row in calib_rows:
        d = {k: row[k] for k in row.keys()}  # noqa: SIM118 - sqlite3.Row has no items()
        cid = _num(d["id"], int, None, p, "calibs: ", "calibs.id")
        if cid is None:
            raise ParseError("calibs: a row has no id", path=p, field="calibs.id")
        where = f"calibs id {cid}: "
        name = _text(d["name"])
        if not name:
            raise ParseError(f"{where}no name", path=p, field="calibs.name")
        if unsafe(name) is not None:
            raise ParseError(f"{where}the name {short(name)} holds a control or invisible "
                             "character", path=p, field="calibs.name", value=short(name))
        sensors = _num(d["sensors"], int, 1, p, where, "calibs.sensors")
        if sensors not in (1, 2):
            raise ParseError(f"{where}sensors must be 1 or 2", path=p, field="calibs.sensors",
                             value=sensors)

        def num(col: str, kind: type, _d: dict[str, Any] = d, _w: str = where) -> Any:
            v = _num(_d[col], kind, CALIBS_DEFAULTS[col], p, _w, f"calibs.{col}")
            if kind is float and not math.isfinite(v):
                notes.append(f"{p}: {_w}calibs.{col} is {v}: read as unknown")
                return math.nan
            return v

        block = decode_coeff(d["coeff"], stored_as=str(d["coeff_type"]), path=p,
                             where=f"calibs id {cid}: calibs.")
        shots, ids, errs, times = by_calib.get(cid) or _shots(iter(()), cid, sensors, p, name,
                                                              notes)
        day, comment = _text(d["day"]), _text(d["comment"])
        try:
            day = check_date(day) or ""
        except OptionError:
            notes.append(f"{p}: {where}calibs.day {short(day)} is not a day: read as unknown")
            day = ""
        if unsafe(comment) is not None:
            notes.append(f"{p}: {where}calibs.comment holds control characters: each read as a "
                         "space")
            comment = "".join(" " if unsafe(ch) else ch for ch in comment)
        calibs.append(Calibration(
            id=cid, name=name, day=day, device=_text(d["device"]),
            comment=comment, algo=num("algo", int), sensors=sensors,
            error=num("error", float), max_error=num("max_error", float),
            iterations=num("iterations", int), stddev=num("stddev", float),
            delta_bh=num("delta_bh", float), dip=num("dip", float), roll=num("roll", float),
            block=block, shots=shots, ids=ids, errors_rad=errs, times=times,
        ))
    return Database(path=p, devices=tuple(devices), calibrations=tuple(calibs),
                    missing_columns=MappingProxyType(missing), warnings=tuple(notes))


def _shots(rows: Iterable[sqlite3.Row], cid: int, sensors: int, p: str, name: str,
           notes: list[str]) -> tuple[Shots, np.ndarray, np.ndarray, np.ndarray]:
    """One calibration's rows of gms (in id order), each checked, into compact arrays."""
    raw, raw2, groups, ids, errs, times = (array("q"), array("q"), array("q"), array("q"),
                                           array("d"), array("d"))
    status = array("b")
    last: int | None = None
    bad_errors: list[int] = []
    bad_times: list[int] = []
    for row in rows:
        d = {k: row[k] for k in row.keys()}  # noqa: SIM118
        gid = _num(d["id"], int, None, p, f"gms calibId {cid}: ", "gms.id")
        if gid is None or gid == last or gid < 1:
            what = "no" if gid is None else "a repeated" if gid == last else "a non-positive"
            raise ParseError(f"gms calibId {cid}: a row has {what} id", path=p, field="gms.id",
                             value=gid)
        last = gid
        where = f"gms calibId {cid} id {gid}: "

        def val(col: str, kind: type, default: Any = None, _d: dict[str, Any] = d,
                _w: str = where) -> Any:
            v = _num(_d[col], kind, default, p, _w, f"gms.{col}")
            if v is None:
                raise ParseError(f"{_w}{col} is empty", path=p, field=f"gms.{col}")
            return v

        def reading(col: str, _val: Any = val, _w: str = where) -> int:
            v = int(_val(col, int, 0 if col in GMS_DEFAULTS else None))
            # TopoDroid's rule for 16-bit words: above 32768 is negative (calibration.md 1.1)
            if 32768 < v < 65536:
                v -= 65536
            if not -LIMIT <= v <= LIMIT:
                raise ParseError(f"{_w}{v} is outside the 16-bit range", path=p,
                                 field=f"gms.{col}", value=v)
            return v

        raw.extend([reading(c) for c in _RAW1])
        raw2.extend([reading(c) for c in _RAW2])
        groups.append(val("grp", int, 0))
        st = val("status", int, 0)
        if st not in (0, 1):
            raise ParseError(f"{where}status must be 0 or 1", path=p, field="gms.status",
                             value=st)
        status.append(st)
        ids.append(gid)
        e = val("error", float, 0.0)
        if not math.isfinite(e):
            bad_errors.append(gid)
            e = math.nan
        errs.append(e)
        t = val("time", int, 0)
        if not 0 <= t <= MAX_TIME:
            bad_times.append(gid)
            times.append(math.nan)
        else:
            times.append(float(t))
    for what, bad, col in (("a non-finite error", bad_errors, "gms.error"),
                           ("a time before 1970 or after 9999", bad_times, "gms.time")):
        if bad:
            notes.append(f"{p}: gms calibId {cid}: {len(bad)} shot(s) have {what} ({col}, "
                         f"ids {_ids(bad)}): read as unknown")
    n = len(ids)
    order = np.sort(np.frombuffer(ids, dtype=np.int64))
    if n > 1 and (order[1:] == order[:-1]).any():  # an id as text beside the same as a number
        gid = int(order[1:][order[1:] == order[:-1]][0])
        raise ParseError(f"gms calibId {cid}: a row has a repeated id", path=p, field="gms.id",
                         value=gid)
    shots = Shots.from_arrays(
        np.frombuffer(raw, dtype=np.int64).reshape(n, 6).copy(),
        groups=np.frombuffer(groups, dtype=np.int64).copy(),
        status=np.frombuffer(status, dtype=np.int8).copy(),
        raw2=np.frombuffer(raw2, dtype=np.int64).reshape(n, 6).copy() if sensors == 2 else None,
        meta={"name": name}, source=f"{p}#calibs.id={cid}",
    )
    return (shots, np.frombuffer(ids, dtype=np.int64).copy(),
            np.frombuffer(errs, dtype=np.float64).copy(),
            np.frombuffer(times, dtype=np.float64).copy())


def _ids(ids: list[int]) -> str:
    return ", ".join(map(str, ids[:5])) + (f", ... ({len(ids)} in all)" if len(ids) > 5 else "")
