"""Stored results: every computation with its settings, and blocks imported from other tools.

A computed result keeps :meth:`distoxcal.CalibrationResult.to_dict` as JSON (``data``, and
``data2`` for the second sensor set when both were computed), so it reopens as the same
:class:`~distoxcal.CalibrationResult`; its settings and figures are columns too, to list and
compare results without reading the JSON. The coefficient block is a BLOB: 52 bytes for one
sensor set, 104 for two.
"""

from __future__ import annotations

import json
import math
import sqlite3
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np

from distoxcal.coefficients import Coefficients
from distoxcal.errors import DistoxcalError, OptionError
from distoxcal.result import CalibrationResult
from distoxcal.shots import DELETED, NORMAL, Shots
from distoxcal.store._calibrations import Calibration
from distoxcal.store._database import Database
from distoxcal.store._errors import NotFoundError, StoreError
from distoxcal.store._instruments import now
from distoxcal.store._jsonable import FORMAT_VERSION, finite
from distoxcal.store._shots import ShotTable

__all__ = ["FIGURES", "StoredResult", "add", "add_imported", "get", "latest", "list_for"]

FIGURES = ("iterations", "converged", "delta_deg", "delta_stddev_deg", "max_error_deg",
           "delta_bh", "dip_deg", "roll_diff_deg")
"""The figures kept as columns."""


def _opt(x: Any) -> Any:
    if isinstance(x, float) and math.isnan(x):
        return None
    return x


@dataclass(frozen=True, eq=False)
class StoredResult:
    """A result as stored.

    ``results`` holds the :class:`~distoxcal.CalibrationResult` of each sensor set computed
    (empty for an imported block). ``sensor_set`` is None when both sets were computed, or for an
    imported block. ``shot_seqs`` are the sequence numbers of the shots, in the order of each
    result's per-shot arrays. ``figures`` are those of the first set (TopoDroid's for an import).
    """

    id: int
    calibration_id: int
    created: str
    origin: str
    algorithm: str | None
    policy: str | None
    sensor_set: int | None
    eps: float | None
    max_iterations: int | None
    figures: Mapping[str, Any]
    block: bytes | None
    shot_seqs: tuple[int, ...] | None
    results: tuple[CalibrationResult, ...] = field(default=())

    @property
    def coeff_hex(self) -> str | None:
        """The stored block in hex, or None."""
        return None if self.block is None else self.block.hex()

    @property
    def converged(self) -> bool | None:
        """Whether every set computed converged (None for an import)."""
        c = self.figures.get("converged")
        return None if c is None else bool(c)

    def coefficients(self) -> list[Coefficients]:
        """The block decoded: each set's :class:`~distoxcal.coefficients.Coefficients`
        (readable as ``c["aG"]`` ... ``c["nL"]`` and ``c["block"]`` too)."""
        return [] if self.block is None else list(Coefficients.from_blocks(self.block))

    @property
    def imported(self) -> bool:
        """Whether another tool computed it (TopoDroid's stored block and figures)."""
        return not self.results

    def computed_shots(self, table: ShotTable) -> tuple[np.ndarray, Shots]:
        """The positions in ``table`` (its calibration's shots) of the shots this result was
        computed from, and those shots as computed.

        The raw counts come from the table (a shot's readings never change); the groups are the
        result's, and a shot is marked deleted when it was out of the fit although grouped, as it
        was at the time of the computation. Shots added since are not in it. An imported result
        (no per-shot figures) has the table's shots as they are.
        """
        s = table.shots
        if not self.results or self.shot_seqs is None:
            return np.arange(len(s), dtype=np.int64), s
        seqs = list(self.shot_seqs)
        idx = table.index(seqs) if seqs else np.zeros(0, dtype=np.int64)
        groups = np.asarray(self.results[0].groups, dtype=np.int64)
        errs = np.vstack([x.figures.shot_errors_deg for x in self.results])
        out_of_fit = np.all(np.isnan(errs), axis=0)
        status = np.where(out_of_fit & (groups > 0), DELETED, NORMAL).astype(np.int8)
        return idx, Shots.from_arrays(s.raw[idx], groups=groups, status=status,
                                      raw2=None if s.raw2 is None else s.raw2[idx],
                                      meta=dict(s.meta))

    def sets(self) -> list[dict[str, Any]]:
        """Each sensor set: a computed one's :meth:`~distoxcal.CalibrationResult.to_dict`, an
        imported one's decoded block; both with ``sensor_set``, ``nonlinear``, ``coeff_hex``."""
        if self.results:
            out = []
            for r in self.results:
                d = r.to_dict()
                d["nonlinear"] = bool(np.any(np.asarray(r.coefficients.nL) != 0))
                out.append(d)
            return out
        # An imported block: its coefficients, and the figures the other tool gave.
        return [{"sensor_set": i + 1, **{k: np.asarray(c[k]).tolist()
                                         for k in ("aG", "bG", "aM", "bM", "nL")},
                 "nonlinear": bool(np.any(np.asarray(c["nL"]) != 0)),
                 "coeff_hex": bytes(c["block"]).hex(),
                 **{k: self.figures.get(k) for k in FIGURES},
                 "in_sample": None, "crossval": None, "sigma_g": None, "sigma_m": None,
                 "outlier_weights": None, "verdict": None}
                for i, c in enumerate(self.coefficients())]

    def to_dict(self, *, sets: bool = True) -> dict[str, Any]:
        """A JSON-ready dict, the same for ``--json`` and the web API: settings, figures,
        ``coeff_hex``, the first set's ``verdict`` (None for an imported block) and, with
        ``sets``, the shots it was computed on and each set's dict.

        Full precision; a value that is not finite is None.
        """
        verdict = self.results[0].verdict if self.results else None
        d: dict[str, Any] = {
            "format_version": FORMAT_VERSION, "id": self.id,
            "calibration_id": self.calibration_id, "created": self.created,
            "origin": self.origin, "imported": self.imported, "algorithm": self.algorithm,
            "policy": self.policy, "sensor_set": self.sensor_set, "eps": self.eps,
            "max_iterations": self.max_iterations,
            **{k: self.figures.get(k) for k in FIGURES},
            "coeff_hex": self.coeff_hex,
            "nonlinear": any(bool(np.any(np.asarray(c["nL"]) != 0))
                             for c in self.coefficients()),
            "verdict": None if verdict is None else verdict.to_dict(),
        }
        if sets:
            d["shot_seqs"] = None if self.shot_seqs is None else list(self.shot_seqs)
            d["sets"] = self.sets()
        out: dict[str, Any] = finite(d)
        return out


