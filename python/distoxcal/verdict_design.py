"""The design bound: how well a design of shots pins a calibration down, against the standard.

The Cramér-Rao bound of the shots' orientations (at a nominal calibration and one unit of noise
on every reading) over that of the standard 14 directions x 4 rolls (:mod:`distoxcal.standard`)
at the same noise and dip. It depends on the design, not on the algorithm, so every result
carries it, and the guided session's stop rule reads its worst orientation.

The engine's bound (``crates/core/src/ml/bound.rs``) cannot serve here: it exists only inside an
ml fit, at that fit's coefficients and estimated noise, and the binding gives it for no other
design, while this ratio is wanted for every algorithm's result and for the standard design at
an equal unit of noise (on noise-free ideal readings the ml fit's noise, and so its bound, is
zero).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from distoxcal.fields import cross
from distoxcal.standard import ROLL_STEP_DEG, ROLLS, STANDARD_DESIGN, sensor_frame
from distoxcal.verdict_values import _median, _num

if TYPE_CHECKING:
    from distoxcal.result import CalibrationResult
    from distoxcal.shots import Shots

__all__ = ["DESIGN_BAD", "DESIGN_DOUBTFUL", "SINGULAR_CONDITION", "DesignBound", "chi2_quantile",
           "coefficient_covariance", "design_bound", "direction_jacobian", "laser",
           "orientations", "sane"]

DESIGN_DOUBTFUL = 2.0
"""The design's predicted direction error (Cramér-Rao bound at equal noise) over that of the
standard 14 directions x 4 rolls, above which the shots do not pin the calibration down well: at
twice the standard's error a calibration needs four times the shots for the same accuracy. The
real sets of 48 and 56 shots here are at 0.99 to 1.22."""

DESIGN_BAD = 10.0
"""The same ratio above which the design is bad: ten times the standard's error is about 1 degree
at the noise of a good DistoX, the error the whole calibration is meant to stay under."""

SINGULAR_CONDITION = 1e3
"""Condition number of a fitted G or M matrix above which it is near singular: a real sensor's
three axes are alike within tens of percent (the real sets here: under 1.2)."""


@dataclass(frozen=True)
class DesignBound:
    """The Cramér-Rao bound of a design of shots: the RMS direction error over the sphere that
    any unbiased calibration of these shots has at least, for a unit of noise, and its ratio to
    that of the standard 14 x 4 design at the same noise and dip (inf: some coefficient is not
    determined at all). ``worst`` is the bound of the worst of the sphere's orientations, for
    the same unit of noise (the guided session's stop rule, :mod:`distoxcal.guidance`)."""

    rms: float
    standard: float
    ratio: float
    worst: float = math.nan
    dof: float = math.nan
    """Effective degrees of freedom of the RMS error's spread from calibration to calibration:
    the RMS error of one calibration is ``rms`` on average, and within :meth:`rms_upper`."""

    def rms_upper(self, q: float = 0.95) -> float:
        """The RMS direction error over the sphere that a calibration of this design stays
        within with probability ``q`` (per unit of noise): ``rms`` on average, more for one."""
        if not math.isfinite(self.rms) or not self.dof > 0:
            return math.inf
        return self.rms * math.sqrt(chi2_quantile(q, self.dof) / self.dof)

    def to_dict(self) -> dict[str, float | None]:
        """A JSON-ready dict."""
        return {"rms": _num(self.rms), "standard": _num(self.standard),
                "ratio": _num(self.ratio), "worst": _num(self.worst), "dof": _num(self.dof)}


def _orientations(gm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Azimuth, clino, roll (radians) of each shot and the dip, from G and M in the device frame."""
    g = gm[:, :3] / np.linalg.norm(gm[:, :3], axis=1, keepdims=True)
    m = gm[:, 3:] / np.linalg.norm(gm[:, 3:], axis=1, keepdims=True)
    w = cross(m, g)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    n = cross(g, w)
    az = np.arctan2(-w[:, 0], n[:, 0])
    cl = -np.arctan2(g[:, 0], np.hypot(n[:, 0], w[:, 0]))
    roll = np.arctan2(g[:, 1], g[:, 2])
    dip = float(np.arcsin(np.clip(_median(np.sum(g * m, axis=1)), -1, 1)))
    return az, cl, roll, dip


def _laser(g: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The laser's direction in the world (north, west, down) from G and M in the device frame."""
    g = g / np.linalg.norm(g, axis=-1, keepdims=True)
    w = cross(m, g)
    w /= np.linalg.norm(w, axis=-1, keepdims=True)
    n = cross(g, w)
    return np.stack([n[..., 0], w[..., 0], g[..., 0]], axis=-1)


def _bound(az: np.ndarray, cl: np.ndarray, roll: np.ndarray, member: np.ndarray,
           dip: float) -> float:
    """RMS direction error bound (radians per unit noise) of shots with these orientations."""
    return _bounds(az, cl, roll, member, dip)[0]


def _bounds(az: np.ndarray, cl: np.ndarray, roll: np.ndarray, member: np.ndarray,
            dip: float) -> tuple[float, float, float]:
    """RMS and worst direction error bound over the sphere (radians per unit noise) of shots
    with these orientations, and the effective degrees of freedom of the RMS error's spread."""
    cov = coefficient_covariance(az, cl, roll, member, dip)
    if cov is None:
        return math.inf, math.inf, math.nan
    jd = _propagation(round(math.degrees(dip), 6))
    var = np.maximum(np.einsum("nij,jk,nik->n", jd, cov, jd), 0.0)
    # The RMS error squared over the sphere is a quadratic form of the coefficients' error,
    # d' A d with A the sphere's mean of jd' jd: a weighted sum of chi-squares whose spread
    # its effective degrees of freedom give (Satterthwaite: tr(M)^2 / tr(M^2), M = cov A).
    m = cov @ _sphere_metric(round(math.degrees(dip), 6))
    tr2 = float(np.trace(m @ m))
    dof = float(np.trace(m)) ** 2 / tr2 if tr2 > 0 else math.nan
    return (float(math.sqrt(float(np.mean(var)))), float(math.sqrt(float(np.max(var)))), dof)


def coefficient_covariance(az: np.ndarray, cl: np.ndarray, roll: np.ndarray,
                           member: np.ndarray, dip: float) -> np.ndarray | None:
    """The Cramér-Rao covariance (24 x 24, per unit noise) of the 24 coefficients of shots
    with these orientations (radians), groups ``member`` (0 to K-1) and dip (radians); None
    where some coefficient is not determined.

    The linear model: raw G = C_G g + c_G and raw M = C_M m + c_M with unit g and m, noise of one
    unit on every reading; unknowns the 24 coefficients and the dip, each group's azimuth and
    clino and each shot's roll (the first shot's roll held: the turn about the laser is free).
    The coefficients are ordered as :func:`direction_jacobian` takes them.
    """
    n = len(az)
    ng = int(member.max()) + 1
    h = 1e-6
    g, m = sensor_frame(az, cl, roll, dip)

    def d(which: str) -> tuple[np.ndarray, np.ndarray]:
        args = {"az": az, "cl": cl, "roll": roll}
        args[which] = args[which] + h
        gp, mp = sensor_frame(args["az"], args["cl"], args["roll"], dip)
        return (gp - g) / h, (mp - m) / h

    _, dm_az = d("az")
    dg_cl, dm_cl = d("cl")
    dg_roll, dm_roll = d("roll")
    _, m_dip = sensor_frame(az, cl, roll, dip + h)
    dm_dip = (m_dip - m) / h
    # Each shot's Jacobian is nonzero in 25 columns of the calibration and dip, 2 of its group
    # (azimuth, clino) and 1 of its own roll: the information is built from these blocks, the
    # roll and then the group unknowns eliminated in closed form (a Schur complement each).
    a = np.zeros((n, 6, 25))
    for k in range(3):
        a[:, k, 3 * k:3 * k + 3] = g            # C_G row k
        a[:, k, 9 + k] = 1.0                    # c_G
        a[:, 3 + k, 12 + 3 * k:15 + 3 * k] = m  # C_M row k
        a[:, 3 + k, 21 + k] = 1.0               # c_M
    a[:, 3:, 24] = dm_dip
    q = np.zeros((n, 6, 2))
    q[:, 3:, 0] = dm_az
    q[:, :3, 1] = dg_cl
    q[:, 3:, 1] = dm_cl
    r = np.concatenate([dg_roll, dm_roll], axis=1)  # (n, 6)
    rr = np.sum(r * r, axis=1)
    rr[0] = np.inf  # the roll gauge: the first shot's roll is held
    ra = np.einsum("ni,nij->nj", r, a) / np.sqrt(rr)[:, None]
    rq = np.einsum("ni,nij->nj", r, q) / np.sqrt(rr)[:, None]
    ra[0], rq[0] = 0.0, 0.0
    flat = a.reshape(-1, 25)
    aa = flat.T @ flat - ra.T @ ra
    aq = np.matmul(a.transpose(0, 2, 1), q) - ra[:, :, None] * rq[:, None, :]
    qq = np.einsum("nia,nib->nab", q, q) - rq[:, :, None] * rq[:, None, :]
    aq_k = np.zeros((ng, 25, 2))
    qq_k = np.zeros((ng, 2, 2))
    np.add.at(aq_k, member, aq)
    np.add.at(qq_k, member, qq)
    try:
        w = np.matmul(aq_k, np.linalg.pinv(qq_k))
        s = aa - np.matmul(w, aq_k.transpose(0, 2, 1)).sum(axis=0)
        cov = np.linalg.inv(s[:24, :24] - np.outer(s[:24, 24], s[24, :24]) / s[24, 24])
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(cov)) or np.linalg.cond(s) > 1e12:
        return None
    return cov


@lru_cache(maxsize=64)
def _sphere_metric(dip_deg: float) -> np.ndarray:
    """The sphere's mean of jd' jd (24 x 24): the RMS direction error squared of a coefficient
    error d is d' A d."""
    jd = _propagation(dip_deg)
    a: np.ndarray = np.einsum("nij,nik->jk", jd, jd) / len(jd)
    a.setflags(write=False)
    return a


def chi2_quantile(q: float, dof: float) -> float:
    """The ``q`` quantile of a chi-square of ``dof`` degrees of freedom (Wilson and Hilferty's
    cube-root normal approximation, within 1% from 3 degrees of freedom on)."""
    from statistics import NormalDist

    z = NormalDist().inv_cdf(q)
    c = 2.0 / (9.0 * dof)
    return dof * max(1.0 - c + z * math.sqrt(c), 0.0) ** 3


@lru_cache(maxsize=64)
def _propagation(dip_deg: float) -> np.ndarray:
    """How the 24 coefficients move the calibrated laser direction of 128 orientations spread
    over the sphere, at the nominal calibration (identity, no offsets): shape (128, 3, 24)."""
    dip = math.radians(dip_deg)
    k = np.arange(128)
    taz = (k * math.pi * (3 - math.sqrt(5))) % (2 * math.pi)
    tcl = np.arcsin(1 - (2 * k + 1) / 128)
    troll = (k * (math.sqrt(2) - 1)) % 1.0 * 2 * math.pi
    tg, tm = sensor_frame(taz, tcl, troll, dip)
    jd = direction_jacobian(tg, tm)
    jd.setflags(write=False)
    return jd


def direction_jacobian(g: np.ndarray, m: np.ndarray) -> np.ndarray:
    """How the 24 coefficients (``coefficient_covariance``'s) move the calibrated laser
    direction (north, west, down) of shots whose calibrated readings are ``g`` and ``m`` (n, 3,
    unit fields): shape (n, 3, 24). A coefficient's error moves the calibrated reading by minus
    its effect."""
    h = 1e-6
    base = _laser(g, m)
    jd = np.zeros((len(g), 3, 24))
    for q in range(24):
        gq, mq = g.copy(), m.copy()
        if q < 9:
            gq[:, q // 3] -= h * g[:, q % 3]
        elif q < 12:
            gq[:, q - 9] -= h
        elif q < 21:
            mq[:, (q - 12) // 3] -= h * m[:, (q - 12) % 3]
        else:
            mq[:, q - 21] -= h
        jd[:, :, q] = (_laser(gq, mq) - base) / h
    return jd


def orientations(gm: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Azimuth, clino, roll (radians) of calibrated shots (n, 6) and their median dip."""
    return _orientations(gm)


def laser(g: np.ndarray, m: np.ndarray) -> np.ndarray:
    """The laser's direction in the world (north, west, down) from G and M in the device
    frame (any shape ending in 3)."""
    return _laser(g, m)


@lru_cache(maxsize=64)
def _standard(dip_deg: float) -> float:
    design = np.repeat(np.radians(np.array(STANDARD_DESIGN)), ROLLS, axis=0)
    roll = np.radians(np.tile(np.arange(ROLLS) * ROLL_STEP_DEG, len(STANDARD_DESIGN)) + 10.0)
    member = np.repeat(np.arange(len(STANDARD_DESIGN)), ROLLS)
    return _bound(design[:, 0], design[:, 1], roll, member, math.radians(dip_deg))


def design_bound(shots: Shots, groups: np.ndarray,
                 result: CalibrationResult | None = None) -> DesignBound:
    """The Cramér-Rao bound of the design of these shots, against the standard design's.

    It depends on the shots' orientations and the noise, not on the algorithm, so every result
    can carry it. The orientations come from the result's calibrated readings when its
    coefficients are sane, else from the raw readings (raw axes are the device's within a few
    degrees, which is plenty for a design). Shots outside the fit (deleted, group <= 0) do not
    count.
    """
    use = (np.asarray(groups) > 0) & (np.asarray(shots.status) == 0)
    raw = shots.raw_f64[use]
    gm = raw / 24000.0
    if result is not None and sane(result.coefficients.aG, result.coefficients.aM):
        gm = result.apply(raw)
    if len(gm) < 4 or not np.all(np.isfinite(gm)):
        return DesignBound(math.inf, math.nan, math.inf, math.inf)
    az, cl, roll, dip = _orientations(gm)
    _, member = np.unique(np.asarray(groups)[use], return_inverse=True)
    dip_deg = round(math.degrees(dip))
    try:
        rms, worst, dof = _bounds(az, cl, roll, member, math.radians(dip_deg))
    except (np.linalg.LinAlgError, FloatingPointError, ValueError):
        rms = worst = math.inf
        dof = math.nan
    std = _standard(float(dip_deg))
    return DesignBound(rms, std, rms / std if math.isfinite(rms) else math.inf, worst, dof)


def sane(a_g: np.ndarray, a_m: np.ndarray) -> bool:
    """Whether fitted G and M matrices are finite and far from singular."""
    return bool(np.all(np.isfinite(a_g)) and np.all(np.isfinite(a_m))
                and np.linalg.cond(a_g) < SINGULAR_CONDITION
                and np.linalg.cond(a_m) < SINGULAR_CONDITION)
