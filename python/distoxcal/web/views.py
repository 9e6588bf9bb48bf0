"""What the result pages show beyond the store's objects: histogram, groups, flagged shots, plots.

The store's objects themselves (instruments, calibrations, shot tables, results) are their
``to_dict()``, the same as the command line's ``--json``; this module adds the views a page
draws from a result and its shots. Pure functions of what the store returns; nothing here
writes. Directions are (east, north, up) unit vectors, as everywhere.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

import distoxcal
from distoxcal import grouping
from distoxcal.result import CalibrationResult
from distoxcal.shots import NORMAL, Shots
from distoxcal.store import (
    DEFAULT_TOLERANCE,
    ShotTable,
    StoredResult,
    finite,
)

__all__ = [
    "HISTOGRAM_BINS",
    "crossval_figures",
    "diagnostics",
    "histogram",
    "result_dict",
]

HISTOGRAM_BINS = 20
"""Bins of 0.1° of the error histogram, as TopoDroid's coefficient dialog."""
ERROR_FLAG_DEG = 1.0
"""A shot's error above this is flagged (TopoDroid's mid-red rows)."""
SIGMA = 3.0
"""Per-shot |G|, |M| and G-M angle this many standard deviations from the mean are flagged."""


def _num(x: Any) -> float | None:
    """A float at full precision, or None where it is missing or not finite."""
    return None if x is None else finite(float(x))


# -- results ------------------------------------------------------------------------------------
def _mean_errors(stored: StoredResult) -> np.ndarray:
    errs = np.vstack([r.figures.shot_errors_deg for r in stored.results])
    have = ~np.isnan(errs)
    count = have.sum(axis=0)
    total = np.where(have, errs, 0.0).sum(axis=0)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def histogram(errors: np.ndarray) -> dict[str, Any]:
    """Counts of per-shot errors in 0.1° bins from 0 to 2°, and how many lie beyond."""
    e = errors[~np.isnan(errors)]
    bins = np.floor(e * 10).astype(np.int64)
    counts = np.bincount(bins[(bins >= 0) & (bins < HISTOGRAM_BINS)], minlength=HISTOGRAM_BINS)
    return {"bin_deg": 0.1, "counts": counts[:HISTOGRAM_BINS].tolist(),
            "over": int(np.count_nonzero(bins >= HISTOGRAM_BINS)), "shots": len(e)}


def _spread(d: Any) -> dict[str, float | None] | None:
    if d is None:
        return None
    return {k: _num(d.get(k)) for k in ("mean_deg", "rms_deg", "max_deg")}


def diagnostics(r: CalibrationResult, shots: Shots, in_fit: np.ndarray) -> dict[str, Any]:
    """Calibrated |G|, |M| and the G-M angle of each shot, with their spread and 3-sigma flags.

    The field strengths are in the calibration's units (1 when the calibration is right); the
    angle is between the calibrated G and M vectors, in degrees. Mean and standard deviation
    are over the shots in the fit. The values and flags are those of
    :func:`distoxcal.validation.diagnostics`.
    """
    from distoxcal.web import quality

    if len(shots):
        got = quality.diagnostics_for(r, shots)
    else:
        none = np.zeros(0)
        got = {"g_abs": none, "m_abs": none, "gm_angle_deg": none}
    out: dict[str, Any] = {}
    for key, flag_key in (("g_abs", "g_flag"), ("m_abs", "m_flag"),
                          ("gm_angle_deg", "angle_flag")):
        v = np.asarray(got[key], dtype=np.float64)
        sel = v[in_fit & np.isfinite(v)]
        mean = float(sel.mean()) if len(sel) else math.nan
        std = float(sel.std()) if len(sel) > 1 else math.nan
        if flag_key in got:
            flag = np.asarray(got[flag_key], dtype=bool)
        else:
            flag = (np.abs(v - mean) > SIGMA * std) if std > 0 else np.zeros(len(v), bool)
        out[key] = {"values": [_num(x) for x in v], "mean": _num(mean), "std": _num(std),
                    "flagged": (np.flatnonzero(flag & in_fit)).tolist()}
    return out


