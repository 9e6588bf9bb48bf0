"""The statistics of a guided session's checks: each shot's deviation from its group and from the
session's field, and the limits the session's own scatter sets for them.

A shot's direction is judged against the mean of the rest of its group, in the sense it moved,
against the scatter its orientation and the session's pointing lead one to expect; its |M| and
its G-M angle against the session's medians, beyond the stated floors and the session's robust
spread.
"""

from __future__ import annotations

import math

import numpy as np

from distoxcal.fields import gm_angle
from distoxcal.guidance.design import orientations, unit_vectors
from distoxcal.guidance.values import Problem

__all__ = [
    "ANGLE_K",
    "DOUBLED_ROLL_DEG",
    "FIELD_ANGLE_DEG",
    "FIELD_STRENGTH",
    "MOVED_DEG",
    "MOVED_K",
    "SETTLE_ANGLE",
    "SPREAD_K",
    "direction_noise",
    "laser_units",
    "mahalanobis2",
    "pointing",
    "scatter",
    "scores",
    "settled_limit",
    "settling",
    "shot_limits",
    "with_limit",
]

MOVED_DEG = 2.0
"""Degrees a shot's calibrated direction may lie from the mean of the rest of its group before
it is named as moved. A careful caver's shots of a group scatter by about 0.3 degrees each
(their distance from the others' mean about 0.5), so 2 is beyond any careful pointing; the
smallest move worth repeating, 3 degrees, is 1.5 times the limit (and, judged, about 2.0 to
2.7 degrees off in simulated sessions: a fit with the shot in takes part of its move). At
2.15, a 3 degree move near the vertical, judged at 2.04, went unnamed."""

MOVED_K = 4.8
"""Times the scatter expected of a shot's direction from the rest of its group (the sensors'
noise at its orientation and the session's pointing scatter, see :func:`shot_limits`) beyond which
it is named as moved, where that is above :data:`MOVED_DEG`. The distance has a Rayleigh tail
(a clean shot lies beyond 4.8 times once in 100,000 judgements), and the pointing scatter is
one figure for the session where a caver's azimuth scatters less, on the sphere, than the
clino away from the level. At 4.5 (:data:`SPREAD_K`), clean shots were named as moved 1 to
6% over their limits: over 800 simulated sessions (seeds 0 to 199, the guided benchmark's four
cases) 11 times, against 6 now, with no move missed more, on the seeds 100 to 199 that it
was not tuned on as well."""

DOUBLED_ROLL_DEG = 30.0
"""Two shots of a group closer than this in roll stand for one roll: a roll was skipped or
taken twice. Rolls a quarter turn apart held within +-15 degrees stay 60 apart, and a skipped
roll (two shots within 20 degrees, as the simulated caver makes it) measures up to a degree
or so more than it was turned: at 20 such a skip of 19.5 degrees went unnamed."""

FIELD_STRENGTH = 0.012
"""Relative deviation of a shot's calibrated |M| from the session's median beyond which the
shot is named as near iron: the sensors' noise alone keeps |M| within about 0.2% per shot
(under 1% in every simulated clean session), iron moves it by percents."""

FIELD_ANGLE_DEG = 0.8
"""Degrees a shot's calibrated angle between G and M may lie from the median before it is
named as near iron: the noise alone scatters it by about 0.2 degrees per shot (0.21 to 0.23
as judged, against a fit without the shot), and the smallest fault worth repeating, 1 degree,
is 5 of those. Measured over 100 simulated sessions with mistakes: of 7,600 judgements of
clean shots none lay beyond the limit this floor sets, and of the 19 angle faults of 1 to 1.7
degrees that a floor of 0.7 with limits widened more (4.5 times the spread, 1.2 times the
bound) let through, 16 lie beyond it."""

ANGLE_K = 3.5
"""Times the session's robust spread of the G-M angle beyond which the angle limit rises above
its floor: the spread of an instrument noisier than the simulated one. Lower than
:data:`SPREAD_K`, since the angle's faults are only about 5 times its noise."""

SPREAD_K = 4.5
"""A shot is named near iron when its |M| lies this many times the session's own robust
scatter away (and beyond the stated floor): at 4.5 standard deviations a clean shot is named
about once in 20,000. A direction's distance has a Rayleigh tail (once in 25,000 at 4.5) and
its own factor, :data:`MOVED_K`; the G-M angle has :data:`ANGLE_K`."""


def laser_units(cal: np.ndarray) -> np.ndarray:
    """The laser directions of calibrated readings as unit vectors (north, east, up)."""
    o = orientations(cal)
    return unit_vectors(o["azimuth"], o["clino"])


