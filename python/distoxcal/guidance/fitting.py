"""The guided session's fits: a quick one of the raw counts that judges each suspect shot, and
the running maximum-likelihood calibration with its Cramér-Rao bound.

The bound is the verdict's design bound (:func:`distoxcal.verdict.design_bound`, per unit of
noise, RMS and worst over the sphere) times the noise the running maximum-likelihood fit
estimates from the shots themselves (its sensor noise, pointing scatter included).

The session's model, running and final, is one (:func:`model_options`): robust maximum
likelihood, with Heeb's three non-linear terms wherever the instrument accepts them. Over
simulated DistoX2s with non-linear terms of sd 0.01 per axis (real DistoX2 sets fit up to about
0.009), a linear fit at the stop (some 50 shots) was over a target of 0.3 deg in 4 of 49
sessions that stopped, and the verdict's model test (:mod:`distoxcal.verdict_model`) had seen
none of those 4 (F ratio 0.2 to 0.4 against its limit of 5, largest term 0.002 to 0.011
against 0.012): it needs more shots than the stop to see terms that size, and in 11 of 60
sessions where it did see them the linear running fit's verdict stayed doubtful and the
session never stopped. The non-linear fit of the same shots was within 0.3 in all 60, and on
a linear instrument it costs little (careful cavers: median 0.153 deg against 0.144, the
largest 0.253; seeds 0 to 59, BENCHMARKS.md). Its bound is the larger of the design's and the
fit's own, which counts the three terms more (some 10% at 50 shots).
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import numpy as np

from distoxcal.calibrate import fit_coefficients
from distoxcal.coefficients import Coefficients
from distoxcal.errors import DistoxcalError
from distoxcal.guidance.values import FitStatus
from distoxcal.shots import Shots

__all__ = ["FIT_FROM", "bound_point", "model_options", "quick_refit", "running_fit"]

FIT_FROM = 16
"""Shots from which the running calibration is fitted (four groups of four): with fewer, the
24 coefficients are not determined and the raw readings serve."""


def model_options(nonlinear: bool) -> dict[str, Any]:
    """The options of :func:`distoxcal.calibrate` for a guided session's calibration, the
    running fit's and the final one alike: robust maximum likelihood, with the non-linear terms
    where the instrument accepts them (``nonlinear``; see the module's note)."""
    return {"algorithm": "ml", "nonlinear": bool(nonlinear)}


def quick_refit(raw: np.ndarray, groups: np.ndarray, held: set[int], nonlinear: bool = False
                ) -> Coefficients | None:
    """A quick fit of the shots not held out: Heeb's (with his non-linear terms where the
    instrument accepts them, ``nonlinear``: an instrument's non-linearity left in the fit that
    judges a shot shows as a dip off by orientation), or where that is not determined (the
    first groups) Heeb's linear one, then the maximum-likelihood one; None when none is."""
    status = np.zeros(len(raw), dtype=np.int8)
    for i in held:
        status[i] = 1
    for algorithm in (("nonlinear", "linear", "ml") if nonlinear else ("linear", "ml")):
        try:
            c, converged = fit_coefficients(raw, groups, status, algorithm=algorithm)
        except (DistoxcalError, ValueError):
            continue
        if np.all(np.isfinite(c.vector)) and np.linalg.cond(c.aG) < 1e3 and \
                np.linalg.cond(c.aM) < 1e3 and converged:
            return c
    return None


def running_fit(raw: np.ndarray, groups: np.ndarray, held: set[int], nonlinear: bool = False
                ) -> FitStatus | None:
    """The running calibration of the shots not held out (:func:`model_options`), and its
    bound."""
    from distoxcal.calibrate import calibrate
    from distoxcal.verdict import design_bound

    status = np.zeros(len(raw), dtype=np.int8)
    for i in held:
        status[i] = 1
    shots = Shots.from_arrays(raw, groups=groups, status=status)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            r = calibrate(shots, crossval=False, **model_options(nonlinear))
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
    rms, worst = math.degrees(b.rms * sigma), math.degrees(b.worst * sigma)
    rms95 = math.degrees(b.rms_upper(0.95) * sigma)
    if nonlinear:
        # The design bound counts the 24 linear coefficients; the fit's own bound counts the
        # three terms too: the larger of the two, the 95% limit in proportion.
        own_rms, own_max = r.ml.bound_rms_deg, r.ml.bound_max_deg
        if own_rms is not None and math.isfinite(own_rms) and own_rms > rms > 0:
            rms95 *= own_rms / rms
            rms = own_rms
        if own_max is not None and math.isfinite(own_max):
            worst = max(worst, own_max)
    return FitStatus("ml-nonlinear" if nonlinear else r.algorithm, r.figures.delta_deg, sigma,
                     rms, worst, b.ratio, r.verdict, c, rms95)


def bound_point(n: int, fit: FitStatus) -> tuple[int, float, float, float]:
    """A point of the bound's curve: shots, worst direction, RMS and the RMS's 95% limit."""
    return (n, fit.bound_worst_deg, fit.bound_rms_deg, fit.bound_rms95_deg)
