"""What a calibration predicts for a check: its coefficients, noise, pointing scatter and field.

A check (:mod:`distoxcal.instrument_check`) is judged against the calibration in force. Three
things scatter a check's shots about their leg's direction, and the calibration's own shots
measure each of them:

- the sensors' noise: the calibrated |G|, |M| and G-M angle of the calibration's shots, which
  pointing cannot move, spread only by it (and by what the model does not represent);
- the pointing scatter: the spread of each group's calibrated directions about the group's
  mean, less the share the sensors' noise explains;
- the calibration's own error: the Cramér-Rao covariance of its coefficients
  (:func:`distoxcal.verdict_design.coefficient_covariance`, the design bound's) at the noise
  its shots carried.

>>> import distoxcal
>>> sim = distoxcal.simulate(seed=3, point=0.3)
>>> b = check_basis(distoxcal.calibrate(sim.shots, crossval=False), sim.shots)
>>> b.determined, 0.15 < b.pointing_deg < 0.45
(True, True)
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from distoxcal.coefficients import Coefficients
from distoxcal.verdict_design import (
    DESIGN_BAD,
    _propagation,
    _standard,
    coefficient_covariance,
    laser,
    orientations,
    sane,
)

if TYPE_CHECKING:
    from distoxcal.result import CalibrationResult
    from distoxcal.shots import Shots

__all__ = ["ABSORBED", "POINTING_IN_FIT", "CheckBasis", "check_basis", "reading_jacobian",
           "tangent_basis", "undetermined_basis"]

ABSORBED = 16
"""Degrees of freedom of the pointing scatter in the groups' spread that a calibration's fit
absorbs (bending its coefficients towards the shots): so much smaller is the in-sample spread
than the scatter of new shots. Measured on simulated calibrations of the standard design
(seeds 1000 to 1059, pointing 0.3 and 0.5 deg, isotropic or as ``beyond.md`` 4 draws it):
15 to 18 of the 84. The sensors' noise it does not absorb (the spread it leaves is 1.05 times
the noise's share)."""

POINTING_IN_FIT = 0.2
"""The share of the pointing variance that acts on the fitted coefficients as noise on every
reading would: a pointing error turns G and M together, and the groups' own directions take
most of it up. The calibration error of simulated calibrations at 0.5 deg of pointing (seeds
1000 to 1039) gives 0.16; the beyond.md table (0.111 deg at sensor noise alone, 0.141 with
0.3 deg of pointing) about 0.14."""

_MIN_GROUPS = 4  # groups of two shots or more to measure the pointing scatter


