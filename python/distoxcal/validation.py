"""Judging calibrations against each other and shot by shot: validation of two calibrations
(``calibration.md`` 5.3), the two sensor sets' direction difference (4.5) and per-shot
diagnostics (calibrated |G|, |M| and G-M angle with 3-sigma flags)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from distoxcal import _core
from distoxcal.coefficients import NAMES, Coefficients
from distoxcal.errors import OptionError
from distoxcal.result import CalibrationResult
from distoxcal.shots import Shots

__all__ = ["Diagnostics", "Validation", "coefficient_vector", "diagnostics",
           "sensor_difference", "validate"]


def coefficient_vector(r: CalibrationResult | Coefficients | Any) -> np.ndarray:
    """The 27 coefficients aG, bG, aM, bM, nL as one flat array (the engine's form), of a result,
    a :class:`~distoxcal.coefficients.Coefficients` or anything with those five attributes."""
    c = getattr(r, "coefficients", r)
    if isinstance(c, Coefficients):
        return c.vector
    return Coefficients(**{k: getattr(r, k) for k in NAMES}).vector


def _stats(s: _core.ErrorStats) -> dict[str, Any]:
    return s._asdict()


@dataclass(frozen=True, eq=False)
class Validation:
    """Validation of calibration A against B.

    ``b_on_a`` is B's accuracy on A's shots, ``a_on_b`` A's on B's, and ``difference`` the angle
    between the two calibrations' directions over both sets of shots; each has ``mean_deg``,
    ``stddev_deg``, ``max_deg`` and ``values_deg`` (the per-shot values, for histograms).
    """

    b_on_a: dict[str, Any]
    a_on_b: dict[str, Any]
    difference: dict[str, Any]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        def clean(d: dict[str, Any]) -> dict[str, Any]:
            return {**d, "values_deg": [float(v) for v in d["values_deg"]]}

        return {"b_on_a": clean(self.b_on_a), "a_on_b": clean(self.a_on_b),
                "difference": clean(self.difference)}


def validate(a: Shots, ra: CalibrationResult, b: Shots, rb: CalibrationResult) -> Validation:
    """Validate calibration ``ra`` (of shots ``a``) against ``rb`` (of shots ``b``).

    The groups used are each result's own.
    """
    d = _core.validate((a.raw_f64, ra.groups, a.status), ra.coefficients.vector,
                       (b.raw_f64, rb.groups, b.status), rb.coefficients.vector)
    return Validation(b_on_a=_stats(d.b_on_a), a_on_b=_stats(d.a_on_b),
                      difference=_stats(d.difference))


def sensor_difference(shots: Shots, r1: CalibrationResult,
                      r2: CalibrationResult) -> dict[str, Any]:
    """Angle between the two sensor sets' calibrated directions: per shot (NaN where a shot is
    not usable) with its mean, population standard deviation and maximum, degrees."""
    if shots.raw2_f64 is None:
        raise OptionError("shots", "one sensor set", "shots with two sensor sets")
    per = _core.sensor_difference(shots.raw_f64, shots.raw2_f64, r1.groups, shots.status,
                                  coefficient_vector(r1), coefficient_vector(r2))
    v = per[~np.isnan(per)]
    return {"mean_deg": float(v.mean()), "stddev_deg": float(v.std()),
            "max_deg": float(v.max()), "shot_deg": per}


@dataclass(frozen=True, eq=False)
class Diagnostics:
    """Per-shot calibrated |G|, |M| and G-M angle (degrees), each with a flag where it is more
    than three standard deviations from the mean over the fitted shots."""

    g_norm: np.ndarray
    m_norm: np.ndarray
    gm_angle_deg: np.ndarray
    g_flag: np.ndarray
    m_flag: np.ndarray
    angle_flag: np.ndarray

    def flags(self) -> list[str]:
        """Per-shot flag words: |G|, |M| or angle beyond 3 sigma."""
        out = []
        for g, m, a in zip(self.g_flag, self.m_flag, self.angle_flag, strict=True):
            out.append(",".join(w for w, f in (("|G|>3σ", g), ("|M|>3σ", m), ("G-M>3σ", a))
                                if f))
        return out

    def to_dict(self) -> dict[str, list[Any]]:
        """JSON-ready dict."""
        return {k: getattr(self, k).tolist() for k in
                ("g_norm", "m_norm", "gm_angle_deg", "g_flag", "m_flag", "angle_flag")}


def diagnostics(shots: Shots, result: CalibrationResult) -> Diagnostics:
    """Calibrated |G|, |M| and G-M angle of every shot, flagged beyond 3 sigma."""
    d = _core.diagnostics(shots.raw_f64, coefficient_vector(result))
    fitted = (shots.status == 0) & (result.groups > 0)

    def flag(v: np.ndarray) -> np.ndarray:
        ref = v[fitted] if fitted.any() else v
        sd = ref.std()
        return np.asarray(np.abs(v - ref.mean()) > 3 * sd) if sd > 0 else np.zeros(len(v), bool)

    return Diagnostics(g_norm=d.g_norm, m_norm=d.m_norm, gm_angle_deg=d.gm_angle_deg,
                       g_flag=flag(d.g_norm), m_flag=flag(d.m_norm),
                       angle_flag=flag(d.gm_angle_deg))
