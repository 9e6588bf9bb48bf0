"""The instrument check's statistics: chi-square and F tails and quantiles (scipy-free), and the
generalised least-squares residual its tests are made of.

The check's statistics are quadratic forms of Gaussian errors: chi-square where every variance
is known, and F where the pointing scatter is estimated from the calibration's groups (the
estimate's own degrees of freedom in the denominator). The incomplete gamma and beta functions
are evaluated by their series and continued fractions (Abramowitz and Stegun 6.5.29, 6.5.31,
26.5.8), to about 1e-12; quantiles by bisection on the tail.

>>> round(chi2_quantile(0.99, 2), 6), round(f_quantile(0.99, 6, math.inf), 6)
(9.21034, 2.801982)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np

__all__ = ["chi2_quantile", "chi2_sf", "chi2_sf_even", "chi2_sf_many", "f_quantile", "f_sf",
           "gls_residual", "gls_residuals", "pointing_posterior"]

_EPS = 1e-15
_TINY = 1e-300


def _gamma_p(a: float, x: float) -> float:
    """The regularized lower incomplete gamma function P(a, x)."""
    if x <= 0:
        return 0.0
    if math.isinf(x):
        return 1.0
    log_front = a * math.log(x) - x - math.lgamma(a)
    if x < a + 1.0:
        term = total = 1.0 / a
        k = a
        for _ in range(10000):
            k += 1.0
            term *= x / k
            total += term
            if abs(term) < abs(total) * _EPS:
                break
        return min(1.0, total * math.exp(log_front))
    return max(0.0, 1.0 - _gamma_q_fraction(a, x, log_front))


def _gamma_q_fraction(a: float, x: float, log_front: float) -> float:
    """Q(a, x) = 1 - P(a, x) by its continued fraction (modified Lentz), for x >= a + 1."""
    b = x + 1.0 - a
    c = 1.0 / _TINY
    d = 1.0 / b
    h = d
    for i in range(1, 10000):
        an = -i * (i - a)
        b += 2.0
        d = an * d + b
        d = _TINY if abs(d) < _TINY else d
        c = b + an / c
        c = _TINY if abs(c) < _TINY else c
        d = 1.0 / d
        step = d * c
        h *= step
        if abs(step - 1.0) < _EPS:
            break
    return math.exp(log_front) * h


def _beta_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of the incomplete beta function (modified Lentz)."""
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c = 1.0
    d = 1.0 - qab * x / qap
    d = _TINY if abs(d) < _TINY else d
    d = 1.0 / d
    h = d
    for m in range(1, 10000):
        m2 = 2 * m
        aa = m * (b - m) * x / ((qam + m2) * (a + m2))
        d = 1.0 + aa * d
        d = _TINY if abs(d) < _TINY else d
        c = 1.0 + aa / c
        c = _TINY if abs(c) < _TINY else c
        d = 1.0 / d
        h *= d * c
        aa = -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2))
        d = 1.0 + aa * d
        d = _TINY if abs(d) < _TINY else d
        c = 1.0 + aa / c
        c = _TINY if abs(c) < _TINY else c
        d = 1.0 / d
        step = d * c
        h *= step
        if abs(step - 1.0) < _EPS:
            break
    return h


def _beta_i(a: float, b: float, x: float) -> float:
    """The regularized incomplete beta function I_x(a, b)."""
    if x <= 0:
        return 0.0
    if x >= 1:
        return 1.0
    log_front = (math.lgamma(a + b) - math.lgamma(a) - math.lgamma(b) + a * math.log(x)
                 + b * math.log1p(-x))
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _beta_fraction(a, b, x) / a
    return 1.0 - math.exp(log_front) * _beta_fraction(b, a, 1.0 - x) / b


def chi2_sf(x: float, dof: float) -> float:
    """The chance that a chi-square of ``dof`` degrees of freedom exceeds ``x``."""
    if x <= 0:
        return 1.0
    a, half = dof / 2.0, x / 2.0
    if half >= a + 1.0:
        return _gamma_q_fraction(a, half, a * math.log(half) - half - math.lgamma(a))
    return 1.0 - _gamma_p(a, half)


def f_sf(x: float, d1: float, d2: float) -> float:
    """The chance that an F of ``d1`` and ``d2`` degrees of freedom exceeds ``x`` (``d2``
    infinite: a chi-square of ``d1`` over ``d1``)."""
    if x <= 0:
        return 1.0
    if math.isinf(d2):
        return chi2_sf(d1 * x, d1)
    # P(F > x) = I_{d2 / (d2 + d1 x)}(d2 / 2, d1 / 2).
    return _beta_i(d2 / 2.0, d1 / 2.0, d2 / (d2 + d1 * x))


