"""Store objects as the JSON the pages show: instruments, calibrations, shots, results, plots.

Pure functions of what the store returns; nothing here writes. The shot list follows
TopoDroid's (``calibration.md`` 1.2 and 8): the number and group on the group's colour (group 0
or below light gray, odd groups light blue, even groups light pink), the data on the colour of
its first flag (saturated dark brown, G-zero dark violet, deleted dark gray, error over 1° mid
red, far from its group dark green, else black).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

import distoxcal
from distoxcal.result import CalibrationResult
from distoxcal.shots import DELETED, NORMAL, Shots
from distoxcal.store import FIGURES, Calibration, Instrument, ShotTable, StoredResult
from distoxcal.store import grouping as grouping_

__all__ = [
    "HISTOGRAM_BINS",
    "calibration_dict",
    "crossval_figures",
    "diagnostics",
    "directions",
    "group_colour",
    "instrument_dict",
    "result_dict",
    "result_shots",
    "result_summary",
    "shot_rows",
]

HISTOGRAM_BINS = 20
"""Bins of 0.1° of the error histogram, as TopoDroid's coefficient dialog (5.1)."""
ERROR_FLAG_DEG = 1.0
"""A shot's error above this is flagged (TopoDroid's mid-red rows)."""
SIGMA = 3.0
"""Per-shot |G|, |M| and G-M angle this many standard deviations from the mean are flagged."""


def _num(x: Any, digits: int = 6) -> float | None:
    if x is None:
        return None
    f = float(x)
    return None if math.isnan(f) or math.isinf(f) else round(f, digits)


def _figures(figures: Any) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k in FIGURES:
        v = figures.get(k)
        if k == "converged":
            out[k] = None if v is None else bool(v)
        elif k == "iterations":
            out[k] = None if v is None else int(v)
        else:
            out[k] = _num(v)
    return out


def instrument_dict(inst: Instrument, calibrations: int | None = None) -> dict[str, Any]:
    """An instrument as JSON."""
    d: dict[str, Any] = {"id": inst.id, "name": inst.name, "family": inst.family,
                         "address": inst.address, "firmware": inst.firmware,
                         "comment": inst.comment, "created": inst.created}
    if calibrations is not None:
        d["calibrations"] = calibrations
    return d


def result_summary(r: StoredResult) -> dict[str, Any]:
    """A stored result's settings and figures, without per-shot data."""
    return {"id": r.id, "calibration_id": r.calibration_id, "created": r.created,
            "origin": r.origin, "imported": not r.results, "algorithm": r.algorithm,
            "policy": r.policy, "sensor_set": r.sensor_set, "eps": r.eps,
            "max_iterations": r.max_iterations,
            **_figures(r.figures),
            "coeff_hex": r.coeff_hex,
            "nonlinear": any(bool(np.any(np.asarray(c["nL"]) != 0)) for c in r.coefficients())}


def calibration_dict(cal: Calibration, latest: StoredResult | None = None) -> dict[str, Any]:
    """A calibration as JSON, with its latest result's summary when given."""
    return {"id": cal.id, "name": cal.name, "instrument_id": cal.instrument_id,
            "instrument": cal.instrument, "date": cal.date, "comment": cal.comment,
            "algorithm": cal.algorithm, "sensors": cal.sensors, "settings": dict(cal.settings),
            "origin": cal.origin, "created": cal.created, "shots": cal.n_shots,
            "deleted": cal.n_deleted,
            "latest_result": None if latest is None else result_summary(latest)}


def group_colour(group: int) -> str:
    """TopoDroid's row colour of a group: ``none`` (0 or below), ``odd`` or ``even``."""
    if group <= 0:
        return "none"
    return "odd" if group % 2 else "even"


def _data_colour(flags: Sequence[str]) -> str:
    for f in ("saturated", "g-zero", "deleted", "error", "far"):
        if f in flags:
            return f
    return "normal"