def result_dict(stored: StoredResult, table: ShotTable, *,
                tolerance: float = DEFAULT_TOLERANCE) -> dict[str, Any]:
    """A stored result in full: each set, the histogram, per-group errors, flagged shots, plots.

    An imported result (TopoDroid's stored block) has its coefficients and TopoDroid's figures
    only; its per-shot errors are those stored with the shots.
    """
    d = stored.to_dict()
    if not stored.results:
        errs = table.error_deg
        ang = table.shots.uncalibrated() if len(table) else np.zeros((0, 3))
        raw_vec = grouping.unit_vectors(ang)
        d.update(histogram=histogram(errs[table.shots.status == NORMAL]),
                 groups=[], flagged=[], diagnostics=None, plot_shots=[
                     {"seq": int(table.seq[i]), "group": int(table.shots.groups[i]),
                      "error_deg": _num(errs[i]), "calibrated": False,
                      "x": _num(raw_vec[i, 0]), "y": _num(raw_vec[i, 1]),
                      "z": _num(raw_vec[i, 2])}
                     for i in range(len(table)) if table.shots.status[i] == NORMAL])
        return d
    idx, shots = stored.computed_shots(table)
    seqs = table.seq[idx]
    first = stored.results[0]
    errs = _mean_errors(stored)
    in_fit = ~np.isnan(errs)
    groups = np.asarray(first.groups)
    per_group = []
    for run in grouping.runs(groups, in_fit):
        e = errs[run]
        per_group.append({"group": int(groups[run[0]]), "seqs": [int(seqs[i]) for i in run],
                          "mean_error_deg": _num(e.mean()), "max_error_deg": _num(e.max())})
    diag = diagnostics(first, shots, in_fit)
    far = grouping.far_from_group(shots, tolerance=tolerance)
    outliers = set(() if first.ml is None else first.ml.outliers)
    flagged = []
    for i in range(len(shots)):
        reasons = []
        if in_fit[i] and errs[i] > ERROR_FLAG_DEG:
            reasons.append(f"error {errs[i]:.2f}° > {ERROR_FLAG_DEG:g}°")
        if first.saturated[i]:
            reasons.append("saturated")
        if first.g_zero[i]:
            reasons.append("G zero")
        if i in outliers:
            reasons.append("outlier (maximum likelihood)")
        if in_fit[i] and far[i]:
            reasons.append(f"far from its group (> {tolerance:g}°)")
        for key, label in (("g_abs", "|G|"), ("m_abs", "|M|"), ("gm_angle_deg", "G-M angle")):
            if i in diag[key]["flagged"]:
                reasons.append(f"{label} beyond {SIGMA:g}σ")
        if reasons:
            flagged.append({"seq": int(seqs[i]), "group": int(groups[i]),
                            "error_deg": _num(errs[i]), "reasons": reasons})
    ang = first.angles(shots.raw_f64) if len(shots) else np.zeros((0, 3))
    vec = grouping.unit_vectors(ang)
    d.update(
        histogram=histogram(errs),
        groups=per_group, flagged=flagged,
        diagnostics={"seqs": [int(s) for s in seqs], "in_fit": in_fit.tolist(), **diag},
        plot_shots=[{"seq": int(seqs[i]), "group": int(groups[i]), "error_deg": _num(errs[i]),
                     "calibrated": True, "x": _num(vec[i, 0]), "y": _num(vec[i, 1]),
                     "z": _num(vec[i, 2])}
                    for i in range(len(shots)) if shots.status[i] == NORMAL and groups[i] >= 0],
    )
    return d


def crossval_figures(stored: StoredResult, table: ShotTable) -> dict[str, Any]:
    """In-sample and leave-one-group-out figures of each set of a computed result.

    A result computed with ``auto`` has them already; otherwise the computation is made again
    from the shots as they were, with ``crossval=True``, and ``reproduced`` says whether it gave
    the same coefficient block (it does unless the engine changed since).
    """
    if not stored.results:
        return {"sets": [], "reproduced": None,
                "message": "an imported block: compute it here for the cross-validated figures"}
    _, shots = stored.computed_shots(table)
    sets = []
    reproduced = True
    for r in stored.results:
        if r.crossval is not None:
            sets.append({"sensor_set": r.sensor_set, "in_sample": _spread(r.crossval.in_sample),
                         "crossval": _spread(r.crossval)})
            continue
        again = distoxcal.calibrate(shots, **r.options(), crossval=True)
        reproduced = reproduced and again.coefficients.block == r.coefficients.block
        sets.append({"sensor_set": r.sensor_set, "in_sample": _spread(None if again.crossval is None
                                                     else again.crossval.in_sample),
                     "crossval": _spread(again.crossval)})
    return {"sets": sets, "reproduced": reproduced, "message": None if reproduced else
            "computed again from the same shots, the coefficients differ: the figures are "
            "those of the computation made now"}

