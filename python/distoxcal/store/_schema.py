"""The store's schema: ordered, named migration steps, each applied in its own transaction.

A step, once applied, is recorded in ``distoxcal_migrations`` and never changes; a change to the
schema is a new step at the end. ``PRAGMA user_version`` holds the number of steps applied, for
other tools. A database that records a step this version does not know was written by a newer
distoxcal and is refused.

Tables
------
``instruments``
    name (unique ignoring case), family, Bluetooth address, firmware, comment.
``calibrations``
    instrument, name (unique per instrument ignoring case), date, comment, algorithm (auto,
    linear, nonlinear), number of sensor sets, settings (JSON), origin (where it was imported
    from).
``shots``
    calibration, sequence number, six raw counts, the second set's six (NULL with one set), group,
    status (0 normal, 1 deleted), error of the latest computation in degrees, time (seconds since
    the epoch).
``results``
    every computed or imported result: its settings and figures as indexed columns, the
    coefficient block (52 or 104 bytes) as a BLOB, the shots it was computed on, and
    :meth:`distoxcal.CalibrationResult.to_dict` as JSON (``data``; ``data2`` for the second sensor
    set when both were computed). A block read from an instrument is never a result.
``backups``
    coefficient blocks read from an instrument (before a write, or on request): the instrument,
    the calibration it was read for (if any), when it was read, where from, and the block.
``downloads``
    where the last download into a calibration stopped (JSON), written in the same transaction
    as the shots it brought.
``writes``
    the write journal: each coefficient write (the instrument's key, its link, what was
    written, by which process, the image read before and the one written), opened before the
    first memory write and closed with its outcome; one left open is an unfinished write.
``checks``
    every check of an instrument as judged: the result it was judged under, when it was taken,
    where from, its protocol and level, :meth:`distoxcal.CheckResult.to_dict` as JSON, and its
    raw shots as JSON (NULL for a check of angles only), to judge them again.
``firmware_seen``
    the firmware (and hardware) each instrument reported, first and last seen while it kept
    reporting it.
"""

from __future__ import annotations

import datetime as _dt
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from distoxcal.store._errors import SchemaError

if TYPE_CHECKING:
    from distoxcal.store._database import Database

__all__ = ["MIGRATIONS", "Migration", "applied_migrations", "check_is_store", "migrate"]


@dataclass(frozen=True)
class Migration:
    """One schema step: a name (sorted order is applied order), its SQL statements, and an
    optional step in Python run after them in the same transaction."""

    name: str
    statements: tuple[str, ...]
    run: Callable[[sqlite3.Connection], None] | None = None


def _canonical_families(conn: sqlite3.Connection) -> None:
    """Stored families become the registry's keys (``X310`` -> ``x310``; unknown -> ``other``)."""
    from distoxcal.instruments import family_of_model

    rows = conn.execute("SELECT id, family FROM instruments").fetchall()
    conn.executemany("UPDATE instruments SET family = ? WHERE id = ?",
                     [(family_of_model(str(r[1] or "")), r[0]) for r in rows])


# Blocks read from an instrument were kept as imported results before 0006 (origins
# "backup:LINK before ..." and "device:LINK"): they move to backups, and out of the results.
_WAS_BACKUP = "(r.origin LIKE 'backup:%' OR r.origin LIKE 'device:%') AND r.block IS NOT NULL"


_RAW = ", ".join(f"{c} INTEGER NOT NULL" for c in ("gx", "gy", "gz", "mx", "my", "mz"))
_RAW2 = ", ".join(f"{c} INTEGER" for c in ("gx2", "gy2", "gz2", "mx2", "my2", "mz2"))