@dataclass(frozen=True)
class CheckBasis:
    """What a calibration predicts for a check of the instrument.

    ``coefficients``: the 27 as :func:`~distoxcal.validation.coefficient_vector` gives them.
    ``sigma_unit``: the sensors' noise per reading of a unit field (the RMS of G's and M's,
    ``sigma_g_unit`` and ``sigma_m_unit``), from the spread of the calibrated |G|, |M| and G-M
    angle. ``pointing_deg``: per-axis standard deviation of the pointing scatter the groups
    showed, the sensors' noise taken out, and ``pointing_dof`` the degrees of freedom of the
    spread it was measured from: ``group_spread_deg`` (per axis, RMS) is ``pointing_weight``
    times the pointing's variance plus ``group_noise_deg`` squared (the sensors' share).
    ``cov``: the 24 x 24 coefficient covariance per unit noise (None where not determined);
    ``sigma_cal`` the noise it is scaled by (the sensors' and the pointing's share). ``m_norm``,
    ``g_norm`` and ``dip_deg``: the calibration's field (means over its shots) with their
    per-shot standard deviations. ``bound_rms_deg``: the RMS direction error over the sphere
    the covariance gives, and ``bound_ratio`` its ratio to the standard design's (above the
    verdict's ``DESIGN_BAD`` the bound counts as not determined). ``determined`` False says why
    not in ``why``.
    """

    coefficients: np.ndarray
    sigma_unit: float
    pointing_deg: float
    pointing_dof: float
    cov: np.ndarray | None
    m_norm: float
    m_norm_sd: float
    dip_deg: float
    dip_sd_deg: float
    bound_rms_deg: float
    determined: bool
    why: str | None = None
    sigma_g_unit: float = math.nan
    sigma_m_unit: float = math.nan
    sigma_cal: float = math.nan
    g_norm: float = math.nan
    g_norm_sd: float = math.nan
    bound_ratio: float = math.inf
    group_noise_deg: float = math.nan
    group_spread_deg: float = math.nan
    pointing_weight: float = math.nan
    shots: int = 0
    groups: int = 0

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (the covariance as nested lists)."""
        d: dict[str, Any] = {}
        for k in self.__dataclass_fields__:
            v = getattr(self, k)
            if k == "coefficients":
                v = [float(x) for x in v]
            elif k == "cov":
                v = None if v is None else v.tolist()
            elif isinstance(v, float):
                v = v if math.isfinite(v) else None
            d[k] = v
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CheckBasis:
        """The basis :meth:`to_dict` gave."""
        kw: dict[str, Any] = {}
        for k, f in cls.__dataclass_fields__.items():
            if k not in d:
                continue
            v = d[k]
            if k == "coefficients":
                v = _frozen(np.asarray(v, dtype=np.float64))
            elif k == "cov":
                v = None if v is None else _frozen(np.asarray(v, dtype=np.float64))
            elif f.type in ("float", "float | None") or isinstance(f.default, float):
                v = math.nan if v is None else float(v)
            kw[k] = v
        return cls(**kw)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CheckBasis):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def tangent_basis(d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors across each direction ``d`` (n, 3, world: north, west, down): one
    level (an azimuth error) and one in the vertical plane (a clino error, + up)."""
    down = np.array([0.0, 0.0, 1.0])
    h = np.cross(down, d)
    norm = np.linalg.norm(h, axis=-1, keepdims=True)
    flat = norm[..., 0] < 1e-9  # straight up or down: any level axis serves
    h = np.where(flat[..., None], np.array([0.0, 1.0, 0.0]), h / np.where(norm > 0, norm, 1.0))
    v = np.cross(h, d)
    return h, v


def reading_jacobian(g: np.ndarray, m: np.ndarray) -> np.ndarray:
    """How each calibrated reading (gx gy gz mx my mz, unit fields) moves the laser direction
    (north, west, down) of shots (n, 3 each): shape (n, 3, 6)."""
    h = 1e-7
    base = laser(g, m)
    out = np.zeros((len(g), 3, 6))
    for q in range(6):
        gq, mq = g.copy(), m.copy()
        if q < 3:
            gq[:, q] += h
        else:
            mq[:, q - 3] += h
        out[:, :, q] = (laser(gq, mq) - base) / h
    return out


def _noise_sd(x: np.ndarray, dof: int) -> float:
    return math.sqrt(float(np.sum(x * x)) / dof) if dof > 0 else math.nan


def undetermined_basis(coefficients: Any, why: str) -> CheckBasis:
    """A basis that cannot score a check, for coefficients whose calibration's shots are not
    at hand (``why`` says so): a check judged against it is ``doubtful`` (``no-bound``)."""
    from distoxcal.validation import coefficient_vector

    return _not_determined(np.asarray(coefficient_vector(coefficients), dtype=np.float64), why)


def _not_determined(c: np.ndarray, why: str, n: int = 0) -> CheckBasis:
    return CheckBasis(_frozen(c.copy()), math.nan, math.nan, math.nan, None, math.nan, math.nan,
                      math.nan, math.nan, math.inf, False, why, shots=n)


