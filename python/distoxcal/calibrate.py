"""The one entry point for computing a calibration."""

from __future__ import annotations

import datetime as _dt
import math
import os
from collections.abc import Mapping, Sequence
from functools import partial
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from distoxcal import _core
from distoxcal.axes import Axes, apply_axes, parse_optional
from distoxcal.coefficients import Coefficients
from distoxcal.errors import DistoxcalError, OptionError
from distoxcal.grouping import DEFAULT_TOLERANCE, POLICIES, check_tolerance
from distoxcal.instruments import FAMILIES, nonlinear_allowed
from distoxcal.result import CalibrationResult
from distoxcal.shots import Shots
from distoxcal.verdict import Verdict, fit_reasons, judge
from distoxcal.verdict_field import GroupField, direction_change_deg, group_fields, leave_out
from distoxcal.verdict_mirror import mirrored_raw
from distoxcal.verdict_model import nonlinearity_of

if TYPE_CHECKING:
    from distoxcal.site import Site

__all__ = [
    "ALGORITHMS",
    "FAMILIES",
    "LOSSES",
    "POLICIES",
    "calibrate",
    "calibrate_sets",
    "cross_validate",
    "fit_coefficients",
    "nonlinear_allowed",
    "resolve_groups",
]

ALGORITHMS = ("auto", "linear", "nonlinear", "min", "ml")
"""Algorithms :func:`calibrate` offers."""
LOSSES = ("soft_l1", "huber", "cauchy", "linear")
"""Robust losses of the maximum-likelihood fit (scipy's names)."""
ANGLE_TOLERANCE = DEFAULT_TOLERANCE
"""Degrees: the default tolerance of the ``angle`` grouping (:mod:`distoxcal.grouping`'s)."""
CROSSVAL_MAX_GROUPS = 200
"""Above this many groups, cross-validation (and so auto's choice by it) is skipped with a
warning: it refits once per group, and a calibration has a few dozen."""

#: Candidates of ``auto``, simplest first: (name, engine algorithm, non-linear).
_CANDIDATES = (("linear", "linear", False), ("ml", "ml", False),
               ("nonlinear", "nonlinear", True), ("ml-nonlinear", "ml-nonlinear", True))
#: ``auto`` keeps a simpler candidate whose cross-validated RMS is within this factor.
_SIMPLER_WITHIN = 1.02


def resolve_groups(shots: Shots, groups: str | npt.ArrayLike | None, *,
                   tolerance: float = ANGLE_TOLERANCE) -> tuple[str, np.ndarray]:
    """The grouping's name and the group of every shot, from a policy name or an array.

    ``None`` means the file's groups when any shot has a positive group, else ``"four"``.
    ``"angle"`` groups consecutive shots whose uncalibrated laser direction stays within
    ``tolerance`` degrees of their group's mean direction (the engine's policy).
    """
    if tolerance is not ANGLE_TOLERANCE:  # the default is known good
        tolerance = check_tolerance(tolerance)
    if groups is None:
        groups = "file" if shots.has_groups else "four"
    if isinstance(groups, str):
        if groups == "file":
            return "file", shots.groups
        if groups not in POLICIES:
            raise OptionError("groups", groups, [*POLICIES, "an array of groups"])
        g = _core.assign_groups(shots.raw_f64, shots.groups, shots.status, groups,
                                tolerance=float(tolerance))
        g.setflags(write=False)
        return groups, g
    arr = np.asarray(groups)
    if arr.shape != (len(shots),) or not np.issubdtype(arr.dtype, np.integer):
        raise OptionError("groups", f"array of shape {arr.shape} and dtype {arr.dtype}",
                          f"an integer array of shape ({len(shots)},)")
    arr = np.array(arr, dtype=np.int64)
    arr.setflags(write=False)
    return "custom", arr


