"""The guided session's fits: a quick one of the raw counts that judges each suspect shot, and
the running maximum-likelihood calibration with its Cramér-Rao bound.

The bound is the verdict's design bound (:func:`distoxcal.verdict.design_bound`, per unit of
noise, RMS and worst over the sphere) times the noise the running maximum-likelihood fit
estimates from the shots themselves (its sensor noise, pointing scatter included).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from distoxcal.calibrate import fit_coefficients
from distoxcal.coefficients import Coefficients
from distoxcal.errors import DistoxcalError
from distoxcal.guidance.values import FitStatus
from distoxcal.shots import Shots

__all__ = ["FIT_FROM", "bound_point", "quick_refit", "running_fit"]

FIT_FROM = 16
"""Shots from which the running calibration is fitted (four groups of four): with fewer, the
24 coefficients are not determined and the raw readings serve."""


def quick_refit(raw: np.ndarray, groups: np.ndarray, held: set[int]) -> Coefficients | None:
    """A quick fit of the shots not held out: Heeb's linear one, or where that is not
    determined (the first groups), the maximum-likelihood one; None when neither is."""
    status = np.zeros(len(raw), dtype=np.int8)
    for i in held:
        status[i] = 1
    for algorithm in ("linear", "ml"):
        try:
            c, converged = fit_coefficients(raw, groups, status, algorithm=algorithm)
        except (DistoxcalError, ValueError):
            continue
        if np.all(np.isfinite(c.vector)) and np.linalg.cond(c.aG) < 1e3 and \
                np.linalg.cond(c.aM) < 1e3 and converged:
            return c
    return None


def running_fit(raw: np.ndarray, groups: np.ndarray, held: set[int]) -> FitStatus | None:
    """The running calibration of the shots not held out, and its bound."""
    from distoxcal.calibrate import calibrate
    from distoxcal.verdict import design_bound

    status = np.zeros(len(raw), dtype=np.int8)
    for i in held:
        status[i] = 1
    shots = Shots.from_arrays(raw, groups=groups, status=status)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = calibrate(shots, algorithm="ml", crossval=False)
    except (DistoxcalError, np.linalg.LinAlgError, ValueError):
        return None
    if r.ml is None or r.ml.sigma_g is None or r.ml.sigma_m is None or r.verdict is None:
        return None
    c = r.coefficients
    if not np.all(np.isfinite(c.vector)):
        return None
    # The verdict's bound: the worse of the raw and the calibrated orientations' (a fit that
    # wandered cannot make the design look better), computed once.
    b = r.verdict.design or design_bound(shots, groups, r)
    gain_g = abs(float(np.linalg.det(c.aG))) ** (1 / 3)
    gain_m = abs(float(np.linalg.det(c.aM))) ** (1 / 3)
    # The bound is per unit of noise on readings of unit fields: the fit's noise in counts
    # times the calibration's gain over the counts of a unit field.
    sigma = math.sqrt(((r.ml.sigma_g * gain_g) ** 2 + (r.ml.sigma_m * gain_m) ** 2) / 2) \
        / 24000.0
    return FitStatus(r.algorithm, r.figures.delta_deg, sigma,
                     math.degrees(b.rms * sigma), math.degrees(b.worst * sigma), b.ratio,
                     r.verdict, c, math.degrees(b.rms_upper(0.95) * sigma))


def bound_point(n: int, fit: FitStatus) -> tuple[int, float, float, float]:
    """A point of the bound's curve: shots, worst direction, RMS and the RMS's 95% limit."""
    return (n, fit.bound_worst_deg, fit.bound_rms_deg, fit.bound_rms95_deg)