def _quantile(q: float, f: Callable[[float], float]) -> float:
    if not 0.0 < q < 1.0:
        raise ValueError(f"q={q!r}: expected a probability strictly between 0 and 1")
    tail = 1.0 - q
    lo, hi = 0.0, 1.0
    while f(hi) > tail:
        lo, hi = hi, hi * 2.0
        if hi > 1e12:
            return math.inf
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > tail:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-13 * hi:
            break
    return 0.5 * (lo + hi)


def chi2_quantile(q: float, dof: float) -> float:
    """The ``q`` quantile of a chi-square of ``dof`` degrees of freedom."""
    return _quantile(q, lambda x: chi2_sf(x, dof))


def f_quantile(q: float, d1: float, d2: float) -> float:
    """The ``q`` quantile of an F of ``d1`` and ``d2`` degrees of freedom (``d2`` infinite:
    a chi-square's over ``d1``)."""
    return _quantile(q, lambda x: f_sf(x, d1, d2))


def gls_residual(y: np.ndarray, w: np.ndarray, x: np.ndarray) -> float:
    """The generalised least-squares residual ``min_b (y - x b)' w (y - x b)`` of ``y`` against
    the columns of ``x`` with weight (inverse covariance) ``w``."""
    wy = w @ y
    if x.shape[1] == 0:
        return float(y @ wy)
    wx = w @ x
    b = np.linalg.lstsq(x.T @ wx, x.T @ wy, rcond=None)[0]
    r = y - x @ b
    return float(r @ (w @ r))


def chi2_sf_even(x: np.ndarray, dof: int) -> np.ndarray:
    """:func:`chi2_sf` of many values at once, for an even ``dof``: ``exp(-x/2)`` times the sum
    of ``(x/2)^j / j!`` for j below ``dof / 2``."""
    half = np.maximum(np.asarray(x, dtype=np.float64), 0.0) / 2.0
    j = np.arange(dof // 2, dtype=np.float64)
    lgam = np.array([math.lgamma(v + 1.0) for v in j])
    with np.errstate(divide="ignore", invalid="ignore"):
        logs = j * np.log(half)[..., None] - lgam - half[..., None]
    logs[..., 0] = -half  # 0 * log(0) is 0: the first term is exp(-x/2)
    out: np.ndarray = np.sum(np.exp(logs), axis=-1)
    return out


def chi2_sf_many(x: np.ndarray, dof: int) -> np.ndarray:
    """:func:`chi2_sf` of many values at once."""
    if dof % 2 == 0:
        return chi2_sf_even(x, dof)
    return np.array([chi2_sf(float(v), dof) for v in np.ravel(x)])


def pointing_posterior(spread2: float, noise2: float, weight: float, dof: float, *,
                       points: int = 160) -> tuple[np.ndarray, np.ndarray]:
    """Pointing variances on a grid and their posterior weights (summing to 1), given the
    groups' per-axis spread ``spread2`` (an estimate of ``weight * p2 + noise2`` with ``dof``
    degrees of freedom, a scaled chi-square) under the prior ``1 / (weight * p2 + noise2)``: the
    reference prior of a variance, under which a plain variance gives back the F test."""
    e_hi = spread2 * dof / chi2_quantile(1e-7, dof)
    hi = max((e_hi - noise2) / weight, 1e-12)
    p2 = np.linspace(0.0, hi, points)
    e = np.maximum(weight * p2 + noise2, 1e-300)
    logp = -(dof / 2.0 + 1.0) * np.log(e) - dof * spread2 / (2.0 * e)
    w = np.exp(logp - np.max(logp))
    w[0] *= 0.5
    w[-1] *= 0.5
    return p2, w / np.sum(w)


def gls_residuals(c: np.ndarray, y: np.ndarray, designs: Sequence[np.ndarray],
                  extra: np.ndarray) -> list[np.ndarray]:
    """:func:`gls_residual` of ``y`` against each design, for the covariances ``c + e I`` of
    every ``e`` in ``extra`` at once (one eigendecomposition of ``c``): a list of arrays."""
    lam, vec = np.linalg.eigh(c)
    lam = np.maximum(lam, 1e-18 * max(float(lam[-1]), 1e-300))
    yt = vec.T @ y
    w = 1.0 / (lam[None, :] + np.asarray(extra, dtype=np.float64)[:, None])  # (grid, dim)
    total = w @ (yt * yt)
    out = []
    for x in designs:
        if x.shape[1] == 0:
            out.append(total)
            continue
        xt = vec.T @ x
        a = w @ (xt * yt[:, None])                       # (grid, q)
        m = np.einsum("gi,iq,ir->gqr", w, xt, xt)        # (grid, q, q)
        sol = np.linalg.solve(m, a[..., None])[..., 0]
        out.append(total - np.sum(a * sol, axis=1))
    return out