def _row(r: sqlite3.Row) -> StoredResult:
    try:
        return _parse(r)
    except (TypeError, ValueError, KeyError, RecursionError, DistoxcalError) as e:
        raise StoreError(f"result {r['id']}: a stored value is damaged ({e})") from None


def _parse(r: sqlite3.Row) -> StoredResult:
    results = tuple(CalibrationResult.from_json(r[k]) for k in ("data", "data2") if r[k])
    figs = {k: r[k] for k in FIGURES}
    if figs["converged"] is not None:
        figs["converged"] = bool(figs["converged"])
    return StoredResult(
        id=r["id"], calibration_id=r["calibration_id"], created=r["created"], origin=r["origin"],
        algorithm=r["algorithm"], policy=r["policy"], sensor_set=r["sensor_set"], eps=r["eps"],
        max_iterations=r["max_iterations"], figures=MappingProxyType(figs),
        block=None if r["block"] is None else bytes(r["block"]),
        shot_seqs=None if r["shot_seqs"] is None else tuple(json.loads(r["shot_seqs"])),
        results=results,
    )


def add(db: Database, cal: Calibration, results: Sequence[CalibrationResult],
        shot_seqs: Sequence[int]) -> StoredResult:
    """Store a computation: one result, or one per sensor set (set 1 first)."""
    if not 1 <= len(results) <= 2:
        raise OptionError("results", len(results), "one result, or one per sensor set")
    first = results[0]
    for r in results:
        n = len(r.figures.shot_errors_deg)
        if n != len(shot_seqs):
            raise OptionError("shot_seqs", len(shot_seqs), f"{n} numbers")
    block = b"".join(r.coefficients.block for r in results)
    d = first.to_dict()
    with db.atomic() as c:
        cur = c.execute(
            "INSERT INTO results (calibration_id, created, origin, algorithm, policy, sensor_set,"
            " eps, max_iterations, iterations, converged, delta_deg, delta_stddev_deg,"
            " max_error_deg, delta_bh, dip_deg, roll_diff_deg, block, shot_seqs, data, data2)"
            " VALUES (?, ?, 'distoxcal', ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (cal.id, now(), first.algorithm, first.policy,
             None if len(results) == 2 else first.sensor_set, first.eps, first.max_iterations,
             first.iterations, int(all(r.converged for r in results)), d["delta_deg"],
             d["delta_stddev_deg"], d["max_error_deg"], d["delta_bh"], d["dip_deg"],
             d["roll_diff_deg"], block, json.dumps([int(s) for s in shot_seqs]),
             first.to_json(), results[1].to_json() if len(results) == 2 else None))
        return get(db, int(cur.lastrowid or 0))


