"""The field at each station: a group of shots near iron, found against the other groups.

Every shot of a calibration sees one field: the same strength of the magnetic field (|M|), the
same dip (the angle between gravity and the field) and the same gravity (|G|). A whole group
taken near iron (a car, rails, reinforced concrete, a headlamp's batteries) reads all its shots
a few percent stronger or weaker and its dip a degree or more off, and a fit of all the shots
bends itself to absorb that group: its error stays small and every direction comes out wrong.

:func:`group_fields` judges each group (two shots or more) by a fit of the *other* groups
(Heeb's, as TopoDroid computes it, so the group cannot pull the fit its way): that group's
median |M|, dip and |G| (one wild shot does not move a median) against the median of the
others'. Its limits follow from the noise the
fit sees (the spread of the shots about their own group's mean, over the square root of the
group's shots, times :data:`NOISE_FACTOR`) and never come below what the groups of a good
calibration hold against each other (:data:`GROUP_STRENGTH`, :data:`GROUP_DIP_DEG`,
:data:`GROUP_GRAVITY`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from distoxcal.fields import gm_angle
from distoxcal.verdict_values import Reason, _median

if TYPE_CHECKING:
    from distoxcal.shots import Shots

__all__ = ["GROUP_DIP_DEG", "GROUP_GRAVITY", "GROUP_STRENGTH", "MIN_FIELD_GROUPS",
           "MIN_GROUPS_LEFT", "NOISE_FACTOR", "SENSOR_DIP_DEG", "GroupField",
           "direction_change_deg", "field_reason", "group_fields", "leave_out",
           "sensor_sets_reason"]

GROUP_STRENGTH = 0.015
"""Relative deviation of a group's mean |M| from the other groups' below which it is never
named: the groups of the real sets here hold within 0.5% of each other (LWB-RR1: 1.3%), and
iron near a station moves a group's |M| by 3 to 5% (measured from outside: 4-5%)."""

GROUP_DIP_DEG = 1.75
"""Deviation of a group's mean dip (degrees) below which it is never named: the real sets'
groups hold within 0.4°, a linear fit of a sensor with non-linear terms of 0.03 within 1.5°,
and iron near a station moves the dip by 2 to 3°."""

GROUP_GRAVITY = 0.03
"""Relative deviation of a group's |G| below which it is never named: gravity is the same
everywhere in a cave, so a group whose |G| differs was shot while the instrument moved or with
an accelerometer off its calibration. The real sets' groups hold within 0.7%; a linear fit of a
sensor with non-linear terms leaves the straight up and down groups up to 1.8% off."""

NOISE_FACTOR = 4.0
"""How many standard errors of a group's mean (the shots' spread about their group's mean over
the square root of its shots) a deviation must exceed: noise alone goes past four standard
errors once in some 16,000 groups."""

MIN_FIELD_GROUPS = 6
"""Groups of two shots or more needed to judge each against the others: with fewer, the fit of
the others does not pin the field down (SAP's 24-shot layout has two)."""

MIN_GROUPS_LEFT = 8
"""Groups of two shots or more that must remain for a group named to be left out (the
verdict's ``few-groups`` limit): with fewer, one more bad group would tip the fit."""


@dataclass(frozen=True)
class GroupField:
    """A group whose field is off the others': its number, its shots (0-based), how far its
    mean |M| (a fraction), dip (degrees, + steeper) and |G| (a fraction) are off the others',
    and the limit of each."""

    group: int
    shots: tuple[int, ...]
    strength: float
    dip_deg: float
    gravity: float
    strength_limit: float
    dip_limit: float
    gravity_limit: float

    @property
    def excess(self) -> float:
        """The largest deviation over its limit (above 1: named)."""
        return max(abs(self.strength) / self.strength_limit, abs(self.dip_deg) / self.dip_limit,
                   abs(self.gravity) / self.gravity_limit)

    def numbers(self) -> str:
        """The shots as a caver counts them (1-based)."""
        return ", ".join(str(i + 1) for i in self.shots)

    def what(self) -> str:
        """What is off, in words."""
        parts = []
        if abs(self.strength) > self.strength_limit:
            parts.append(f"a magnetic field {abs(self.strength):.1%} "
                         f"{'stronger' if self.strength > 0 else 'weaker'}")
        if abs(self.dip_deg) > self.dip_limit:
            parts.append(f"a dip {abs(self.dip_deg):.1f}° "
                         f"{'steeper' if self.dip_deg > 0 else 'shallower'}")
        if abs(self.gravity) > self.gravity_limit:
            parts.append(f"gravity {abs(self.gravity):.1%} "
                         f"{'stronger' if self.gravity > 0 else 'weaker'}")
        return " and ".join(parts)


