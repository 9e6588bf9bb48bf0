"""The one entry point for computing a calibration."""

from __future__ import annotations

import math
import os
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt

from distoxcal import _core
from distoxcal.axes import Axes, apply_axes, parse_optional
from distoxcal.errors import DistoxcalError, DistoxcalWarning, OptionError
from distoxcal.result import CalibrationResult
from distoxcal.shots import Shots
from distoxcal.verdict import fit_reasons, judge

__all__ = [
    "ALGORITHMS",
    "FAMILIES",
    "LOSSES",
    "POLICIES",
    "calibrate",
    "cross_validate",
    "nonlinear_allowed",
    "resolve_groups",
]

ALGORITHMS = ("auto", "linear", "nonlinear", "min", "ml")
"""Algorithms :func:`calibrate` offers."""
POLICIES = ("file", "four", "first16")
"""Named grouping policies."""
LOSSES = ("soft_l1", "huber", "cauchy", "linear")
"""Robust losses of the maximum-likelihood fit (scipy's names)."""
FAMILIES = ("a3", "x310", "ble", "cavway", "bric", "sap")
"""Instrument families."""

#: Candidates of ``auto``, simplest first: (name, engine algorithm, non-linear).
_CANDIDATES = (("linear", "linear", False), ("ml", "ml", False),
               ("nonlinear", "nonlinear", True), ("ml-nonlinear", "ml", True))
#: ``auto`` keeps a simpler candidate whose cross-validated RMS is within this factor.
_SIMPLER_WITHIN = 1.02


def resolve_groups(shots: Shots, groups: str | npt.ArrayLike | None) -> tuple[str, np.ndarray]:
    """The grouping's name and the group of every shot, from a policy name or an array.

    ``None`` means the file's groups when any shot has a positive group, else ``"four"``.
    """
    if groups is None:
        groups = "file" if shots.has_groups else "four"
    if isinstance(groups, str):
        if groups not in POLICIES:
            raise OptionError("groups", groups, [*POLICIES, "an array of groups"])
        if groups == "file":
            return "file", shots.groups
        g = _core.assign_groups(shots.raw_f64, shots.groups, shots.status, groups)
        g.setflags(write=False)
        return groups, g
    arr = np.asarray(groups)
    if arr.shape != (len(shots),) or not np.issubdtype(arr.dtype, np.integer):
        raise OptionError("groups", f"array of shape {arr.shape} and dtype {arr.dtype}",
                          f"an integer array of shape ({len(shots)},)")
    arr = np.array(arr, dtype=np.int64)
    arr.setflags(write=False)
    return "custom", arr


def _firmware(firmware: str | tuple[int, ...] | None) -> tuple[int, ...] | None:
    if firmware is None:
        return None
    if isinstance(firmware, tuple):
        return firmware
    try:
        return tuple(int(p) for p in str(firmware).split("."))
    except ValueError:
        raise OptionError("firmware", firmware, "a version such as '2.4'") from None


def nonlinear_allowed(family: str | None, firmware: str | tuple[int, ...] | None = None, *,
                      allow_nonlinear: bool = False) -> tuple[bool, str]:
    """Whether an instrument accepts non-linear terms, and why.

    The DistoX2 (x310) does from firmware 2.3 (compared as a version, not TopoDroid's digit
    test), the DistoX BLE always, the others not. Without a family, only ``allow_nonlinear``
    allows them.
    """
    if family is None:
        return (allow_nonlinear,
                "allowed by allow_nonlinear" if allow_nonlinear
                else "no instrument given (allow_nonlinear allows non-linear terms)")
    if family not in FAMILIES:
        raise OptionError("family", family, FAMILIES)
    fw = _firmware(firmware)
    if family == "ble":
        return True, "the DistoX BLE accepts non-linear terms"
    if family == "x310":
        if fw is None:
            return False, "DistoX2 firmware unknown (2.3 or later accepts non-linear terms)"
        ok = fw >= (2, 3)
        fws = ".".join(map(str, fw))
        return ok, f"DistoX2 firmware {fws} {'accepts' if ok else 'lacks'} non-linear terms"
    return False, f"the {family} family takes linear coefficients only"


