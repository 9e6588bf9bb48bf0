"""Text views of a calibration.

As TopoDroid's coefficient dialog shows them (``calibration.md`` 5.1), with the error histogram
and a per-shot table.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from distoxcal.summary import coefficient_rows as _coefficient_rows
from distoxcal.summary import coefficients_text
from distoxcal.summary import num as _num

if TYPE_CHECKING:
    from distoxcal.result import CalibrationResult
    from distoxcal.shots import Shots

__all__ = ["coefficients_text", "histogram_text", "shot_flags", "shots_table", "stored_text"]


def stored_text(sets: Sequence[Any], figures: Mapping[str, Any]) -> str:
    """A stored block, decoded, with the figures stored beside it (no histogram).

    ``sets`` holds each sensor set's coefficients, readable as ``c["aG"]`` ... ``c["nL"]`` and
    ``c["block"]`` (:class:`~distoxcal.coefficients.Coefficients`). This is what TopoDroid's
    dialog shows for stored coefficients.
    """
    lines: list[str] = []
    for k, c in enumerate(sets, start=1):
        if len(sets) > 1:
            lines.append(f"Sensor set {k}:")
        lines += _coefficient_rows(np.asarray(c["bG"]), np.asarray(c["aG"]),
                                   np.asarray(c["bM"]), np.asarray(c["aM"]),
                                   np.asarray(c["nL"]))
        lines.append(f"Coefficients: {bytes(c['block']).hex()}")
        lines.append("")
    it = figures.get("iterations")
    lines += [
        f"Average error: {_num(figures.get('delta_deg'))}° "
        f"(Heeb's delta {_num(figures.get('delta_bh'), '{:.3f}')})",
        f"Error stddev: {_num(figures.get('delta_stddev_deg'))}°",
        f"Max. error: {_num(figures.get('max_error_deg'))}°",
        f"Iterations: {'n/a' if it is None else it}",
        f"Magn. dip: {_num(figures.get('dip_deg'))}°",
        f"Roll diff.: {_num(figures.get('roll_diff_deg'))}°",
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
        if r.figures.shot_errors_deg[i] > 1.0:
            f.append("error>1°")
        if r.ml is not None and i in r.ml.outliers:
            f.append("outlier")
        out.append(",".join(f))
    return out


def shots_table(r: CalibrationResult, shots: Shots, extra: list[str] | None = None) -> str:
    """One line per shot: index, group, error, uncalibrated azimuth, clino, roll, flags (and the
    ``extra`` flags given per shot, such as the diagnostics')."""
    ang = shots.uncalibrated()
    flags = shot_flags(r, shots)
    if extra is not None:
        flags = [",".join(x for x in pair if x) for pair in zip(flags, extra, strict=True)]
    out = ["    #  group  error°  azimuth°  clino°   roll°  flags"]
    for i in range(len(shots)):
        err = r.figures.shot_errors_deg[i]
        es = "     -" if math.isnan(err) else f"{err:6.3f}"
        out.append(f"{i + 1:5d} {int(r.groups[i]):6d}  {es}  {ang[i, 0]:8.2f} {ang[i, 1]:7.2f} "
                   f"{ang[i, 2]:7.2f}  {flags[i]}")
    return "\n".join(out)