def calibrate_sets(shots: Shots | str | os.PathLike[str], *, sensor_set: int | None = None,
                   **options: Any) -> tuple[CalibrationResult, ...]:
    """Calibrate every sensor set of the shots at once: one result per set, set 1 first.

    Shots with two sensor sets (a Cavway X1) give two results, whose blocks joined are the
    instrument's 104 bytes; ``sensor_set`` picks one. ``options`` are :func:`calibrate`'s.

    Examples
    --------
    >>> r1, r2 = calibrate_sets("tests/data/synthetic/two-sensors/calib.csv", algorithm="linear")
    >>> (r1.sensor_set, r2.sensor_set), len(r1.coefficients.block + r2.coefficients.block)
    ((1, 2), 104)

    """
    if isinstance(shots, (str, os.PathLike)):
        from distoxcal.io import load

        shots = load(shots)
    if sensor_set is not None and sensor_set not in (1, 2):
        raise OptionError("sensor_set", sensor_set, "1 or 2")
    sets = [sensor_set] if sensor_set else list(range(1, shots.sensor_sets + 1))
    return tuple(calibrate(shots, sensor_set=s, **options) for s in sets)


def fit_coefficients(raw: npt.ArrayLike, groups: npt.ArrayLike, status: npt.ArrayLike, *,
                     algorithm: str = "linear") -> tuple[Coefficients, bool]:
    """The engine's bare fit of raw counts: the coefficients and whether it converged.

    No cross-validation, bound or verdict: the quick look of a live guide between two shots.
    ``status`` is 0 for a shot in the fit, 1 for one left out; ``algorithm`` the engine's
    (``linear``, ``ml``, ...). Raises as :func:`calibrate` does when the fit is not determined.
    """
    d = _core.fit(np.ascontiguousarray(raw, dtype=np.float64), np.asarray(groups, dtype=np.int64),
                  np.asarray(status, dtype=np.int8), algorithm=algorithm, bound=False)
    return Coefficients.from_vector(d.coefficients), d.converged


def _positive(v: object) -> bool:
    """A finite number above zero (a bool is not a number here)."""
    return (type(v) is float or (isinstance(v, (int, float)) and not isinstance(v, bool))) \
        and 0 < v < math.inf


def _at_least_zero(v: object) -> bool:
    """A finite number, zero or more."""
    return (type(v) is float or (isinstance(v, (int, float)) and not isinstance(v, bool))) \
        and 0 <= v < math.inf


#: The options' defaults, checked once here rather than on every call (the common case).
_DEFAULTS = (1e-6, 200, 1, "soft_l1", 3.0, 3.0, 0.05, 25.0)
#: The engine's options at their defaults, by name (:data:`_DEFAULTS`; never changed).
_OPTIONS: Mapping[str, Any] = MappingProxyType(dict(zip(
    ("eps", "max_iterations", "sensor_set", "loss", "f_scale", "beta", "gamma",
     "outlier_threshold"), _DEFAULTS, strict=True)))
#: The settings of a Heeb fit without axis maps or site, shared by the results (read-only).
_HEEB_SETTINGS = {nl: MappingProxyType({"nonlinear": nl}) for nl in (False, True)}
#: The algorithms that leave out of the fit a group whose field is off the others'.
_JUDGES_FIELD = ("auto", "ml")


def _check_options(algorithm: str, eps: float, max_iterations: int, sensor_set: int,
                   loss: str, f_scale: float, beta: float, gamma: float) -> None:
    if algorithm not in ALGORITHMS:
        raise OptionError("algorithm", algorithm, ALGORITHMS)
    for name, v in (("eps", eps), ("f_scale", f_scale)):
        if not _positive(v):
            raise OptionError(name, v, "a positive number")
    for name, v in (("beta", beta), ("gamma", gamma)):
        if not _at_least_zero(v):
            raise OptionError(name, v, "a number >= 0")
    if not isinstance(max_iterations, (int, np.integer)) or isinstance(max_iterations, bool) \
            or max_iterations < 1:
        raise OptionError("max_iterations", max_iterations, "a positive integer")
    if sensor_set not in (1, 2):
        raise OptionError("sensor_set", sensor_set, "1 or 2")
    if loss not in LOSSES:
        raise OptionError("loss", loss, LOSSES)