MIGRATIONS: tuple[Migration, ...] = (
    Migration("0001_instruments", (
        """CREATE TABLE instruments (
            id INTEGER PRIMARY KEY,
            name TEXT NOT NULL COLLATE NOCASE UNIQUE CHECK (name <> ''),
            family TEXT NOT NULL DEFAULT 'other',
            address TEXT,
            firmware TEXT,
            comment TEXT NOT NULL DEFAULT '',
            created TEXT NOT NULL
        )""",
        "CREATE INDEX instruments_address ON instruments (address COLLATE NOCASE)",
    )),
    Migration("0002_calibrations", (
        """CREATE TABLE calibrations (
            id INTEGER PRIMARY KEY,
            instrument_id INTEGER NOT NULL REFERENCES instruments (id) ON DELETE CASCADE,
            name TEXT NOT NULL COLLATE NOCASE CHECK (name <> ''),
            day TEXT NOT NULL DEFAULT '',
            comment TEXT NOT NULL DEFAULT '',
            algorithm TEXT NOT NULL DEFAULT 'auto'
                CHECK (algorithm IN ('auto', 'linear', 'nonlinear')),
            sensors INTEGER NOT NULL DEFAULT 1 CHECK (sensors IN (1, 2)),
            settings TEXT NOT NULL DEFAULT '{}',
            origin TEXT NOT NULL DEFAULT '',
            created TEXT NOT NULL,
            UNIQUE (instrument_id, name)
        )""",
        "CREATE INDEX calibrations_name ON calibrations (name)",
    )),
    Migration("0003_shots", (
        f"""CREATE TABLE shots (
            calibration_id INTEGER NOT NULL REFERENCES calibrations (id) ON DELETE CASCADE,
            seq INTEGER NOT NULL CHECK (seq > 0),
            {_RAW},
            {_RAW2},
            grp INTEGER NOT NULL DEFAULT 0,
            status INTEGER NOT NULL DEFAULT 0 CHECK (status IN (0, 1)),
            error_deg REAL,
            time INTEGER,
            PRIMARY KEY (calibration_id, seq)
        ) WITHOUT ROWID""",
    )),
    Migration("0004_results", (
        """CREATE TABLE results (
            id INTEGER PRIMARY KEY,
            calibration_id INTEGER NOT NULL REFERENCES calibrations (id) ON DELETE CASCADE,
            created TEXT NOT NULL,
            origin TEXT NOT NULL DEFAULT 'distoxcal',
            algorithm TEXT,
            policy TEXT,
            sensor_set INTEGER,
            eps REAL,
            max_iterations INTEGER,
            iterations INTEGER,
            converged INTEGER,
            delta_deg REAL,
            delta_stddev_deg REAL,
            max_error_deg REAL,
            delta_bh REAL,
            dip_deg REAL,
            roll_diff_deg REAL,
            block BLOB CHECK (block IS NULL OR length(block) IN (52, 104)),
            shot_seqs TEXT,
            data TEXT,
            data2 TEXT
        )""",
        "CREATE INDEX results_calibration ON results (calibration_id, id)",
    )),
    Migration("0005_canonical_families", (), run=_canonical_families),
    Migration("0006_backups", (
        """CREATE TABLE backups (
            id INTEGER PRIMARY KEY,
            instrument_id INTEGER NOT NULL REFERENCES instruments (id) ON DELETE CASCADE,
            calibration_id INTEGER REFERENCES calibrations (id) ON DELETE SET NULL,
            read_at TEXT NOT NULL,
            created TEXT NOT NULL,
            origin TEXT NOT NULL DEFAULT '',
            block BLOB NOT NULL CHECK (length(block) IN (52, 104))
        )""",
        "CREATE INDEX backups_instrument ON backups (instrument_id, id)",
        f"""INSERT INTO backups (instrument_id, calibration_id, read_at, created, origin, block)
            SELECT c.instrument_id, r.calibration_id, r.created, r.created, r.origin, r.block
            FROM results r JOIN calibrations c ON c.id = r.calibration_id
            WHERE {_WAS_BACKUP} ORDER BY r.id""",
        f"DELETE FROM results WHERE id IN (SELECT r.id FROM results r WHERE {_WAS_BACKUP})",
    )),
    Migration("0007_downloads", (
        """CREATE TABLE downloads (
            calibration_id INTEGER PRIMARY KEY
                REFERENCES calibrations (id) ON DELETE CASCADE,
            state TEXT NOT NULL,
            updated TEXT NOT NULL
        )""",
    )),
    # An instrument's axis maps (as calibrate's --axes, NULL: none) and a calibration's site
    # (LAT,LON,ALT; NULL: unknown).
    Migration("0008_axes_and_site", (
        "ALTER TABLE instruments ADD COLUMN axes TEXT",
        "ALTER TABLE instruments ADD COLUMN axes2 TEXT",
        "ALTER TABLE calibrations ADD COLUMN site TEXT",
    )),
    # The write journal (store/_journal.py): a coefficient write is recorded before its first
    # memory write, and closed once the instrument was read back holding one whole block.
    Migration("0009_write_journal", (
        """CREATE TABLE writes (
            id INTEGER PRIMARY KEY,
            key TEXT NOT NULL,
            instrument_id INTEGER REFERENCES instruments (id) ON DELETE SET NULL,
            family TEXT NOT NULL,
            link TEXT NOT NULL,
            what TEXT NOT NULL,
            writer TEXT NOT NULL,
            pid INTEGER NOT NULL,
            host TEXT NOT NULL,
            old_image BLOB,
            new_image BLOB,
            started TEXT NOT NULL,
            ended TEXT,
            outcome TEXT
        )""",
        "CREATE INDEX writes_open ON writes (key) WHERE ended IS NULL",
    )),
    # What an imported file said of itself that its writer needs again (SAP's firmware, conf,
    # field scale and sensor axes: keys ``sap:...``), as JSON: an export then keeps it.
    Migration("0010_calibration_file_meta", (
        "ALTER TABLE calibrations ADD COLUMN file_meta TEXT NOT NULL DEFAULT '{}'",
    )),
    # The instrument's life (store/_checks.py): its checks as judged, and the firmware it
    # reported over time; an instrument's firmware already known is its first one seen.
    Migration("0011_checks", (
        """CREATE TABLE checks (
            id INTEGER PRIMARY KEY,
            instrument_id INTEGER NOT NULL REFERENCES instruments (id) ON DELETE CASCADE,
            result_id INTEGER REFERENCES results (id) ON DELETE SET NULL,
            taken_at TEXT NOT NULL,
            created TEXT NOT NULL,
            origin TEXT NOT NULL DEFAULT '',
            protocol TEXT NOT NULL DEFAULT '',
            level TEXT NOT NULL CHECK (level IN ('pass', 'doubtful', 'fail')),
            data TEXT NOT NULL,
            shots TEXT
        )""",
        "CREATE INDEX checks_instrument ON checks (instrument_id, taken_at, id)",
        """CREATE TABLE firmware_seen (
            id INTEGER PRIMARY KEY,
            instrument_id INTEGER NOT NULL REFERENCES instruments (id) ON DELETE CASCADE,
            firmware TEXT NOT NULL,
            hardware TEXT,
            first_seen TEXT NOT NULL,
            last_seen TEXT NOT NULL,
            origin TEXT NOT NULL DEFAULT ''
        )""",
        "CREATE INDEX firmware_seen_instrument ON firmware_seen (instrument_id, id)",
        """INSERT INTO firmware_seen (instrument_id, firmware, first_seen, last_seen, origin)
            SELECT id, firmware, created, created, 'the store (before 0011)' FROM instruments
            WHERE firmware IS NOT NULL AND firmware <> '' ORDER BY id""",
    )),
)
"""Every schema step, in the order applied."""

