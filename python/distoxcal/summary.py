"""A calibration as text, as TopoDroid's coefficient dialog shows it: the coefficient rows, the
figures, the block in hex, and what auto, cross-validation, the ml fit and the verdict add.

Results know nothing of rendering beyond this text; ``report/`` reuses it.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from distoxcal.result import CalibrationResult

__all__ = ["NOT_DETERMINED", "coefficient_rows", "coefficients_text", "num"]

NOT_DETERMINED = "not determined (the shots do not pin the calibration down)"
"""How a bound that says nothing is shown (:data:`distoxcal.result.BOUND_LIMIT_DEG`)."""


def num(x: float | None, fmt: str = "{:.4f}") -> str:
    """``x`` formatted, or "n/a" for None and NaN."""
    return "n/a" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x)


def coefficient_rows(bG: np.ndarray, aG: np.ndarray, bM: np.ndarray, aM: np.ndarray,  # noqa: N803
                     nL: np.ndarray) -> list[str]:  # noqa: N803
    """The coefficient rows: ``b`` then the matrix row, each %8.4f, then the non-linear terms."""
    lines = []
    for name, b, a in (("G", bG, aG), ("M", bM, aM)):
        for k in range(3):
            lines.append(f"{name}{'xyz'[k]} {b[k]:8.4f} {a[k, 0]:8.4f} {a[k, 1]:8.4f} "
                         f"{a[k, 2]:8.4f}")
    lines.append(f"NL  {nL[0]:8.4f} {nL[1]:8.4f} {nL[2]:8.4f}")
    return lines


def coefficients_text(r: CalibrationResult) -> str:
    """Coefficient rows, figures and the block in hex, and what the result adds to them."""
    c, f = r.coefficients, r.figures
    lines = coefficient_rows(c.bG, c.aG, c.bM, c.aM, c.nL)
    lines += [
        "",
        f"Algorithm: {r.algorithm}, groups {r.policy}, sensor set {r.sensor_set}",
        f"Average error: {num(f.delta_deg)}° (Heeb's delta {f.delta_bh:.3f})",
        f"Error stddev: {num(f.delta_stddev_deg)}°",
        f"Max. error: {f.max_error_deg:.4f}°",
        f"Iterations: {r.iterations} ({r.message})",
        f"Magn. dip: {f.dip_deg:.4f}°",
        f"Roll diff.: {num(f.roll_diff_deg)}°",
        f"Coefficients: {c.block.hex()}",
    ]
    if r.choice is not None:
        lines.append(f"Chosen by auto: {r.choice}")
    cv = r.crossval
    if cv is not None:
        lines.append(f"Direction spread in groups: in-sample RMS {cv.in_sample['rms_deg']:.3f}°, "
                     f"cross-validated (leave one group out) RMS {cv['rms_deg']:.3f}° "
                     f"(mean {cv['mean_deg']:.3f}°, max {cv['max_deg']:.3f}°)")
    ml = r.ml
    if ml is not None:
        if ml.bound_determined:
            lines.append(f"Uncertainty (Cramér-Rao bound): RMS {ml.bound_rms_deg:.3f}°, "
                         f"worst {num(ml.bound_max_deg, '{:.3f}')}° over the sphere")
        elif ml.bound_determined is False:
            lines.append(f"Uncertainty (Cramér-Rao bound): {NOT_DETERMINED}")
        if ml.sigma_g is not None:
            lines.append(f"Noise: G {ml.sigma_g:.1f}, M {num(ml.sigma_m, '{:.1f}')} counts")
        if ml.outliers:
            named = ", ".join(f"{i + 1} (weight {ml.weights[i]:.2f})" for i in ml.outliers)
            lines.append(f"Outliers: {named}")
        else:
            lines.append("Outliers: none")
    if r.min is not None and r.min.objective is not None:
        lines.append(f"Error function E (matrices' traces held fixed): {r.min.objective:.6g} "
                     f"(largest gradient component {num(r.min.gradient_max, '{:.2e}')})")
    if r.verdict is not None:
        lines += ["", r.verdict.text()]
    return "\n".join(lines)
