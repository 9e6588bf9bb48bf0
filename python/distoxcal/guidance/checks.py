"""The guided session's checks: the shot most over a limit (moved, near iron), judged under a
fit without it; two shots of a group at one roll; a reading that gives no direction."""

from __future__ import annotations

import math

import numpy as np

from distoxcal.fields import gm_angle
from distoxcal.guidance.design import ROLLS, roll_slot
from distoxcal.guidance.fitting import FIT_FROM, quick_refit
from distoxcal.guidance.planning import relative_rolls
from distoxcal.guidance.statistics import DOUBLED_ROLL_DEG, scores
from distoxcal.guidance.values import Problem
from distoxcal.guidance.words import doubled_roll_words

__all__ = ["CANDIDATES", "CLOSE", "REOPEN_K", "SOUND_DEG", "UNFITTED_K", "readable", "rejudged",
           "roll_problems", "unsound_problem", "worst_shot"]

UNFITTED_K = 1.5
"""Times its limit a shot must lie off to be named when no running fit can be made without it
(at the 16th shot, a fit of the other 15 is not determined): judged only by a fit that has it
in, a clean shot's deviation is less certain, and a real fault that is not that clear is
judged at the next shot by a fit without it."""


CANDIDATES = 6
"""Shots near a limit (over half of it) judged again under a fit without them, at most: a fit
that took a bad shot in absorbs part of its fault."""


REOPEN_K = 1.25
"""Times its limit a shot whose own window has closed must lie off to be named when an update
judges every shot again (the one before named a new shot, which an older bad shot dragging
the fit can cause): such a shot drags by a fault well over its limit, and a session with
mistakes reopens at each of them, so that its clean shots were judged over and over (the G-M
angle named a clean shot late in 11 of 600 simulated sessions with mistakes, against 3 in
600 of careful cavers; tuning seeds 0-199 and 20000-20399)."""


CLOSE = 0.05
"""Of the candidates over their limits, those whose removal leaves the other shots' largest
score (deviation over limit) within this of the lowest are judged alike: the furthest off of
them is named first."""


LEVERAGE_MAX = 0.5
"""The share of a shot's G-M angle deviation, judged without it, that a fit with it takes up
(its leverage, ``1 - with / without``) above which the fit, not the shot, is in doubt: the
shot is then named only :data:`UNFITTED_K` times over its limit. A fit of 16 to 20 shots
takes up 0.34 of a fault in the median and 0.47 at the 90th percentile (BENCHMARKS.md,
``--leverage``); the clean shot 19 of ``tests/data/repro/guided-false-iron-seed19.csv``, 0.4
deg off in truth, was judged 0.68 deg off with it and 1.47 without (a leverage of 0.54), so
named at 1.0 against a limit of 0.83."""


def _loose(with_: float, without: float) -> bool:
    """Whether the fit takes up more than :data:`LEVERAGE_MAX` of a shot's deviation (its
    deviation under a fit with it, against one without it)."""
    if without == 0.0 or with_ * without <= 0.0:
        return abs(without) > abs(with_)
    return 1.0 - with_ / without > LEVERAGE_MAX


def worst_shot(raw: np.ndarray, cal: np.ndarray, groups: np.ndarray, numbers: list[int],
           held: set[int], bound_rms_deg: float = 0.0, open_: np.ndarray | None = None,
           nonlinear: bool = False, reopened: np.ndarray | None = None
           ) -> tuple[int, Problem] | None:
    """The shot that is most over a limit (moved, or near iron), judged under a calibration of
    the others, and its problem; None when every shot not held out is within the limits.
    Only the shots ``open_`` marks (default: all) may be named; ``nonlinear``: the quick fits
    that judge them have the instrument's non-linear terms (:func:`quick_refit`). A shot
    ``reopened`` marks (its own window closed, judged again since the update before named a
    new shot) is named only :data:`REOPEN_K` times over its limit."""
    keep = np.array([i not in held for i in range(len(cal))])
    if keep.sum() < FIT_FROM - 2:
        return None
    score, moved, dev_m, dev_a, lim = scores(cal, groups, keep, bound_rms_deg)
    score = np.where(keep if open_ is None else keep & open_, score, 0.0)
    order = [int(i) for i in np.argsort(-score)[:CANDIDATES] if score[i] > 0.5]
    # Each candidate over its limit: (the largest score of the other shots under the fit
    # without it, its own score, the shot, its three deviations).
    rows: list[tuple[float, float, int, float, float, float]] = []
    for i in order:
        c = quick_refit(raw, groups, held | {i}, nonlinear)
        if c is None:  # too few shots for a fit without it: as the fit with it saw it, and
            # only a clear fault (see UNFITTED_K)
            if score[i] > UNFITTED_K:
                rows.append((math.inf, float(score[i]), i, float(moved[i]), float(dev_m[i]),
                             float(dev_a[i])))
            continue
        k2 = keep.copy()
        k2[i] = False
        _, mv, dm, da, _ = scores(c.apply(raw), groups, k2, bound_rms_deg, limits=False)
        # A fit with the shot in absorbs part of its fault, one without it adds its own
        # uncertainty to the shot's deviation: their geometric mean is the deviation of the
        # shot at the noise of the others (a residual over the root of one less its leverage).
        mv_i = math.sqrt(moved[i] * mv[i])
        dm_i = math.copysign(math.sqrt(abs(dev_m[i] * dm[i])), dm[i])
        da_i = math.copysign(math.sqrt(abs(dev_a[i] * da[i])), da[i])
        own = max(mv_i / lim[0][i], abs(dm_i) / lim[1],
                  abs(da_i) / lim[2] / (UNFITTED_K if _loose(dev_a[i], da[i]) else 1.0))
        if reopened is not None and reopened[i]:
            own /= REOPEN_K
        if own > 1.0:
            others = np.maximum(np.maximum(mv / lim[0], np.abs(dm) / lim[1]),
                                np.abs(da) / lim[2])
            rows.append((float(np.max(others[k2], initial=0.0)), float(own), i, mv_i, dm_i,
                         da_i))
    if not rows:
        return None
    # The shot whose removal leaves the others closest to their limits is the one at fault,
    # before one that lies further off by itself: a shot that moved drags the fit, which then
    # shows another shot of its group off in its G-M angle (removing that one leaves the moved
    # shot, removing the moved one leaves both within their limits). Within CLOSE of the best,
    # the shot furthest off.
    least = min(r[0] for r in rows)
    best = max((r for r in rows if r[0] <= least + CLOSE), key=lambda r: r[1])
    _, sc_i, i, mv_i, dm_i, da_i = best
    n = numbers[i]
    # A field or dip fault leaves the direction where it was (iron turns M within the plane of
    # G and M, or scales it): a shot off its group beyond its limit moved, and a fit that has
    # it in shows the move in its field and dip too. (Every row is over its limit, so a move
    # that is the largest part of its score is over its own.)
    if mv_i > lim[0][i]:
        return i, Problem("moved", (n,), f"shot {n} is {mv_i:.1f} deg off its group: repeat "
                          "it (delete it, hold the group's direction and take that roll again)",
                          mv_i, round(float(lim[0][i]), 3))
    if abs(dm_i) / lim[1] >= sc_i:
        return i, Problem("iron-field", (n,),
                          f"shot {n} sees a magnetic field {100 * abs(dm_i):.1f}% "
                          f"{'stronger' if dm_i > 0 else 'weaker'} than the others: iron "
                          "near? Move away from metal and repeat it", dm_i, round(lim[1], 4))
    return i, Problem("iron-angle", (n,),
                      f"shot {n}'s dip is {abs(da_i):.1f} deg off the others': iron near? "
                      "Move away from metal and repeat it", da_i, round(lim[2], 3))


