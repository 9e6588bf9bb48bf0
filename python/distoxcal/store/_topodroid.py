"""Bringing a TopoDroid device database into the store, in one transaction.

Every device becomes an instrument (found again by its Bluetooth address on a later import), and
every calibration keeps its name, date, comment, algorithm and sensor sets; its shots keep their
TopoDroid ids as sequence numbers, with their status, group, error and time; its stored
coefficient block, byte for byte, and TopoDroid's figures become an imported result.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from distoxcal.instruments import family_of_model
from distoxcal.io import topodroid_db
from distoxcal.store import _calibrations as calibrations
from distoxcal.store import _instruments as instruments
from distoxcal.store import _results as results
from distoxcal.store import _shots as shots
from distoxcal.store._database import Database
from distoxcal.store._errors import DuplicateNameError

__all__ = ["ImportReport", "import_database"]

_ALGO = {0: "auto", 1: "linear", 2: "nonlinear"}


@dataclass
class ImportReport:
    """What an import did: instruments made, calibrations imported and skipped (names)."""

    instruments: list[str] = field(default_factory=list)
    calibrations: list[tuple[str, str]] = field(default_factory=list)
    skipped: list[tuple[str, str]] = field(default_factory=list)
    renamed: list[tuple[str, str, str]] = field(default_factory=list)
    """``(instrument, name, new name)`` of calibrations renamed because another of the same
    database has the name but for case."""
    shots: int = 0
    warnings: list[str] = field(default_factory=list)
    """The reader's warnings: values of the database read as unknown."""


def _free_name(db: Database, instrument_id: int, name: str) -> str:
    """``name``, else ``name (2)``, ``name (3)``, ...: the first not taken on the instrument
    (names are unique per instrument ignoring case)."""
    new, k = name, 1
    while db.conn.execute("SELECT 1 FROM calibrations WHERE instrument_id = ? AND name = ?",
                          (instrument_id, new)).fetchone():
        k += 1
        new = f"{name} ({k})"
    return new


def _instrument(db: Database, address: str, dev: topodroid_db.Device | None, sensors: int,
                report: ImportReport) -> instruments.Instrument:
    if address:
        found = instruments.find_by_address(db, address)
        if found is not None:
            return found
    name = (dev.name if dev and dev.name else "") or (dev.nickname if dev else "") or address \
        or "TopoDroid"
    base, k = name, 1
    while db.conn.execute("SELECT 1 FROM instruments WHERE name = ?", (name,)).fetchone():
        k += 1
        name = f"{base} ({k})"
    family = family_of_model(dev.model) if dev else "other"
    if family == "other" and sensors == 2:
        family = "cavway"
    comment = f"nickname {dev.nickname}" if dev and dev.nickname and dev.nickname != name else ""
    inst = instruments.add(db, name, family=family, address=address or None, comment=comment)
    report.instruments.append(inst.name)
    return inst


def import_database(db: Database, td: topodroid_db.Database, *,
                    skip_existing: bool = False) -> ImportReport:
    """Import everything of a TopoDroid database read by :func:`distoxcal.io.topodroid_db.read`.

    Raises
    ------
    DuplicateNameError
        A calibration of the same name is on the same instrument already (unless
        ``skip_existing``, which leaves it as it is). Nothing is imported then.

    """
    report = ImportReport(warnings=list(td.warnings))
    origin_file = Path(td.path).name
    by_address = {d.address.lower(): d for d in td.devices if d.address}
    here: set[tuple[int, str]] = set()  # (instrument, name ignoring case) imported just now
    with db.atomic():
        for d in td.devices:
            _instrument(db, d.address, d, 1, report)
        for c in td.calibrations:
            dev = by_address.get(c.device.lower())
            inst = _instrument(db, c.device, dev, c.sensors, report)
            clash = db.conn.execute(
                "SELECT 1 FROM calibrations WHERE instrument_id = ? AND name = ?",
                (inst.id, c.name)).fetchone()
            name = c.name
            if clash and (inst.id, c.name.lower()) in here:
                # TopoDroid tells "Jan" from "jan", the store does not: the second gets a suffix.
                name = _free_name(db, inst.id, c.name)
                report.renamed.append((inst.name, c.name, name))
                report.warnings.append(f"calibration {c.name!r} of {inst.name} imported as "
                                       f"{name!r}: another of this database has its name "
                                       "but for case")
            elif clash:
                if skip_existing:
                    report.skipped.append((inst.name, c.name))
                    continue
                raise DuplicateNameError("calibration", c.name, f"on instrument {inst.name!r} "
                                         "(skip it with --skip-existing)")
            here.add((inst.id, c.name.lower()))
            cal = calibrations.new(db, name, instrument=inst.id, date=c.day,
                                   comment=c.comment, algorithm=_ALGO.get(c.algo, "auto"),
                                   sensors=c.sensors, origin=f"topodroid:{origin_file}#{c.id}")
            shots.add(db, cal, c.shots, seqs=[int(i) for i in c.ids],
                      errors_deg=np.degrees(c.errors_rad), times=c.times.astype(np.float64))
            report.shots += len(c.shots)
            if c.block is not None or c.iterations > 0:
                results.add_imported(
                    db, cal, block=c.block, origin=f"topodroid:{origin_file}#{c.id}",
                    algorithm={1: "linear", 2: "nonlinear"}.get(c.algo),
                    figures={
                        "iterations": c.iterations, "delta_deg": c.error,
                        "delta_stddev_deg": c.stddev, "max_error_deg": c.max_error,
                        "delta_bh": c.delta_bh,
                        "dip_deg": c.dip if math.isfinite(c.dip) and abs(c.dip) < 180 else None,
                        "roll_diff_deg": c.roll,
                    })
            report.calibrations.append((inst.name, cal.name))
    return report