def _fields(raw: np.ndarray, groups: np.ndarray, status: np.ndarray,
            algorithm: str) -> np.ndarray | None:
    from distoxcal import _core
    from distoxcal.coefficients import Coefficients

    try:
        d = _core.fit(raw, groups, status, algorithm=algorithm, bound=False)
    except Exception:  # a fit of the others that cannot run judges nothing
        return None
    c = Coefficients.from_vector(d.coefficients)
    if not np.all(np.isfinite(c.vector)):
        return None
    return c.apply(raw)


def _measures(f: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """|M|, dip (degrees) and |G| of calibrated fields."""
    return (np.linalg.norm(f[:, 3:], axis=1), 90.0 - gm_angle(f),
            np.linalg.norm(f[:, :3], axis=1))


def _medians(x: np.ndarray, label: np.ndarray, count: np.ndarray) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """Each group's median of ``x`` and the median of all the other groups' values, for
    groups ``label`` (0 to K-1, one a value) of ``count`` values each: a sort of all the
    values and one of each group, not a median per group in a loop."""
    k = len(count)
    order = np.argsort(x, kind="stable")
    xs, ls = x[order], label[order]
    # Each group's values, sorted: row j holds group j's in order, padded with +inf.
    pad = np.full((k, int(count.max())), np.inf)
    by_group = np.argsort(ls, kind="stable")  # grouped, each group's values still in order
    rank = np.empty(len(x), dtype=np.int64)
    rank[by_group] = np.arange(len(x)) - (np.cumsum(count) - count)[ls[by_group]]
    pad[ls, rank] = xs
    rows = np.arange(k)
    lo, hi = (count - 1) // 2, count // 2
    own = (pad[rows, lo] + pad[rows, hi]) / 2
    # The others' median: the values in order without group j's, at the middle rank(s).
    keep = ls[None, :] != rows[:, None]
    cum = np.cumsum(keep, axis=1)
    n = len(x) - count
    at_lo = np.argmax(cum >= ((n - 1) // 2 + 1)[:, None], axis=1)
    at_hi = np.argmax(cum >= (n // 2 + 1)[:, None], axis=1)
    return own, (xs[at_lo] + xs[at_hi]) / 2


def _judge(raw: np.ndarray, groups: np.ndarray, status: np.ndarray,
           algorithm: str) -> list[tuple[GroupField, float]]:
    """Every group of two shots or more, each judged by a fit of the others, with how far the
    others then stray from each other (the sum of their squared deviations over the limits)."""
    use = (groups > 0) & (status == 0)
    ks, counts = np.unique(groups[use], return_counts=True)
    ks = ks[counts >= 2]
    if len(ks) < MIN_FIELD_GROUPS:
        return []
    full = _fields(raw, groups, status, algorithm)
    if full is None:
        return []
    judged_at = use & np.isin(groups, ks)
    label = np.searchsorted(ks, groups[judged_at])
    count = np.bincount(label, minlength=len(ks))
    # The noise: each shot's |M|, dip and |G| about its own group's mean (the field of one
    # station is one, so only noise and the calibration's error across rolls spread them).
    spread = []
    for x, relative in zip(_measures(full[judged_at]), (True, False, True), strict=True):
        mean = np.bincount(label, weights=x, minlength=len(ks)) / count
        v = x / mean[label] - 1.0 if relative else x - mean[label]
        spread.append(math.sqrt(float(np.sum(v * v)) / max(int(np.sum(count - 1)), 1)))
    s_m, s_d, s_g = spread
    root = np.sqrt(count)
    limits = (np.maximum(GROUP_STRENGTH, NOISE_FACTOR * s_m / root),
              np.maximum(GROUP_DIP_DEG, NOISE_FACTOR * s_d / root),
              np.maximum(GROUP_GRAVITY, NOISE_FACTOR * s_g / root))
    shots_of = [tuple(int(i) for i in np.flatnonzero(judged_at)[label == j])
                for j in range(len(ks))]
    out = []
    for j, k in enumerate(ks):
        f = _fields(raw, np.where(groups == k, 0, groups), status, algorithm)
        if f is None:
            continue
        mag, dip, grav = _measures(f[judged_at])
        (m_own, m_rest), (d_own, d_rest), (g_own, g_rest) = (
            _medians(mag, label, count), _medians(dip, label, count),
            _medians(grav, label, count))
        dev = (m_own / m_rest - 1, d_own - d_rest, g_own / g_rest - 1)
        excess = np.max(np.stack([np.abs(d) / lim for d, lim in zip(dev, limits,
                                                                     strict=True)]), axis=0)
        mine = GroupField(group=int(k), shots=shots_of[j], strength=float(dev[0][j]),
                          dip_deg=float(dev[1][j]), gravity=float(dev[2][j]),
                          strength_limit=float(limits[0][j]), dip_limit=float(limits[1][j]),
                          gravity_limit=float(limits[2][j]))
        out.append((mine, float(np.sum(excess ** 2) - excess[j] ** 2)))
    return out


def group_fields(raw: np.ndarray, groups: np.ndarray, status: np.ndarray, *,
                 nonlinear: bool = False) -> list[GroupField]:
    """The groups whose field is off the others', worst first.

    ``raw`` (n, 6) raw counts, ``groups`` and ``status`` as the fit takes them (shots of group
    0 or deleted do not count). ``nonlinear`` fits the others with Heeb's non-linear term. Empty
    when there are fewer than :data:`MIN_FIELD_GROUPS` groups of two shots or more.

    One group near iron bends the fit of the others too, and two can make a clean group look
    off. So the group whose leaving out makes the others agree best is taken first; it is
    named if it is off the fit of the others, and the rest judged again without it, until none
    is off.
    """
    raw = np.ascontiguousarray(raw, dtype=np.float64)
    g = np.array(groups, dtype=np.int64)
    status = np.asarray(status)
    if not np.all(np.isfinite(raw)):
        return []
    algorithm = "nonlinear" if nonlinear else "linear"
    named: list[GroupField] = []
    while True:
        judged = _judge(raw, g, status, algorithm)
        if not judged:
            return named
        worst, _ = min(judged, key=lambda x: x[1])
        if worst.excess <= 1.0:
            return named
        named.append(worst)
        g[g == worst.group] = 0


def leave_out(shots: Shots, groups: np.ndarray, named: Sequence[GroupField]) -> np.ndarray | None:
    """The groups with ``named`` left out (their shots in group 0, out of the fit), or None
    where the rest would not determine the calibration: fewer than the verdict's
    ``MIN_GROUPS`` groups, or a design bound over ``DESIGN_DOUBTFUL`` times the standard's."""
    from distoxcal.verdict_design import DESIGN_DOUBTFUL, design_bound

    g = np.array(groups, dtype=np.int64)
    for x in named:
        g[g == x.group] = 0
    use = (g > 0) & (np.asarray(shots.status) == 0)
    _, sizes = np.unique(g[use], return_counts=True)
    if int(np.sum(sizes >= 2)) < MIN_GROUPS_LEFT:
        return None
    if not design_bound(shots, g).ratio <= DESIGN_DOUBTFUL:
        return None
    g.setflags(write=False)
    return g


def direction_change_deg(before: np.ndarray, after: np.ndarray) -> float:
    """RMS angle (degrees) between the laser directions two calibrations give, from their
    calibrated readings (n, 6) of the same shots."""
    from distoxcal.fields import cross

    def laser(f: np.ndarray) -> np.ndarray:
        g = f[:, :3] / np.linalg.norm(f[:, :3], axis=1, keepdims=True)
        w = cross(f[:, 3:], g)
        w /= np.linalg.norm(w, axis=1, keepdims=True)
        n = cross(g, w)
        return np.stack([n[:, 0], w[:, 0], g[:, 0]], axis=1)

    c = np.clip(np.sum(laser(before) * laser(after), axis=1), -1.0, 1.0)
    return float(np.degrees(np.sqrt(np.mean(np.arccos(c) ** 2))))


def field_reason(named: Sequence[GroupField], *, left_out: bool, changed: str = "",
                 suggest: bool = True) -> Reason:
    """``field-anomaly`` for the groups named: left out of the fit (``changed`` says what
    that changed) or kept (``suggest``: name the algorithms that would leave them out)."""
    one = len(named) == 1
    each = "; ".join(f"group {x.group} (shots {x.numbers()}) reads {x.what()}" for x in named)
    limits = (f"limits {named[0].strength_limit:.1%} in strength, {named[0].dip_limit:.2f}° in "
              f"dip and {named[0].gravity_limit:.1%} in gravity")
    where = "that station was" if one else "those stations were"
    head = (f"Against the fit of the other groups, {each} ({limits}, from the noise and what "
            f"the groups of a good calibration hold): {where} near iron or a current (a car, "
            "rails, reinforced concrete, headlamp batteries).")
    worst = max(x.excess for x in named)
    if left_out:
        return Reason("field-anomaly", "good",
                      f"{head} {'It was' if one else 'They were'} left out of the fit, which "
                      f"the other groups still determine{changed}. Take "
                      f"{'that direction' if one else 'those directions'} again away from metal "
                      "to use all the shots.", worst, 1.0)
    how = (" Or compute with --algorithm auto or ml, which leave such a group out where the "
           "others still determine the calibration." if suggest else
           " The other groups alone do not determine the calibration, so it stayed in.")
    return Reason("field-anomaly", "doubtful",
                  f"{head} The fit bent itself to absorb {'it' if one else 'them'}: directions "
                  f"can be off by a degree or more where the error looks small. Take "
                  f"{'that direction' if one else 'those directions'} again away from metal."
                  + how, worst, 1.0)


SENSOR_DIP_DEG = 1.0
"""Difference of the two sensor sets' calibrated dips (degrees) below which it is never named:
both sets read one field, and a good calibration's dip holds to a few tenths of a degree (the
simulated Cavway's two sets: within 0.1°)."""


def sensor_sets_reason(raw: np.ndarray, raw2: np.ndarray, groups: np.ndarray,
                       status: np.ndarray, *, nonlinear: bool = False) -> Reason | None:
    """``sensor-sets-disagree`` where the two sensor sets of one instrument (a Cavway X1) see
    different fields: their dips, or their groups' strengths, differ by more than the noise
    allows (limits: :data:`NOISE_FACTOR` standard errors, at least :data:`SENSOR_DIP_DEG` and
    :data:`GROUP_STRENGTH`). Both fitted alike (Heeb's, as TopoDroid), so the test does not
    depend on the algorithm."""
    groups = np.asarray(groups, dtype=np.int64)
    use = (groups > 0) & (np.asarray(status) == 0)
    if use.sum() < 8:
        return None
    algorithm = "nonlinear" if nonlinear else "linear"
    one = _fields(np.ascontiguousarray(raw, dtype=np.float64), groups, status, algorithm)
    two = _fields(np.ascontiguousarray(raw2, dtype=np.float64), groups, status, algorithm)
    if one is None or two is None:
        return None
    (mag1, dip1, _), (mag2, dip2, _) = _measures(one[use]), _measures(two[use])
    n = int(use.sum())
    d1, d2 = _median(dip1), _median(dip2)
    se = math.sqrt(float(np.var(dip1) + np.var(dip2)) / n)
    dip_limit = max(SENSOR_DIP_DEG, NOISE_FACTOR * se)
    # The same field's strength, station by station: each set's groups relative to its median.
    ks = np.unique(groups[use])
    rel = np.array([_median(mag1[groups[use] == k]) / _median(mag1)
                    - _median(mag2[groups[use] == k]) / _median(mag2) for k in ks])
    noise = math.sqrt(float(np.var(mag1 / _median(mag1)) + np.var(mag2 / _median(mag2))))
    size = float(np.median(np.unique(groups[use], return_counts=True)[1]))
    strength_limit = max(GROUP_STRENGTH, NOISE_FACTOR * noise / math.sqrt(size))
    worst = int(np.argmax(np.abs(rel))) if len(rel) else 0
    off_dip = abs(d1 - d2) > dip_limit
    off_strength = len(rel) > 0 and abs(rel[worst]) > strength_limit
    if not (off_dip or off_strength):
        return None
    what = []
    if off_dip:
        what.append(f"a dip of {d1:.1f}° in sensor set 1 and {d2:.1f}° in set 2 (limit "
                    f"{dip_limit:.1f}° apart)")
    if off_strength:
        what.append(f"a field {abs(rel[worst]):.1%} apart in strength at group {int(ks[worst])} "
                    f"(limit {strength_limit:.1%})")
    return Reason("sensor-sets-disagree", "doubtful",
                  f"The instrument's two sensor sets see different fields at one site: "
                  f"{' and '.join(what)}. Both read the same Earth, so one set's sensor is "
                  "faulty, miswired (--axes2) or near a magnet in the instrument. Check both "
                  "against a few surveyed directions (distoxcal check-targets) before writing.",
                  max(abs(d1 - d2) / dip_limit, abs(rel[worst]) / strength_limit
                      if len(rel) else 0.0), 1.0)