def _engine_kw(shots: Shots, engine: str, opts: Mapping[str, Any]) -> dict[str, Any]:
    # The options are checked numbers: the binding takes an int or a numpy number for a float.
    n = opts["max_iterations"]
    return {
        "algorithm": engine, "eps": opts["eps"],
        "max_iterations": n if type(n) is int and n < 2**32 else int(min(n, 2**32 - 1)),
        "beta": opts["beta"], "gamma": opts["gamma"], "loss": opts["loss"],
        "f_scale": opts["f_scale"], "raw2": shots.raw2_f64,
        "outlier_threshold": opts["outlier_threshold"], "sensor_set": opts["sensor_set"],
    }


def _spread(s: _core.Spread | None) -> dict[str, Any]:
    assert s is not None
    return {"mean_deg": s.mean_deg, "rms_deg": s.rms_deg, "max_deg": s.max_deg}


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
    crossval: bool | None = None,
    axes: str | Axes | None = None,
    axes2: str | Axes | None = None,
    site: str | Site | None = None,
    date: str | _dt.date | float | None = None,
) -> CalibrationResult:
    """Compute a calibration.

    Parameters
    ----------
    shots : Shots or path
        The calibration shots, or a file to :func:`distoxcal.load`.
    algorithm : {"auto", "linear", "nonlinear", "min", "ml"}
        Beat Heeb's linear or non-linear algorithm; TopoDroid's error minimisation ("min");
        robust maximum likelihood ("ml"); or "auto", which picks among linear, non-linear and
        ml by leave-one-group-out error and by what the instrument accepts, and says why (a
        cross-validation below its own in-sample error has failed and chooses nothing; where
        the instrument accepts them and a linear model is too simple for the shots,
        :mod:`distoxcal.verdict_model`, only non-linear candidates are weighed). "auto" and
        "ml" leave out of the fit a group whose field is off the others' (a station near
        iron, :mod:`distoxcal.verdict_field`) where the rest still determines the calibration,
        and the verdict says what that changed.
    groups : {"file", "four", "first16", "angle"} or array of int, optional
        The file's groups, TopoDroid's groups of four, PocketTopo's first 16 in fours then one
        group per shot, groups by the laser direction (a shot more than 40° from its group's
        mean direction starts the next group), or one group per shot given. Default: the
        file's when it has any positive group, else ``"four"``.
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
    crossval : bool, optional
        Compute the in-sample and leave-one-group-out figures (each group left out of the fit
        in turn, and its directions judged by the fit of the others). Default: for ``auto``,
        which chooses by them, yes; for the others, no. Off, ``auto`` takes the simplest
        candidate the instrument accepts. Where it cannot run (too few groups to leave one
        out) or is skipped (more than ``CROSSVAL_MAX_GROUPS`` groups), the figures are None
        and a warning says why; it never fails a calibration that computed.
    axes, axes2 : str or Axes, optional
        A map of the raw axes of the first and the second sensor set, applied before anything
        else, such as ``"gx,-gy,gz,mx,my,mz"`` (see :class:`distoxcal.axes.Axes`). The result's
        ``settings`` record a map that changes something.
    site, date : optional
        Where (``"LAT,LON[,ALT]"`` or a :class:`distoxcal.site.Site`) and when (``YYYY-MM-DD``,
        a date or a decimal year; default today) the shots were taken: the verdict then
        weighs the calibrated dip against the World Magnetic Model's there
        (``dip-mismatch``), and the settings record both.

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
    DegenerateInputError
        The shots admit no finite calibration (G parallel to M in every shot, or a fit that
        comes out not a number): such a result is never returned.

    Examples
    --------
    >>> import distoxcal
    >>> r = distoxcal.calibrate("tests/data/real/distox2-a.csv", algorithm="linear",
    ...                         groups="four")
    >>> r.iterations, r.converged, round(r.figures.delta_deg, 3)
    (37, True, 0.425)
    >>> r.coefficients.block.hex()[:16]
    '5709086e17001dff'

    """
    defaults = (eps, max_iterations, sensor_set, loss, f_scale, beta, gamma,
                outlier_threshold) == _DEFAULTS and type(max_iterations) is int \
        and type(sensor_set) is int
    if not defaults or algorithm not in ALGORITHMS:
        _check_options(algorithm, eps, max_iterations, sensor_set, loss, f_scale, beta, gamma)
        if not isinstance(outlier_threshold, (int, float)) or not outlier_threshold > 0:
            raise OptionError("outlier_threshold", outlier_threshold, "a positive number")
    ax = ax2 = field = None
    if axes is not None or axes2 is not None or site is not None or date is not None:
        ax, ax2 = parse_optional(axes, "axes"), parse_optional(axes2, "axes2")
        if site is not None:
            from distoxcal.site import field_at  # the World Magnetic Model, where asked for

            field = field_at(site, date)
        elif date is not None:
            raise OptionError("date", date, "a site with it (the date is for the site's field)")
    if not isinstance(shots, Shots):
        from distoxcal.io import load

        shots = load(shots)
    if ax is not None or ax2 is not None:
        shots = apply_axes(shots, ax, ax2)
    if sensor_set == 2 and shots.raw2 is None:
        raise OptionError("sensor_set", sensor_set, "1: these shots have one sensor set")
    policy, g = ("file", shots.groups) if isinstance(groups, str) and groups == "file" \
        else resolve_groups(shots, groups)
    opts = _OPTIONS if defaults else {
        "eps": eps, "max_iterations": max_iterations, "beta": beta, "gamma": gamma,
        "loss": loss, "f_scale": f_scale, "sensor_set": sensor_set,
        "outlier_threshold": outlier_threshold}
    notes: list[str] = []
    cv_on = crossval if crossval is not None else algorithm == "auto"
    off = "as cross-validation is off"
    if cv_on and (groups_n := len(_core.group_runs(g, (shots.status == 0) & (g > 0)))) \
            > CROSSVAL_MAX_GROUPS:
        notes.append(f"cross-validation skipped: {groups_n} groups, more than "
                     f"{CROSSVAL_MAX_GROUPS} (it refits once per group)")
        cv_on, off = False, f"as cross-validation is skipped for {groups_n} groups"
    choice: str | None = None
    candidates: dict[str, Any] | None = None
    with_cv = True
    g_all, left = g, _iron_groups(shots, g, sensor_set) if algorithm in _JUDGES_FIELD else None
    if left is not None:
        g = left[1]
        notes.append(f"{_groups_text(left[0])} left out of the fit: "
                     f"{'its' if len(left[0]) == 1 else 'their'} field is off the other "
                     "groups' (see the verdict's field-anomaly)")
    if algorithm == "auto":
        engine, d, choice, candidates, with_cv = _choose(
            shots, g, opts, family, firmware, allow_nonlinear, None if cv_on else off, notes)
    else:
        engine = "ml-nonlinear" if algorithm == "ml" and nonlinear else algorithm
        if algorithm == "nonlinear" and family is not None:
            ok, why = nonlinear_allowed(family, firmware)
            if not ok:
                notes.append(f"{why}: the instrument will ignore or misread the non-linear "
                             "terms")
        if defaults and shots.raw2 is None:
            # The engine's defaults are these: the common call passes no more (each keyword
            # costs the binding's parser time, a fraction of a microsecond).
            d = _core.fit(shots.raw_f64, g, shots.status, algorithm=engine, crossval=cv_on)
        else:
            d = _core.fit(shots.raw_f64, g, shots.status, crossval=cv_on,
                          **_engine_kw(shots, engine, opts))
    # Counted by the engine on the groups it fitted, unless groups were left out since.
    ungrouped = d.ungrouped if left is None else int(
        np.count_nonzero((g_all == 0) & (shots.status == 0)))
    if policy in ("file", "custom") and ungrouped:
        notes.insert(0, f"{ungrouped} shot(s) have no group (group 0) and are left out of the "
                     "fit, as TopoDroid leaves them: give them groups (distoxcal shot group, or "
                     "groups='four') to use them")
    if cv_on and with_cv and d.crossval_error is not None:
        notes.append(f"cross-validation could not run, its figures are left out: "
                     f"{d.crossval_error}")
    if not defaults:  # the defaults are within the engine's limits
        _limit_notes(d, eps, max_iterations, notes)
    engine_used = engine
    nl = engine in ("nonlinear", "ml-nonlinear")
    engine = "ml" if engine == "ml-nonlinear" else engine
    settings: dict[str, Any] = {"nonlinear": nl}
    dip = None
    plain = ax is None and ax2 is None and field is None and engine not in ("ml", "min")
    if ax is not None or ax2 is not None:
        settings.update({k: str(a) for k, a in (("axes", ax), ("axes2", ax2))
                         if a is not None and not a.is_identity})
    if field is not None:
        settings.update(site=str(field.site), date=field.date)
        dip = field.dip_deg
    if engine == "ml":
        settings.update(loss=loss, f_scale=float(f_scale),
                        outlier_threshold=float(outlier_threshold))
    elif engine == "min":
        settings.update(beta=float(beta), gamma=float(gamma))

    changed = "" if left is None else _change(shots, g_all, engine_used, opts, d)
    accepts: tuple[bool | None, str] = (None, "no instrument given")
    if family is not None or allow_nonlinear:
        accepts = nonlinear_allowed(family, firmware, allow_nonlinear=allow_nonlinear)

    # Every result carries its verdict (distoxcal.verdict): what to trust, and why not. It is
    # judged the first time it is read (it costs far more than a linear fit). A partial, not a
    # closure: half the cost, and calibrate's locals stay plain ones.
    verdict_of = partial(_verdict, shots, dip, () if left is None else left[0], changed,
                         accepts)
    return CalibrationResult._from_engine(d, algorithm=engine, policy=policy, groups=g,
                                          sensor_set=sensor_set,
                                          settings=_HEEB_SETTINGS[nl] if plain else settings,
                                          warnings=tuple(notes) if notes else (),
                                          judge=verdict_of,
                                          crossval=with_cv, choice=choice,
                                          candidates=candidates)