def check_basis(result: CalibrationResult | Coefficients | Any, shots: Shots) -> CheckBasis:
    """What ``result`` predicts for a check, from its own ``shots`` (their groups as the fit
    used them, ``result.groups``, and their status; the ml fit's outliers left out).

    ``result`` may also be bare coefficients (a :class:`~distoxcal.coefficients.Coefficients`
    or anything with ``aG bG aM bM nL``, as an imported TopoDroid block): then the shots'
    own groups serve."""
    from distoxcal.validation import coefficient_vector

    vec = np.asarray(coefficient_vector(result), dtype=np.float64)
    c = Coefficients.from_vector(vec)
    if not sane(c.aG, c.aM):
        return _not_determined(vec, "its coefficients are not a working calibration")
    own = getattr(result, "groups", None)
    groups = np.asarray(own if own is not None and len(own) == len(shots) else shots.groups)
    use = (groups > 0) & (np.asarray(shots.status) == 0)
    ml = getattr(result, "ml", None)
    if ml is not None:
        use[list(ml.outliers)] = False
    raw2 = shots.raw2_f64
    second = getattr(result, "sensor_set", 1) == 2
    raw = raw2 if second and raw2 is not None else shots.raw_f64
    f = Coefficients.from_vector(vec).apply(raw[use])
    n = len(f)
    if n < 8 or not np.all(np.isfinite(f)):
        return _not_determined(vec, "too few shots in its fit", n)
    g_len, m_len = np.linalg.norm(f[:, :3], axis=1), np.linalg.norm(f[:, 3:], axis=1)
    g, m = f[:, :3] / g_len[:, None], f[:, 3:] / m_len[:, None]
    dip = np.degrees(np.arcsin(np.clip(np.sum(g * m, axis=1), -1, 1)))
    # The sensors' noise: |G| and |M| are moved by the radial part of each sensor's noise, the
    # G-M angle by one across part of each; the fit absorbs 9 of the first two's degrees of
    # freedom (each sensor's 6 scales and shears and 3 offsets) and 4 of the angle's.
    s_g = _noise_sd(g_len / np.mean(g_len) - 1, n - 9)
    s_m = _noise_sd(m_len / np.mean(m_len) - 1, n - 9)
    s_dip = _noise_sd(np.radians(dip - np.mean(dip)), n - 4)
    # Pooled (the angle's variance is the sum of both sensors'), split as the magnitudes say.
    pooled = (s_g ** 2 * (n - 9) + s_m ** 2 * (n - 9) + s_dip ** 2 * (n - 4)) \
        / (2 * (n - 9) + 2 * (n - 4))
    share = s_g ** 2 / (s_g ** 2 + s_m ** 2) if s_g ** 2 + s_m ** 2 > 0 else 0.5
    var_g, var_m = 2 * pooled * share, 2 * pooled * (1 - share)
    sigma_g, sigma_m = math.sqrt(var_g), math.sqrt(var_m)
    sigma = math.sqrt((var_g + var_m) / 2)
    # The pointing scatter: each group's directions about their mean, less the sensors'
    # noise, over what the fit leaves of it. Its model is beyond.md 4's (azimuth and clino
    # each scattered by p degrees: p cos(clino) and p across the sphere), which errs on the
    # safe side where a caver's scatter is the same across the sphere.
    u = laser(g, m)
    gid = groups[use]
    ks, member, counts = np.unique(gid, return_inverse=True, return_counts=True)
    k_multi = int(np.sum(counts >= 2))
    m_shots = int(np.sum(counts[counts >= 2]))
    jr = reading_jacobian(g, m)
    tr = sigma_g ** 2 * np.sum(jr[:, :, :3] ** 2, axis=(1, 2)) \
        + sigma_m ** 2 * np.sum(jr[:, :, 3:] ** 2, axis=(1, 2))
    cos2 = 1.0 - u[:, 2] ** 2  # cos^2 of each shot's clino
    spread = []
    for j in np.flatnonzero(counts >= 2):
        at = member == j
        mean = np.sum(u[at], axis=0)
        mean /= np.linalg.norm(mean)
        spread.append((float(np.sum(np.arccos(np.clip(u[at] @ mean, -1.0, 1.0)) ** 2)),
                       float(np.mean(tr[at])), float(np.mean(cos2[at])), int(counts[j])))
    sp = np.array(spread).reshape(-1, 4)
    dof = 2 * (m_shots - k_multi) - ABSORBED
    pointing_deg = pointing_dof = group_noise = group_spread = weight = math.nan
    if k_multi >= _MIN_GROUPS and dof > 0:
        free = 2 * (m_shots - k_multi)  # the spread's per-axis terms: each group's shots less one
        keep = sp[:, 3] - 1
        kept = dof / free
        noise = float(np.sum(sp[:, 1] * keep)) / free
        weight = float(np.sum((1.0 + sp[:, 2]) * keep)) * kept / free
        spread2 = float(np.sum(sp[:, 0])) / free
        p2 = max(spread2 - noise, 0.0) / weight
        group_noise, group_spread = math.degrees(math.sqrt(noise)), math.degrees(math.sqrt(spread2))
        pointing_deg = math.degrees(math.sqrt(p2))
        # The spread's degrees of freedom (Satterthwaite): each group's spread along and across
        # the level is a chi-square of its shots less one, of its own variance; the noise's
        # share is itself estimated from the field's spread.
        lam_h = kept * p2 * sp[:, 2] + sp[:, 1] / 2
        lam_v = kept * p2 + sp[:, 1] / 2
        var_ss = 2 * float(np.sum((lam_h ** 2 + lam_v ** 2) * keep)) * kept / free ** 2
        var_noise = 2 * noise ** 2 / (2 * (n - 9) + 2 * (n - 4))
        pointing_dof = 2 * (p2 * weight + noise) ** 2 / (var_ss + var_noise)
    # The calibration's own error.
    az, cl, roll, _ = orientations(f)
    cov = coefficient_covariance(az, cl, roll, member, math.radians(float(np.median(dip))))
    p_rad = math.radians(pointing_deg) if math.isfinite(pointing_deg) else 0.0
    sigma_cal = math.sqrt(sigma ** 2 + POINTING_IN_FIT * p_rad ** 2)
    bound = ratio = math.inf
    if cov is not None:
        cov = _frozen(cov)
        dip_deg = round(float(np.median(dip)), 6)
        jd = _propagation(dip_deg)
        var = np.maximum(np.einsum("nij,jk,nik->n", jd, cov, jd), 0.0)
        rms = math.sqrt(float(np.mean(var)))
        bound = math.degrees(rms * sigma_cal)
        ratio = rms / _standard(float(round(dip_deg)))
    why = None
    if cov is None:
        why = "its shots do not determine every coefficient (its bound is not determined)"
    elif not ratio <= DESIGN_BAD:
        why = (f"its shots pin it down {ratio:.0f} times as poorly as the standard 56 shots "
               "(its bound is not determined)")
    elif not math.isfinite(pointing_deg):
        why = (f"it has {k_multi} groups of two shots or more: too few to measure the pointing "
               f"scatter (give it with --pointing)")
    return CheckBasis(
        coefficients=_frozen(vec.copy()), sigma_unit=sigma, pointing_deg=pointing_deg,
        pointing_dof=pointing_dof, cov=cov, m_norm=float(np.mean(m_len)),
        m_norm_sd=float(np.std(m_len, ddof=1)), dip_deg=float(np.mean(dip)),
        dip_sd_deg=float(np.std(dip, ddof=1)), bound_rms_deg=bound,
        determined=why is None, why=why, bound_ratio=ratio,
        sigma_g_unit=sigma_g, sigma_m_unit=sigma_m, sigma_cal=sigma_cal,
        g_norm=float(np.mean(g_len)), g_norm_sd=float(np.std(g_len, ddof=1)),
        group_noise_deg=group_noise, group_spread_deg=group_spread, pointing_weight=weight,
        shots=n,
        groups=len(ks))
