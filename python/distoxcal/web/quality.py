"""Coverage, validation, per-shot diagnostics, checks and the report, as the pages show them.

The tools themselves are the package's: :mod:`distoxcal.coverage`, :mod:`distoxcal.validation`,
:mod:`distoxcal.checks` and :mod:`distoxcal.report.calibration` (issue 4). Each is looked up
when it is used, and a build without it says so instead of failing, so that the pages show what
exists and name what does not.
"""

from __future__ import annotations

import importlib
import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from distoxcal.result import CalibrationResult
from distoxcal.store import Calibration, Store, StoredResult, instruments
from distoxcal.store.shots import ShotTable
from distoxcal.web.errors import ApiError

__all__ = ["DISC_SIZE", "available", "check_raw_file", "check_survey_file", "coverage_for",
           "diagnostics_for", "report_for", "validation_for"]

DISC_SIZE = 121
"""Pixels across each coverage disc sent to the page (TopoDroid draws 181)."""

_MODULES = {"coverage": "distoxcal.coverage", "validation": "distoxcal.validation",
            "checks": "distoxcal.checks", "report": "distoxcal.report.calibration"}
_NEEDS = {"coverage": ("coverage", "disc_images"), "validation": ("validate", "diagnostics"),
          "checks": ("check_survey", "check_raw"), "report": ("report_data", "write_report")}


def _module(kind: str) -> ModuleType | None:
    try:
        mod = importlib.import_module(_MODULES[kind])
    except (ImportError, AttributeError):  # not in this build, or the engine lacks its part
        return None
    return mod if all(callable(getattr(mod, n, None)) for n in _NEEDS[kind]) else None


def available() -> dict[str, Any]:
    """Which tools this build has: ``{"coverage": bool, ..., "missing": [names]}``."""
    have = {k: _module(k) is not None for k in _MODULES}
    return {**have, "missing": [k for k, v in have.items() if not v]}


def _unavailable(what: str) -> dict[str, Any]:
    return {"available": False,
            "message": f"{what} is not in this build of distoxcal yet (issue 4)"}


def _clean(a: np.ndarray) -> list[list[float | None]]:
    return [[None if math.isnan(v) else round(float(v), 4) for v in row] for row in a]


def _result_shots(stored: StoredResult, table: ShotTable) -> Any:
    from distoxcal.web.views import result_shots

    return result_shots(stored, table)[1]


def coverage_for(stored: StoredResult, table: ShotTable) -> dict[str, Any]:
    """The coverage of a computed result's shots (``calibration.md`` 5.4), with both discs.

    ``raw_percent`` (what TopoDroid checks before a write), ``calibrated_percent`` (with the
    non-linear term), ``g_percent``, ``m_percent``, ``roll_percent``, and ``discs``: upper and
    lower hemisphere, raw and calibrated, as grids of cell values (0 covered, 1 uncovered).
    """
    mod = _module("coverage")
    if mod is None:
        return _unavailable("coverage")
    if not stored.results:
        shots = table.shots
        cov = mod.coverage(shots)
    else:
        shots = _result_shots(stored, table)
        cov = mod.coverage(shots, stored.results[0])
    if len(shots) == 0:
        return {"available": False, "message": "no shots"}
    discs = []
    for kind, values in (("raw", cov.raw_values), ("calibrated", cov.calibrated_values)):
        if values is None:
            continue
        upper, lower = mod.disc_images(values, DISC_SIZE)
        discs.append({"kind": kind, "upper": _clean(upper), "lower": _clean(lower)})
    return {"available": True, "raw_percent": cov.raw, "calibrated_percent": cov.calibrated,
            "g_percent": cov.g, "m_percent": cov.m, "roll_percent": cov.roll,
            "warning": cov.warning, "discs": discs}


def diagnostics_for(r: CalibrationResult, shots: Any) -> dict[str, Any] | None:
    """Per-shot calibrated |G|, |M|, G-M angle and their 3-sigma flags, from the package's
    :func:`distoxcal.validation.diagnostics`; None when this build lacks it."""
    mod = _module("validation")
    if mod is None:
        return None
    d = mod.diagnostics(shots, r)
    return {"g_abs": d.g_norm, "m_abs": d.m_norm, "gm_angle_deg": d.gm_angle_deg,
            "g_flag": d.g_flag, "m_flag": d.m_flag, "angle_flag": d.angle_flag}


def _spread(d: Mapping[str, Any]) -> dict[str, Any]:
    def num(x: Any) -> float | None:
        return None if x is None or not math.isfinite(float(x)) else float(x)

    vals = [float(v) for v in d["values_deg"] if v is not None and math.isfinite(float(v))]
    return {"mean_deg": num(d["mean_deg"]), "stddev_deg": num(d["stddev_deg"]),
            "max_deg": num(d["max_deg"]), "values_deg": vals}