def _check_options(algorithm: str, eps: float, max_iterations: int, sensor_set: int,
                   loss: str, f_scale: float, beta: float, gamma: float) -> None:
    if algorithm not in ALGORITHMS:
        raise OptionError("algorithm", algorithm, ALGORITHMS)
    for name, v in (("eps", eps), ("f_scale", f_scale)):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v <= 0:
            raise OptionError(name, v, "a positive number")
    for name, v in (("beta", beta), ("gamma", gamma)):
        if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v) or v < 0:
            raise OptionError(name, v, "a number >= 0")
    if not isinstance(max_iterations, (int, np.integer)) or isinstance(max_iterations, bool) \
            or max_iterations < 1:
        raise OptionError("max_iterations", max_iterations, "a positive integer")
    if sensor_set not in (1, 2):
        raise OptionError("sensor_set", sensor_set, "1 or 2")
    if loss not in LOSSES:
        raise OptionError("loss", loss, LOSSES)


def _engine_kw(shots: Shots, engine: str, nonlinear: bool,
               opts: Mapping[str, Any]) -> dict[str, Any]:
    return {
        "algorithm": engine, "nonlinear": nonlinear, "eps": float(opts["eps"]),
        "max_iterations": int(min(opts["max_iterations"], 2**32 - 1)),
        "beta": float(opts["beta"]), "gamma": float(opts["gamma"]), "loss": opts["loss"],
        "f_scale": float(opts["f_scale"]), "raw2": shots.raw2_f64,
        "outlier_threshold": float(opts["outlier_threshold"]),
        "sensor_set": opts["sensor_set"],
    }


def _spread(d: Mapping[str, Any]) -> dict[str, Any]:
    return {"mean_deg": d["mean_deg"], "rms_deg": d["rms_deg"], "max_deg": d["max_deg"]}