def shot_rows(table: ShotTable, *, tolerance: float = grouping_.DEFAULT_TOLERANCE,
              min_error: float | None = None) -> list[dict[str, Any]]:
    """Each shot of a calibration as the list shows it.

    ``seq group status error_deg azimuth_deg clino_deg roll_deg raw raw2 flags group_colour
    data_colour found``; ``error_deg`` is the stored error of the latest computation, the
    angles are uncalibrated, ``found`` marks a shot of TopoDroid's search (``calibration.md``
    8.1: a grouped shot whose error is at least ``min_error``).
    """
    s = table.shots
    ang = s.uncalibrated()
    fl = s.flags()
    far = grouping_.far_from_group(s, tolerance=tolerance)
    out = []
    for i in range(len(table)):
        err = float(table.error_deg[i])
        flags = [name for name, on in (
            ("saturated", fl["saturated"][i]), ("g-zero", fl["g_zero"][i]),
            ("deleted", fl["deleted"][i]),
            ("error", not math.isnan(err) and err > ERROR_FLAG_DEG), ("far", far[i])) if on]
        g = int(s.groups[i])
        out.append({
            "seq": int(table.seq[i]), "group": g, "status": int(s.status[i]),
            "error_deg": _num(err), "azimuth_deg": _num(ang[i, 0], 3),
            "clino_deg": _num(ang[i, 1], 3), "roll_deg": _num(ang[i, 2], 3),
            "raw": [int(v) for v in s.raw[i]],
            "raw2": None if s.raw2 is None else [int(v) for v in s.raw2[i]],
            "flags": flags, "group_colour": group_colour(g), "data_colour": _data_colour(flags),
            "found": bool(min_error is not None and g > 0 and s.status[i] == NORMAL
                          and not math.isnan(err) and err >= min_error),
        })
    return out


# -- results ------------------------------------------------------------------------------------
def result_shots(stored: StoredResult, table: ShotTable) -> tuple[np.ndarray, Shots]:
    """The positions in ``table`` of a computed result's shots, and those shots as computed.

    The raw counts come from the table (a shot's readings never change); the groups are the
    result's, and a shot is marked deleted when it was out of the fit although grouped, as it
    was at the time of the computation. Shots added since are not in it.
    """
    seqs = list(stored.shot_seqs or ())
    idx = table.index(seqs) if seqs else np.zeros(0, dtype=np.int64)
    s = table.shots
    r = stored.results[0]
    groups = np.asarray(r.groups, dtype=np.int64)
    errs = np.vstack([x.shot_errors_deg for x in stored.results])
    out_of_fit = np.all(np.isnan(errs), axis=0)
    status = np.where(out_of_fit & (groups > 0), DELETED, NORMAL).astype(np.int8)
    shots = Shots.from_arrays(s.raw[idx], groups=groups, status=status,
                              raw2=None if s.raw2 is None else s.raw2[idx], meta=dict(s.meta))
    return idx, shots


def _mean_errors(stored: StoredResult) -> np.ndarray:
    errs = np.vstack([r.shot_errors_deg for r in stored.results])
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


def _set_dict(r: CalibrationResult) -> dict[str, Any]:
    return {
        "sensor_set": r.sensor_set, "algorithm": r.algorithm, "policy": r.policy,
        **{k: np.asarray(getattr(r, k)).tolist() for k in ("aG", "bG", "aM", "bM", "nL")},
        "nonlinear": r.nonlinear, "coeff_hex": r.coeff_hex, "iterations": r.iterations,
        "converged": r.converged, "message": r.message, "delta_deg": _num(r.delta_deg),
        "delta_stddev_deg": _num(r.delta_stddev_deg), "max_error_deg": _num(r.max_error_deg),
        "delta_bh": _num(r.delta_bh), "dip_deg": _num(r.dip_deg),
        "roll_diff_deg": _num(r.roll_diff_deg), "in_sample": _spread(r.in_sample),
        "crossval": _spread(r.crossval), "choice": r.choice,
        "outliers": None if r.outliers is None else list(r.outliers),
        "bound_rms_deg": _num(r.bound_rms_deg), "bound_max_deg": _num(r.bound_max_deg),
        "settings": dict(r.settings),
    }


def _spread(d: Any) -> dict[str, float | None] | None:
    if d is None:
        return None
    return {k: _num(d.get(k)) for k in ("mean_deg", "rms_deg", "max_deg")}


def _imported_set(c: dict[str, Any], i: int, figures: Any) -> dict[str, Any]:
    return {"sensor_set": i + 1, **{k: np.asarray(c[k]).tolist()
                                    for k in ("aG", "bG", "aM", "bM", "nL")},
            "nonlinear": bool(np.any(np.asarray(c["nL"]) != 0)),
            "coeff_hex": bytes(c["block"]).hex() if "block" in c else None,
            **_figures(figures),
            "in_sample": None, "crossval": None}


