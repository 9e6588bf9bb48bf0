"""Group assignment for the store's ``shot group``, and the "far from its group" flag.

``four`` and ``first16`` are the engine's (``calibration.md`` 2.2, 2.3). ``angle`` is the policy
"by angular distance" that TopoDroid dropped, made to work: consecutive shots whose uncalibrated
laser direction stays within ``tolerance`` degrees of their group's running mean direction form
one group, and a shot further away starts the next group. The direction is that of the laser axis
(from the uncalibrated azimuth and clino), so the roll about the laser axis, which a calibration
group is made of, does not count.

Pure functions of :class:`distoxcal.Shots`; nothing here touches the database.
"""

from __future__ import annotations

import math

import numpy as np

from distoxcal import _core
from distoxcal.errors import OptionError
from distoxcal.shots import NORMAL, Shots

__all__ = ["GROUP_POLICIES", "angle_groups", "directions", "far_from_group", "regroup", "runs"]

GROUP_POLICIES = ("four", "first16", "angle")
"""Policies of :func:`regroup`."""
DEFAULT_TOLERANCE = 40.0
"""Degrees: TopoDroid's ``DISTOX_GROUP_DISTANCE`` default."""


def check_tolerance(tolerance: float) -> float:
    """``tolerance`` as a float in 0..180 degrees, else OptionError."""
    if not isinstance(tolerance, (int, float)) or isinstance(tolerance, bool) \
            or not math.isfinite(tolerance) or not 0 <= tolerance <= 180:
        raise OptionError("tolerance", tolerance, "degrees from 0 to 180")
    return float(tolerance)


def directions(shots: Shots) -> np.ndarray:
    """Unit vectors of the uncalibrated laser direction, shape (n, 3); NaN where undefined.

    Examples
    --------
    >>> s = Shots.from_arrays([[0, 0, 16000, 8000, 0, 14000]])
    >>> (directions(s).round(3) + 0.0).tolist()
    [[1.0, 0.0, 0.0]]

    """
    ang = np.radians(shots.uncalibrated())
    b, c = ang[:, 0], ang[:, 1]
    return np.column_stack([np.cos(c) * np.cos(b), np.cos(c) * np.sin(b), np.sin(c)])


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    nu, nv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if nu == 0 or nv == 0:
        return 0.0
    return math.degrees(math.acos(max(-1.0, min(1.0, float(u @ v) / (nu * nv)))))


def runs(groups: np.ndarray, in_fit: np.ndarray) -> list[list[int]]:
    """The groups as the fit sees them (``calibration.md`` 2.4): shot indices of each run.

    A run is the shots that share a positive group number, contiguous in shot order; shots with
    group <= 0, or not in the fit, between members do not break it; a number that comes back after
    another positive group starts a new run.

    Examples
    --------
    >>> runs(np.array([1, 0, 1, 2, 1]), np.ones(5, bool))
    [[0, 2], [3], [4]]

    """
    out: list[list[int]] = []
    cur: int | None = None
    for i, g in enumerate(groups):
        if g <= 0 or not in_fit[i]:
            continue
        if cur == g:
            out[-1].append(i)
        else:
            out.append([i])
            cur = int(g)
    return out