def scores(cal: np.ndarray, groups: np.ndarray, keep: np.ndarray, bound_rms_deg: float = 0.0,
            *, limits: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                             tuple[np.ndarray, float, float]]:
    """Each shot's deviation over its limit (the largest of the three), the three (degrees off
    its group's other kept shots, |M| against the kept shots' median, G-M angle against
    theirs) and the limits (the moved one shot by shot, see :func:`shot_limits`). Without
    ``limits`` (a refit that only measures), the scores and limits are left at zero and one."""
    mag = np.linalg.norm(cal[:, 3:6], axis=1)
    ang = gm_angle(cal)
    dev_m = mag / np.median(mag[keep]) - 1
    dev_a = ang - np.median(ang[keep])
    units = laser_units(cal)
    # Each shot against the sum of its group's other kept shots, all groups at once.
    _, member = np.unique(groups, return_inverse=True)
    kf = keep.astype(np.float64)
    total = np.zeros((int(member.max()) + 1 if len(member) else 0, 3))
    np.add.at(total, member, units * kf[:, None])
    count = np.bincount(member, weights=kf, minlength=len(total))
    rest = total[member] - units * kf[:, None]
    others = count[member] - kf
    # With one other shot, which of the two moved is not known.
    valid = others >= 2
    norm = np.linalg.norm(rest, axis=1)
    hat = rest / np.where(valid & (norm > 0), norm, 1.0)[:, None]
    cos = np.einsum("ij,ij->i", units, hat)
    moved = np.where(valid, np.degrees(np.arccos(np.clip(cos, -1, 1))), 0.0)
    if not limits:
        return np.zeros(len(cal)), moved, dev_m, dev_a, (np.ones(len(cal)), 1.0, 1.0)
    # The deviation across (horizontal) and along the vertical circle of the others' mean,
    # each against the scatter the shot's orientation leads one to expect (see shot_limits).
    across = np.cross(np.array([0.0, 0.0, 1.0]), hat)
    an = np.linalg.norm(across, axis=1)
    across = np.where((an > 1e-9)[:, None], across / np.where(an > 1e-9, an, 1.0)[:, None],
                      np.array([0.0, 1.0, 0.0]))
    up = np.cross(hat, across)
    dev = units - hat
    d_h = np.degrees(np.einsum("ij,ij->i", dev, across))
    d_v = np.degrees(np.einsum("ij,ij->i", dev, up))
    lim = shot_limits(cal, across, up, d_h, d_v, valid, others, moved, dev_m, dev_a, keep,
                  bound_rms_deg)
    # Only the farthest shot of a group can have moved: the others lie off by its echo (their
    # rest's mean carries it), in the opposite sense.
    far = np.zeros(len(total))
    np.maximum.at(far, member, np.where(keep, moved, 0.0))
    own = np.where(moved >= far[member], moved, 0.0)
    score = np.maximum(np.maximum(np.abs(dev_m) / lim[1], np.abs(dev_a) / lim[2]),
                       own / lim[0])
    return score, moved, dev_m, dev_a, lim


def direction_noise(cal: np.ndarray, across: np.ndarray, up: np.ndarray, sigma_g: float,
                     sigma_m: float) -> np.ndarray:
    """Each shot's covariance (degrees squared, across and along the vertical circle) of its
    calibrated direction under sensor noise of ``sigma_g`` and ``sigma_m`` (unit fields) on
    every axis: the calibrated readings nudged axis by axis. Isotropic noise in the instrument
    stays isotropic as it turns, so the covariance depends on the orientation, not the roll
    (the azimuth of a level shot at a steep dip scatters several times its clino)."""
    n = len(cal)
    eps = 1e-5
    stack = np.repeat(cal[None], 7, axis=0)
    for k in range(6):
        stack[k + 1, :, k] += eps
    u = laser_units(stack.reshape(-1, 6)).reshape(7, n, 3)
    jac = (u[1:] - u[0]) / eps  # (6, n, 3): radians per unit of each axis
    jh = np.einsum("kni,ni->kn", jac, across)
    jv = np.einsum("kni,ni->kn", jac, up)
    s2 = np.array([sigma_g] * 3 + [sigma_m] * 3)[:, None] ** 2
    rad2 = math.degrees(1.0) ** 2
    cov: np.ndarray = np.stack([np.sum(s2 * jh * jh, axis=0), np.sum(s2 * jh * jv, axis=0),
                                np.sum(s2 * jv * jv, axis=0)], axis=1) * rad2
    return cov


