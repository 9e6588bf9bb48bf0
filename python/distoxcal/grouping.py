"""The grouping policies, their tolerance, group assignment and the "far from its group" flag.

The one list of policies (:data:`GROUPINGS`, with the words a page shows for each and whether it
takes the tolerance) and the one tolerance check (:func:`check_tolerance`): :func:`distoxcal.
calibrate`, the store's ``shot group``, the command line and the workbench all take them from
here.

Every policy is the engine's: ``four`` and ``first16`` (TopoDroid's and PocketTopo's), and
``angle``, the policy "by angular distance" that TopoDroid dropped, made to work: consecutive
shots whose uncalibrated laser direction stays within ``tolerance`` degrees of their group's
running mean direction form one group, and a shot further away starts the next group. The
direction is that of the laser axis, so the roll about it, which a calibration group is made of,
does not count. This module adds the store's rules (from a shot, negative groups keep theirs)
and the "far from its group" flag.

Pure functions of :class:`distoxcal.Shots`; nothing here touches the database.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from distoxcal import _core
from distoxcal.errors import OptionError
from distoxcal.shots import NORMAL, Shots

__all__ = ["DEFAULT_TOLERANCE", "GROUPINGS", "GROUP_POLICIES", "POLICIES", "Policy", "angle_groups",
           "check_tolerance", "directions", "far_from_group", "policies", "regroup", "runs",
           "unit_vectors"]

DEFAULT_TOLERANCE = 40.0
"""Degrees: the ``angle`` policy's default tolerance, TopoDroid's ``DISTOX_GROUP_DISTANCE``."""


@dataclass(frozen=True)
class Policy:
    """A grouping policy: its ``name``, what it does in a caver's words, and whether it takes
    the tolerance (degrees, :data:`DEFAULT_TOLERANCE` unless given)."""

    name: str
    title: str
    takes_tolerance: bool = False

    def to_dict(self) -> dict[str, Any]:
        """The policy as JSON: name, title, and the default tolerance (None: takes none)."""
        return {"name": self.name, "title": self.title,
                "tolerance": DEFAULT_TOLERANCE if self.takes_tolerance else None}


GROUPINGS = (
    Policy("file", "the stored groups"),
    Policy("four", "four at a time (TopoDroid)"),
    Policy("first16", "only the first 16 (PocketTopo)"),
    Policy("angle", "by angle (consecutive shots within the tolerance)", takes_tolerance=True),
)
"""Every grouping policy, ``file`` (the groups the shots have) first."""
POLICIES = tuple(p.name for p in GROUPINGS)
"""The names of :data:`GROUPINGS`: what :func:`distoxcal.calibrate`'s ``groups`` takes."""
GROUP_POLICIES = POLICIES[1:]
"""The policies that assign groups (:func:`regroup`): all but ``file``."""


def policies() -> list[dict[str, Any]]:
    """:data:`GROUPINGS` as JSON, for a page's choices."""
    return [p.to_dict() for p in GROUPINGS]


def check_tolerance(tolerance: float) -> float:
    """``tolerance`` as a float in 0..180 degrees, else OptionError.

    >>> check_tolerance(40)
    40.0
    """
    if not isinstance(tolerance, (int, float)) or isinstance(tolerance, bool) \
            or not math.isfinite(tolerance) or not 0 <= tolerance <= 180:
        raise OptionError("tolerance", tolerance, "degrees from 0 to 180")
    return float(tolerance)


def unit_vectors(angles_deg: np.ndarray) -> np.ndarray:
    """Unit vectors (east, north, up) of azimuth and clino in degrees (columns 0 and 1 of
    ``angles_deg``), shape (n, 3): the one axis order of every direction distoxcal shows.

    Examples
    --------
    >>> (unit_vectors(np.array([[90.0, 0.0, 0.0], [0.0, 90.0, 0.0]])).round(3) + 0.0).tolist()
    [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]

    """
    a = np.asarray(angles_deg, dtype=np.float64).reshape(-1, np.shape(angles_deg)[-1])
    b, c = np.radians(a[:, 0]), np.radians(a[:, 1])
    return np.column_stack([np.cos(c) * np.sin(b), np.cos(c) * np.cos(b), np.sin(c)])


def directions(shots: Shots) -> np.ndarray:
    """Unit vectors (east, north, up) of the uncalibrated laser direction, shape (n, 3); NaN
    where undefined.

    Examples
    --------
    >>> s = Shots.from_arrays([[0, 0, 16000, 8000, 0, 14000]])
    >>> (directions(s).round(3) + 0.0).tolist()
    [[0.0, 1.0, 0.0]]

    """
    return unit_vectors(shots.uncalibrated())


def runs(groups: np.ndarray, in_fit: np.ndarray) -> list[list[int]]:
    """The groups as the fit sees them (the engine's runs): shot indices of each run.

    A run is the shots that share a positive group number, contiguous in shot order; shots with
    group <= 0, or not in the fit, between members do not break it; a number that comes back after
    another positive group starts a new run.

    Examples
    --------
    >>> runs(np.array([1, 0, 1, 2, 1]), np.ones(5, bool))
    [[0, 2], [3], [4]]

    """
    return _core.group_runs(np.asarray(groups, dtype=np.int64), np.asarray(in_fit, dtype=bool))


def angle_groups(shots: Shots, *, tolerance: float = DEFAULT_TOLERANCE,
                 start: int | None = None, skip: np.ndarray | None = None) -> np.ndarray:
    """Groups by angular distance to the running mean direction of the group being built.

    The engine's ``angle`` policy (:func:`distoxcal.calibrate.resolve_groups` offers it too).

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
    if start is not None and not 0 <= start < n:
        raise OptionError("start", start, f"a shot index from 0 to {n - 1}")
    status = shots.status
    if skip is not None:
        status = np.where(np.asarray(skip, dtype=bool), 1, status).astype(np.int8)
    out: np.ndarray = _core.assign_groups(shots.raw_f64, shots.groups, status, "angle",
                                          start=start, tolerance=tol)
    return np.asarray(out, dtype=np.int64)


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
    status = np.where(skip, 1, shots.status).astype(np.int8)
    out: np.ndarray = _core.assign_groups(shots.raw_f64, shots.groups, status, policy,
                                          start=None if start is None else int(start),
                                          tolerance=float(tolerance))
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
