"""The one entry point for computing a calibration."""

from __future__ import annotations

import math
import os
import warnings
from typing import Any

import numpy as np
import numpy.typing as npt

from distoxcal import _core
from distoxcal.errors import DistoxcalWarning, OptionError
from distoxcal.result import CalibrationResult
from distoxcal.shots import Shots

__all__ = ["ALGORITHMS", "POLICIES", "calibrate", "resolve_groups"]

ALGORITHMS = ("linear", "nonlinear")
"""Algorithms :func:`calibrate` offers."""
POLICIES = ("file", "four", "first16")
"""Named grouping policies."""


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


def _check_options(algorithm: str, eps: float, max_iterations: int, sensor_set: int) -> None:
    if algorithm not in ALGORITHMS:
        raise OptionError("algorithm", algorithm, ALGORITHMS)
    if (not isinstance(eps, (int, float)) or isinstance(eps, bool) or not math.isfinite(eps)
            or eps <= 0):
        raise OptionError("eps", eps, "a positive number")
    if not isinstance(max_iterations, (int, np.integer)) or isinstance(max_iterations, bool) \
            or max_iterations < 1:
        raise OptionError("max_iterations", max_iterations, "a positive integer")
    if sensor_set not in (1, 2):
        raise OptionError("sensor_set", sensor_set, "1 or 2")


def calibrate(
    shots: Shots | str | os.PathLike[str],
    *,
    algorithm: str = "linear",
    groups: str | npt.ArrayLike | None = None,
    eps: float = 1e-6,
    max_iterations: int = 200,
    sensor_set: int = 1,
) -> CalibrationResult:
    """Compute a calibration with Beat Heeb's algorithm.

    Parameters
    ----------
    shots : Shots or path
        The calibration shots, or a file to :func:`distoxcal.load`.
    algorithm : {"linear", "nonlinear"}
        Heeb's linear algorithm, or with the quadratic G term.
    groups : {"file", "four", "first16"} or array of int, optional
        The file's groups, TopoDroid's groups of four, PocketTopo's first 16 in fours then one
        group per shot, or one group per shot given. Default: the file's when it has any
        positive group, else ``"four"``.
    eps : float
        Exit error: the iteration stops when no matrix coefficient moves by more. Below 1e-6 it
        is raised to 1e-6 with a warning, as TopoDroid does.
    max_iterations : int
        Iteration limit; reaching it means not converged. Below 10 it is raised to 10.
    sensor_set : {1, 2}
        Which sensor set to calibrate, on instruments with two.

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
    >>> r = distoxcal.calibrate("tests/data/real/distox2-a.csv", groups="four")
    >>> r.iterations, r.converged, round(r.delta_deg, 3)
    (37, True, 0.425)
    >>> r.coeff_hex[:16]
    '5709086e17001dff'

    """
    _check_options(algorithm, eps, max_iterations, sensor_set)
    if not isinstance(shots, Shots):
        from distoxcal.io import load

        shots = load(shots)
    if sensor_set == 2 and shots.raw2 is None:
        raise OptionError("sensor_set", sensor_set, "1: these shots have one sensor set")
    policy, g = resolve_groups(shots, groups)
    d: dict[str, Any] = _core.heeb(
        shots.raw_f64, g, shots.status, nonlinear=algorithm == "nonlinear", eps=float(eps),
        max_iterations=int(min(max_iterations, 2**32 - 1)), raw2=shots.raw2_f64,
        sensor_set=sensor_set,
    )
    if d["eps"] != eps:
        warnings.warn(f"eps={eps!r} is below {_core.MIN_EPS}: raised to {d['eps']}",
                      DistoxcalWarning, stacklevel=2)
    if d["max_iterations"] != max_iterations:
        warnings.warn(f"max_iterations={max_iterations!r} is below {_core.MIN_MAX_ITERATIONS}: "
                      f"raised to {d['max_iterations']}", DistoxcalWarning, stacklevel=2)
    return CalibrationResult._from_engine(d, algorithm=algorithm, policy=policy, groups=g,
                                          sensor_set=sensor_set)
