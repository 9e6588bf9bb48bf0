"""Coverage, validation, per-shot diagnostics, checks and the report, as the pages show them.

The tools themselves are the package's: :mod:`distoxcal.coverage`, :mod:`distoxcal.validation`,
:mod:`distoxcal.checks` and :mod:`distoxcal.report.calibration`; this module only shapes their
answers for the pages. They are imported where they are used, so that the server starts quickly.
"""

from __future__ import annotations

import math
import os
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from distoxcal.result import CalibrationResult
from distoxcal.store import Calibration, ShotTable, Store, StoredResult
from distoxcal.web.errors import ApiError
from distoxcal.web.exporting import upload_name

__all__ = ["DISC_SIZE", "check_raw_file", "check_survey_file", "coverage_for",
           "diagnostics_for", "report_for", "sensor_difference_for", "validation_for"]

DISC_SIZE = 121
"""Pixels across each coverage disc sent to the page (TopoDroid draws 181)."""


def _clean(a: np.ndarray) -> list[list[float | None]]:
    return [[None if math.isnan(v) else round(float(v), 4) for v in row] for row in a]


def coverage_for(stored: StoredResult, table: ShotTable) -> dict[str, Any]:
    """The coverage of a computed result's shots, with both discs.

    ``raw_percent`` (what TopoDroid checks before a write), ``calibrated_percent`` (with the
    non-linear term), ``g_percent``, ``m_percent``, ``roll_percent``, and ``discs``: upper and
    lower hemisphere, raw and calibrated, as grids of cell values (0 covered, 1 uncovered);
    ``sensor_set``, the set they are of (a two-set result's first), of ``sensor_sets``.
    """
    from distoxcal import coverage as mod

    if not stored.results:
        shots = table.shots
        cov = mod.coverage(shots)
    else:
        shots = stored.computed_shots(table)[1]
        cov = mod.coverage(shots, stored.results[0])
    if len(shots) == 0:
        return {"available": False, "message": "no shots"}
    discs = []
    for kind, values in (("raw", cov.raw_values), ("calibrated", cov.calibrated_values)):
        if values is None:
            continue
        upper, lower = mod.disc_images(values, DISC_SIZE)
        discs.append({"kind": kind, "upper": _clean(upper), "lower": _clean(lower)})
    # of a two-set result, the first set's shots and coefficients: say so
    sensor_set = stored.results[0].sensor_set if stored.results else 1
    return {"available": True, "sensor_set": sensor_set, "sensor_sets": len(stored.results),
            "raw_percent": cov.raw, "calibrated_percent": cov.calibrated,
            "g_percent": cov.g, "m_percent": cov.m, "roll_percent": cov.roll,
            "warning": cov.warning, "discs": discs}


def diagnostics_for(r: CalibrationResult, shots: Any) -> dict[str, Any]:
    """Per-shot calibrated |G|, |M|, G-M angle and their 3-sigma flags, from the package's
    :func:`distoxcal.validation.diagnostics`."""
    from distoxcal.validation import diagnostics

    d = diagnostics(shots, r)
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
    """Validation of two calibrations: B's coefficients on A's shots,
    A's on B's, and the direction differences over both; or why there is none."""
    from distoxcal.validation import validate

    if not a.results or not b.results:
        return {"available": False, "message": "validation needs computed results (an "
                                               "imported block has no groups to use): compute "
                                               "both calibrations here first"}
    v = validate(a.computed_shots(ta)[1], a.results[0], b.computed_shots(tb)[1], b.results[0])
    return {"available": True, "b_on_a": _spread(v.b_on_a), "a_on_b": _spread(v.a_on_b),
            "difference": _spread(v.difference)}


