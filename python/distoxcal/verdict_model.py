"""A model too simple: a sensor whose non-linearity a linear calibration cannot follow.

An accelerometer that is not quite linear (Heeb's quadratic G term, ``calibration.md`` 4.1)
leaves a linear calibration errors with a pattern of their own: they grow with the square of
each axis's reading, where noise is the same in every orientation. :func:`nonlinearity` fits
the shots both ways (Heeb's linear and non-linear algorithms, as TopoDroid computes them) and
measures how much of the linear fit's error the three non-linear terms take away, against what
three more unknowns would take away from noise alone (an F ratio: about 1 for noise, in practice
below 1 here because the shots' errors are not independent), and how large the terms the
non-linear fit finds are (the pattern's size in the terms' own direction).

The limit, :data:`NONLINEAR_LIMIT`, lies above every linear instrument here and below the
sensors whose linear calibration is half a degree off (see the README's "The verdict").
Cross-validation was weighed too and does not tell: its excess over the in-sample error is what
the ml fit's bound predicts, about alike for linear and non-linear sensors (BENCHMARKS.md).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from distoxcal.verdict_values import Reason, _median

if TYPE_CHECKING:
    from distoxcal._core import Fit

__all__ = ["NONLINEAR_LIMIT", "NONLINEAR_TERM", "Nonlinearity", "model_reason", "nonlinearity",
           "nonlinearity_of"]

NONLINEAR_LIMIT = 5.0
"""The F ratio above which the non-linear terms explain more than noise could: simulated
linear sensors (noise of 30 and 60 counts, 0.2° pointing) stay under 0.5, the real sets here
under 3.3 (LWB-RR1, 1.5 for distox2-a); a sensor with non-linear terms of 0.01 whose linear
calibration is over 0.5° off comes out at 5.6 and more, one of 0.03 at 15 on average."""


NONLINEAR_TERM = 0.012
"""The largest non-linear term of Heeb's non-linear fit above which the sensor is not linear,
whatever the F ratio: a term on the laser's axis depends on the clino alone, the same for every
roll of a group, so it hardly shows in how a group's shots disagree, but the fit still finds it.
Simulated linear sensors give terms under 0.003, the real DistoX2 sets here under 0.009; the
sensors of non-linear terms of 0.03 whose linear calibration is over 0.5° off with an F ratio
under the limit give 0.014 and 0.015 (seeds 1001 to 1040)."""


WILD_FACTOR = 4.0
"""A shot whose error in the linear fit is over this many times the median shot's is wild and
left out of the test: a non-linear sensor's errors grow smoothly with the orientation, a wild
shot's alone (the median of a good set's errors is about 0.3°, its largest about 1°)."""


@dataclass(frozen=True)
class Nonlinearity:
    """The F ratio of the non-linear terms and the largest term the non-linear fit finds, with
    their limits."""

    ratio: float
    term: float = 0.0
    limit: float = NONLINEAR_LIMIT
    term_limit: float = NONLINEAR_TERM

    @property
    def too_simple(self) -> bool:
        """Whether a linear calibration is a model too simple for these shots."""
        return bool(self.ratio > self.limit or self.term > self.term_limit)


def _sum_sq(d: Fit) -> tuple[float, int]:
    e = np.asarray(d.shot_errors_deg, dtype=np.float64)
    e = e[np.isfinite(e)]
    return float(np.sum(e * e)), len(e)


def nonlinearity_of(linear: Fit, nonlinear: Fit, groups: np.ndarray,
                    status: np.ndarray) -> Nonlinearity | None:
    """The F ratio from a linear and a non-linear fit of the same shots (``_core.fit``'s
    results); None where there are too few shots to tell."""
    lin, n = _sum_sq(linear)
    nl, _ = _sum_sq(nonlinear)
    use = (np.asarray(groups) > 0) & (np.asarray(status) == 0)
    # A set, not np.unique: that imports numpy.ma (some 15 ms of every command's start).
    k = len(set(np.asarray(groups)[use].tolist()))
    # Each shot's error has two degrees of freedom; each group's direction takes two, the
    # calibration 24 and the non-linear terms 3.
    dof = 2 * n - 2 * k - 27
    if dof < 10 or not nl > 0 or not np.isfinite(lin):
        return None
    terms = np.abs(np.asarray(nonlinear.coefficients, dtype=np.float64)[24:27])
    return Nonlinearity(max(lin - nl, 0.0) / 3.0 / (nl / dof),
                        float(np.max(terms)) if np.all(np.isfinite(terms)) else 0.0)


def nonlinearity(raw: np.ndarray, groups: np.ndarray, status: np.ndarray) -> Nonlinearity | None:
    """:func:`nonlinearity_of` the shots' own two Heeb fits."""
    from distoxcal import _core

    try:
        linear = _core.fit(raw, groups, status, algorithm="linear", bound=False)
        # A wild shot (iron, a knock) at full weight bends both fits its own way: shots whose
        # error is over WILD_FACTOR times the median are left out of the test.
        e = np.asarray(linear.shot_errors_deg, dtype=np.float64)
        # verdict_values' median: np.median imports numpy.ma (some 7 ms of every calibrate)
        med = _median(e[np.isfinite(e)]) if np.any(np.isfinite(e)) else 0.0
        wild = np.isfinite(e) & (e > WILD_FACTOR * med)
        if wild.any():
            groups = np.where(wild, 0, groups)
            linear = _core.fit(raw, groups, status, algorithm="linear", bound=False)
        nonlinear = _core.fit(raw, groups, status, algorithm="nonlinear", bound=False)
    except Exception:  # shots that cannot be fitted are judged elsewhere
        return None
    return nonlinearity_of(linear, nonlinear, groups, status)


def model_reason(test: Nonlinearity, accepted: bool | None, why: str) -> Reason:
    """``model-too-simple``: the test failed for a linear calibration. ``accepted`` and
    ``why`` are what the instrument registry says of non-linear terms (None: no instrument)."""
    head = (f"The calibration's errors follow the pattern a not quite linear accelerometer "
            f"leaves (its non-linear terms take away {test.ratio:.1f} times what noise alone "
            f"would, limit {test.limit:.0f}, and the largest of them is {test.term:.3f}, limit "
            f"{test.term_limit:.3f}), which a linear calibration cannot follow: directions can "
            "be half a degree or more off where the error looks small.")
    if accepted:
        out = (f" This instrument accepts non-linear terms ({why}): compute with --algorithm "
               "nonlinear, or auto, which uses them when this test fails.")
    elif accepted is None:
        out = (" If your instrument accepts non-linear terms (a DistoX2 from firmware 2.3, a "
               "DistoX BLE), name it (--instrument NAME, or --family and --firmware) or give "
               "--allow-nonlinear, and auto uses them; if it does not, ask its maker for a "
               "firmware that does.")
    else:
        out = (f" This instrument cannot use them ({why}): update its firmware to one that "
               "accepts non-linear terms (a DistoX2 from 2.3), then compute again.")
    return Reason("model-too-simple", "doubtful", head + out, test.ratio, test.limit)