def _verdict(shots: Shots, dip: float | None, left_out: Sequence[GroupField], changed: str,
             accepts: tuple[bool | None, str], r: CalibrationResult) -> Verdict:
    """The verdict of ``r``, computed from ``shots`` (:func:`distoxcal.verdict.judge`)."""
    return judge(shots, r, expected_dip=dip, left_out=left_out, changed=changed,
                 nonlinear=accepts)


def _limit_notes(d: _core.Fit, eps: float, max_iterations: int, notes: list[str]) -> None:
    """Where the engine raised or lowered ``eps`` or ``max_iterations`` to its limits."""
    if d.eps != eps:
        notes.append(f"eps={eps!r} is below {_core.MIN_EPS}: raised to {d.eps}")
    if d.max_iterations > max_iterations:
        notes.append(f"max_iterations={max_iterations!r} is below "
                     f"{_core.MIN_MAX_ITERATIONS}: raised to {d.max_iterations}")
    elif d.max_iterations < max_iterations:
        notes.append(f"max_iterations={max_iterations!r} is above the engine's limit: "
                     f"lowered to {d.max_iterations}")


def _set_shots(shots: Shots, sensor_set: int) -> Shots:
    return shots if sensor_set == 1 else shots.replace(raw=shots.raw2, raw2=None)


