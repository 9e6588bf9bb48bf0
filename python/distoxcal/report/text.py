"""Text views of a calibration.

As TopoDroid's coefficient dialog shows them (``calibration.md`` 5.1), with the error histogram
and a per-shot table.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from distoxcal.result import CalibrationResult
    from distoxcal.shots import Shots

__all__ = ["coefficients_text", "histogram_text", "shot_flags", "shots_table"]


def _num(x: float | None, fmt: str = "{:.4f}") -> str:
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x)


def coefficients_text(r: CalibrationResult) -> str:
    """Coefficient rows (``b`` then the matrix row, each %8.4f), figures and the block in hex."""
    lines = []
    for name, b, a in (("G", r.bG, r.aG), ("M", r.bM, r.aM)):
        for k in range(3):
            lines.append(f"{name}{'xyz'[k]} {b[k]:8.4f} {a[k, 0]:8.4f} {a[k, 1]:8.4f} "
                         f"{a[k, 2]:8.4f}")
    lines.append(f"NL  {r.nL[0]:8.4f} {r.nL[1]:8.4f} {r.nL[2]:8.4f}")
    lines += [
        "",
        f"Algorithm: {r.algorithm}, groups {r.policy}, sensor set {r.sensor_set}",
        f"Average error: {_num(r.delta_deg)}° (BH delta {r.delta_bh:.3f})",
        f"Error stddev: {_num(r.delta_stddev_deg)}°",
        f"Max. error: {r.max_error_deg:.4f}°",
        f"Iterations: {r.iterations} ({r.message})",
        f"Magn. dip: {r.dip_deg:.4f}°",
        f"Roll diff.: {_num(r.roll_diff_deg)}°",
        f"Coefficients: {r.coeff_hex}",
    ]
    return "\n".join(lines)


def histogram_text(errors_deg: np.ndarray, *, bins: int = 20, width: int = 40) -> str:
    """The per-shot error histogram in 0.1° bins, as TopoDroid's, with marks at 0.5° and 1°.

    Values past the last bin are counted on a line of their own.
    """
    e = np.asarray(errors_deg, dtype=float)
    e = e[~np.isnan(e)]
    idx = np.floor(e * 10).astype(int)
    counts = np.bincount(idx[(idx >= 0) & (idx < bins)], minlength=bins)
    over = int(np.count_nonzero(idx >= bins))
    top = max(int(counts.max()) if len(counts) else 0, over, 1)
    out = ["Error histogram (0.1° bins):"]
    for b in range(bins):
        mark = " <- 0.5°" if b == 5 else (" <- 1.0°" if b == 10 else "")
        bar = "#" * round(counts[b] * width / top)
        out.append(f"{b / 10:4.1f}-{(b + 1) / 10:3.1f} {counts[b]:3d} {bar}{mark}")
    if over:
        out.append(f"  >={bins / 10:3.1f} {over:3d} {'#' * round(over * width / top)}")
    return "\n".join(out)


def shot_flags(r: CalibrationResult, shots: Shots) -> list[str]:
    """Per-shot flag words: saturated, g-zero, deleted, error>1°."""
    out = []
    for i in range(len(shots)):
        f = []
        if r.saturated[i]:
            f.append("saturated")
        if r.g_zero[i]:
            f.append("g-zero")
        if shots.status[i]:
            f.append("deleted")
        if r.shot_errors_deg[i] > 1.0:
            f.append("error>1°")
        out.append(",".join(f))
    return out


def shots_table(r: CalibrationResult, shots: Shots) -> str:
    """One line per shot: index, group, error, uncalibrated azimuth, clino, roll, flags."""
    ang = shots.uncalibrated()
    flags = shot_flags(r, shots)
    out = ["    #  group  error°  azimuth°  clino°   roll°  flags"]
    for i in range(len(shots)):
        err = r.shot_errors_deg[i]
        es = "     -" if math.isnan(err) else f"{err:6.3f}"
        out.append(f"{i + 1:5d} {int(r.groups[i]):6d}  {es}  {ang[i, 0]:8.2f} {ang[i, 1]:7.2f} "
                   f"{ang[i, 2]:7.2f}  {flags[i]}")
    return "\n".join(out)
