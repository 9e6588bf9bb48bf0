"""Shots of a calibration: sequence number, raw counts (one or two sets), group, status, error.

Deleting a shot sets its status to 1 and keeps everything else, so :func:`set_status` with 0
brings it back exactly as it was.
"""

from __future__ import annotations

import json
import math
import sqlite3
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from distoxcal import grouping
from distoxcal.errors import OptionError
from distoxcal.grouping import DEFAULT_TOLERANCE
from distoxcal.shots import DELETED, NORMAL, Shots
from distoxcal.store._calibrations import Calibration
from distoxcal.store._database import Database
from distoxcal.store._errors import NotFoundError, StoreError, StoreInputError
from distoxcal.store._jsonable import FORMAT_VERSION, finite

__all__ = ["CHUNK", "FILE_META", "ShotTable", "add", "file_meta", "keep_file_meta", "load",
           "refuse_repeats", "search", "set_errors", "set_groups", "set_status"]

RAW1 = ("gx", "gy", "gz", "mx", "my", "mz")
RAW2 = ("gx2", "gy2", "gz2", "mx2", "my2", "mz2")
CHUNK = 500
"""Shots written per statement batch; ``progress`` is called after each."""
LIMIT = 32768
ERROR_FLAG_DEG = 1.0
"""A shot's error above this, in degrees, is flagged (TopoDroid's mid-red rows)."""

Progress = Callable[[int, int], None]


@dataclass(frozen=True, eq=False)
class ShotTable:
    """A calibration's shots as stored, in sequence order.

    Attributes
    ----------
    seq : ndarray of int64
        Sequence numbers (TopoDroid's ids, or 1, 2, ... in import order).
    shots : Shots
        Raw counts, groups and status, ready for :func:`distoxcal.calibrate`.
    error_deg : ndarray of float64
        Error of each shot in the latest computation, degrees; NaN when not in it.
    time : ndarray of float64
        Time of each shot, seconds since the epoch; NaN when unknown.

    """

    seq: np.ndarray
    shots: Shots
    error_deg: np.ndarray
    time: np.ndarray
    calibration_id: int | None = None

    def __len__(self) -> int:
        return len(self.seq)

    def rows(self, *, tolerance: float = DEFAULT_TOLERANCE,
             min_error: float | None = None) -> list[dict[str, Any]]:
        """Each shot as TopoDroid's list shows it, a JSON-ready dict.

        ``seq group status error_deg azimuth_deg clino_deg roll_deg raw raw2 time flags
        group_colour data_colour found``. ``error_deg`` is the stored error of the latest
        computation; the angles are uncalibrated, full precision (None where not finite).
        ``flags`` are ``saturated``, ``g-zero``, ``deleted``, ``error`` (over 1°) and ``far``
        (from its group by more than ``tolerance`` degrees). ``group_colour`` is TopoDroid's row
        colour of the group (``none`` for group 0 or below, ``odd``, ``even``), ``data_colour``
        that of the first flag (or ``normal``). ``found`` marks a grouped normal shot whose
        error is at least ``min_error``, as ``shot search`` finds them.
        """
        s = self.shots
        ang = s.uncalibrated() if len(self) else np.zeros((0, 3))
        fl = s.flags()
        far = grouping.far_from_group(s, tolerance=tolerance)
        out = []
        for i in range(len(self)):
            err = float(self.error_deg[i])
            known = math.isfinite(err)
            flags = [name for name, on in (
                ("saturated", fl["saturated"][i]), ("g-zero", fl["g_zero"][i]),
                ("deleted", fl["deleted"][i]), ("error", known and err > ERROR_FLAG_DEG),
                ("far", far[i])) if on]
            g = int(s.groups[i])
            t = float(self.time[i])
            out.append({
                "seq": int(self.seq[i]), "group": g, "status": int(s.status[i]),
                "error_deg": finite(err), "azimuth_deg": finite(ang[i, 0]),
                "clino_deg": finite(ang[i, 1]), "roll_deg": finite(ang[i, 2]),
                "raw": [int(v) for v in s.raw[i]],
                "raw2": None if s.raw2 is None else [int(v) for v in s.raw2[i]],
                "time": int(t) if math.isfinite(t) else None, "flags": flags,
                "group_colour": "none" if g <= 0 else ("odd" if g % 2 else "even"),
                "data_colour": flags[0] if flags else "normal",
                "found": bool(min_error is not None and g > 0 and s.status[i] == NORMAL
                              and known and err >= min_error),
            })
        return out

    def to_dict(self, *, tolerance: float = DEFAULT_TOLERANCE,
                min_error: float | None = None) -> dict[str, Any]:
        """A JSON-ready dict, the same for ``--json`` and the web API: ``shots`` are
        :meth:`rows`."""
        meta = self.shots.meta
        return {"format_version": FORMAT_VERSION, "calibration_id": self.calibration_id,
                "calibration": meta.get("name"), "instrument": meta.get("instrument"),
                "sensors": self.shots.sensor_sets,
                "shots": self.rows(tolerance=tolerance, min_error=min_error)}

    def index(self, seqs: Iterable[int]) -> np.ndarray:
        """Row positions of the given sequence numbers; raises NotFoundError for a missing one."""
        pos = {int(s): i for i, s in enumerate(self.seq)}
        out = []
        for s in seqs:
            if int(s) not in pos:
                raise NotFoundError("shot", int(s))
            out.append(pos[int(s)])
        return np.array(out, dtype=np.int64)