def diagnostics(r: CalibrationResult, shots: Shots, in_fit: np.ndarray) -> dict[str, Any]:
    """Calibrated |G|, |M| and the G-M angle of each shot, with their spread and 3-sigma flags.

    The field strengths are in the calibration's units (1 when the calibration is right); the
    angle is between the calibrated G and M vectors, in degrees. Mean and standard deviation
    are over the shots in the fit. The values and flags are those of
    :func:`distoxcal.validation.diagnostics` where this build has it; else they are computed
    here from :meth:`~distoxcal.CalibrationResult.apply`.
    """
    from distoxcal.web import quality

    got = quality.diagnostics_for(r, shots) if len(shots) else None
    if got is None:
        gm = r.apply(shots.raw_f64) if len(shots) else np.zeros((0, 6))
        g, m = gm[:, :3], gm[:, 3:]
        gn, mn = np.linalg.norm(g, axis=1), np.linalg.norm(m, axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = np.einsum("ij,ij->i", g, m) / (gn * mn)
        got = {"g_abs": gn, "m_abs": mn, "gm_angle_deg": np.degrees(np.arccos(np.clip(cos, -1,
                                                                                     1)))}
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


def directions(angles_deg: np.ndarray) -> np.ndarray:
    """Unit vectors (east, north, up) of azimuth and clino in degrees, shape (n, 3)."""
    b, c = np.radians(angles_deg[:, 0]), np.radians(angles_deg[:, 1])
    return np.column_stack([np.cos(c) * np.sin(b), np.cos(c) * np.cos(b), np.sin(c)])


def result_dict(stored: StoredResult, table: ShotTable, *,
                tolerance: float = grouping_.DEFAULT_TOLERANCE) -> dict[str, Any]:
    """A stored result in full: each set, the histogram, per-group errors, flagged shots, plots.

    An imported result (TopoDroid's stored block) has its coefficients and TopoDroid's figures
    only; its per-shot errors are those stored with the shots.
    """
    d = result_summary(stored)
    if not stored.results:
        sets = [_imported_set(c, i, stored.figures) for i, c in enumerate(stored.coefficients())]
        errs = table.error_deg
        ang = table.shots.uncalibrated() if len(table) else np.zeros((0, 3))
        d.update(sets=sets, histogram=histogram(errs[table.shots.status == NORMAL]),
                 groups=[], flagged=[], diagnostics=None, plot_shots=[
                     {"seq": int(table.seq[i]), "group": int(table.shots.groups[i]),
                      "error_deg": _num(errs[i]), "calibrated": False,
                      **dict(zip(("x", "y", "z"), (_num(v) for v in directions(ang[i:i + 1])[0]),
                                 strict=True))}
                     for i in range(len(table)) if table.shots.status[i] == NORMAL])
        return d
    idx, shots = result_shots(stored, table)
    seqs = table.seq[idx]
    first = stored.results[0]
    errs = _mean_errors(stored)
    in_fit = ~np.isnan(errs)
    groups = np.asarray(first.groups)
    per_group = []
    for run in grouping_.runs(groups, in_fit):
        e = errs[run]
        per_group.append({"group": int(groups[run[0]]), "seqs": [int(seqs[i]) for i in run],
                          "mean_error_deg": _num(e.mean()), "max_error_deg": _num(e.max())})
    diag = diagnostics(first, shots, in_fit)
    far = grouping_.far_from_group(shots, tolerance=tolerance)
    outliers = set(first.outliers or ())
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
    vec = directions(ang)
    d.update(
        sets=[_set_dict(r) for r in stored.results],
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
    _, shots = result_shots(stored, table)
    sets = []
    reproduced = True
    for r in stored.results:
        if r.in_sample is not None and r.crossval is not None:
            sets.append({"sensor_set": r.sensor_set, "in_sample": _spread(r.in_sample),
                         "crossval": _spread(r.crossval)})
            continue
        st = dict(r.settings)
        kw: dict[str, Any] = {}
        if r.algorithm == "ml":
            kw = {k: st[k] for k in ("loss", "f_scale", "outlier_threshold") if k in st}
            kw["nonlinear"] = bool(st.get("nonlinear", False))
        if r.algorithm == "min":
            kw = {k: st[k] for k in ("beta", "gamma") if k in st}
        again = distoxcal.calibrate(shots, algorithm=r.algorithm, groups=np.asarray(r.groups),
                                    eps=max(r.eps, 1e-6), max_iterations=max(r.max_iterations, 10),
                                    sensor_set=r.sensor_set, crossval=True, **kw)
        reproduced = reproduced and again.coeff_hex == r.coeff_hex
        sets.append({"sensor_set": r.sensor_set, "in_sample": _spread(again.in_sample),
                     "crossval": _spread(again.crossval)})
    return {"sets": sets, "reproduced": reproduced, "message": None if reproduced else
            "computed again from the same shots, the coefficients differ: the figures are "
            "those of the computation made now"}