def calibrate(
    shots: Shots | str | os.PathLike[str],
    *,
    algorithm: str = "auto",
    groups: str | npt.ArrayLike | None = None,
    eps: float = 1e-6,
    max_iterations: int = 200,
    sensor_set: int = 1,
    nonlinear: bool = False,
    loss: str = "soft_l1",
    f_scale: float = 3.0,
    outlier_threshold: float = 25.0,
    beta: float = 3.0,
    gamma: float = 0.05,
    family: str | None = None,
    firmware: str | None = None,
    allow_nonlinear: bool = False,
    crossval: bool = False,
    axes: str | Axes | None = None,
    axes2: str | Axes | None = None,
) -> CalibrationResult:
    """Compute a calibration.

    Parameters
    ----------
    shots : Shots or path
        The calibration shots, or a file to :func:`distoxcal.load`.
    algorithm : {"auto", "linear", "nonlinear", "min", "ml"}
        Beat Heeb's linear or non-linear algorithm; TopoDroid's error minimisation ("min");
        robust maximum likelihood ("ml"); or "auto", which picks among linear, non-linear and
        ml by leave-one-group-out error and by what the instrument accepts, and says why.
    groups : {"file", "four", "first16"} or array of int, optional
        The file's groups, TopoDroid's groups of four, PocketTopo's first 16 in fours then one
        group per shot, or one group per shot given. Default: the file's when it has any
        positive group, else ``"four"``.
    eps : float
        Heeb's exit error: the iteration stops when no matrix coefficient moves by more. Below
        1e-6 it is raised to 1e-6 with a warning, as TopoDroid does.
    max_iterations : int
        Heeb's iteration limit; reaching it means not converged. Below 10 it is raised to 10.
    sensor_set : {1, 2}
        Which sensor set to calibrate, on instruments with two.
    nonlinear : bool
        With ``algorithm="ml"``: fit Heeb's quadratic G term too.
    loss : {"soft_l1", "huber", "cauchy", "linear"}
        The maximum-likelihood fit's robust loss; ``f_scale`` is its scale in units of the
        estimated noise.
    f_scale : float
        See ``loss``.
    outlier_threshold : float
        The maximum-likelihood fit names a shot an outlier when the squared normalised residual
        of its G or its M reading (three components) exceeds this.
    beta, gamma : float
        Weights of the min algorithm's G·M and group terms (TopoDroid's defaults).
    family, firmware : str, optional
        The instrument, for ``auto``: non-linear terms only where it accepts them.
    allow_nonlinear : bool
        For ``auto`` without a family: allow non-linear terms.
    crossval : bool
        Also compute the in-sample and leave-one-group-out figures (``beyond.md`` 2).
    axes, axes2 : str or Axes, optional
        A map of the raw axes of the first and the second sensor set, applied before anything
        else, such as ``"gx,-gy,gz,mx,my,mz"`` (see :class:`distoxcal.axes.Axes`). The result's
        ``settings`` record a map that changes something.

    Returns
    -------
    CalibrationResult
        Not converging is a result (``converged`` False), not an error.

    Raises
    ------
    OptionError
        A keyword option has a bad value.
    TooFewShotsError, TooFewGroupedError, SingularMatrixError
        The shots cannot be calibrated.

    Examples
    --------
    >>> import distoxcal
    >>> r = distoxcal.calibrate("tests/data/real/distox2-a.csv", algorithm="linear",
    ...                         groups="four")
    >>> r.iterations, r.converged, round(r.delta_deg, 3)
    (37, True, 0.425)
    >>> r.coeff_hex[:16]
    '5709086e17001dff'

    """
    _check_options(algorithm, eps, max_iterations, sensor_set, loss, f_scale, beta, gamma)
    if not isinstance(outlier_threshold, (int, float)) or not outlier_threshold > 0:
        raise OptionError("outlier_threshold", outlier_threshold, "a positive number")
    ax, ax2 = parse_optional(axes, "axes"), parse_optional(axes2, "axes2")
    if not isinstance(shots, Shots):
        from distoxcal.io import load

        shots = load(shots)
    shots = apply_axes(shots, ax, ax2)
    if sensor_set == 2 and shots.raw2 is None:
        raise OptionError("sensor_set", sensor_set, "1: these shots have one sensor set")
    policy, g = resolve_groups(shots, groups)
    opts = {"eps": eps, "max_iterations": max_iterations, "beta": beta, "gamma": gamma,
            "loss": loss, "f_scale": f_scale, "sensor_set": sensor_set,
            "outlier_threshold": outlier_threshold}
    engine, nl = algorithm, nonlinear and algorithm == "ml"
    if algorithm == "auto":
        engine, nl, d = _choose(shots, g, opts, family, firmware, allow_nonlinear)
    else:
        if algorithm == "nonlinear" and family is not None:
            ok, why = nonlinear_allowed(family, firmware)
            if not ok:
                warnings.warn(f"{why}: the instrument will ignore or misread the non-linear "
                              "terms", DistoxcalWarning, stacklevel=2)
        d = _core.fit(shots.raw_f64, g, shots.status, crossval=crossval,
                      **_engine_kw(shots, engine, nl, opts))
    if d["eps"] != eps:
        warnings.warn(f"eps={eps!r} is below {_core.MIN_EPS}: raised to {d['eps']}",
                      DistoxcalWarning, stacklevel=2)
    if d["max_iterations"] != max_iterations:
        warnings.warn(f"max_iterations={max_iterations!r} is below {_core.MIN_MAX_ITERATIONS}: "
                      f"raised to {d['max_iterations']}", DistoxcalWarning, stacklevel=2)
    if "logo" in d:
        d["in_sample"] = _spread(d["in_sample"])
        d["crossval"] = _spread(d.pop("logo"))
    settings: dict[str, Any] = {"nonlinear": nl or engine == "nonlinear"}
    settings.update({k: str(a) for k, a in (("axes", ax), ("axes2", ax2))
                     if a is not None and not a.is_identity})
    if engine == "ml":
        settings.update(loss=loss, f_scale=float(f_scale),
                        outlier_threshold=float(outlier_threshold))
    if engine == "min":
        settings.update(beta=float(beta), gamma=float(gamma))
    result = CalibrationResult._from_engine(d, algorithm=engine, policy=policy, groups=g,
                                            sensor_set=sensor_set, settings=settings)
    # Every result carries its verdict (distoxcal.verdict): what to trust, and why not.
    object.__setattr__(result, "verdict", judge(shots, result))
    return result