def validation_for(a: StoredResult, ta: ShotTable, b: StoredResult,
                   tb: ShotTable) -> dict[str, Any]:
    """Validation of two calibrations (``calibration.md`` 5.3): B's coefficients on A's shots,
    A's on B's, and the direction differences over both; or why there is none."""
    mod = _module("validation")
    if mod is None:
        return _unavailable("validation of two calibrations")
    if not a.results or not b.results:
        return {"available": False, "message": "validation needs computed results (an "
                                               "imported block has no groups to use): compute "
                                               "both calibrations here first"}
    v = mod.validate(_result_shots(a, ta), a.results[0], _result_shots(b, tb), b.results[0])
    return {"available": True, "b_on_a": _spread(v.b_on_a), "a_on_b": _spread(v.a_on_b),
            "difference": _spread(v.difference)}


def _upload_path(tmp: str, data: bytes, filename: str) -> str:
    name = os.path.basename(filename.replace("\\", "/")) or "upload"
    path = os.path.join(tmp, "upload" + Path(name).suffix[:10])
    with open(path, "wb") as f:
        f.write(data)
    return path


def _renamed(e: Exception, filename: str) -> Exception:
    from distoxcal.errors import ParseError

    if isinstance(e, UnicodeDecodeError):
        return ParseError(f"not a text file ({e.reason})", path=filename)
    if isinstance(e, ParseError):
        return ParseError(e.message, path=filename, line=e.line, field=e.field, value=e.value)
    return e


def check_survey_file(data: bytes, filename: str, *, roll_spread_deg: float,
                      back_deg: float) -> dict[str, Any]:
    """Checks of survey shots in an uploaded file (``calibration.md`` 5.2, done right)."""
    mod = _module("checks")
    if mod is None:
        raise ApiError(404, "the checks are not in this build of distoxcal yet (issue 4)")
    with tempfile.TemporaryDirectory(prefix="distoxcal-check-") as tmp:
        try:
            c = mod.check_survey(_upload_path(tmp, data, filename),
                                 roll_spread_deg=roll_spread_deg, back_deg=back_deg)
        except (ValueError, UnicodeDecodeError) as e:  # ParseError is a ValueError
            raise _renamed(e, filename) from None
    d: dict[str, Any] = c.to_dict()
    d["file"] = filename
    return d


def check_raw_file(st: Store, data: bytes, filename: str, calibrations: Sequence[Calibration],
                   *, roll_spread_deg: float, back_deg: float) -> dict[str, Any]:
    """Raw check shots in an uploaded file judged under each calibration's latest result."""
    mod = _module("checks")
    if mod is None:
        raise ApiError(404, "the checks are not in this build of distoxcal yet (issue 4)")
    named: dict[str, Any] = {}
    for cal in calibrations:
        r = st.latest_result(cal)
        if r is None or not r.results:
            raise ApiError(422, f"calibration {cal.name!r} has no computed result", "calibrations")
        named[f"{cal.name} ({cal.instrument}), result {r.id}"] = r.results[0]
    with tempfile.TemporaryDirectory(prefix="distoxcal-check-") as tmp:
        try:
            rep = mod.check_raw(_upload_path(tmp, data, filename), named,
                                roll_spread_deg=roll_spread_deg, back_deg=back_deg)
        except (ValueError, UnicodeDecodeError) as e:  # ParseError is a ValueError
            raise _renamed(e, filename) from None
    d: dict[str, Any] = rep.to_dict()
    d["file"] = filename
    return d


def report_for(st: Store, cal: Calibration) -> str:
    """The HTML report of a calibration's latest computed result."""
    mod = _module("report")
    if mod is None:
        raise ApiError(404, "the report is not in this build of distoxcal yet (issue 4)")
    res = st.latest_result(cal)
    if res is None or not res.results:
        raise ApiError(404, f"calibration {cal.name!r} has no computed result: compute it first")
    shots = _result_shots(res, st.shots(cal))
    inst = instruments.get(st.db, cal.instrument_id)
    info = {"instrument": f"{inst.name} ({inst.family})", "date": cal.date,
            "result": f"{res.id}, computed {res.created}"}
    if cal.comment:
        info["comment"] = cal.comment
    data = mod.report_data(shots, res.results[0], title=cal.name, info=info)
    with tempfile.TemporaryDirectory(prefix="distoxcal-report-") as tmp:
        path = mod.write_report(data, os.path.join(tmp, "report.html"), format="html")
        text: str = Path(path).read_text(encoding="utf-8")
    return text
