"""A guided calibration: each arriving shot placed, checked and fitted, and an honest stop.

:class:`Guide` keeps the shots of a session; :meth:`Guide.add` takes one and returns an
:class:`Update`, a frozen picture of the whole session after it: where every shot fell in the
standard design, which slots are filled and which are missing, what to shoot next, the problems
named (a shot that moved, a skipped or doubled roll, a shot near iron), the running fit and its
Cramér-Rao bound from 16 shots on, and whether the stop rule holds. The picture is recomputed
from the shots each time, so deleting the last shot (:meth:`Guide.delete_last`) gives the same
picture as never having taken it. A shot is first named only while it is fresh
(:data:`NAMED_WITHIN`), so a shot deleted from the middle leaves the others' windows as they
were.

The jobs live beside it: the values (:mod:`~distoxcal.guidance.values`), where shots fall and
what next (:mod:`~distoxcal.guidance.planning`), the fits (:mod:`~distoxcal.guidance.fitting`),
the statistics and the checks (:mod:`~distoxcal.guidance.statistics`,
:mod:`~distoxcal.guidance.checks`), the stop rule (:mod:`~distoxcal.guidance.stop`) and the
words (:mod:`~distoxcal.guidance.words`).

>>> from distoxcal.device.sim.caver import Caver
>>> caver, guide = Caver(2), Guide()
>>> caver.follow(lambda: guide.next)
>>> u = guide.add(caver.take()[0])
>>> u.n_shots, u.next.roll_slot, u.next.new_group
(1, 1, False)
>>> u.next.text
'same direction, roll a quarter turn on (to 90 deg from this group’s first shot)'
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from distoxcal.coverage import raw_coverage
from distoxcal.errors import OptionError
from distoxcal.guidance.checks import (
    UNFITTED_K,
    readable,
    rejudged,
    roll_problems,
    unsound_problem,
    worst_shot,
)
from distoxcal.guidance.design import RAW_SLOT_DEG
from distoxcal.guidance.fitting import FIT_FROM, bound_point, quick_refit, running_fit
from distoxcal.guidance.planning import (
    GROUP_DEG,
    RAW_GROUP_DEG,
    RAW_SAME_DEG,
    asked_directions,
    grouping,
    join_held,
    next_shot,
    place,
)
from distoxcal.guidance.statistics import (
    DOUBLED_ROLL_DEG,
    FIELD_ANGLE_DEG,
    FIELD_STRENGTH,
    MOVED_DEG,
    MOVED_K,
    settled_limit,
    with_limit,
)
from distoxcal.guidance.stop import MIN_CONSISTENT_GROUPS, stop_status
from distoxcal.guidance.values import (
    FitStatus,
    GroupStatus,
    NextShot,
    Placement,
    Problem,
    StopStatus,
    Update,
)
from distoxcal.shots import Shots

__all__ = [
    "DEFAULT_TARGET",
    "DOUBLED_ROLL_DEG",
    "FIELD_ANGLE_DEG",
    "FIELD_STRENGTH",
    "FIT_FROM",
    "GROUP_DEG",
    "MIN_CONSISTENT_GROUPS",
    "MOVED_DEG",
    "MOVED_K",
    "RAW_GROUP_DEG",
    "RAW_SAME_DEG",
    "FitStatus",
    "GroupStatus",
    "Guide",
    "NextShot",
    "Placement",
    "Problem",
    "StopStatus",
    "Update",
    "check_target",
]

DEFAULT_TARGET = 0.3
"""Degrees: the default target for the bound's worst direction over the sphere. A good DistoX
calibration of the standard 56 shots reaches an RMS direction error of 0.1 to 0.2 degrees, and
the instrument's own resolution and a caver's pointing at a survey station are about 0.3 to 0.5
degrees: a calibration whose worst direction is within 0.3 degrees adds less to a survey shot
than the shot's own pointing does. The stop rule asks the RMS error's 95% limit to be within
it too, so that the true error is within the target in 19 sessions of 20."""

NAMED_WITHIN = 2
"""Shots after its own (or after the running fit's start, for a shot taken before it) during
which a shot may first be named: its checks are made while the caver can still repeat it
from where they stand, and a shot judged again at every later update would sooner or later
cross a limit by noise alone (every update tests every shot again: about 50 tests each over a
session). A shot once named is judged at every update until it is deleted or clears; and after
an update that named a new shot, the next one judges every shot (an older bad shot that drags
the fit makes each new one look off)."""

MAX_NAMED = 8
"""Problems named at most in one update (each costs a quick refit)."""



def check_target(target: float, option: str = "target") -> None:
    """Refuse a target that is not a positive number of degrees (:class:`OptionError` naming
    ``option``)."""
    if isinstance(target, bool) or not isinstance(target, (int, float)) \
            or not math.isfinite(target) or target <= 0:
        raise OptionError(option, target, "a positive number of degrees")


@dataclass
class _Shot:
    number: int
    raw: tuple[int, ...]
    raw2: tuple[int, ...] | None
    same: bool = False
    """Taken when the guidance asked for the last group's next roll (not a new direction)."""
    slot: int = 0
    """The roll slot the guidance asked for."""
    reference: int | None = None
    """The shot that roll counted from."""
    direction: int = -1
    """The design direction the guidance asked for (-1: none, the first shot)."""



class Guide:
    """The guidance of one calibration session.

    Parameters
    ----------
    target : float
        Degrees: the stop rule's limit on the bound's worst direction (:data:`DEFAULT_TARGET`).
    sensor_set : {1, 2}
        Which sensor set the running fit calibrates (a Cavway X1 has two).
    nonlinear : bool
        Whether the instrument accepts Heeb's non-linear terms: the running fit then fits them,
        as the session's final calibration does (:func:`~distoxcal.guidance.fitting.model_options`).

    """

    def __init__(self, *, target: float = DEFAULT_TARGET, sensor_set: int = 1,
                 nonlinear: bool = False) -> None:
        check_target(target)
        if sensor_set not in (1, 2):
            raise OptionError("sensor_set", sensor_set, "1 or 2")
        if not isinstance(nonlinear, bool):
            raise OptionError("nonlinear", nonlinear, "true or false")
        self.nonlinear = nonlinear
        self.target = float(target)
        self.sensor_set = sensor_set
        self._shots: list[_Shot] = []
        self._count = 0
        self._named: set[tuple[str, tuple[int, ...]]] = set()
        self._told: set[tuple[int, ...]] = set()  # complete groups whose spread was told
        self._ever: set[int] = set()  # shots named at some update
        self._fit_start: int | None = None  # the shot count when the running fit started
        self._reopen = False  # the last shot's update named a new shot: judge every shot
        self._away = False  # the last shot taken began a group and was deleted (see delete)
        self._history: list[tuple[int, float, float, float]] = []
        self._log: list[tuple[int, Problem]] = []
        self.last: Update = self._update("start", None)

    # -- the caver's actions ---------------------------------------------------------------------
    def add(self, raw: Sequence[int], raw2: Sequence[int] | None = None, *,
            number: int | None = None) -> Update:
        """Take a shot (its six raw counts, and the second sensor set's); returns the update.

        ``number`` is the shot's number in the session (default: the next one); a store's shot
        numbers can be passed so that the names agree.
        """
        if len(raw) != 6 or (raw2 is not None and len(raw2) != 6):
            raise OptionError("raw", list(raw), "six raw counts gx gy gz mx my mz")
        self._count = max(self._count + 1, number or 0)
        self._away = False
        n = self._count if number is None else number
        self._shots.append(_Shot(n, tuple(int(v) for v in raw),
                                 None if raw2 is None else tuple(int(v) for v in raw2),
                                 same=bool(self._shots) and not self.last.next.new_group,
                                 slot=self.last.next.roll_slot,
                                 reference=self.last.next.reference,
                                 direction=self.last.next.direction if self._shots else -1))
        return self._update("shot", n)

    def delete(self, number: int) -> Update:
        """Delete the shot of this number; returns the update."""
        for i, s in enumerate(self._shots):
            if s.number == number:
                if i == len(self._shots) - 1 and i > 0:
                    # The caver stands where the shot just deleted pointed: when it began a
                    # group, the group before lies behind them, and a roll asked there would be
                    # taken from a new hold, degrees off that group's shots (and named moved).
                    group = {p.number: p.group for p in self.last.placements}
                    self._away = group.get(number) != group.get(self._shots[i - 1].number)
                del self._shots[i]
                return self._update("delete", number)
        raise OptionError("shot", number, [str(s.number) for s in self._shots])

    def delete_last(self) -> Update:
        """Delete the last shot taken; returns the update."""
        if not self._shots:
            raise OptionError("shot", "the last", "a session with a shot")
        return self.delete(self._shots[-1].number)

    @property
    def next(self) -> NextShot:
        """What to shoot next (the last update's)."""
        return self.last.next

    @property
    def taken(self) -> int:
        """Shots taken in the session, the deleted ones too (the highest number so far)."""
        return self._count

    @property
    def named(self) -> tuple[tuple[int, Problem], ...]:
        """Every problem named during the session, with the shot it was named at (the shot
        just taken, or the last one kept at a deletion), in order: those since cleared or
        deleted too."""
        return tuple(self._log)

    @property
    def numbers(self) -> tuple[int, ...]:
        """The numbers of the shots kept."""
        return tuple(s.number for s in self._shots)

    def shots(self) -> Shots:
        """The shots kept, grouped as the guidance groups them."""
        if not self._shots:
            return Shots.from_arrays(np.empty((0, 6), dtype=np.int64))
        grp = self.last.placements
        two = all(s.raw2 is not None for s in self._shots)
        return Shots.from_arrays(
            np.array([s.raw for s in self._shots], dtype=np.int64),
            groups=[p.group for p in grp],
            status=[1 if p.held_out else 0 for p in grp],
            raw2=np.array([s.raw2 for s in self._shots], dtype=np.int64) if two else None,
            source="guided session")

    # -- the picture -----------------------------------------------------------------------------
    def _raw(self) -> np.ndarray:
        if self.sensor_set == 2 and all(s.raw2 is not None for s in self._shots):
            return np.array([s.raw2 for s in self._shots], dtype=np.float64).reshape(-1, 6)
        return np.array([s.raw for s in self._shots], dtype=np.float64).reshape(-1, 6)

    def _update(self, event: str, shot: int | None) -> Update:
        t0 = time.perf_counter()
        every = self._raw()
        # A reading that is none (G or M zero, or the two along each other: no direction) is
        # named and kept out of everything else.
        sound, gm_angle = readable(every)
        raw = every[sound]
        numbers = [s.number for s, ok in zip(self._shots, sound, strict=True) if ok]
        unsound = [(s.number, float(a)) for s, ok, a in zip(self._shots, sound, gm_angle,
                                                            strict=True) if not ok]
        n = len(every)
        starts = self._fit_start is None and len(raw) >= FIT_FROM
        if starts:
            self._fit_start = self._count
        fresh = np.array([self._open(k) for k in numbers], dtype=bool)
        open_ = fresh | self._reopen
        reopened = open_ & ~fresh
        gm = raw / 24000.0
        # Group first by the raw directions (consecutive shots in one design direction), then
        # check and fit; once fitted, group again by the calibrated directions.
        same = np.array([s.same for s, ok in zip(self._shots, sound, strict=True) if ok],
                        dtype=bool)
        groups, dirs, o = grouping(gm, np.where(same, RAW_SAME_DEG, RAW_GROUP_DEG),
                                    RAW_SLOT_DEG)
        asked = np.array([s.direction for s, ok in zip(self._shots, sound, strict=True) if ok],
                         dtype=np.int64)
        dirs = asked_directions(groups, dirs, o, asked)
        groups, dirs = join_held(groups, dirs, same, asked)
        held: set[int] = set()
        order: list[int] = []  # the shots held out, in the order of ``problems``
        problems: list[Problem] = []
        fit: FitStatus | None = None
        if len(raw) >= FIT_FROM:
            # One problem at a time, the worst first, each held out of the next fit: a shot
            # that moved 10 degrees must not drag the calibration that judges the others.
            for _ in range(MAX_NAMED):
                coeffs = quick_refit(raw, groups, held, self.nonlinear)
                if coeffs is None:
                    break
                cal = coeffs.apply(raw)
                groups, dirs, o = grouping(cal)
                worst = worst_shot(raw, cal, groups, numbers, held, open_=open_,
                                   nonlinear=self.nonlinear, reopened=reopened)
                if worst is None:
                    break
                held.add(worst[0])
                order.append(worst[0])
                problems.append(worst[1])
            order, problems = rejudged(raw, groups, numbers, order, problems, self.nonlinear)
            held = set(order)
            fit = running_fit(raw, groups, held, self.nonlinear)
            if fit is None and problems:
                # No running fit without the suspects (too few shots left): each was judged
                # by a fit that had it in, so only a clear fault is named now; the rest are
                # judged by a fit without them at the next shot.
                kept = [(i, p) for i, p in zip(order, problems, strict=True)
                        if abs(p.value) >= UNFITTED_K * p.limit]
                order = [i for i, _ in kept]
                problems = [p for _, p in kept]
                held = set(order)
                fit = running_fit(raw, groups, held, self.nonlinear)
            if fit is not None:
                # Judged again with the running fit's own uncertainty: a shot named under a
                # calibration not yet settled (its bound still large) may only show that
                # calibration's error, which differs from roll to roll.
                kept = [(i, p) for i, p in zip(order, problems, strict=True)
                        if abs(p.value) > settled_limit(p, fit.bound_rms_deg)]
                if len(kept) < len(problems):
                    held = {i for i, _ in kept}
                    problems = [with_limit(p, fit.bound_rms_deg) for _, p in kept]
                    fit = running_fit(raw, groups, held, self.nonlinear) or fit
                else:
                    problems = [with_limit(p, fit.bound_rms_deg) for p in problems]
                cal = fit.coefficients.apply(raw)
                groups, dirs, o = grouping(cal)
                worst = worst_shot(raw, cal, groups, numbers, held, fit.bound_rms_deg, open_,
                                   self.nonlinear, reopened)
                if worst is not None:  # seen only under the better fit: named, fitted again
                    held.add(worst[0])
                    problems.append(worst[1])
                    fit = running_fit(raw, groups, held, self.nonlinear) or fit
        if starts and fit is None:
            # The running fit has not started after all (a suspect held out leaves too few):
            # the shots before it stay open until it does.
            self._fit_start = None
        problems = roll_problems(o, groups, numbers, held) + problems
        advised: list[tuple[int, int | None] | None] = [
            (s.slot, s.reference) if s.same else None
            for s, ok in zip(self._shots, sound, strict=True) if ok]
        placements, group_status, slots = place(o, groups, dirs, numbers, held, problems,
                                                 fit is not None, advised)
        if unsound:
            problems = [unsound_problem(k, a) for k, a in unsound] + problems
            placements = tuple(sorted(placements + tuple(
                Placement(k, 0, None, 0, math.nan, math.nan, math.nan, True)
                for k, _ in unsound), key=lambda p: p.number))
        nxt, missing = next_shot(group_status, slots, problems, numbers, resume=not self._away)
        if fit is not None and event == "shot":
            self._history.append(bound_point(n, fit))
        elif event == "delete":
            self._history = [h for h in self._history if h[0] < n] + (
                [bound_point(n, fit)] if fit is not None else [])
        cover = None
        if fit is not None:
            in_fit = Shots.from_arrays(np.rint(raw).astype(np.int64), groups=groups,
                                       status=[1 if i in held else 0 for i in range(len(raw))])
            cover = raw_coverage(in_fit)
        stop = stop_status(fit, group_status, self.target, len(self._shots), cover)
        keys = {(p.code, p.shots) for p in problems}
        named = {p.shots[0] for p in problems if p.code != "doubled-roll"}
        if event == "shot":
            # This update named a new shot: the next one judges every shot again, since the
            # fault may lie in an older shot that drags the fit (each new one then looks off).
            self._reopen = bool(named - self._ever)
        self._ever |= named
        new = tuple(p for p in problems if (p.code, p.shots) not in self._named)
        at = shot if event == "shot" and shot is not None else (
            self._shots[-1].number if self._shots else 0)
        self._log += [(at, p) for p in new]
        self._named = keys
        told = {g.shots for g in group_status if g.complete and g.spread_deg is not None}
        completed = tuple(g for g in group_status if g.shots in told - self._told)
        self._told = told
        u = Update(event, shot, n, self.target, placements, slots, group_status,
                   tuple(problems), new, nxt, missing, fit, tuple(self._history), stop,
                   (time.perf_counter() - t0) * 1000.0, completed)
        self.last = u
        return u

    def _open(self, number: int) -> bool:
        """Whether the checks may name this shot now: within :data:`NAMED_WITHIN` shots of
        its own or of the running fit's start, or named before."""
        start = self._fit_start if self._fit_start is not None else self._count
        return number in self._ever or self._count - max(number, start) <= NAMED_WITHIN