def angle_groups(shots: Shots, *, tolerance: float = DEFAULT_TOLERANCE,
                 start: int | None = None, skip: np.ndarray | None = None) -> np.ndarray:
    """Groups by angular distance to the running mean direction of the group being built.

    Parameters
    ----------
    shots : Shots
        The shots, with their current groups and status.
    tolerance : float
        Degrees: a shot further than this from its group's mean direction starts a new group.
    start : int, optional
        0-based index: the shot keeps its group, which continues for the shots after it; shots
        before it keep theirs. By default groups are numbered from 1 at the first shot.
    skip : ndarray of bool, optional
        Shots that keep their group and take no part (deleted shots always do).

    Returns
    -------
    ndarray of int64
        The new group of every shot. A shot without a direction (G-zero) gets group 0.

    """
    tol = check_tolerance(tolerance)
    n = len(shots)
    groups = np.array(shots.groups, dtype=np.int64)
    keep = shots.status != NORMAL
    if skip is not None:
        keep = keep | np.asarray(skip, dtype=bool)
    dirs = directions(shots)
    ok = np.all(np.isfinite(dirs), axis=1)
    total: np.ndarray | None = None
    if start is None:
        group, first = 1, 0
    else:
        if not 0 <= start < n:
            raise OptionError("start", start, f"a shot index from 0 to {n - 1}")
        group, first = int(groups[start]), start + 1
        # the running mean starts from the start shot's group as it stands
        for r in runs(groups, ~keep & ok):
            if start in r:
                total = dirs[[i for i in r if i <= start]].sum(axis=0)
        if total is None and ok[start]:
            total = dirs[start].copy()
    for k in range(first, n):
        if keep[k]:
            continue
        if not ok[k]:
            groups[k] = 0
            continue
        if total is not None and _angle_deg(total, dirs[k]) > tol:
            group += 1
            total = None
        groups[k] = group
        total = dirs[k].copy() if total is None else total + dirs[k]
    return groups


def regroup(shots: Shots, policy: str, *, start: int | None = None,
            tolerance: float = DEFAULT_TOLERANCE) -> np.ndarray:
    """New groups by ``policy`` ("four", "first16" or "angle"), from the beginning or from a shot.

    From a shot (``start``, 0-based) this is ``calibration.md`` 2.3 but shots with a negative
    group keep it and take no slot; from the beginning it is 2.2, which overwrites them. Deleted
    shots always keep their group.

    Examples
    --------
    >>> s = Shots.from_arrays([[0, 0, 16000, 8000, 0, 14000]] * 6, groups=[0, 0, -1, 0, 0, 0])
    >>> regroup(s, "four").tolist(), regroup(s.with_groups([2, 0, -1, 0, 0, 0]), "four",
    ...                                      start=0).tolist()
    ([1, 1, 1, 1, 2, 2], [2, 2, -1, 2, 2, 3])

    """
    if policy not in GROUP_POLICIES:
        raise OptionError("policy", policy, GROUP_POLICIES)
    check_tolerance(tolerance)
    if start is not None and not (isinstance(start, (int, np.integer))
                                  and 0 <= start < len(shots)):
        raise OptionError("start", start, f"a shot index from 0 to {len(shots) - 1}")
    skip = shots.groups < 0 if start is not None else np.zeros(len(shots), dtype=bool)
    if start is not None:
        skip[start] = False
    if policy == "angle":
        return angle_groups(shots, tolerance=tolerance, start=start, skip=skip)
    status = np.where(skip, 1, shots.status).astype(np.int8)
    out: np.ndarray = _core.assign_groups(shots.raw_f64, shots.groups, status, policy,
                                          start=None if start is None else int(start))
    return np.asarray(out, dtype=np.int64)


def far_from_group(shots: Shots, groups: np.ndarray | None = None, *,
                   tolerance: float = DEFAULT_TOLERANCE) -> np.ndarray:
    """Whether each shot is far from its group (``calibration.md`` 2.5).

    A normal shot with a group above 0 is far when the mean angle between its uncalibrated
    direction and those of the other members of its group exceeds ``tolerance`` degrees.
    """
    tol = check_tolerance(tolerance)
    g = shots.groups if groups is None else np.asarray(groups)
    dirs = directions(shots)
    ok = np.all(np.isfinite(dirs), axis=1)
    far = np.zeros(len(shots), dtype=bool)
    for r in runs(g, (shots.status == NORMAL) & ok):
        if len(r) < 2:
            continue
        d = dirs[r]
        cos = np.clip(d @ d.T, -1.0, 1.0)
        ang = np.degrees(np.arccos(cos))
        mean = (ang.sum(axis=1) - np.diag(ang)) / (len(r) - 1)
        far[r] = mean > tol
    return far