def _iron_groups(shots: Shots, g: np.ndarray,
                 sensor_set: int) -> tuple[list[GroupField], np.ndarray] | None:
    """The groups whose field is off the others' (:mod:`distoxcal.verdict_field`) and the
    groups without them, where the rest still determines the calibration; else None."""
    one = _set_shots(shots, sensor_set)
    if mirrored_raw(one.raw_f64, np.where((g > 0) & (one.status == 0), g, 0)):
        return None  # a fit of mirrored frames is wrong everywhere: no group is to blame
    named = group_fields(one.raw_f64, g, one.status)
    kept = leave_out(one, g, named) if named else None
    return None if kept is None else (named, kept)


def _groups_text(named: list[GroupField]) -> str:
    return ("group " if len(named) == 1 else "groups ") + ", ".join(
        f"{x.group} (shots {x.numbers()})" for x in named)


def _change(shots: Shots, g_all: np.ndarray, engine: str, opts: Mapping[str, Any],
            d: _core.Fit) -> str:
    """What leaving the groups out changed: the mean error, and how far directions moved."""
    try:
        before = _core.fit(shots.raw_f64, g_all, shots.status, bound=False,
                           **_engine_kw(shots, engine, opts))
    except DistoxcalError:
        return ""
    one = _set_shots(shots, int(opts["sensor_set"]))
    raw = one.raw_f64[(g_all > 0) & (one.status == 0)]
    moved = direction_change_deg(Coefficients.from_vector(before.coefficients).apply(raw),
                                 Coefficients.from_vector(d.coefficients).apply(raw))
    return (f": with them the mean error was {before.delta_deg:.2f}°, "
            f"without {d.delta_deg:.2f}°, and directions moved by {moved:.2f}° RMS")


