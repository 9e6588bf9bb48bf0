"""The result of a calibration: a frozen object with coefficients, figures, per-shot errors."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from distoxcal import _core
from distoxcal.errors import ParseError
from distoxcal.verdict import Verdict

__all__ = ["FORMAT_VERSION", "CalibrationResult"]

FORMAT_VERSION = 1
"""Version of the dict and JSON form written by :meth:`CalibrationResult.to_dict`."""

_ARRAYS = ("aG", "bG", "aM", "bM", "nL")
_FIGURES = ("bound_rms_deg", "bound_max_deg", "sigma_g", "sigma_m", "objective", "gradient_max")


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


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """A calibration: coefficients, how the fit ended, and its figures.

    Angles are in degrees. ``shot_errors_deg`` has one entry per shot, in file order, NaN for
    shots not in the fit (deleted, or group <= 0). ``delta_deg`` is TopoDroid's mean per-shot
    error over groups of two or more shots; ``delta_bh`` is Heeb's delta (100 x the RMS residual of
    unit vectors, not degrees). Every algorithm's figures follow Heeb's definitions.

    The maximum-likelihood fit adds ``outliers`` (shot indices), ``weights`` (per shot), the
    Cramér-Rao bound ``bound_rms_deg`` and ``bound_max_deg`` and the noise ``sigma_g`` and
    ``sigma_m`` (counts); the min algorithm its ``objective`` and ``gradient_max``; ``auto`` its
    ``choice`` and the ``candidates`` it weighed. ``in_sample`` and ``crossval`` are the spread
    figures of ``beyond.md`` 2 (``mean_deg rms_deg max_deg``), when computed.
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
    aG: np.ndarray  # noqa: N815 - the spec's names
    bG: np.ndarray  # noqa: N815
    aM: np.ndarray  # noqa: N815
    bM: np.ndarray  # noqa: N815
    nL: np.ndarray  # noqa: N815
    block: bytes
    delta_deg: float | None
    delta_stddev_deg: float | None
    max_error_deg: float
    delta_bh: float
    dip_deg: float
    roll_diff_deg: float | None
    roll_diff_topodroid_deg: float | None
    shot_errors_deg: np.ndarray
    saturated: np.ndarray
    g_zero: np.ndarray
    settings: Mapping[str, Any] = field(default_factory=dict)
    outliers: tuple[int, ...] | None = None
    weights: np.ndarray | None = None
    bound_rms_deg: float | None = None
    bound_max_deg: float | None = None
    sigma_g: float | None = None
    sigma_m: float | None = None
    objective: float | None = None
    gradient_max: float | None = None
    choice: str | None = None
    candidates: Mapping[str, Any] | None = None
    in_sample: Mapping[str, float] | None = None
    crossval: Mapping[str, float] | None = None
    verdict: Verdict | None = None
    format_version: int = FORMAT_VERSION

    @classmethod
    def _from_engine(
        cls, d: dict[str, Any], *, algorithm: str, policy: str, groups: np.ndarray,
        sensor_set: int, settings: Mapping[str, Any],
    ) -> CalibrationResult:
        """Build from the dict of ``_core.fit`` (internal)."""
        for k in ("aG", "bG", "aM", "bM", "nL", "shot_errors_deg", "saturated", "g_zero"):
            d[k].setflags(write=False)
        if "weights" in d:
            d["weights"].setflags(write=False)
            d["outliers"] = tuple(d["outliers"])
            del d["start_iterations"]
        if "reason" in d:
            del d["reason"], d["d"]
        # Optional fields the engine did not give fall back to their class-level default (None).
        d["settings"] = MappingProxyType(dict(settings))
        # The engine's dict has every field but these; taking it as __dict__ skips the
        # frozen dataclass's per-field object.__setattr__, which dominates a fast calibration.
        d.update(algorithm=algorithm, policy=policy, groups=groups, sensor_set=sensor_set,
                 format_version=FORMAT_VERSION)
        obj = cls.__new__(cls)
        object.__setattr__(obj, "__dict__", d)
        return obj

    # -- status, scipy style ------------------------------------------------------------------
    @property
    def success(self) -> bool:
        """Whether the fit converged."""
        return self.converged

    @property
    def status(self) -> int:
        """0 converged, 1 stopped at the iteration limit."""
        return 0 if self.converged else 1

    @property
    def coeff_hex(self) -> str:
        """The coefficient block in hex, as written to the instrument."""
        return self.block.hex()

    @property
    def nonlinear(self) -> bool:
        """Whether the calibration has a non-linear G term."""
        return bool(np.any(self.nL != 0))

    # -- use ------------------------------------------------------------------------------------
    def apply(self, raw: npt.ArrayLike) -> np.ndarray:
        """Calibrated G and M (scaled units, shape (n, 6)) of raw readings, shape (n, 6)."""
        r = np.ascontiguousarray(np.atleast_2d(np.asarray(raw, dtype=np.float64)))
        out: np.ndarray = _core.apply(r, self.aG, self.bG, self.aM, self.bM, self.nL)
        return out

    def angles(self, raw: npt.ArrayLike) -> np.ndarray:
        """Calibrated azimuth, clino and roll in degrees, shape (n, 3), of raw readings."""
        out: np.ndarray = _core.angles(self.apply(raw))
        return out

    # -- text -----------------------------------------------------------------------------------
    def summary(self) -> str:
        """The coefficients and figures as TopoDroid's coefficient dialog shows them."""
        from distoxcal.report.text import coefficients_text

        return coefficients_text(self)

    def __repr__(self) -> str:
        d = "n/a" if self.delta_deg is None else f"{self.delta_deg:.3f}"
        return (f"<CalibrationResult {self.algorithm} policy={self.policy} "
                f"iterations={self.iterations} converged={self.converged} delta_deg={d}>")

    # -- dict and JSON --------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict; NaN and missing figures become None."""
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
            **{k: _opt_floats(getattr(self, k)) for k in _ARRAYS},
            "coeff_hex": self.coeff_hex,
            "delta_deg": _opt_float(self.delta_deg),
            "delta_stddev_deg": _opt_float(self.delta_stddev_deg),
            "max_error_deg": _opt_float(self.max_error_deg),
            "delta_bh": _opt_float(self.delta_bh),
            "dip_deg": _opt_float(self.dip_deg),
            "roll_diff_deg": _opt_float(self.roll_diff_deg),
            "roll_diff_topodroid_deg": _opt_float(self.roll_diff_topodroid_deg),
            "shot_errors_deg": [_opt_float(e) for e in self.shot_errors_deg],
            "flags": {
                "saturated": np.flatnonzero(self.saturated).tolist(),
                "g_zero": np.flatnonzero(self.g_zero).tolist(),
            },
            "settings": dict(self.settings),
            "outliers": None if self.outliers is None else list(self.outliers),
            "weights": None if self.weights is None else [_opt_float(w) for w in self.weights],
            **{k: _opt_float(getattr(self, k)) for k in _FIGURES},
            "choice": self.choice,
            "candidates": None if self.candidates is None else dict(self.candidates),
            "in_sample": None if self.in_sample is None else dict(self.in_sample),
            "crossval": None if self.crossval is None else dict(self.crossval),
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
            arrays = {k: _ro(np.array(d[k], dtype=np.float64)) for k in _ARRAYS}
            # A result with a non-finite coefficient is never a converged calibration.
            finite = all(bool(np.all(np.isfinite(a))) for a in arrays.values())
            return cls(
                algorithm=d["algorithm"], policy=d["policy"], groups=_ro(d["groups"], np.int64),
                sensor_set=int(d.get("sensor_set", 1)), iterations=int(d["iterations"]),
                converged=bool(d["converged"]) and finite,
                message=d.get("message", "converged" if d["converged"] else "not converged"),
                eps=float(d["eps"]), max_iterations=int(d["max_iterations"]),
                aG=arrays["aG"], bG=arrays["bG"], aM=arrays["aM"], bM=arrays["bM"],
                nL=arrays["nL"], block=block, delta_deg=_opt_float(d["delta_deg"]),
                delta_stddev_deg=_opt_float(d["delta_stddev_deg"]),
                max_error_deg=_nan(d["max_error_deg"]), delta_bh=_nan(d["delta_bh"]),
                dip_deg=_nan(d["dip_deg"]), roll_diff_deg=_opt_float(d["roll_diff_deg"]),
                roll_diff_topodroid_deg=_opt_float(d.get("roll_diff_topodroid_deg")),
                shot_errors_deg=_ro([np.nan if e is None else e for e in d["shot_errors_deg"]]),
                saturated=_ro(sat, bool), g_zero=_ro(gz, bool),
                settings=MappingProxyType(dict(d.get("settings") or {})),
                outliers=None if d.get("outliers") is None else tuple(d["outliers"]),
                weights=None if d.get("weights") is None
                else _ro([np.nan if w is None else w for w in d["weights"]]),
                bound_rms_deg=_opt_float(d.get("bound_rms_deg")),
                bound_max_deg=_opt_float(d.get("bound_max_deg")),
                sigma_g=_opt_float(d.get("sigma_g")), sigma_m=_opt_float(d.get("sigma_m")),
                objective=_opt_float(d.get("objective")),
                gradient_max=_opt_float(d.get("gradient_max")),
                choice=d.get("choice"), candidates=d.get("candidates"),
                in_sample=d.get("in_sample"), crossval=d.get("crossval"),
                verdict=None if d.get("verdict") is None else Verdict.from_dict(d["verdict"]),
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
        for f in fields(self):
            a, b = getattr(self, f.name), getattr(other, f.name)
            if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
                if a is None or b is None or not np.array_equal(
                        a, b, equal_nan=np.asarray(a).dtype.kind == "f"):
                    return False
            elif isinstance(a, Mapping) and isinstance(b, Mapping):
                if dict(a) != dict(b):
                    return False
            elif a != b:
                return False
        return True

    __hash__ = None  # type: ignore[assignment]

