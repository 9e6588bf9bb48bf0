"""How far a survey shot moves from one calibration to the next: the drift between two
calibrations of one instrument, over the sphere and over their own shots.

Over the sphere: the readings that calibration ``a`` maps to each orientation of a fixed
quasi-uniform set (:func:`distoxcal.sim_change.orientations`: uniform in direction and roll, in
a field of ``a``'s dip) are turned into directions by both calibrations, through the engine's
own angles; the angle between the two is how far that shot moves. Its RMS and its worst over
the set are ``rms_deg`` and ``max_deg``. Over the shots: the validation figure
(:func:`distoxcal.validation.validate`'s ``difference``: the angle between the two
calibrations' directions over both calibrations' shots), where both results were computed.

>>> import numpy as np
>>> from distoxcal.coefficients import Coefficients
>>> a = Coefficients(aG=np.eye(3), bG=np.zeros(3), aM=np.eye(3), bM=np.zeros(3), nL=np.zeros(3))
>>> turn = np.array([[np.cos(0.01), 0, np.sin(0.01)], [0, 1, 0], [-np.sin(0.01), 0, np.cos(0.01)]])
>>> b = Coefficients(aG=turn, bG=np.zeros(3), aM=turn, bM=np.zeros(3), nL=np.zeros(3))
>>> d = drift(a, b, dip_deg=60.0)
>>> round(d.rms_deg, 4), round(d.max_deg, 4), round(float(np.degrees(0.01)), 4)
(0.573, 0.573, 0.573)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from distoxcal.coefficients import Coefficients
from distoxcal.errors import OptionError
from distoxcal.fields import unit_angle_deg
from distoxcal.result import CalibrationResult
from distoxcal.shots import Shots
from distoxcal.sim_change import ORIENTATIONS, orientations
from distoxcal.simulate import Truth
from distoxcal.standard import sensor_frame

__all__ = ["Drift", "drift"]


@dataclass(frozen=True)
class Drift:
    """How far a survey shot moves from calibration ``a`` to ``b``: ``rms_deg`` and ``max_deg``
    over ``orientations`` orientations of the sphere in a field of dip ``dip_deg``;
    ``shots_mean_deg`` and ``shots_max_deg`` the validation figure over both calibrations' shots
    (None where a result was not computed here)."""

    rms_deg: float
    max_deg: float
    dip_deg: float
    orientations: int
    shots_mean_deg: float | None = None
    shots_max_deg: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"rms_deg": self.rms_deg, "max_deg": self.max_deg, "dip_deg": self.dip_deg,
                "orientations": self.orientations, "shots_mean_deg": self.shots_mean_deg,
                "shots_max_deg": self.shots_max_deg}


def _coefficients(c: Any) -> Coefficients:
    c = getattr(c, "coefficients", c)
    if not isinstance(c, Coefficients):
        raise OptionError("calibration", type(c).__name__, "a result or its coefficients")
    return c


def _units(angles_deg: np.ndarray) -> np.ndarray:
    az, cl = np.radians(angles_deg[:, 0]), np.radians(angles_deg[:, 1])
    return np.stack([np.cos(cl) * np.cos(az), np.cos(cl) * np.sin(az), np.sin(cl)], axis=1)


def drift(a: CalibrationResult | Coefficients, b: CalibrationResult | Coefficients, *,
          dip_deg: float | None = None, shots_a: Shots | None = None,
          shots_b: Shots | None = None, n: int = ORIENTATIONS) -> Drift:
    """The drift from calibration ``a`` to ``b`` (results, or coefficients with ``dip_deg``).

    ``dip_deg`` defaults to ``a``'s (else ``b``'s) computed dip. With both results computed and
    their shots (``shots_a``, ``shots_b``: each result's own), the validation figure too.
    """
    ca, cb = _coefficients(a), _coefficients(b)
    if dip_deg is None:
        for r in (a, b):
            d = getattr(getattr(r, "figures", None), "dip_deg", None)
            if d is not None and math.isfinite(float(d)):
                dip_deg = float(d)
                break
    if dip_deg is None or not math.isfinite(float(dip_deg)):
        raise OptionError("dip_deg", dip_deg, "the field's dip in degrees (neither "
                                              "calibration gives one)")
    o = orientations(n)
    g, m = sensor_frame(o[:, 0], o[:, 1], o[:, 2], math.radians(float(dip_deg)))
    raw = Truth(np.asarray(ca.aG), np.asarray(ca.bG), np.asarray(ca.aM), np.asarray(ca.bM),
                np.asarray(ca.nL), float(dip_deg)).raw(g, m)
    ua, ub = _units(ca.angles(raw)), _units(cb.angles(raw))
    ang = unit_angle_deg(ua, ub)
    ang = ang[np.isfinite(ang)]
    mean = mx = None
    if (isinstance(a, CalibrationResult) and isinstance(b, CalibrationResult)
            and shots_a is not None and shots_b is not None):
        from distoxcal.validation import validate

        diff = validate(shots_a, a, shots_b, b).difference
        mean, mx = float(diff["mean_deg"]), float(diff["max_deg"])
    return Drift(rms_deg=float(np.sqrt(np.mean(ang ** 2))) if len(ang) else math.nan,
                 max_deg=float(ang.max()) if len(ang) else math.nan, dip_deg=float(dip_deg),
                 orientations=len(ang), shots_mean_deg=mean, shots_max_deg=mx)