def add_imported(db: Database, cal: Calibration, *, block: bytes | None, origin: str,
                 algorithm: str | None = None,
                 figures: Mapping[str, Any] | None = None) -> StoredResult:
    """Store a block and figures another tool computed (TopoDroid's stored calibration)."""
    if block is not None and len(block) not in (52, 104):
        raise OptionError("block", len(block), "52 or 104 bytes")
    for k in figures or {}:
        if k not in FIGURES:
            raise OptionError("figures", k, FIGURES)
    f = {k: _opt((figures or {}).get(k)) for k in FIGURES}
    with db.atomic() as c:
        cur = c.execute(
            "INSERT INTO results (calibration_id, created, origin, algorithm, iterations,"
            " converged, delta_deg, delta_stddev_deg, max_error_deg, delta_bh, dip_deg,"
            " roll_diff_deg, block) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (cal.id, now(), origin, algorithm, f["iterations"], f["converged"], f["delta_deg"],
             f["delta_stddev_deg"], f["max_error_deg"], f["delta_bh"], f["dip_deg"],
             f["roll_diff_deg"], block))
        return get(db, int(cur.lastrowid or 0))


def get(db: Database, result_id: int, *, calibration: Calibration | None = None) -> StoredResult:
    """The result with that id (of ``calibration``, if given)."""
    r = db.conn.execute("SELECT * FROM results WHERE id = ?", (result_id,)).fetchone()
    if r is None or (calibration is not None and r["calibration_id"] != calibration.id):
        where = "" if calibration is None else f"for calibration {calibration.name!r}"
        raise NotFoundError("result", result_id, where)
    return _row(r)


def latest(db: Database, cal: Calibration, *, computed: bool = False) -> StoredResult | None:
    """The calibration's latest result (with ``computed``, the latest computed here), or None."""
    # Before the backups table, blocks read from an instrument were stored as imported results
    # with these origins; schema step 0006 moves them out, and none is ever the latest result.
    only = (" AND data IS NOT NULL" if computed else
            " AND origin NOT LIKE 'backup:%' AND origin NOT LIKE 'device:%'")
    r = db.conn.execute(f"SELECT * FROM results WHERE calibration_id = ?{only} ORDER BY id DESC "
                        "LIMIT 1", (cal.id,)).fetchone()
    return None if r is None else _row(r)


def list_for(db: Database, cal: Calibration) -> list[StoredResult]:
    """Every result of the calibration, oldest first."""
    return [_row(r) for r in db.conn.execute(
        "SELECT * FROM results WHERE calibration_id = ? ORDER BY id", (cal.id,))]

def export_options(stored: StoredResult | None, shot_errors_deg: np.ndarray) -> dict[str, Any]:
    """The ``result`` and ``second`` options of TopoDroid's CSV writer from a stored result.

    A computed result gives its own coefficients, an imported one its block decoded; the
    per-shot errors are those given (the ones stored with the shots), so that they line up with
    the shots written even when shots were added after the computation. A result of only the
    second sensor set gives none.
    """
    if stored is None or stored.block is None or stored.sensor_set == 2:
        return {}
    f = stored.figures

    def z(x: Any) -> float:
        return 0.0 if x is None else float(x)

    sets = [r.coefficients for r in stored.results] or stored.coefficients()
    figures = types.SimpleNamespace(
        delta_deg=f.get("delta_deg"), delta_stddev_deg=f.get("delta_stddev_deg"),
        max_error_deg=z(f.get("max_error_deg")), delta_bh=z(f.get("delta_bh")),
        shot_errors_deg=shot_errors_deg)
    return {key: types.SimpleNamespace(coefficients=c, figures=figures,
                                       iterations=int(f.get("iterations") or 0))
            for key, c in zip(("result", "second"), sets, strict=False)}