def _choose(shots: Shots, g: np.ndarray, opts: Mapping[str, Any], family: str | None,
            firmware: str | None, allow_nonlinear: bool
            ) -> tuple[str, bool, dict[str, Any]]:
    """``auto``: the candidate with the lowest leave-one-group-out RMS.

    Only candidates the instrument accepts are weighed; a simpler one within 2% wins. Returns the
    chosen algorithm and its fit, with the choice and the candidates' figures.
    """
    ok, why = nonlinear_allowed(family, firmware, allow_nonlinear=allow_nonlinear)
    scores: dict[str, dict[str, Any]] = {}
    fits: dict[str, dict[str, Any]] = {}
    failures: list[DistoxcalError] = []
    for name, engine, nl in _CANDIDATES:
        if nl and not ok:
            continue
        try:
            d = _core.fit(shots.raw_f64, g, shots.status, crossval=True,
                          **_engine_kw(shots, engine, nl, opts))
        except DistoxcalError as e:
            scores[name] = {"error": str(e)}
            failures.append(e)
            continue
        fits[name] = d
        scores[name] = {"in_sample": _spread(d["in_sample"]), "crossval": _spread(d["logo"])}
    rated = [(n, s["crossval"]["rms_deg"]) for n, s in scores.items() if "crossval" in s]
    # Never choose a candidate judged bad from its own fit when another is not.
    bad = {n for n, _ in rated if any(
        x.level == "bad" for x in fit_reasons(fits[n], float(fits[n]["dip_deg"]), True))}
    for n in bad:
        scores[n]["verdict"] = "bad"
    if bad and len(bad) < len(rated):
        rated = [(n, r) for n, r in rated if n not in bad]
    if not rated:
        # The shots cannot be calibrated at all: say why, as the algorithms do.
        raise failures[0]
    best_rms = min(r for _, r in rated)
    best = next(n for n, r in rated if r <= best_rms * _SIMPLER_WITHIN)
    engine, nl = next((e, n) for name, e, n in _CANDIDATES if name == best)
    others = ", ".join(f"{n} {r:.3f}°" for n, r in rated if n != best)
    lowest = min(rated, key=lambda x: x[1])[0]
    simpler = (f", within {100 * (_SIMPLER_WITHIN - 1):.0f}% of {lowest}'s and simpler"
               if lowest != best else "")
    reason = (f"{best}: leave-one-group-out RMS {dict(rated)[best]:.3f}°{simpler}"
              + (f" (against {others})" if others else "") + f"; {why}")
    d = fits[best]
    d["choice"] = reason
    d["candidates"] = scores
    return engine, nl, d


def cross_validate(shots: Shots | str | os.PathLike[str], **options: Any) -> dict[str, Any]:
    """In-sample and leave-one-group-out figures of a calibration (``beyond.md`` 2).

    Takes :func:`calibrate`'s options; returns ``{"algorithm", "in_sample", "crossval"}``, each
    figure with ``mean_deg``, ``rms_deg`` and ``max_deg``.
    """
    r = calibrate(shots, crossval=True, **options)
    return {"algorithm": r.algorithm, "in_sample": r.in_sample, "crossval": r.crossval}