_LEDGER = "distoxcal_migrations"


def applied_migrations(db: Database) -> list[str]:
    """Names of the steps recorded in the database, in the order applied."""
    rows = db.conn.execute(f"SELECT name FROM {_LEDGER} ORDER BY rowid").fetchall()
    return [r[0] for r in rows]


def check_is_store(db: Database) -> None:
    """Raise SchemaError unless the database is empty or a distoxcal store (changing nothing)."""
    tables = {r[0] for r in db.conn.execute(
        "SELECT name FROM sqlite_master WHERE type = 'table' AND name NOT LIKE 'sqlite_%'")}
    if tables and _LEDGER not in tables:
        hint = " (a TopoDroid database? use import-topodroid)" if "calibs" in tables else ""
        raise SchemaError(f"{db.path}: not a distoxcal store: it holds other tables{hint}")


def migrate(db: Database) -> list[str]:
    """Apply the steps the database lacks, each in its own transaction; return their names.

    Raises
    ------
    SchemaError
        The file holds tables of another program, or steps this version does not know.

    """
    conn = db.conn
    check_is_store(db)
    conn.execute(f"CREATE TABLE IF NOT EXISTS {_LEDGER} "
                 "(name TEXT PRIMARY KEY, applied TEXT NOT NULL)")
    known = [m.name for m in MIGRATIONS]
    unknown = [n for n in applied_migrations(db) if n not in known]
    if unknown:
        raise SchemaError(f"{db.path}: written by a newer distoxcal (schema steps "
                          f"{', '.join(unknown)}); upgrade distoxcal to open it")
    applied = set(applied_migrations(db))
    done: list[str] = []
    for k, m in enumerate(MIGRATIONS, start=1):
        if m.name in applied:
            continue
        with db.atomic() as c:
            # Checked again under the write lock: another process may have just applied it.
            if c.execute(f"SELECT 1 FROM {_LEDGER} WHERE name = ?", (m.name,)).fetchone():
                continue
            for stmt in m.statements:
                c.execute(stmt)
            if m.run is not None:
                m.run(c)
            c.execute(f"INSERT INTO {_LEDGER} (name, applied) VALUES (?, ?)",
                      (m.name, _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds")))
            c.execute(f"PRAGMA user_version = {k}")
            done.append(m.name)
    return done