def check_survey_file(data: bytes, filename: str, *, roll_spread_deg: float,
                      back_deg: float) -> dict[str, Any]:
    """Checks of survey shots in an uploaded file: roll spread, forward and back, triangles."""
    from distoxcal.checks import check_survey
    from distoxcal.io.survey import read_survey

    survey = read_survey(data, name=upload_name(filename))
    c = check_survey(survey, roll_spread_deg=roll_spread_deg, back_deg=back_deg)
    d: dict[str, Any] = c.to_dict()
    d["file"] = filename
    return d


def _result_file(data: bytes, filename: str) -> CalibrationResult:
    """A result's JSON file (``distoxcal calibrate --json``), or a 422 naming it."""
    try:
        return CalibrationResult.from_json(data.decode("utf-8"))
    except (ValueError, TypeError, KeyError, UnicodeDecodeError, RecursionError) as e:
        raise ApiError(422, f"{upload_name(filename)}: not a result's JSON file (as "
                            f"'distoxcal calibrate --json' writes): {e}", "result_files") from None


def check_raw_file(st: Store, data: bytes, filename: str, calibrations: Sequence[Calibration],
                   *, roll_spread_deg: float, back_deg: float,
                   result_files: Sequence[tuple[str, bytes]] = ()) -> dict[str, Any]:
    """Raw check shots in an uploaded file judged under each calibration's latest result and
    under each result's JSON file."""
    from distoxcal.checks import check_raw
    from distoxcal.io.survey import read_raw_checks

    named: dict[str, Any] = {}
    own: dict[str, Any] = {}
    for cal in calibrations:
        r = st.latest_result(cal)
        if r is None or not r.results:
            raise ApiError(422, f"calibration {cal.name!r} has no computed result", "calibrations")
        label = f"{cal.name} ({cal.instrument}), result {r.id}"
        named[label] = r.results[0]
        own[label] = r.computed_shots(st.shots(cal))[1]  # to judge the check against
    for fname, fdata in result_files:
        named[f"{upload_name(fname)} (file)"] = _result_file(fdata, fname)
    if not named:
        raise ApiError(422, "choose at least one calibration, or a result's JSON file",
                       "calibration_ids")
    checks = read_raw_checks(data, name=upload_name(filename))
    rep = check_raw(checks, named, roll_spread_deg=roll_spread_deg, back_deg=back_deg,
                    shots=own)
    d: dict[str, Any] = rep.to_dict()
    d["file"] = filename
    return d


def report_for(st: Store, cal: Calibration) -> str:
    """The HTML report of a calibration's latest computed result."""
    from distoxcal.report.calibration import report_data, write_report

    res = st.latest_result(cal)
    if res is None or not res.results:
        raise ApiError(404, f"calibration {cal.name!r} has no computed result: compute it first")
    shots = res.computed_shots(st.shots(cal))[1]
    inst = st.instrument(cal.instrument_id)
    info = {"instrument": f"{inst.name} ({inst.family})", "date": cal.date,
            "result": f"{res.id}, computed {res.created}"}
    if cal.comment:
        info["comment"] = cal.comment
    data = report_data(shots, res.results[0], title=cal.name, info=info)
    with tempfile.TemporaryDirectory(prefix="distoxcal-report-") as tmp:
        path = write_report(data, os.path.join(tmp, "report.html"), format="html")
        text: str = Path(path).read_text(encoding="utf-8")
    return text


def sensor_difference_for(stored: StoredResult, table: ShotTable) -> dict[str, Any] | None:
    """For a result of two sensor sets, the angle between the directions they give for the
    same shots (mean, stddev, max), as ``calibrate`` prints it; None otherwise. The rest of
    what the command line shows of a result is in its ``to_dict()``."""
    if len(stored.results) != 2 or table.shots.raw2 is None:
        return None
    from distoxcal.validation import sensor_difference

    shots = stored.computed_shots(table)[1]
    diff = sensor_difference(shots, stored.results[0], stored.results[1])
    return {k: _finite(diff[k]) for k in ("mean_deg", "stddev_deg", "max_deg")}


def _finite(x: Any) -> float | None:
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None
