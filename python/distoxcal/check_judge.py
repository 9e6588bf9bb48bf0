"""The instrument check's arithmetic: each shot's direction and covariance, the two tests, the
field and the likely sensor. :func:`distoxcal.instrument_check.judge_check` is the entry point
and says what the test is."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from distoxcal.check_basis import CheckBasis, reading_jacobian, tangent_basis
from distoxcal.check_stats import (
    chi2_sf_many,
    f_quantile,
    f_sf,
    gls_residuals,
    pointing_posterior,
)
from distoxcal.coefficients import Coefficients
from distoxcal.standard import sensor_frame
from distoxcal.verdict_design import DESIGN_BAD, direction_jacobian, laser
from distoxcal.verdict_field import (
    GROUP_DIP_DEG,
    GROUP_GRAVITY,
    GROUP_STRENGTH,
    NOISE_FACTOR,
    _measures,
)
from distoxcal.verdict_values import Reason, _median

__all__ = ["FIGURES", "SENSOR_P", "Judged", "Prepared", "evaluate",
           "prepare_angles", "prepare_raw"]

SENSOR_P = 0.01
"""Level at which a part of a failed check counts as off, to tell the sensors apart: the clino
part of the roll spread (the magnetometer moves only the azimuth), and the spread of |M|, |G|
or the dip from roll to roll."""


FIGURES = ("score_deg", "predicted_deg", "limit_deg", "roll_spread_rms_deg",
           "roll_spread_predicted_deg", "fore_back_deg", "m_norm_ratio", "g_norm_ratio",
           "dip_change_deg", "roll_spread_statistic", "roll_spread_p", "fore_back_statistic",
           "fore_back_p", "field_spread_p", "m_spread_ratio", "g_spread_ratio",
           "dip_spread_ratio", "azimuth_spread_p", "clino_spread_p", "test_level",
           "pointing_dof")
"""The figures of every check (None where one does not apply): the score (the RMS angle of each
shot to its leg's direction, back shots reversed), what the calibration predicts for it and
about where it fails, the roll spread and the fore/back angle, the field against the
calibration's, each test's statistic and chance under an unchanged instrument, the level each
was judged at and the pointing's degrees of freedom (None: given, so known)."""


@dataclass(frozen=True)
class Prepared:
    """A check's shots under a calibration: directions as shot (north, west, down), how each
    moves with the calibrated readings and with the coefficients, legs, back flags and the
    calibrated fields (None for angles)."""

    u: np.ndarray
    jr: np.ndarray
    jc: np.ndarray
    legs: tuple[str, ...]
    back: np.ndarray
    fields: np.ndarray | None = None


def prepare_raw(raw: np.ndarray, status: np.ndarray, legs: Sequence[str], back: Sequence[bool],
                basis: CheckBasis) -> Prepared:
    """Raw check shots (counts) under the basis's coefficients; deleted shots left out."""
    keep = np.asarray(status) == 0
    f = Coefficients.from_vector(basis.coefficients).apply(np.asarray(raw)[keep])
    g = f[:, :3] / np.linalg.norm(f[:, :3], axis=1, keepdims=True)
    m = f[:, 3:] / np.linalg.norm(f[:, 3:], axis=1, keepdims=True)
    lg = tuple(x for x, k in zip(legs, keep, strict=True) if k)
    bk = np.array([b for b, k in zip(back, keep, strict=True) if k], dtype=bool)
    return Prepared(laser(g, m), reading_jacobian(g, m), direction_jacobian(g, m), lg, bk, f)


def prepare_angles(azimuth: Any, clino: Any, roll: Any, legs: Sequence[str],
                   back: Sequence[bool], basis: CheckBasis) -> Prepared:
    """The instrument's angles (degrees): readings are those of a perfect instrument in the
    calibration's field (its dip), for the Jacobians."""
    az, cl, ro = (np.radians(np.asarray(x, dtype=np.float64)) for x in (azimuth, clino, roll))
    dip = math.radians(basis.dip_deg if math.isfinite(basis.dip_deg) else 60.0)
    g, m = sensor_frame(az, cl, np.nan_to_num(ro), dip)
    return Prepared(laser(g, m), reading_jacobian(g, m), direction_jacobian(g, m),
                    tuple(legs), np.asarray(back, dtype=bool))


@dataclass(frozen=True)
class Judged:
    """What :func:`evaluate` found."""

    reasons: tuple[Reason, ...]
    sensor: str | None
    figures: Mapping[str, float | None]
    legs: tuple[Mapping[str, Any], ...]
    pointing_deg: float | None


def _indicator(index: np.ndarray, k: int) -> np.ndarray:
    """The design matrix (2n, 2k) of one direction (two tangent coordinates) per index."""
    x = np.zeros((2 * len(index), 2 * k))
    rows = np.arange(len(index))
    x[2 * rows, 2 * index] = 1.0
    x[2 * rows + 1, 2 * index + 1] = 1.0
    return x


def _unit(v: np.ndarray) -> np.ndarray:
    out: np.ndarray = v / np.linalg.norm(v, axis=-1, keepdims=True)
    return out


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    out: np.ndarray = np.degrees(np.arccos(np.clip(np.sum(_unit(a) * _unit(b), axis=-1), -1, 1)))
    return out


def _rms(x: np.ndarray) -> float | None:
    return float(np.sqrt(np.mean(np.asarray(x) ** 2))) if len(x) else None


@dataclass
class _Test:
    p: float | None = None  # the chance of so large a statistic under an unchanged instrument
    dof: int = 0
    failed: bool = False


def evaluate(s: Prepared, basis: CheckBasis, *, pointing_deg: float | None,
             alpha: float) -> Judged:
    """The check's reasons, likely sensor, figures and legs (see
    :mod:`distoxcal.instrument_check`)."""
    n = len(s.u)
    sgn = np.where(s.back, -1.0, 1.0)
    v = s.u * sgn[:, None]
    names = list(dict.fromkeys(s.legs))
    li = np.array([names.index(x) for x in s.legs])
    parts = list(dict.fromkeys(zip(s.legs, s.back.tolist(), strict=True)))
    pi = np.array([parts.index(p) for p in zip(s.legs, s.back.tolist(), strict=True)])
    n_leg, n_part = len(names), len(parts)
    d = _unit(np.stack([np.sum(v[li == k], axis=0) for k in range(n_leg)]))
    h, up = tangent_basis(d)
    a = np.stack([h[li], up[li]], axis=1) * sgn[:, None, None]  # (n, 2, 3)
    y = np.einsum("nij,nj->ni", a, s.u).ravel()
    reasons: list[Reason] = []
    figures: dict[str, float | None] = {}
    # The figures any check has, whatever its basis.
    x_leg, x_part = _indicator(li, n_leg), _indicator(pi, n_part)
    hat_leg = x_leg @ np.linalg.pinv(x_leg)
    hat_part = x_part @ np.linalg.pinv(x_part)
    r_leg = (y - hat_leg @ y).reshape(n, 2)
    r_part = (y - hat_part @ y).reshape(n, 2)
    figures["score_deg"] = math.degrees(_rms(np.linalg.norm(r_leg, axis=1)) or 0.0)
    figures["roll_spread_rms_deg"] = math.degrees(_rms(np.linalg.norm(r_part, axis=1)) or 0.0)
    legs_out, fb = [], []
    for k, name in enumerate(names):
        at = li == k
        fwd, bwd = at & ~s.back, at & s.back
        back_deg = None
        if fwd.any() and bwd.any():
            back_deg = float(_angle_deg(np.sum(v[fwd], axis=0), np.sum(v[bwd], axis=0)))
            fb.append(back_deg)
        legs_out.append({
            "leg": name, "forward": int(fwd.sum()), "back": int(bwd.sum()),
            "azimuth_deg": float(np.degrees(np.arctan2(-d[k, 1], d[k, 0])) % 360),
            "clino_deg": float(-np.degrees(np.arcsin(np.clip(d[k, 2], -1, 1)))),
            "spread_rms_deg": math.degrees(
                _rms(np.linalg.norm(r_part[at], axis=1)) or 0.0),
            "fore_back_deg": back_deg})
    figures["fore_back_deg"] = _rms(np.array(fb)) if fb else None
    dof_w, dof_fb = 2 * (n - n_part), 2 * (n_part - n_leg)
    # The covariance of the shots' tangent coordinates.
    p_deg = pointing_deg if pointing_deg is not None else basis.pointing_deg
    usable = math.isfinite(p_deg) and math.isfinite(basis.sigma_g_unit)
    sensor = None
    bounded = basis.cov is not None and basis.bound_ratio <= DESIGN_BAD
    if not bounded or not usable:
        why = basis.why or "its bound is not determined"
        reasons.append(Reason("no-bound", "doubtful",
                              f"This check cannot be scored against the calibration: {why}. "
                              "Recalibrate with a full set of shots (14 directions at 4 rolls) "
                              "to check the instrument against it."))
    fail_level = "fail" if bounded else "doubtful"
    fld = _field(s.fields, basis, pi, n_part, figures)
    k = int(dof_w > 0) + int(dof_fb > 0) + int(fld.spread.p is not None)
    level = alpha / max(k, 1)
    if fld.spread.p is not None:
        fld.spread.failed = fld.spread.p < level
    w_test = fb_test = _Test()
    words: list[str] = []
    if usable:
        p = math.radians(p_deg)
        sig = np.r_[np.full(3, basis.sigma_g_unit), np.full(3, basis.sigma_m_unit)]
        aj = np.einsum("nij,njq->niq", a, s.jr) * sig[None, None, :]  # (n, 2, 6)
        rest = np.zeros((2 * n, 2 * n))  # all but the pointing
        for i in range(n):
            rest[2 * i:2 * i + 2, 2 * i:2 * i + 2] = aj[i] @ aj[i].T
        if basis.cov is not None:
            b = np.einsum("nij,njq->niq", a, s.jc).reshape(2 * n, 24)
            rest += basis.sigma_cal ** 2 * (b @ basis.cov @ b.T)
        cov = rest + p * p * np.eye(2 * n)
        grid, weights, nu = _pointing_grid(basis, pointing_deg, p, cov)
        t_part, t_leg = gls_residuals(rest, y, [x_part, x_leg], grid)
        w_test = _test(t_part, dof_w, weights, level)
        fb_test = _test(t_leg - t_part, dof_fb, weights, level)
        at_p = gls_residuals(rest, y, [x_part, x_leg], np.array([p * p]))
        m_leg = np.eye(2 * n) - hat_leg
        pred2 = float(np.trace(m_leg @ cov @ m_leg.T)) / n
        figures["predicted_deg"] = math.degrees(math.sqrt(pred2))
        if dof_w + dof_fb > 0:
            figures["limit_deg"] = math.degrees(math.sqrt(
                pred2 * f_quantile(1 - alpha, dof_w + dof_fb, nu)))
        figures.update(
            roll_spread_statistic=float(at_p[0][0]) / dof_w if dof_w else None,
            roll_spread_p=w_test.p,
            fore_back_statistic=(float(at_p[1][0] - at_p[0][0]) / dof_fb if dof_fb
                                 else None),
            fore_back_p=fb_test.p, test_level=level, pointing_dof=nu)
        m_part = np.eye(2 * n) - hat_part
        spread_pred = math.degrees(math.sqrt(float(np.trace(m_part @ cov @ m_part.T)) / n))
        figures["roll_spread_predicted_deg"] = spread_pred
        figures["azimuth_spread_p"], figures["clino_spread_p"] = (
            _axis_p(y, rest, pi, n_part, grid, weights, ax) for ax in (0, 1))
        who = ", ".join(f"leg {x}" for x in names)
        if w_test.failed:
            words.append(
                f"The shots of {who} spread {figures['roll_spread_rms_deg']:.2f}° RMS about "
                f"their directions from roll to roll, where this calibration with "
                f"{p_deg:.2f}° of pointing scatter predicts {spread_pred:.2f}°: an unchanged "
                f"instrument spreads so much with chance {w_test.p:.2g} (limit {level:.2g}).")
        if fb_test.failed:
            reasons.append(Reason(
                "fore-back", fail_level,
                f"Forward and back shots of {who} disagree by "
                f"{figures['fore_back_deg'] or 0.0:.2f}° (RMS over legs), more than the "
                f"calibration and the pointing allow: an unchanged instrument disagrees so "
                f"much with chance {fb_test.p:.2g} (limit {level:.2g}).", fb_test.p, level))
    if fld.spread.failed:
        words.append("The field the shots read changes from roll to roll beyond what the "
                     "sensors' noise allows (" + "; ".join(fld.spread_words or ["all three "
                     "measures a little"]) + f"): an unchanged instrument does so with chance "
                     f"{fld.spread.p:.2g} (limit {level:.2g}).")
    if words:
        ps = [t.p for t in (w_test, fld.spread) if t.failed and t.p is not None]
        reasons.append(Reason("roll-spread", fail_level, " ".join(words), min(ps), level))
    if dof_w <= 0 and dof_fb <= 0:
        reasons.append(Reason("few-shots", "doubtful",
                              f"{n} shots, one a leg and direction: nothing to compare. Shoot "
                              "each leg at 4 rolls, forward and back."))
    if fld.shifted:
        reasons.append(Reason(
            "field-anomaly", "doubtful",
            "Against the calibration's field, " + "; ".join(fld.shifted) + ". Away from iron, "
            "with the same battery and holster, check again: a new site changes the dip and "
            "the field's strength, the same for every shot."))
    if s.fields is None:
        reasons.append(Reason("angles-only", "pass",
                              "The instrument gave its angles only (no raw readings), so the "
                              "field was not checked: a battery or holster shows only through "
                              "the directions."))
    roll_failed = w_test.failed or fld.spread.failed
    if roll_failed or fb_test.failed:
        sensor = _sensor(fld.off, figures.get("clino_spread_p"), roll_failed,
                         s.fields is not None)
    for key in FIGURES:  # every check has every figure, None where it does not apply
        figures.setdefault(key, None)
    return Judged(tuple(reasons), sensor, figures, tuple(legs_out),
                  float(p_deg) if math.isfinite(p_deg) else None)


def _pointing_grid(basis: CheckBasis, pointing_deg: float | None, p: float,
                   cov: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """The pointing variances (rad^2) the test integrates over and their weights, and the
    degrees of freedom of an F that approximates it (for the limit in degrees): the one
    given, or the posterior of the calibration's estimate."""
    if pointing_deg is not None or not math.isfinite(basis.pointing_dof):
        return np.array([p * p]), np.array([1.0]), math.inf
    spread2 = math.radians(basis.group_spread_deg) ** 2
    noise2 = math.radians(basis.group_noise_deg) ** 2
    grid, weights = pointing_posterior(spread2, noise2, basis.pointing_weight,
                                       basis.pointing_dof)
    # Satterthwaite: the check's mean variance per axis spreads as the estimate does.
    s2 = float(np.trace(cov)) / len(cov)
    nu = basis.pointing_dof * (s2 * basis.pointing_weight / max(spread2, 1e-300)) ** 2
    return grid, weights, nu


def _test(t: np.ndarray, dof: int, weights: np.ndarray, level: float) -> _Test:
    """The chance of a statistic ``t`` (one per pointing variance) under an unchanged
    instrument, averaged over the pointing's weights."""
    if dof <= 0:
        return _Test()
    p = float(np.sum(weights * chi2_sf_many(t, dof)))
    return _Test(p=p, dof=dof, failed=p < level)


def _axis_p(y: np.ndarray, rest: np.ndarray, pi: np.ndarray, n_part: int, grid: np.ndarray,
            weights: np.ndarray, axis: int) -> float | None:
    """The chance of the within-leg spread of one tangent axis (0 azimuth, 1 clino) under an
    unchanged instrument."""
    rows = np.arange(axis, len(y), 2)
    dof = len(rows) - n_part
    if dof <= 0:
        return None
    x = np.zeros((len(rows), n_part))
    x[np.arange(len(rows)), pi] = 1.0
    (t,) = gls_residuals(rest[np.ix_(rows, rows)], y[rows], [x], grid)
    return _test(t, dof, weights, 1.0).p


@dataclass
class _Field:
    """What the field of a check says: which measures are off (shifted or spread), the
    shift's reason words and the spread test."""

    off: dict[str, bool]
    shifted: list[str]
    spread: _Test
    spread_words: list[str]


def _field(f: np.ndarray | None, basis: CheckBasis, pi: np.ndarray, n_part: int,
           figures: dict[str, float | None]) -> _Field:
    """The field each shot reads against the calibration's: the median's shift (a new site, or
    iron nearby: ``field-anomaly``) and the spread from roll to roll within each leg and
    direction (the sensors: part of ``roll-spread``), with the chance of that spread under an
    unchanged instrument (F, the calibration's per-shot spread over the degrees of freedom its
    fit left)."""
    out = _Field({"m": False, "g": False, "dip": False}, [], _Test(), [])
    for k in ("m_norm_ratio", "g_norm_ratio", "dip_change_deg"):
        figures[k] = None
    if f is None or not math.isfinite(basis.m_norm) or basis.shots < 12:
        return out
    n = len(f)
    mag, dip, grav = _measures(f)
    mag_r, grav_r = _median(mag) / basis.m_norm, _median(grav) / basis.g_norm
    dip_c = _median(dip) - basis.dip_deg
    figures.update(m_norm_ratio=mag_r, g_norm_ratio=grav_r, dip_change_deg=dip_c)
    # The calibration's per-shot spreads, its fit's absorbed degrees of freedom put back (9 of
    # each magnitude's, 4 of the angle's: see check_basis).
    d_mag, d_dip = basis.shots - 9, basis.shots - 4
    sd_m = basis.m_norm_sd / basis.m_norm * math.sqrt((basis.shots - 1) / d_mag)
    sd_g = basis.g_norm_sd / basis.g_norm * math.sqrt((basis.shots - 1) / d_mag)
    sd_d = basis.dip_sd_deg * math.sqrt((basis.shots - 1) / d_dip)
    lim_m = max(GROUP_STRENGTH, NOISE_FACTOR * sd_m / math.sqrt(n))
    lim_g = max(GROUP_GRAVITY, NOISE_FACTOR * sd_g / math.sqrt(n))
    lim_d = max(GROUP_DIP_DEG, NOISE_FACTOR * sd_d / math.sqrt(n))
    if abs(mag_r - 1) > lim_m:
        out.shifted.append(f"the magnetic field reads {abs(mag_r - 1):.1%} "
                           f"{'stronger' if mag_r > 1 else 'weaker'} (limit {lim_m:.1%})")
    if abs(dip_c) > lim_d:
        out.shifted.append(f"the dip reads {abs(dip_c):.1f}° "
                           f"{'steeper' if dip_c > 0 else 'shallower'} (limit {lim_d:.2f}°)")
    if abs(grav_r - 1) > lim_g:
        out.shifted.append(f"gravity reads {abs(grav_r - 1):.1%} off (limit {lim_g:.1%}): the "
                           "accelerometer changed")
    out.off.update(m=abs(mag_r - 1) > lim_m, g=abs(grav_r - 1) > lim_g, dip=abs(dip_c) > lim_d)
    dof = n - n_part
    if dof <= 0 or not min(sd_m, sd_g, sd_d) > 0:
        return out
    sums = []
    for name, x, sd0, d0 in (("m", mag / _median(mag), sd_m, d_mag),
                             ("g", grav / _median(grav), sd_g, d_mag),
                             ("dip", dip, sd_d, d_dip)):
        means = np.bincount(pi, weights=x, minlength=n_part) / np.bincount(pi, minlength=n_part)
        ss = float(np.sum((x - means[pi]) ** 2)) / sd0 ** 2
        ratio = math.sqrt(ss / dof)
        figures[f"{name}_spread_ratio"] = ratio
        p_one = f_sf(ss / dof, dof, d0)
        if p_one < SENSOR_P:
            out.off[name] = True
        sums.append(ss)
        if p_one < SENSOR_P:
            what = {"m": "the field's strength", "g": "gravity", "dip": "the dip"}[name]
            out.spread_words.append(f"{what} varies {ratio:.1f} times as much as in the "
                                    "calibration")
    # The three are about independent (radial noise of each sensor, and across it).
    p = f_sf(sum(sums) / (3 * dof), 3 * dof, d_mag)
    figures["field_spread_p"] = p
    out.spread = _Test(p=p, dof=3 * dof)
    return out


def _sensor(off: Mapping[str, bool], clino_p: float | None, roll_failed: bool,
            raw: bool) -> str | None:
    """The likely sensor of a failed check: the field names the magnetometer (|M|) or the
    accelerometer (|G|, or the dip alone: the accelerometer turned against the magnetometer,
    whose own changes move |M| too); else the clino tells the laser from the magnetometer,
    which moves only the azimuth."""
    clino_off = clino_p is not None and clino_p < SENSOR_P
    if off["m"]:
        return "magnetometer"
    if off["g"] or off["dip"]:
        return "accelerometer"
    if not roll_failed or clino_off:
        return "laser" if raw else None
    return "magnetometer"
