"""Angular coverage of calibration shots, with the two hemisphere discs as arrays (drawn by
:func:`distoxcal.report.plots.save_coverage_png`).

>>> import distoxcal
>>> shots = distoxcal.load("tests/data/real/distox2-a.csv")
>>> c = coverage(shots)
>>> round(c.raw, 1), c.warning is None
(98.4, True)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from distoxcal import _core
from distoxcal.shots import Shots

if TYPE_CHECKING:
    from distoxcal.result import CalibrationResult

__all__ = ["WARN_BELOW", "CoverageReport", "coverage", "disc_images", "raw_coverage"]

WARN_BELOW = 95.0
"""Coverage (percent) below which TopoDroid warns before writing coefficients."""

_sizes, _CELLS = _core.coverage_grid()
_SIZES = np.asarray(_sizes)
_STARTS = np.concatenate([[0], np.cumsum(_SIZES)])


@dataclass(frozen=True, eq=False)
class CoverageReport:
    """Coverage percentages and cell values (1 uncovered ... 0 covered, 4586 cells).

    ``calibrated`` is None without a calibration; it includes the non-linear term, which
    TopoDroid leaves out.
    """

    raw: float
    calibrated: float | None
    g: float
    m: float
    roll: float
    raw_values: np.ndarray
    calibrated_values: np.ndarray | None

    @property
    def warning(self) -> str | None:
        """TopoDroid's warning when the raw coverage is under 95%, else None."""
        if self.raw < WARN_BELOW:
            return f"angle coverage {self.raw:.1f}% is below {WARN_BELOW:.0f}%"
        return None

    def to_dict(self) -> dict[str, float | None]:
        """The percentages."""
        return {"raw": self.raw, "calibrated": self.calibrated, "g": self.g, "m": self.m,
                "roll": self.roll}


def raw_coverage(shots: Shots) -> float:
    """TopoDroid's angle coverage (percent) of the raw shots in their own groups, alone: the
    figure :attr:`CoverageReport.raw` and its warning give, without the other four (the live
    guidance asks for it at every shot)."""
    pct, _ = _core.coverage(shots.raw_f64, shots.groups, shots.status, "raw")
    return float(pct)


def coverage(shots: Shots, result: CalibrationResult | None = None) -> CoverageReport:
    """Raw, G, M and roll coverage of the shots, and calibrated coverage under ``result``.

    With a result, the shots are grouped as its fit grouped them; without one, as
    :func:`distoxcal.calibrate` would group them (their own groups, or fours when they have
    none). Coverage counts the shots a fit uses: an ungrouped shot is in none.
    """
    if result is None:
        from distoxcal.calibrate import resolve_groups
        from distoxcal.errors import DistoxcalError

        try:
            groups = resolve_groups(shots, None)[1]
        except DistoxcalError:  # too few to group: none is in a fit
            groups = shots.groups
    else:
        groups = np.asarray(result.groups, dtype=np.int64)
    args = (shots.raw_f64, groups, shots.status)
    raw, raw_v = _core.coverage(*args, "raw")
    cal, cal_v = (None, None) if result is None else _core.coverage(
        *args, "calibrated", result.coefficients.vector)
    g, _ = _core.coverage(*args, "g")
    m, _ = _core.coverage(*args, "m")
    roll, _ = _core.coverage(*args, "roll")
    return CoverageReport(raw=raw, calibrated=cal, g=g, m=m, roll=roll, raw_values=raw_v,
                          calibrated_values=cal_v)


def _ring_value(values: np.ndarray, ring: np.ndarray, frac: np.ndarray) -> np.ndarray:
    """Values interpolated in azimuth within each ring."""
    t = _SIZES[ring]
    x = frac * t
    x0 = np.floor(x).astype(int)
    w = x - x0
    a = values[_STARTS[ring] + x0 % t]
    b = values[_STARTS[ring] + (x0 + 1) % t]
    out: np.ndarray = (1 - w) * a + w * b
    return out


def disc_images(values: np.ndarray, size: int = 181) -> tuple[np.ndarray, np.ndarray]:
    """The upper and lower hemisphere discs as TopoDroid draws them, seen from above (north up,
    east right): arrays (size, size) of cell values, NaN outside the disc."""
    half = size // 2
    j, i = np.mgrid[-half:half + 1, -half:half + 1].astype(float)
    rho = np.hypot(i, j)
    inside = rho < 90 * half / 90
    p = np.floor(rho * 90 / half)
    frac = (np.arctan2(i, -j) + np.pi) / (2 * np.pi)
    r1 = np.minimum((p // 3).astype(int), 30)
    r2 = np.minimum(r1 + 1, 30)
    w = (p % 3) / 3
    out = []
    for lower in (False, True):
        a1 = 60 - r1 if lower else r1
        a2 = 60 - r2 if lower else r2
        v = (1 - w) * _ring_value(values, a1, frac) + w * _ring_value(values, a2, frac)
        out.append(np.where(inside, v, np.nan))
    return out[0], out[1]