def rejudged(raw: np.ndarray, groups: np.ndarray, numbers: list[int], order: list[int],
             problems: list[Problem], nonlinear: bool = False
             ) -> tuple[list[int], list[Problem]]:
    """The shots named one at a time (``order``, by index, with their ``problems``), each
    judged again under a fit without the others named: a shot named while a worse one still
    dragged the fit (a move, iron near, at the running fit's start) is cleared, and the others
    keep the deviation seen without that drag."""
    if len(order) < 2:
        return order, problems
    kept = dict(zip(order, problems, strict=True))
    for i in order:
        others = set(kept) - {i}
        c = quick_refit(raw, groups, others, nonlinear)
        if c is None:
            continue
        only = np.zeros(len(raw), dtype=bool)
        only[i] = True
        again = worst_shot(raw, c.apply(raw), groups, numbers, others, open_=only,
                           nonlinear=nonlinear)
        if again is None:
            del kept[i]
        elif again[1].code == kept[i].code:
            kept[i] = again[1]
    return list(kept), list(kept.values())


def roll_problems(o: dict[str, np.ndarray], groups: np.ndarray, numbers: list[int],
                  held: set[int] | frozenset[int] = frozenset()) -> list[Problem]:
    """Two shots of a group closer in roll than :data:`DOUBLED_ROLL_DEG`: in a group still
    short of a roll, a roll skipped; in a group with its four rolls, a roll taken twice (the
    shots ``held`` out, by index, aside: a named shot kept beside its repeat is no mistake)."""
    out = []
    for k in np.unique(groups):
        idx = np.flatnonzero(groups == k)
        rolls = relative_rolls(o, idx)
        complete = len({roll_slot(float(r)) for r in rolls}) == ROLLS
        for b in range(1, len(idx)):
            if complete and idx[b] in held:
                continue
            for a in range(b):
                if complete and idx[a] in held:
                    continue
                diff = abs((rolls[b] - rolls[a] + 180.0) % 360.0 - 180.0)
                if diff < DOUBLED_ROLL_DEG:
                    na, nb = numbers[idx[a]], numbers[idx[b]]
                    out.append(Problem("doubled-roll", (na, nb),
                                       doubled_roll_words(na, nb, diff, complete), diff,
                                       DOUBLED_ROLL_DEG))
                    break
    return out


SOUND_DEG = 2.0
"""Degrees the raw G and M must lie apart (and from lying opposite) for a reading to give a
direction: a field of zero, or G along M, leaves the azimuth and the roll undefined. The
Earth's field is 20 to 90 degrees from the vertical everywhere a cave is."""


def readable(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which readings give a direction, and the raw angle between G and M (degrees; NaN where
    a field is zero or not a number)."""
    angle = gm_angle(raw)
    with np.errstate(invalid="ignore"):
        return np.isfinite(angle) & (angle > SOUND_DEG) & (angle < 180.0 - SOUND_DEG), angle


def unsound_problem(number: int, angle: float) -> Problem:
    """The problem of a reading that gives no direction."""
    what = ("a sensor reads no field" if not math.isfinite(angle) else
            f"G and M lie {angle:.1f} deg from {'each other' if angle < 90 else 'opposite'}")
    return Problem("bad-reading", (number,), f"shot {number} is not a reading ({what}): delete "
                   "it and take it again; if it comes back, a sensor is faulty",
                   angle if math.isfinite(angle) else 0.0, SOUND_DEG)
