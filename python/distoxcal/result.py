"""The result of a calibration: a frozen value, nested by meaning.

``result.coefficients`` (a :class:`~distoxcal.coefficients.Coefficients`), ``result.figures``
(how well the calibration fits its shots), ``result.crossval`` (the in-sample and
leave-one-group-out spread, when computed), ``result.ml`` (what the maximum-likelihood fit adds),
``result.min`` (what the min algorithm adds), ``result.warnings`` (what deserves a second look, as
data) and ``result.verdict`` (whether to trust it, by :mod:`distoxcal.verdict`; judged once, when
first asked for).

:meth:`CalibrationResult.to_dict` and :meth:`~CalibrationResult.to_json` keep one flat form,
with the keys the command line's ``--json`` documents.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from distoxcal import _core
from distoxcal.coefficients import NAMES, Coefficients
from distoxcal.errors import ParseError
from distoxcal.verdict import Verdict

__all__ = ["FORMAT_VERSION", "CalibrationResult", "CrossValidation", "Figures", "MinExtras",
           "MlExtras"]

FORMAT_VERSION = 1
"""Version of the dict and JSON form written by :meth:`CalibrationResult.to_dict`."""

_SPREAD = ("mean_deg", "rms_deg", "max_deg")


BOUND_LIMIT_DEG = 90.0
"""A Cramér-Rao bound over this many degrees (or not finite) says nothing: no direction can be
more than 180 degrees wrong, and an RMS of 90 is the error of a direction drawn at random. Such
a bound is kept as NaN and shown as "not determined"."""


def _bound_figure(x: Any) -> float | None:
    """A bound figure as kept: None where not computed, NaN where not determined."""
    if x is None:
        return None
    f = float(x)
    return f if math.isfinite(f) and abs(f) <= BOUND_LIMIT_DEG else math.nan


def _opt_float(x: Any) -> float | None:
    if x is None:
        return None
    f = float(x)
    return f if math.isfinite(f) else None


def _nan(x: Any) -> float:
    return math.nan if x is None else float(x)


def _opt_floats(a: np.ndarray) -> list[Any]:
    """Nested lists of an array, a non-finite number as None (JSON has no NaN)."""
    out: list[Any] = np.where(np.isfinite(a), a.astype(object), np.array(None)).tolist()
    return out


def _ro(a: npt.ArrayLike, dtype: Any = np.float64) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    arr.setflags(write=False)
    return arr


def _spread(d: Mapping[str, Any]) -> Mapping[str, float]:
    return MappingProxyType({k: float(d[k]) for k in _SPREAD})


def _spread_of(s: _core.Spread) -> Mapping[str, float]:
    return MappingProxyType({"mean_deg": s.mean_deg, "rms_deg": s.rms_deg,
                             "max_deg": s.max_deg})


@dataclass(frozen=True, eq=False)
class Figures:
    """How well a calibration fits its shots, by Heeb's definitions for every algorithm.

    Angles in degrees. ``shot_errors_deg`` has one entry per shot, NaN for shots not in the fit.
    ``delta_deg`` is TopoDroid's mean per-shot error over groups of two or more shots;
    ``delta_bh`` Heeb's delta (100 x the RMS residual of unit vectors, not degrees).
    """

    delta_deg: float | None
    delta_stddev_deg: float | None
    max_error_deg: float
    delta_bh: float
    dip_deg: float
    roll_diff_deg: float | None
    roll_diff_topodroid_deg: float | None
    shot_errors_deg: np.ndarray


@dataclass(frozen=True, eq=False)
class CrossValidation(Mapping[str, float]):
    """The leave-one-group-out spread (``mean_deg rms_deg max_deg``), and ``in_sample``'s.

    It reads as the mapping of the leave-one-group-out figures, as ``result.crossval`` did when
    it was a dict: ``result.crossval["rms_deg"]``.
    """

    logo: Mapping[str, float]
    in_sample: Mapping[str, float]

    def __getitem__(self, key: str) -> float:
        return self.logo[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.logo)

    def __len__(self) -> int:
        return len(self.logo)


@dataclass(frozen=True, eq=False)
class MlExtras:
    """What the maximum-likelihood fit adds: ``outliers`` (0-based shot indices), ``weights``
    (per shot, NaN outside the fit), the Cramér-Rao bound ``bound_rms_deg`` and
    ``bound_max_deg`` (None when not computed, NaN when not determined: see
    :data:`BOUND_LIMIT_DEG`) and the noise ``sigma_g``, ``sigma_m`` (counts)."""

    outliers: tuple[int, ...]
    weights: np.ndarray
    bound_rms_deg: float | None
    bound_max_deg: float | None
    sigma_g: float | None
    sigma_m: float | None

    @property
    def bound_determined(self) -> bool | None:
        """Whether the bound says something (None: not computed)."""
        if self.bound_rms_deg is None:
            return None
        return all(x is not None and math.isfinite(x)
                   for x in (self.bound_rms_deg, self.bound_max_deg))


@dataclass(frozen=True)
class MinExtras:
    """What the min algorithm adds: its error function at the result, and E's largest gradient
    component there."""

    objective: float | None
    gradient_max: float | None


def _equal(a: Any, b: Any) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return a is not None and b is not None and bool(np.array_equal(
            a, b, equal_nan=np.asarray(a).dtype.kind == "f"))
    if dataclasses.is_dataclass(a) and not isinstance(a, type):
        return type(a) is type(b) and all(
            _equal(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a)
            if f.compare)
    if isinstance(a, Mapping) and isinstance(b, Mapping):
        return dict(a) == dict(b)
    return bool(a == b)


#: The result's fields that :meth:`CalibrationResult._from_engine` leaves in the engine's fit
#: until one of them is read.
_FROM_FIT = frozenset({"iterations", "converged", "message", "eps", "max_iterations",
                       "coefficients", "figures", "saturated", "g_zero"})


def _fit_fields(d: _core.Fit) -> dict[str, Any]:
    """The fields of :data:`_FROM_FIT` from the engine's fit (its arrays come read-only)."""
    figures = object.__new__(Figures)
    figures.__dict__.update(
        delta_deg=d.delta_deg, delta_stddev_deg=d.delta_stddev_deg,
        max_error_deg=d.max_error_deg, delta_bh=d.delta_bh, dip_deg=d.dip_deg,
        roll_diff_deg=d.roll_diff_deg, roll_diff_topodroid_deg=d.roll_diff_topodroid_deg,
        shot_errors_deg=d.shot_errors_deg)
    return {"iterations": d.iterations, "converged": d.converged, "message": d.message,
            "eps": d.eps, "max_iterations": d.max_iterations,
            "coefficients": Coefficients._of_engine(d.coefficients), "figures": figures,
            "saturated": d.saturated, "g_zero": d.g_zero}


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """A calibration: its coefficients, how the fit ended, and its figures.

    ``algorithm`` is the algorithm that ran (``auto`` names its pick, and says why in
    ``choice``, with the ``candidates`` it weighed). ``groups`` is the group of every shot the
    fit used (``policy`` says where they came from). Not converging is a result
    (``converged`` False), not an error.

    Read the nested values: ``r.coefficients.aG``, ``r.figures.delta_deg``, ``r.ml.outliers``.
    """

    algorithm: str
    policy: str
    groups: np.ndarray
    sensor_set: int
    iterations: int
    converged: bool
    message: str
    eps: float
    max_iterations: int
    coefficients: Coefficients
    figures: Figures
    saturated: np.ndarray
    g_zero: np.ndarray
    settings: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    crossval: CrossValidation | None = None
    ml: MlExtras | None = None
    min: MinExtras | None = None
    choice: str | None = None
    candidates: Mapping[str, Any] | None = None
    warnings: tuple[str, ...] = ()
    _verdict: Verdict | None = field(default=None, repr=False)
    format_version: int = FORMAT_VERSION
    #: Judges the result the first time :attr:`verdict` is read (then dropped).
    _judge: Callable[[CalibrationResult], Verdict] | None = field(default=None, repr=False)

    @classmethod
    def _from_engine(
        cls, d: _core.Fit, *, algorithm: str, policy: str, groups: np.ndarray,
        sensor_set: int, settings: Mapping[str, Any], warnings: tuple[str, ...] = (),
        judge: Callable[[CalibrationResult], Verdict] | None = None, crossval: bool = True,
        choice: str | None = None, candidates: Mapping[str, Any] | None = None,
    ) -> CalibrationResult:
        """Build from the engine's fit (internal); ``judge`` gives the verdict, called the
        first time it is read; ``crossval`` False leaves the fit's cross-validation out.
        ``settings`` (a dict the result then owns, or a read-only mapping) and ``warnings``
        are taken as they are.

        What the engine computed is read from its fit the first time one of it is read
        (:data:`_FROM_FIT`): a calibration's hot path reads none of it, and its twenty values
        cost more to copy than the fit itself takes beside them. ``ml``, ``min`` and
        ``crossval`` are set here, as their fields' defaults are the class's attributes."""
        # The frozen value is filled in directly, as its generated __init__ would (it sets each
        # field through object.__setattr__, a few microseconds a result); a field left at its
        # default is the class's attribute, as dataclass makes it. The engine's arrays come
        # read-only.
        r = object.__new__(cls)
        own = r.__dict__
        # (item by item: a fifth cheaper than update's keywords)
        own["algorithm"], own["policy"], own["groups"] = algorithm, policy, groups
        own["sensor_set"] = sensor_set
        own["settings"] = settings if type(settings) is MappingProxyType \
            else MappingProxyType(settings)
        own["_judge"], own["_fit"] = judge, d
        if warnings:
            own["warnings"] = warnings
        if (e := d.ml) is not None:
            own["ml"] = MlExtras(tuple(e.outliers), e.weights, _bound_figure(e.bound_rms_deg),
                                 _bound_figure(e.bound_max_deg), e.sigma_g, e.sigma_m)
        if (m := d.min) is not None:
            own["min"] = MinExtras(m.objective, m.gradient_max)
        if crossval and (logo := d.logo) is not None and (ins := d.in_sample) is not None:
            own["crossval"] = CrossValidation(logo=_spread_of(logo), in_sample=_spread_of(ins))
        if choice is not None:
            own["choice"] = choice
        if candidates is not None:
            own["candidates"] = candidates
        return r

    if not TYPE_CHECKING:

        def __getattr__(self, name: str) -> Any:
            # Only for the fields _from_engine leaves in the engine's fit: all are taken from it
            # at the first one read, and the fit is dropped.
            if name in _FROM_FIT:
                own = self.__dict__
                if (d := own.get("_fit")) is not None:
                    own.update(_fit_fields(d))
                    own.pop("_fit", None)
                if name in own:  # also where another thread took them first
                    return own[name]
            raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    @property
    def verdict(self) -> Verdict | None:
        """Whether to trust the result, and why not (:func:`distoxcal.verdict.judge`); None for
        a result read without one. Judged once, the first time it is read."""
        judge = self._judge
        if judge is not None:
            object.__setattr__(self, "_verdict", judge(self))
            object.__setattr__(self, "_judge", None)
        return self._verdict

    def with_verdict(self, verdict: Verdict | None) -> CalibrationResult:
        """The same result with its verdict (what :func:`distoxcal.verdict.judge` found)."""
        return dataclasses.replace(self, _verdict=verdict, _judge=None)

    def with_warnings(self, *more: str) -> CalibrationResult:
        """The same result with more warnings (and the same verdict, judged when asked)."""
        return dataclasses.replace(self, warnings=(*self.warnings, *more))

    def options(self) -> dict[str, Any]:
        """The options of :func:`distoxcal.calibrate` this result was computed with, so that
        ``calibrate(shots, **result.options())`` computes it again from the same shots: the
        algorithm (the one ``auto`` chose), the groups as the array it fitted, ``eps`` and
        ``max_iterations`` as the engine ran them, the sensor set, the algorithm's own settings
        (``nonlinear``, ``loss``, ``f_scale``, ``outlier_threshold`` of ml; ``beta``, ``gamma``
        of min) and the axis maps and site it was computed with.

        Examples
        --------
        >>> import distoxcal
        >>> shots = distoxcal.load("tests/data/real/distox2-a.csv")
        >>> r = distoxcal.calibrate(shots, algorithm="ml", loss="huber", groups="four")
        >>> again = distoxcal.calibrate(shots, **r.options())
        >>> again.coefficients.block == r.coefficients.block, r.options()["loss"]
        (True, 'huber')

        """
        s = self.settings
        out: dict[str, Any] = {"algorithm": self.algorithm, "groups": np.asarray(self.groups),
                               "eps": self.eps, "max_iterations": self.max_iterations,
                               "sensor_set": self.sensor_set}
        if self.algorithm == "ml":
            out["nonlinear"] = bool(s.get("nonlinear", False))
            out.update({k: s[k] for k in ("loss", "f_scale", "outlier_threshold") if k in s})
        elif self.algorithm == "min":
            out.update({k: s[k] for k in ("beta", "gamma") if k in s})
        out.update({k: s[k] for k in ("axes", "axes2", "site", "date") if k in s})
        return out

    # -- status, scipy style ------------------------------------------------------------------
    @property
    def success(self) -> bool:
        """Whether the fit converged."""
        return self.converged

    @property
    def status(self) -> int:
        """0 converged, 1 stopped at the iteration limit."""
        return 0 if self.converged else 1

    # -- use ------------------------------------------------------------------------------------
    def apply(self, raw: npt.ArrayLike) -> np.ndarray:
        """Calibrated G and M (scaled units, shape (n, 6)) of raw readings, shape (n, 6)."""
        return self.coefficients.apply(raw)

    def angles(self, raw: npt.ArrayLike) -> np.ndarray:
        """Calibrated azimuth, clino and roll in degrees, shape (n, 3), of raw readings."""
        return self.coefficients.angles(raw)

    # -- text -----------------------------------------------------------------------------------
    def summary(self) -> str:
        """The coefficients and figures as TopoDroid's coefficient dialog shows them."""
        from distoxcal.summary import coefficients_text

        return coefficients_text(self)

    def __repr__(self) -> str:
        delta = self.figures.delta_deg
        d = "n/a" if delta is None else f"{delta:.3f}"
        return (f"<CalibrationResult {self.algorithm} policy={self.policy} "
                f"iterations={self.iterations} converged={self.converged} delta_deg={d}>")

    # -- dict and JSON --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict, flat; NaN and missing figures become None. The same object for the
        command line's ``--json`` and the web API (``outlier_weights`` are ``weights`` of the
        ``outliers``, in their order)."""
        f, c, ml = self.figures, self.coefficients, self.ml
        return {
            "format_version": self.format_version,
            "algorithm": self.algorithm,
            "policy": self.policy,
            "groups": [int(g) for g in self.groups],
            "sensor_set": self.sensor_set,
            "iterations": self.iterations,
            "converged": self.converged,
            "message": self.message,
            "eps": self.eps,
            "max_iterations": self.max_iterations,
            **{k: _opt_floats(getattr(c, k)) for k in NAMES},
            "coeff_hex": c.block.hex(),
            "delta_deg": _opt_float(f.delta_deg),
            "delta_stddev_deg": _opt_float(f.delta_stddev_deg),
            "max_error_deg": _opt_float(f.max_error_deg),
            "delta_bh": _opt_float(f.delta_bh),
            "dip_deg": _opt_float(f.dip_deg),
            "roll_diff_deg": _opt_float(f.roll_diff_deg),
            "roll_diff_topodroid_deg": _opt_float(f.roll_diff_topodroid_deg),
            "shot_errors_deg": [_opt_float(e) for e in f.shot_errors_deg],
            "flags": {
                "saturated": np.flatnonzero(self.saturated).tolist(),
                "g_zero": np.flatnonzero(self.g_zero).tolist(),
            },
            "settings": dict(self.settings),
            "outliers": None if ml is None else list(ml.outliers),
            "weights": None if ml is None else [_opt_float(w) for w in ml.weights],
            "outlier_weights": None if ml is None else [_opt_float(ml.weights[i])
                                                        for i in ml.outliers],
            "bound_rms_deg": None if ml is None else _opt_float(ml.bound_rms_deg),
            "bound_max_deg": None if ml is None else _opt_float(ml.bound_max_deg),
            "bound_determined": None if ml is None else ml.bound_determined,
            "sigma_g": None if ml is None else _opt_float(ml.sigma_g),
            "sigma_m": None if ml is None else _opt_float(ml.sigma_m),
            "objective": None if self.min is None else _opt_float(self.min.objective),
            "gradient_max": None if self.min is None else _opt_float(self.min.gradient_max),
            "choice": self.choice,
            "candidates": None if self.candidates is None else dict(self.candidates),
            "in_sample": None if self.crossval is None else dict(self.crossval.in_sample),
            "crossval": None if self.crossval is None else dict(self.crossval.logo),
            "warnings": list(self.warnings),
            "verdict": None if self.verdict is None else self.verdict.to_dict(),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> CalibrationResult:
        """Read :meth:`to_dict`'s form, or a legacy one (TopoDroid reference files, no version)."""
        version = d.get("format_version", 0)
        if version not in (0, FORMAT_VERSION):
            raise ParseError(f"unknown format_version {version}", field="format_version",
                             value=version)
        try:
            n = len(d["shot_errors_deg"])
            flags = d.get("flags", {})
            sat = np.zeros(n, dtype=bool)
            sat[flags.get("saturated", [])] = True
            gz = np.zeros(n, dtype=bool)
            gz[flags.get("g_zero", [])] = True
            block = bytes.fromhex(d["coeff_hex"])
            if len(block) != 52:
                raise ParseError("a coefficient block has 52 bytes", field="coeff_hex",
                                 value=d["coeff_hex"])
            coefficients = Coefficients(**{k: np.array(d[k], dtype=np.float64) for k in NAMES})
            # A result with a non-finite coefficient is never a converged calibration.
            finite = bool(np.all(np.isfinite(coefficients.vector)))
            ml = None
            if d.get("outliers") is not None:
                ml = MlExtras(
                    outliers=tuple(int(i) for i in d["outliers"]),
                    weights=_ro([np.nan if w is None else w for w in d.get("weights") or []]),
                    bound_rms_deg=math.nan if d.get("bound_determined") is False
                    else _opt_float(d.get("bound_rms_deg")),
                    bound_max_deg=math.nan if d.get("bound_determined") is False
                    else _opt_float(d.get("bound_max_deg")),
                    sigma_g=_opt_float(d.get("sigma_g")), sigma_m=_opt_float(d.get("sigma_m")))
            mn = None
            if d.get("objective") is not None:
                mn = MinExtras(_opt_float(d.get("objective")), _opt_float(d.get("gradient_max")))
            cv = None
            if d.get("crossval") is not None and d.get("in_sample") is not None:
                cv = CrossValidation(logo=_spread(d["crossval"]), in_sample=_spread(d["in_sample"]))
            return cls(
                algorithm=d["algorithm"], policy=d["policy"], groups=_ro(d["groups"], np.int64),
                sensor_set=int(d.get("sensor_set", 1)), iterations=int(d["iterations"]),
                converged=bool(d["converged"]) and finite,
                message=d.get("message", "converged" if d["converged"] else "not converged"),
                eps=float(d["eps"]), max_iterations=int(d["max_iterations"]),
                coefficients=coefficients,
                figures=Figures(
                    delta_deg=_opt_float(d["delta_deg"]),
                    delta_stddev_deg=_opt_float(d["delta_stddev_deg"]),
                    max_error_deg=_nan(d["max_error_deg"]), delta_bh=_nan(d["delta_bh"]),
                    dip_deg=_nan(d["dip_deg"]), roll_diff_deg=_opt_float(d["roll_diff_deg"]),
                    roll_diff_topodroid_deg=_opt_float(d.get("roll_diff_topodroid_deg")),
                    shot_errors_deg=_ro([np.nan if e is None else e
                                         for e in d["shot_errors_deg"]])),
                saturated=_ro(sat, bool), g_zero=_ro(gz, bool),
                settings=MappingProxyType(dict(d.get("settings") or {})),
                crossval=cv, ml=ml, min=mn,
                choice=d.get("choice"), candidates=d.get("candidates"),
                warnings=tuple(str(w) for w in d.get("warnings") or ()),
                _verdict=None if d.get("verdict") is None else Verdict.from_dict(d["verdict"]),
            )
        except KeyError as e:
            raise ParseError(f"missing key {e.args[0]!r}", field=str(e.args[0])) from None

    def to_json(self, **kw: Any) -> str:
        """The dict form as JSON text."""
        return json.dumps(self.to_dict(), **kw)

    @classmethod
    def from_json(cls, text: str) -> CalibrationResult:
        """Read :meth:`to_json`'s text."""
        try:
            return cls.from_dict(json.loads(text))
        except json.JSONDecodeError as e:
            raise ParseError(e.msg, line=e.lineno, value=text[e.pos:e.pos + 20]) from None

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, CalibrationResult):
            return NotImplemented
        return _equal(self.verdict, other.verdict) and all(
            _equal(getattr(self, f.name), getattr(other, f.name))
            for f in dataclasses.fields(self) if f.name not in ("_verdict", "_judge"))

    __hash__ = None  # type: ignore[assignment]