def _ints(a: np.ndarray, what: str) -> np.ndarray:
    if a.dtype.kind == "f" and not (np.all(np.isfinite(a)) and np.all(a == np.round(a))):
        raise OptionError(what, "non-integer readings", "raw counts as integers")
    out = np.asarray(a, dtype=np.int64)
    if out.size and (out.min() < -LIMIT or out.max() > LIMIT):
        raise OptionError(what, "readings outside -32768..32768", "16-bit raw counts")
    return out


def add(db: Database, cal: Calibration, shots: Shots, *, seqs: Sequence[int] | None = None,
        errors_deg: Sequence[float] | np.ndarray | None = None,
        times: Sequence[float | None] | np.ndarray | None = None,
        progress: Progress | None = None) -> list[int]:
    """Append shots to a calibration in one transaction; returns their sequence numbers.

    Parameters
    ----------
    db, cal : Database, Calibration
        The store and the calibration.
    shots : Shots
        The shots, one or two sensor sets as the calibration has.
    seqs : sequence of int, optional
        Sequence numbers to keep (a TopoDroid import keeps TopoDroid's ids); by default they
        continue from the calibration's last.
    errors_deg, times : sequence, optional
        Stored error (degrees) and time (seconds since the epoch) of each shot.
    progress : callable, optional
        Called as ``progress(done, total)`` after each batch of :data:`CHUNK` shots.

    Raises
    ------
    StoreInputError
        The shots have another number of sensor sets than the calibration, or a sequence
        number is taken.

    """
    n = len(shots)
    if shots.sensor_sets != cal.sensors:
        raise StoreInputError(f"calibration {cal.name!r} has {cal.sensors} sensor set(s), "
                              f"these shots {shots.sensor_sets}")
    raw = _ints(shots.raw, "raw")
    raw2 = None if shots.raw2 is None else _ints(shots.raw2, "raw2")
    for what, arr in (("seqs", seqs), ("errors_deg", errors_deg), ("times", times)):
        if arr is not None and len(arr) != n:
            raise OptionError(what, len(arr), f"{n} entries, one per shot")
    with db.atomic() as c:
        if seqs is None:
            last = c.execute("SELECT coalesce(max(seq), 0) FROM shots WHERE calibration_id = ?",
                             (cal.id,)).fetchone()[0]
            new = list(range(last + 1, last + 1 + n))
        else:
            new = [int(s) for s in seqs]
            if len(set(new)) != n or min(new, default=1) < 1:
                raise OptionError("seqs", "repeated or below 1", "distinct numbers from 1 on")
        cols = ("calibration_id", "seq", *RAW1, *RAW2, "grp", "status", "error_deg", "time")
        sql = f"INSERT INTO shots ({', '.join(cols)}) VALUES ({', '.join('?' * len(cols))})"
        for a in range(0, n, CHUNK):
            rows = []
            for i in range(a, min(n, a + CHUNK)):
                r2 = (None,) * 6 if raw2 is None else tuple(int(v) for v in raw2[i])
                e = None if errors_deg is None else errors_deg[i]
                t = None if times is None else times[i]
                rows.append((cal.id, new[i], *(int(v) for v in raw[i]), *r2,
                             int(shots.groups[i]), int(shots.status[i]),
                             None if e is None or np.isnan(e) else float(e),
                             None if t is None or np.isnan(t) else int(t)))
            try:
                c.executemany(sql, rows)
            except sqlite3.IntegrityError:
                raise StoreInputError(f"calibration {cal.name!r} already has a shot numbered "
                                      "as one of these") from None
            if progress is not None:
                progress(min(n, a + CHUNK), n)
    return new