def scatter(cov: np.ndarray, inflate: np.ndarray, pointing: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The covariance (across-across, across-along, along-along) of each shot's deviation from
    its group's other shots: the sensors' (``cov``) plus the pointing scatter, both times
    ``inflate`` (one plus one over the number of others)."""
    p2 = pointing * pointing
    return (cov[:, 0] + p2) * inflate, cov[:, 1] * inflate, (cov[:, 2] + p2) * inflate


def mahalanobis2(v: tuple[np.ndarray, np.ndarray, np.ndarray], x: np.ndarray,
                  y: np.ndarray) -> np.ndarray:
    """The squared Mahalanobis length of each (x, y) under its 2 x 2 covariance ``v``."""
    a, b, c = v
    m2: np.ndarray = (c * x ** 2 - 2 * b * x * y + a * y ** 2) / np.maximum(a * c - b * b, 1e-12)
    return m2


def pointing(d_h: np.ndarray, d_v: np.ndarray, cov: np.ndarray, inflate: np.ndarray) -> float:
    """The pointing scatter (degrees, per axis) that makes the median of the shots' squared
    Mahalanobis distances that of a 2-D normal's (2 ln 2): robust to the few shots that moved.
    0 when the sensors' noise alone explains the scatter."""
    def median_m2(p: float) -> float:
        return float(np.median(mahalanobis2(scatter(cov, inflate, p), d_h, d_v)))
    target = 2 * math.log(2)
    if len(d_h) == 0 or median_m2(0.0) <= target:
        return 0.0
    lo, hi = 0.0, 5.0
    for _ in range(14):  # to 0.0003 degrees
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if median_m2(mid) > target else (lo, mid)
    return hi


def shot_limits(cal: np.ndarray, across: np.ndarray, up: np.ndarray, d_h: np.ndarray,
            d_v: np.ndarray, valid: np.ndarray, others: np.ndarray, moved: np.ndarray,
            dev_m: np.ndarray, dev_a: np.ndarray, keep: np.ndarray, bound_rms_deg: float = 0.0
            ) -> tuple[np.ndarray, float, float]:
    """The limits of a session: each at least its stated floor, and wider where the session's
    own shots scatter more (a loose early calibration, a noisy instrument, a shaky hand). The
    field limits are :data:`SPREAD_K` times the robust spread of |M| and :data:`ANGLE_K` times
    that of the G-M angle. The moved limit is each shot's own: :data:`MOVED_K` times the
    scatter expected in the sense it moved, from the sensors' noise (the spreads of |M| and of
    the angle give it) carried to its direction at its orientation, plus the pointing scatter
    the session's shots show."""
    s_m = 1.4826 * float(np.median(np.abs(dev_m[keep])))
    s_a = 1.4826 * float(np.median(np.abs(dev_a[keep])))
    # |M| scatters by the magnetometer's noise along M; the G-M angle by both sensors' across.
    sigma_m = s_m
    sigma_g = math.sqrt(max(math.radians(s_a) ** 2 - s_m ** 2, (0.5 * math.radians(s_a)) ** 2))
    cov = direction_noise(cal, across, up, sigma_g, sigma_m)
    inflate = 1.0 + 1.0 / np.maximum(others, 1.0)
    use = keep & valid & (moved > 0)
    p = pointing(d_h[use], d_v[use], cov[use], inflate[use]) if use.sum() >= 6 else 0.0
    u = np.hypot(d_h, d_v)
    uh = np.divide(d_h, u, out=np.zeros_like(u), where=u > 0)
    uv = np.divide(d_v, u, out=np.ones_like(u), where=u > 0)
    # The scatter in the sense of each shot's deviation: 1 / sqrt(u' V^-1 u).
    sense = 1.0 / np.sqrt(np.maximum(mahalanobis2(scatter(cov, inflate, p), uh, uv), 1e-12))
    sense = np.where(use.sum() >= 6, sense, 0.0)
    return (np.hypot(np.maximum(MOVED_DEG, MOVED_K * sense), settling("moved", bound_rms_deg)),
            math.hypot(max(FIELD_STRENGTH, SPREAD_K * s_m),
                       settling("iron-field", bound_rms_deg)),
            math.hypot(max(FIELD_ANGLE_DEG, ANGLE_K * s_a),
                       settling("iron-angle", bound_rms_deg)))


SETTLE_ANGLE = 0.5
"""A shot's G-M angle judged under a calibration of the others carries that calibration's
error at the shot's orientation, about 0.4 times the running bound's RMS (measured in
simulated clean sessions, the fitted angles against the true ones: 0.13 degrees at the fit's
start, bound 0.35, and 0.07 at 56 shots, bound 0.16); the session's spread of the angle
already carries part of it, so the limit is widened in quadrature by half the bound."""


def settling(code: str, bound_rms_deg: float) -> float:
    """What the running fit's own uncertainty (its bound's RMS, degrees) adds to a problem's
    limit, in the limit's unit: only the G-M angle's is widened. The |M| limit is not: the
    robust spread of the session already carries most of it, and widening it too lost small
    iron mistakes in simulated sessions. Nor is the moved one: in simulated sessions a clean
    shot's distance from its group, over the scatter expected (:func:`shot_limits`), is the same
    under a loose early fit (bound 0.35 to 0.7 degrees) as under a settled one (below 0.25),
    since the pointing scatter measured from the session's shots carries the fit's error too;
    widened by twice the bound, a 3 degree move was missed at the fit's start."""
    return SETTLE_ANGLE * bound_rms_deg if code == "iron-angle" else 0.0


def settled_limit(p: Problem, bound_rms_deg: float) -> float:
    """A problem's limit widened in quadrature by the running fit's own uncertainty."""
    return math.hypot(p.limit, settling(p.code, bound_rms_deg))


def with_limit(p: Problem, bound_rms_deg: float) -> Problem:
    """The problem with its limit widened by the running fit's uncertainty (as judged)."""
    if settling(p.code, bound_rms_deg) == 0.0:
        return p
    return Problem(p.code, p.shots, p.text, p.value,
                   round(settled_limit(p, bound_rms_deg), 4))