def _choose(shots: Shots, g: np.ndarray, opts: Mapping[str, Any], family: str | None,
            firmware: str | None, allow_nonlinear: bool, cv_off: str | None,
            notes: list[str]) -> tuple[str, _core.Fit, str, dict[str, Any], bool]:
    """``auto``: the cross-validated choice among the candidates the instrument accepts.

    The candidate with the lowest leave-one-group-out RMS wins; a simpler one within 2% wins
    over it. Where cross-validation is off or cannot run, the simplest candidate the instrument
    accepts (``cv_off`` says why it is off). Returns the chosen engine algorithm and its fit,
    the ``choice`` (why), the ``candidates`` weighed, and whether the fit's cross-validation
    is the result's.
    """
    ok, why = nonlinear_allowed(family, firmware, allow_nonlinear=allow_nonlinear)
    accepted = [(name, engine) for name, engine, nl in _CANDIDATES if ok or not nl]
    simplest, simplest_engine = accepted[0]

    def fit(engine: str, cv: bool) -> _core.Fit:
        return _core.fit(shots.raw_f64, g, shots.status, crossval=cv,
                         **_engine_kw(shots, engine, opts))

    def take_simplest(reason: str, d: _core.Fit | None = None
                      ) -> tuple[str, _core.Fit, str, dict[str, Any], bool]:
        d = fit(simplest_engine, False) if d is None else d
        return (simplest_engine, d,
                f"{simplest}: the simplest candidate the instrument accepts, {reason}; {why}",
                {simplest: {}}, False)

    if cv_off is not None:
        return take_simplest(cv_off)
    scores: dict[str, dict[str, Any]] = {}
    fits: dict[str, _core.Fit] = {}
    failures: list[DistoxcalError] = []
    for name, engine in accepted:
        try:
            d = fit(engine, True)
        except DistoxcalError as e:
            scores[name] = {"error": str(e)}
            failures.append(e)
            continue
        if d.crossval_error is not None:
            # Too few groups to leave one out: no candidate can be cross-validated.
            notes.append(f"cross-validation could not run: {d.crossval_error}")
            return take_simplest("as cross-validation cannot run on these shots",
                                 d if name == simplest else None)
        fits[name] = d
        scores[name] = {"in_sample": _spread(d.in_sample), "crossval": _spread(d.logo)}
        logo, ins = scores[name]["crossval"], scores[name]["in_sample"]
        if not logo["rms_deg"] >= ins["rms_deg"]:
            # A fit predicts the groups it never saw no better than those it was fitted to: a
            # cross-validation below the in-sample error is one whose refits went elsewhere
            # (not converged, or onto another answer), never a reason to choose the fit.
            scores[name]["crossval_failed"] = (
                f"its leave-one-group-out RMS {logo['rms_deg']:.3f}° is below its own "
                f"in-sample RMS {ins['rms_deg']:.3f}°")
    rated = [(n, s["crossval"]["rms_deg"]) for n, s in scores.items()
             if "crossval" in s and "crossval_failed" not in s
             and math.isfinite(s["crossval"]["rms_deg"])]
    failed_cv = [f"{n} ({s['crossval_failed']})" for n, s in scores.items()
                 if "crossval_failed" in s]
    if failed_cv:
        notes.append("cross-validation failed for " + "; ".join(failed_cv)
                     + ": not chosen by it")
    if fits and not rated:
        notes.append("cross-validation gave no figure to choose by")
        return take_simplest("as cross-validation gave no figure to choose by",
                             fits.get(simplest))
    # Never choose a candidate judged bad from its own fit when another is not.
    bad = {n for n, _ in rated if any(
        x.level == "bad" for x in fit_reasons(Coefficients.from_vector(fits[n].coefficients),
                                              float(fits[n].dip_deg), fits[n].converged, None,
                                              fits[n].delta_deg))}
    for n in bad:
        scores[n]["verdict"] = "bad"
    if bad and len(bad) < len(rated):
        rated = [(n, r) for n, r in rated if n not in bad]
    # Non-linear terms where the instrument accepts them and a linear model is too simple.
    test = (nonlinearity_of(fits["linear"], fits["nonlinear"], g, shots.status)
            if "linear" in fits and "nonlinear" in fits else None)
    curved = [(n, r) for n, r in rated if n in ("nonlinear", "ml-nonlinear")]
    if test is not None and test.too_simple and curved:
        rated = curved
        why = (f"{why}; non-linear terms, as a linear model is too simple (F ratio "
               f"{test.ratio:.1f}, limit {test.limit:.0f}; largest term {test.term:.3f}, limit "
               f"{test.term_limit:.3f})")
    if not rated:
        # The shots cannot be calibrated at all: say why, as the algorithms do.
        raise failures[0]
    best_rms = min(r for _, r in rated)
    best = next(n for n, r in rated if r <= best_rms * _SIMPLER_WITHIN)
    engine = next(e for name, e in accepted if name == best)
    others = ", ".join(f"{n} {r:.3f}°" for n, r in rated if n != best)
    lowest = min(rated, key=lambda x: x[1])[0]
    simpler = (f", within {100 * (_SIMPLER_WITHIN - 1):.0f}% of {lowest}'s and simpler"
               if lowest != best else "")
    reason = (f"{best}: leave-one-group-out RMS {dict(rated)[best]:.3f}°{simpler}"
              + (f" (against {others})" if others else "") + f"; {why}")
    return engine, fits[best], reason, scores, True


def cross_validate(shots: Shots | str | os.PathLike[str], **options: Any) -> dict[str, Any]:
    """In-sample and leave-one-group-out figures of a calibration.

    The leave-one-group-out figures fit the calibration without each group in turn and measure
    that group's shots against it: an honest estimate of the error on shots the fit never saw.
    Takes :func:`calibrate`'s options; returns ``{"algorithm", "in_sample", "crossval"}``, each
    figure with ``mean_deg``, ``rms_deg`` and ``max_deg``.
    """
    r = calibrate(shots, crossval=True, **options)
    cv = r.crossval
    return {"algorithm": r.algorithm, "in_sample": None if cv is None else dict(cv.in_sample),
            "crossval": None if cv is None else dict(cv.logo)}