def load(db: Database, cal: Calibration, *, deleted: bool = True) -> ShotTable:
    """The calibration's shots in sequence order; without ``deleted``, normal ones only.

    Raises
    ------
    StoreError
        A stored value is damaged (text where a number belongs, a missing second set).

    """
    where = "" if deleted else f" AND status = {NORMAL}"
    rows = db.conn.execute(
        f"SELECT seq, {', '.join(RAW1)}, {', '.join(RAW2)}, grp, status, error_deg, time "
        f"FROM shots WHERE calibration_id = ?{where} ORDER BY seq", (cal.id,)).fetchall()
    try:
        return _table(db, cal, rows)
    except (TypeError, ValueError, OverflowError) as e:
        raise StoreError(f"calibration {cal.name!r}: a stored shot is damaged ({e})") from None


def _table(db: Database, cal: Calibration, rows: list[sqlite3.Row]) -> ShotTable:
    n = len(rows)
    a = np.array([tuple(r) for r in rows], dtype=object).reshape(n, 17)
    raw2 = None
    if cal.sensors == 2:
        if n and any(v is None for v in a[:, 7:13].ravel()):
            raise StoreInputError(f"calibration {cal.name!r}: a shot lacks its second set")
        raw2 = a[:, 7:13].astype(np.int64)
    algo = {"auto": 0, "linear": 1, "nonlinear": 2}.get(cal.algorithm, 0)
    device = db.conn.execute("SELECT address FROM instruments WHERE id = ?",
                             (cal.instrument_id,)).fetchone()
    meta = {"name": cal.name, "date": cal.date, "comment": cal.comment,
            "instrument": cal.instrument, "topodroid:algo": algo}
    if device is not None and device[0]:
        meta["device"] = device[0]
    meta.update(file_meta(db, cal))
    shots = Shots.from_arrays(a[:, 1:7].astype(np.int64), groups=a[:, 13].astype(np.int64),
                              status=a[:, 14].astype(np.int8), raw2=raw2, meta=meta,
                              source=f"{db.path}:{cal.name}")

    def floats(col: np.ndarray) -> np.ndarray:
        return np.array([np.nan if v is None else float(v) for v in col], dtype=np.float64)

    return ShotTable(seq=a[:, 0].astype(np.int64), shots=shots, error_deg=floats(a[:, 15]),
                     time=floats(a[:, 16]), calibration_id=cal.id)


def numbers(db: Database, cal: Calibration) -> list[int]:
    """The calibration's shot sequence numbers, in order."""
    return [int(r[0]) for r in db.conn.execute(
        "SELECT seq FROM shots WHERE calibration_id = ? ORDER BY seq", (cal.id,))]


def _check_seqs(db: Database, cal: Calibration, seqs: Iterable[int]) -> list[int]:
    want = sorted({int(s) for s in seqs})
    have = {r[0] for r in db.conn.execute("SELECT seq FROM shots WHERE calibration_id = ?",
                                          (cal.id,))}
    for s in want:
        if s not in have:
            raise NotFoundError("shot", s, f"in calibration {cal.name!r}")
    return want


def set_status(db: Database, cal: Calibration, seqs: Iterable[int], status: int) -> int:
    """Delete (1) or undelete (0) shots; returns how many changed. Nothing else changes."""
    if status not in (NORMAL, DELETED):
        raise OptionError("status", status, "0 (normal) or 1 (deleted)")
    with db.atomic() as c:
        want = _check_seqs(db, cal, seqs)
        cur = c.executemany("UPDATE shots SET status = ? WHERE calibration_id = ? AND seq = ? "
                            "AND status != ?", [(status, cal.id, s, status) for s in want])
        return int(cur.rowcount)


def set_groups(db: Database, cal: Calibration, groups: Mapping[int, int]) -> int:
    """Set the groups of shots by sequence number; returns how many changed."""
    with db.atomic() as c:
        _check_seqs(db, cal, groups)
        cur = c.executemany(
            "UPDATE shots SET grp = ? WHERE calibration_id = ? AND seq = ? AND grp != ?",
            [(int(g), cal.id, int(s), int(g)) for s, g in groups.items()])
        return int(cur.rowcount)


def set_errors(db: Database, cal: Calibration, errors_deg: Mapping[int, float | None]) -> None:
    """Store each shot's error (degrees; None or NaN: not in the computation)."""
    with db.atomic() as c:
        c.executemany(
            "UPDATE shots SET error_deg = ? WHERE calibration_id = ? AND seq = ?",
            [(None if e is None or np.isnan(e) else float(e), cal.id, int(s))
             for s, e in errors_deg.items()])


def search(db: Database, cal: Calibration, min_error_deg: float = 1.0) -> list[tuple[int, int,
                                                                                     float]]:
    """Normal shots with a group above 0 and an error of at least ``min_error_deg``, worst first.

    Returns ``(seq, group, error_deg)`` tuples (``calibration.md`` 8.1).
    """
    if not isinstance(min_error_deg, (int, float)) or isinstance(min_error_deg, bool) \
            or not np.isfinite(min_error_deg):
        raise OptionError("min_error_deg", min_error_deg, "a number of degrees")
    rows = db.conn.execute(
        "SELECT seq, grp, error_deg FROM shots WHERE calibration_id = ? AND status = 0 "
        "AND grp > 0 AND error_deg >= ? ORDER BY error_deg DESC, seq",
        (cal.id, float(min_error_deg))).fetchall()
    return [(int(r[0]), int(r[1]), float(r[2])) for r in rows]


FILE_META = ("sap:",)
"""The prefixes of the ``Shots.meta`` keys an imported file's calibration keeps for its export."""


def keep_file_meta(db: Database, cal: Calibration, meta: Mapping[str, Any]) -> None:
    """Keep what a file said of itself that its writer needs again (SAP's firmware, conf, field
    scale, axes) with the calibration it made."""
    kept = {k: v for k, v in meta.items() if k.startswith(FILE_META)}
    if kept:
        db.conn.execute("UPDATE calibrations SET file_meta = ? WHERE id = ?",
                        (json.dumps(_plain(kept)), cal.id))


def file_meta(db: Database, cal: Calibration) -> dict[str, Any]:
    """The file meta kept with ``cal`` (empty if none, or if it was damaged)."""
    try:
        row = db.conn.execute("SELECT file_meta FROM calibrations WHERE id = ?",
                              (cal.id,)).fetchone()
        got = json.loads(row[0]) if row is not None and row[0] else {}
    except (ValueError, sqlite3.OperationalError):  # damaged; a schema before the column
        return {}
    return {k: v for k, v in got.items() if k.startswith(FILE_META)} if isinstance(got, dict) \
        else {}


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


def refuse_repeats(db: Database, cal: Calibration, shots: Shots) -> None:
    """Refuse to append ``shots`` that are every one in ``cal`` already, readings and all (the
    same file imported twice doubles every shot, and the fit counts each twice)."""
    if not len(shots):
        return
    rows = db.conn.execute(f"SELECT {', '.join(RAW1)} FROM shots WHERE calibration_id = ?",
                           (cal.id,)).fetchall()
    have: dict[tuple[int, ...], int] = {}
    for r in rows:
        have[tuple(r)] = have.get(tuple(r), 0) + 1
    for row in shots.raw.tolist():
        k = tuple(row)
        if have.get(k, 0) < 1:
            return
        have[k] -= 1
    raise OptionError("append", True, f"shots not in calibration {cal.name!r} already: all "
                      f"{len(shots)} are in it, the same readings (the same file imported "
                      "twice?); give --force to add them again")
