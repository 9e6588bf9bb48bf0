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

The bound is the verdict's design bound (:func:`distoxcal.verdict.design_bound`, per unit of
noise, RMS and worst over the sphere) times the noise the running maximum-likelihood fit
estimates from the shots themselves (its sensor noise, pointing scatter included).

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
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from distoxcal import _core
from distoxcal.coefficients import Coefficients
from distoxcal.errors import DistoxcalError, OptionError
from distoxcal.fields import gm_angle
from distoxcal.guidance.design import (
    DIRECTIONS,
    ORDER,
    RAW_SLOT_DEG,
    ROLLS,
    SLOT_DEG,
    nearest_directions,
    orientations,
    roll_slot,
    unit_vectors,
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

FIT_FROM = 16
"""Shots from which the running calibration is fitted (four groups of four): with fewer, the
24 coefficients are not determined and the raw readings serve."""

GROUP_DEG = 15.0
"""Degrees a shot may lie from the mean direction of the group being taken and still belong to
it: a caver holds a group's direction within a degree or so, the design's directions are 45
degrees apart, and a shot that moved by 3 to 10 degrees is still of its group (and named)."""

RAW_GROUP_DEG = 30.0
"""The same before the running calibration, for a shot taken when the guidance asked for a new
direction (or with no guidance): the raw readings' directions wander with the roll, offsets
and gains not yet known. In 300 simulated sessions a shot lay from the rest of its group by
4.7 degrees in the median, 22 at the 99th percentile and up to 44; the nearest other
directions of the design lie 60 degrees away."""

RAW_SAME_DEG = 45.0
"""The same for a shot taken when the guidance asked for the group's next roll: the caver was
told to hold the direction, so only a shot further off than the raw readings ever wander
(1 shot in 700 beyond 30 degrees) and most of the way to the next direction (60 degrees)
starts a new group. At 30, a shot 40 degrees off by its raw reading started one, and the
roll advice then counted from it: the caver was told the same roll five times over."""

MOVED_DEG = 2.0
"""Degrees a shot's calibrated direction may lie from the mean of the rest of its group before
it is named as moved. A careful caver's shots of a group scatter by about 0.3 degrees each
(their distance from the others' mean about 0.5), so 2 is beyond any careful pointing; the
smallest move worth repeating, 3 degrees, is 1.5 times the limit (and, judged, about 2.0 to
2.7 degrees off in simulated sessions: a fit with the shot in takes part of its move). At
2.15, a 3 degree move near the vertical, judged at 2.04, went unnamed."""

MOVED_K = 4.8
"""Times the scatter expected of a shot's direction from the rest of its group (the sensors'
noise at its orientation and the session's pointing scatter, see :func:`_limits`) beyond which
it is named as moved, where that is above :data:`MOVED_DEG`. The distance has a Rayleigh tail
(a clean shot lies beyond 4.8 times once in 100,000 judgements), and the pointing scatter is
one figure for the session where a caver's azimuth scatters less, on the sphere, than the
clino away from the level. At 4.5 (:data:`SPREAD_K`), clean shots were named as moved 1 to
6% over their limits: over 800 simulated sessions (seeds 0 to 199, the guided benchmark's four
cases) 11 times, against 6 now, with no move missed more, on the seeds 100 to 199 that it
was not tuned on as well."""

DOUBLED_ROLL_DEG = 30.0
"""Two shots of a group closer than this in roll stand for one roll: a roll was skipped or
taken twice. Rolls a quarter turn apart held within +-15 degrees stay 60 apart, and a skipped
roll (two shots within 20 degrees, as the simulated caver makes it) measures up to a degree
or so more than it was turned: at 20 such a skip of 19.5 degrees went unnamed."""

FIELD_STRENGTH = 0.012
"""Relative deviation of a shot's calibrated |M| from the session's median beyond which the
shot is named as near iron: the sensors' noise alone keeps |M| within about 0.2% per shot
(under 1% in every simulated clean session), iron moves it by percents."""

FIELD_ANGLE_DEG = 0.8
"""Degrees a shot's calibrated angle between G and M may lie from the median before it is
named as near iron: the noise alone scatters it by about 0.2 degrees per shot (0.21 to 0.23
as judged, against a fit without the shot), and the smallest fault worth repeating, 1 degree,
is 5 of those. Measured over 100 simulated sessions with mistakes: of 7,600 judgements of
clean shots none lay beyond the limit this floor sets, and of the 19 angle faults of 1 to 1.7
degrees that a floor of 0.7 with limits widened more (4.5 times the spread, 1.2 times the
bound) let through, 16 lie beyond it."""

ANGLE_K = 3.5
"""Times the session's robust spread of the G-M angle beyond which the angle limit rises above
its floor: the spread of an instrument noisier than the simulated one. Lower than
:data:`SPREAD_K`, since the angle's faults are only about 5 times its noise."""

NAMED_WITHIN = 2
"""Shots after its own (or after the running fit's start, for a shot taken before it) during
which a shot may first be named: its checks are made while the caver can still repeat it
from where they stand, and a shot judged again at every later update would sooner or later
cross a limit by noise alone (every update tests every shot again: about 50 tests each over a
session). A shot once named is judged at every update until it is deleted or clears; and after
an update that named a new shot, the next one judges every shot (an older bad shot that drags
the fit makes each new one look off)."""

UNFITTED_K = 1.5
"""Times its limit a shot must lie off to be named when no running fit can be made without it
(at the 16th shot, a fit of the other 15 is not determined): judged only by a fit that has it
in, a clean shot's deviation is less certain, and a real fault that is not that clear is
judged at the next shot by a fit without it."""

MAX_NAMED = 8
"""Problems named at most in one update (each costs a quick refit)."""

MAX_GROUP = ROLLS + 2
"""Shots of one group after which the guidance moves on to another direction whatever the
group still lacks: a roll that cannot be had there is had in another group."""

SPREAD_K = 4.5
"""A shot is named near iron when its |M| lies this many times the session's own robust
scatter away (and beyond the stated floor): at 4.5 standard deviations a clean shot is named
about once in 20,000. A direction's distance has a Rayleigh tail (once in 25,000 at 4.5) and
its own factor, :data:`MOVED_K`; the G-M angle has :data:`ANGLE_K`."""

MIN_CONSISTENT_GROUPS = 6
"""Complete groups (a shot at each of the 4 rolls) with no problem named that the stop rule
asks for: fewer, and the check of every group against the others rests on too little."""


@dataclass(frozen=True)
class Placement:
    """Where a shot fell: its number, group, design direction (None: off the design) and roll
    slot (0 to 3), its azimuth and clino (degrees; headings from the first shot's) and its roll
    from the group's first shot, and whether it is left out of the fit (a problem names it). A
    reading that gives no direction is in group 0, its angles NaN."""

    number: int
    group: int
    direction: int | None
    roll_slot: int
    heading: float
    clino: float
    roll: float
    held_out: bool

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        def num(x: float) -> float | None:  # None: a reading that gives no direction
            return round(x, 3) if math.isfinite(x) else None
        return {"number": self.number, "group": self.group, "direction": self.direction,
                "roll_slot": self.roll_slot, "heading": num(self.heading),
                "clino": num(self.clino), "roll": num(self.roll), "held_out": self.held_out}


@dataclass(frozen=True)
class Problem:
    """Something wrong with the shots, named: ``code`` (``moved``, ``doubled-roll``,
    ``iron-field``, ``iron-angle``, ``bad-reading``), the shots it concerns, what to tell the
    caver, the measured value and the limit it crossed."""

    code: str
    shots: tuple[int, ...]
    text: str
    value: float
    limit: float

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"code": self.code, "shots": list(self.shots), "text": self.text,
                "value": round(self.value, 4), "limit": self.limit}


@dataclass(frozen=True)
class GroupStatus:
    """One group of shots in one direction: its direction, shots, filled roll slots, whether it
    is complete (all 4 rolls) and consistent (no problem named), and its spread under the
    running calibration (the RMS of each shot's angle to the rest of the group's mean, degrees;
    None before the running fit)."""

    group: int
    direction: int | None
    shots: tuple[int, ...]
    rolls: tuple[int, ...]
    complete: bool
    consistent: bool
    spread_deg: float | None
    reference: int | None = None
    """The shot the group's rolls count from (its first shot not held out)."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"group": self.group, "direction": self.direction, "shots": list(self.shots),
                "reference": self.reference,
                "rolls": list(self.rolls), "complete": self.complete,
                "consistent": self.consistent,
                "spread_deg": None if self.spread_deg is None else round(self.spread_deg, 4)}


@dataclass(frozen=True)
class NextShot:
    """What to shoot next: the design direction and roll slot, and the words for it."""

    direction: int
    roll_slot: int
    new_group: bool
    text: str
    reference: int | None = None
    """The shot whose roll the roll slot counts from (the group's first kept shot)."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"direction": self.direction, "roll_slot": self.roll_slot,
                "new_group": self.new_group, "text": self.text, "reference": self.reference}


@dataclass(frozen=True)
class FitStatus:
    """The running calibration: its algorithm, mean error, noise estimate, Cramér-Rao bound
    (RMS and worst direction over the sphere, degrees), verdict and coefficients, and the RMS
    error that a calibration of these shots stays within 19 times in 20 (``bound_rms95_deg``:
    the bound is an average over calibrations, one of them errs more or less)."""

    algorithm: str
    delta_deg: float | None
    sigma: float
    bound_rms_deg: float
    bound_worst_deg: float
    design_ratio: float
    verdict: Any
    coefficients: Coefficients
    bound_rms95_deg: float = math.inf

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        def num(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else round(float(x), 5)
        return {"algorithm": self.algorithm, "delta_deg": num(self.delta_deg),
                "sigma": num(self.sigma), "bound_rms_deg": num(self.bound_rms_deg),
                "bound_worst_deg": num(self.bound_worst_deg),
                "bound_rms95_deg": num(self.bound_rms95_deg),
                "design_ratio": num(self.design_ratio), "verdict": self.verdict.to_dict(),
                "coeff_hex": self.coefficients.block.hex()}


@dataclass(frozen=True)
class StopStatus:
    """The stop rule: whether it holds, and each of its three conditions with what is missing."""

    ready: bool
    bound_ok: bool
    groups_ok: bool
    verdict_ok: bool
    consistent_groups: int
    text: str

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"ready": self.ready, "bound_ok": self.bound_ok, "groups_ok": self.groups_ok,
                "verdict_ok": self.verdict_ok, "consistent_groups": self.consistent_groups,
                "text": self.text}


@dataclass(frozen=True)
class Update:
    """The session after one shot (or one deletion): frozen, and :meth:`to_dict` for the
    command line's ``--json`` and the workbench's event stream."""

    event: str
    shot: int | None
    n_shots: int
    target: float
    placements: tuple[Placement, ...]
    slots: tuple[tuple[tuple[int, ...], ...], ...]
    groups: tuple[GroupStatus, ...]
    problems: tuple[Problem, ...]
    new_problems: tuple[Problem, ...]
    next: NextShot
    missing: tuple[str, ...]
    fit: FitStatus | None
    history: tuple[tuple[int, float, float, float], ...]
    """The bound's curve from the 16th shot on: (shots, worst direction, RMS, the RMS error's
    95% limit), degrees."""
    stop: StopStatus
    elapsed_ms: float = field(compare=False, default=0.0)
    completed: tuple[GroupStatus, ...] = ()
    """Complete groups whose spread under the running calibration this update tells for the
    first time: the group its shot completed, or at the running fit's start every group
    completed before it."""

    @property
    def filled(self) -> int:
        """Slots of the 56 with a shot in them."""
        return sum(1 for row in self.slots for s in row if s)

    def lines(self) -> list[str]:
        """The update as lines for a terminal."""
        out = []
        head = f"{self.n_shots} shots, {self.filled} of 56 slots"
        if self.fit is not None:
            head += (f"; bound {self.fit.bound_rms_deg:.3f} deg RMS, "
                     f"{self.fit.bound_worst_deg:.3f} worst (target {self.target:g}); "
                     f"verdict {self.fit.verdict.level}")
        out.append(head)
        out += [f"  group {g.group} complete ({_direction_words(g.direction)}): spread "
                f"{g.spread_deg:.2f} deg under the running calibration"
                for g in self.completed if g.spread_deg is not None]
        out += [f"  ! {p.text}" for p in self.new_problems]
        out.append(("  STOP: " if self.stop.ready else "  ") + self.stop.text)
        if not self.stop.ready:
            out.append(f"  next: {self.next.text}")
            if self.next.new_group and self.n_shots:
                out.append(f"  missing: {_missing_words(self.slots)}")
        return out

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"event": self.event, "shot": self.shot, "n_shots": self.n_shots,
                "target": self.target, "filled": self.filled,
                "placements": [p.to_dict() for p in self.placements],
                "slots": [[list(s) for s in row] for row in self.slots],
                "directions": [{"index": d.index, "words": d.words, "kind": d.kind,
                                "heading": d.heading, "clino": d.clino} for d in DIRECTIONS],
                "groups": [g.to_dict() for g in self.groups],
                "problems": [p.to_dict() for p in self.problems],
                "new_problems": [p.to_dict() for p in self.new_problems],
                "next": self.next.to_dict(), "missing": list(self.missing),
                "missing_text": _missing_words(self.slots),
                "fit": None if self.fit is None else self.fit.to_dict(),
                "history": [[x if math.isfinite(x) else None for x in h] for h in self.history],
                "stop": self.stop.to_dict(),
                "completed": [g.group for g in self.completed],
                "elapsed_ms": round(self.elapsed_ms, 2)}


def _direction_words(d: int | None) -> str:
    return "off the design" if d is None else DIRECTIONS[d].words


def _missing_words(slots: tuple[tuple[tuple[int, ...], ...], ...]) -> str:
    """The design's directions with no shot yet, in a caver's words: by clino, with their
    headings from the first shot's ("level at 90, 180; 45 deg up at 135; straight down")."""
    parts = []
    for clino, kind in ((0.0, "level"), (45.0, "45 deg up"), (-45.0, "45 deg down")):
        heads = [f"{d.heading:.0f}" for d in DIRECTIONS if d.clino == clino
                 and d.heading is not None and not any(slots[d.index])]
        if heads:
            parts.append(f"{kind} at {', '.join(heads)}")
    parts += [d.words for d in DIRECTIONS if d.heading is None and not any(slots[d.index])]
    return "; ".join(parts) + " (headings from the first shot's)" if parts else "none"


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


def _roll_words(slot: int) -> str:
    return {0: "any roll", 1: "a quarter turn on (to 90 deg from this group’s first shot)",
            2: "half a turn (to 180 deg from this group’s first shot)",
            3: "three quarters of a turn (to 270 deg from this group’s first shot)"}[slot]


class Guide:
    """The guidance of one calibration session.

    Parameters
    ----------
    target : float
        Degrees: the stop rule's limit on the bound's worst direction (:data:`DEFAULT_TARGET`).
    sensor_set : {1, 2}
        Which sensor set the running fit calibrates (a Cavway X1 has two).

    """

    def __init__(self, *, target: float = DEFAULT_TARGET, sensor_set: int = 1) -> None:
        check_target(target)
        if sensor_set not in (1, 2):
            raise OptionError("sensor_set", sensor_set, "1 or 2")
        self.target = float(target)
        self.sensor_set = sensor_set
        self._shots: list[_Shot] = []
        self._count = 0
        self._named: set[tuple[str, tuple[int, ...]]] = set()
        self._told: set[tuple[int, ...]] = set()  # complete groups whose spread was told
        self._ever: set[int] = set()  # shots named at some update
        self._fit_start: int | None = None  # the shot count when the running fit started
        self._reopen = False  # the last shot's update named a new shot: judge every shot
        self._history: list[tuple[int, float, float, float]] = []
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
        n = self._count if number is None else number
        self._shots.append(_Shot(n, tuple(int(v) for v in raw),
                                 None if raw2 is None else tuple(int(v) for v in raw2),
                                 same=bool(self._shots) and not self.last.next.new_group))
        return self._update("shot", n)

    def delete(self, number: int) -> Update:
        """Delete the shot of this number; returns the update."""
        for i, s in enumerate(self._shots):
            if s.number == number:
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
        sound, gm_angle = _sound(every)
        raw = every[sound]
        numbers = [s.number for s, ok in zip(self._shots, sound, strict=True) if ok]
        unsound = [(s.number, float(a)) for s, ok, a in zip(self._shots, sound, gm_angle,
                                                            strict=True) if not ok]
        n = len(every)
        starts = self._fit_start is None and len(raw) >= FIT_FROM
        if starts:
            self._fit_start = self._count
        open_ = np.array([self._reopen or self._open(k) for k in numbers], dtype=bool)
        gm = raw / 24000.0
        # Group first by the raw directions (consecutive shots in one design direction), then
        # check and fit; once fitted, group again by the calibrated directions.
        same = np.array([s.same for s, ok in zip(self._shots, sound, strict=True) if ok],
                        dtype=bool)
        groups, dirs, o = _grouping(gm, np.where(same, RAW_SAME_DEG, RAW_GROUP_DEG),
                                    RAW_SLOT_DEG)
        held: set[int] = set()
        order: list[int] = []  # the shots held out, in the order of ``problems``
        problems: list[Problem] = []
        fit: FitStatus | None = None
        if len(raw) >= FIT_FROM:
            # One problem at a time, the worst first, each held out of the next fit: a shot
            # that moved 10 degrees must not drag the calibration that judges the others.
            for _ in range(MAX_NAMED):
                coeffs = _quick_fit(raw, groups, held)
                if coeffs is None:
                    break
                cal = coeffs.apply(raw)
                groups, dirs, o = _grouping(cal)
                worst = _worst(raw, cal, groups, numbers, held, open_=open_)
                if worst is None:
                    break
                held.add(worst[0])
                order.append(worst[0])
                problems.append(worst[1])
            fit = self._fit(raw, groups, held)
            if fit is None and problems:
                # No running fit without the suspects (too few shots left): each was judged
                # by a fit that had it in, so only a clear fault is named now; the rest are
                # judged by a fit without them at the next shot.
                kept = [(i, p) for i, p in zip(order, problems, strict=True)
                        if abs(p.value) >= UNFITTED_K * p.limit]
                order = [i for i, _ in kept]
                problems = [p for _, p in kept]
                held = set(order)
                fit = self._fit(raw, groups, held)
            if fit is not None:
                # Judged again with the running fit's own uncertainty: a shot named under a
                # calibration not yet settled (its bound still large) may only show that
                # calibration's error, which differs from roll to roll.
                kept = [(i, p) for i, p in zip(order, problems, strict=True)
                        if abs(p.value) > _settled_limit(p, fit.bound_rms_deg)]
                if len(kept) < len(problems):
                    held = {i for i, _ in kept}
                    problems = [_with_limit(p, fit.bound_rms_deg) for _, p in kept]
                    fit = self._fit(raw, groups, held) or fit
                else:
                    problems = [_with_limit(p, fit.bound_rms_deg) for p in problems]
                cal = fit.coefficients.apply(raw)
                groups, dirs, o = _grouping(cal)
                worst = _worst(raw, cal, groups, numbers, held, fit.bound_rms_deg, open_)
                if worst is not None:  # seen only under the better fit: named, fitted again
                    held.add(worst[0])
                    problems.append(worst[1])
                    fit = self._fit(raw, groups, held) or fit
        if starts and fit is None:
            # The running fit has not started after all (a suspect held out leaves too few):
            # the shots before it stay open until it does.
            self._fit_start = None
        problems = _roll_problems(o, groups, numbers) + problems
        placements, group_status, slots = _place(o, groups, dirs, numbers, held, problems,
                                                 fit is not None)
        if unsound:
            problems = [_unsound_problem(k, a) for k, a in unsound] + problems
            placements = tuple(sorted(placements + tuple(
                Placement(k, 0, None, 0, math.nan, math.nan, math.nan, True)
                for k, _ in unsound), key=lambda p: p.number))
        nxt, missing = _next(group_status, slots, problems, numbers)
        if fit is not None and event == "shot":
            self._history.append(_point(n, fit))
        elif event == "delete":
            self._history = [h for h in self._history if h[0] < n] + (
                [_point(n, fit)] if fit is not None else [])
        stop = self._stop(fit, group_status)
        keys = {(p.code, p.shots) for p in problems}
        named = {p.shots[0] for p in problems if p.code != "doubled-roll"}
        if event == "shot":
            # This update named a new shot: the next one judges every shot again, since the
            # fault may lie in an older shot that drags the fit (each new one then looks off).
            self._reopen = bool(named - self._ever)
        self._ever |= named
        new = tuple(p for p in problems if (p.code, p.shots) not in self._named)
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

    def _fit(self, raw: np.ndarray, groups: np.ndarray, held: set[int]) -> FitStatus | None:
        """The running calibration of the shots not held out, and its bound."""
        from distoxcal.calibrate import calibrate
        from distoxcal.verdict import design_bound

        status = np.zeros(len(raw), dtype=np.int8)
        for i in held:
            status[i] = 1
        shots = Shots.from_arrays(raw, groups=groups, status=status)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                r = calibrate(shots, algorithm="ml", crossval=False)
        except (DistoxcalError, np.linalg.LinAlgError, ValueError):
            return None
        if r.ml is None or r.ml.sigma_g is None or r.ml.sigma_m is None or r.verdict is None:
            return None
        c = r.coefficients
        if not np.all(np.isfinite(c.vector)):
            return None
        # The verdict's bound: the worse of the raw and the calibrated orientations' (a fit that
        # wandered cannot make the design look better), computed once.
        b = r.verdict.design or design_bound(shots, groups, r)
        gain_g = abs(float(np.linalg.det(c.aG))) ** (1 / 3)
        gain_m = abs(float(np.linalg.det(c.aM))) ** (1 / 3)
        # The bound is per unit of noise on readings of unit fields: the fit's noise in counts
        # times the calibration's gain over the counts of a unit field.
        sigma = math.sqrt(((r.ml.sigma_g * gain_g) ** 2 + (r.ml.sigma_m * gain_m) ** 2) / 2) \
            / 24000.0
        return FitStatus(r.algorithm, r.figures.delta_deg, sigma,
                         math.degrees(b.rms * sigma), math.degrees(b.worst * sigma), b.ratio,
                         r.verdict, c, math.degrees(b.rms_upper(0.95) * sigma))

    def _stop(self, fit: FitStatus | None, groups: tuple[GroupStatus, ...]) -> StopStatus:
        good = sum(1 for g in groups if g.complete and g.consistent)
        groups_ok = good >= MIN_CONSISTENT_GROUPS
        bound_ok = fit is not None and fit.bound_worst_deg <= self.target \
            and fit.bound_rms95_deg <= self.target
        verdict_ok = fit is not None and fit.verdict.level == "good"
        need = []
        if fit is None:
            need.append(f"the running calibration starts at {FIT_FROM} shots" + (
                ", a named shot left out of them" if len(self._shots) >= FIT_FROM else ""))
        elif fit.bound_worst_deg > self.target:
            need.append(f"the worst direction's bound is {fit.bound_worst_deg:.2f} deg, above "
                        f"the target {self.target:g}")
        elif not bound_ok:
            need.append(f"the RMS error may still be {fit.bound_rms95_deg:.2f} deg (19 times "
                        f"in 20), above the target {self.target:g}")
        if not groups_ok:
            need.append(f"{good} of {MIN_CONSISTENT_GROUPS} complete consistent groups")
        if fit is not None and not verdict_ok:
            need.append(f"the verdict is {fit.verdict.level} ("
                        + ", ".join(fit.verdict.codes) + ")")
        ready = bound_ok and groups_ok and verdict_ok
        text = ("enough: the worst direction and the RMS error (19 times in 20) are within "
                f"the target, {good} groups are complete and consistent, and the verdict is good"
                if ready else "not yet: " + "; ".join(need))
        return StopStatus(ready, bound_ok, groups_ok, verdict_ok, good, text)


def _point(n: int, fit: FitStatus) -> tuple[int, float, float, float]:
    """A point of the bound's curve: shots, worst direction, RMS and the RMS's 95% limit."""
    return (n, fit.bound_worst_deg, fit.bound_rms_deg, fit.bound_rms95_deg)


# -- the pieces ------------------------------------------------------------------------------------
def _grouping(gm: np.ndarray, tolerance: float | np.ndarray = GROUP_DEG,
              slot: float = SLOT_DEG
              ) -> tuple[np.ndarray, list[int | None], dict[str, np.ndarray]]:
    """Groups of consecutive shots within ``tolerance`` degrees (one for all, or each shot's
    own) of their group's mean direction, each group's design direction, and the shots'
    orientations (headings from the first shot's)."""
    n = len(gm)
    if n == 0:
        return np.zeros(0, dtype=np.int64), [], {k: np.zeros(0) for k in
                                                 ("azimuth", "clino", "roll_g", "roll_m",
                                                  "weight_g", "weight_m")}
    o = orientations(gm)
    heading0 = float(o["azimuth"][0])
    o["heading"] = (o["azimuth"] - heading0) % 360.0
    units = unit_vectors(o["azimuth"], o["clino"])
    groups = np.zeros(n, dtype=np.int64)
    dirs: list[int | None] = []
    k = 0
    # Plain floats: a loop over the shots, where numpy's per-call cost would dominate.
    cos_tol = np.broadcast_to(np.cos(np.radians(tolerance)), (n,)).tolist()
    tx = ty = tz = 0.0
    for i, (x, y, z) in enumerate(units.tolist()):
        norm = math.sqrt(tx * tx + ty * ty + tz * tz)
        if i == 0 or (x * tx + y * ty + z * tz) < cos_tol[i] * max(norm, 1e-12):
            k += 1
            tx = ty = tz = 0.0
        tx, ty, tz = tx + x, ty + y, tz + z
        groups[i] = k
    for j in range(1, k + 1):
        mean = units[groups == j].sum(axis=0)
        near, _ = nearest_directions(np.atleast_2d(mean / np.linalg.norm(mean)), heading0,
                                     slot)
        dirs.append(int(near[0]) if near[0] >= 0 else None)
    return groups, dirs, o


SOUND_DEG = 2.0
"""Degrees the raw G and M must lie apart (and from lying opposite) for a reading to give a
direction: a field of zero, or G along M, leaves the azimuth and the roll undefined. The
Earth's field is 20 to 90 degrees from the vertical everywhere a cave is."""


def _sound(raw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Which readings give a direction, and the raw angle between G and M (degrees; NaN where
    a field is zero or not a number)."""
    angle = gm_angle(raw)
    with np.errstate(invalid="ignore"):
        return np.isfinite(angle) & (angle > SOUND_DEG) & (angle < 180.0 - SOUND_DEG), angle


def _unsound_problem(number: int, angle: float) -> Problem:
    """The problem of a reading that gives no direction."""
    what = ("a sensor reads no field" if not math.isfinite(angle) else
            f"G and M lie {angle:.1f} deg from {'each other' if angle < 90 else 'opposite'}")
    return Problem("bad-reading", (number,), f"shot {number} is not a reading ({what}): delete "
                   "it and take it again; if it comes back, a sensor is faulty",
                   angle if math.isfinite(angle) else 0.0, SOUND_DEG)


def _quick_fit(raw: np.ndarray, groups: np.ndarray, held: set[int]) -> Coefficients | None:
    """A quick fit of the shots not held out: Heeb's linear one, or where that is not
    determined (the first groups), the maximum-likelihood one; None when neither is."""
    status = np.zeros(len(raw), dtype=np.int8)
    for i in held:
        status[i] = 1
    for algorithm in ("linear", "ml"):
        try:
            d = _core.fit(np.ascontiguousarray(raw), groups, status, algorithm=algorithm,
                          bound=False)
        except (DistoxcalError, ValueError):
            continue
        c = Coefficients.from_vector(d.coefficients)
        if np.all(np.isfinite(c.vector)) and np.linalg.cond(c.aG) < 1e3 and \
                np.linalg.cond(c.aM) < 1e3 and d.converged:
            return c
    return None


def _laser_units(cal: np.ndarray) -> np.ndarray:
    o = orientations(cal)
    return unit_vectors(o["azimuth"], o["clino"])


def _scores(cal: np.ndarray, groups: np.ndarray, keep: np.ndarray, bound_rms_deg: float = 0.0,
            *, limits: bool = True) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray,
                                             tuple[np.ndarray, float, float]]:
    """Each shot's deviation over its limit (the largest of the three), the three (degrees off
    its group's other kept shots, |M| against the kept shots' median, G-M angle against
    theirs) and the limits (the moved one shot by shot, see :func:`_limits`). Without
    ``limits`` (a refit that only measures), the scores and limits are left at zero and one."""
    mag = np.linalg.norm(cal[:, 3:6], axis=1)
    ang = gm_angle(cal)
    dev_m = mag / np.median(mag[keep]) - 1
    dev_a = ang - np.median(ang[keep])
    units = _laser_units(cal)
    # Each shot against the sum of its group's other kept shots, all groups at once.
    _, member = np.unique(groups, return_inverse=True)
    kf = keep.astype(np.float64)
    total = np.zeros((int(member.max()) + 1 if len(member) else 0, 3))
    np.add.at(total, member, units * kf[:, None])
    count = np.bincount(member, weights=kf, minlength=len(total))
    rest = total[member] - units * kf[:, None]
    others = count[member] - kf
    # With one other shot, which of the two moved is not known.
    valid = others >= 2
    norm = np.linalg.norm(rest, axis=1)
    hat = rest / np.where(valid & (norm > 0), norm, 1.0)[:, None]
    cos = np.einsum("ij,ij->i", units, hat)
    moved = np.where(valid, np.degrees(np.arccos(np.clip(cos, -1, 1))), 0.0)
    if not limits:
        return np.zeros(len(cal)), moved, dev_m, dev_a, (np.ones(len(cal)), 1.0, 1.0)
    # The deviation across (horizontal) and along the vertical circle of the others' mean,
    # each against the scatter the shot's orientation leads one to expect (see _limits).
    across = np.cross(np.array([0.0, 0.0, 1.0]), hat)
    an = np.linalg.norm(across, axis=1)
    across = np.where((an > 1e-9)[:, None], across / np.where(an > 1e-9, an, 1.0)[:, None],
                      np.array([0.0, 1.0, 0.0]))
    up = np.cross(hat, across)
    dev = units - hat
    d_h = np.degrees(np.einsum("ij,ij->i", dev, across))
    d_v = np.degrees(np.einsum("ij,ij->i", dev, up))
    lim = _limits(cal, across, up, d_h, d_v, valid, others, moved, dev_m, dev_a, keep,
                  bound_rms_deg)
    # Only the farthest shot of a group can have moved: the others lie off by its echo (their
    # rest's mean carries it), in the opposite sense.
    far = np.zeros(len(total))
    np.maximum.at(far, member, np.where(keep, moved, 0.0))
    own = np.where(moved >= far[member], moved, 0.0)
    score = np.maximum(np.maximum(np.abs(dev_m) / lim[1], np.abs(dev_a) / lim[2]),
                       own / lim[0])
    return score, moved, dev_m, dev_a, lim


def _direction_noise(cal: np.ndarray, across: np.ndarray, up: np.ndarray, sigma_g: float,
                     sigma_m: float) -> np.ndarray:
    """Each shot's covariance (degrees squared, across and along the vertical circle) of its
    calibrated direction under sensor noise of ``sigma_g`` and ``sigma_m`` (unit fields) on
    every axis: the calibrated readings nudged axis by axis. Isotropic noise in the instrument
    stays isotropic as it turns, so the covariance depends on the orientation, not the roll
    (the azimuth of a level shot at a steep dip scatters several times its clino)."""
    n = len(cal)
    eps = 1e-5
    stack = np.repeat(cal[None], 7, axis=0)
    for k in range(6):
        stack[k + 1, :, k] += eps
    u = _laser_units(stack.reshape(-1, 6)).reshape(7, n, 3)
    jac = (u[1:] - u[0]) / eps  # (6, n, 3): radians per unit of each axis
    jh = np.einsum("kni,ni->kn", jac, across)
    jv = np.einsum("kni,ni->kn", jac, up)
    s2 = np.array([sigma_g] * 3 + [sigma_m] * 3)[:, None] ** 2
    rad2 = math.degrees(1.0) ** 2
    cov: np.ndarray = np.stack([np.sum(s2 * jh * jh, axis=0), np.sum(s2 * jh * jv, axis=0),
                                np.sum(s2 * jv * jv, axis=0)], axis=1) * rad2
    return cov


def _scatter(cov: np.ndarray, inflate: np.ndarray, pointing: float
             ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The covariance (across-across, across-along, along-along) of each shot's deviation from
    its group's other shots: the sensors' (``cov``) plus the pointing scatter, both times
    ``inflate`` (one plus one over the number of others)."""
    p2 = pointing * pointing
    return (cov[:, 0] + p2) * inflate, cov[:, 1] * inflate, (cov[:, 2] + p2) * inflate


def _mahalanobis2(v: tuple[np.ndarray, np.ndarray, np.ndarray], x: np.ndarray,
                  y: np.ndarray) -> np.ndarray:
    """The squared Mahalanobis length of each (x, y) under its 2 x 2 covariance ``v``."""
    a, b, c = v
    m2: np.ndarray = (c * x ** 2 - 2 * b * x * y + a * y ** 2) / np.maximum(a * c - b * b, 1e-12)
    return m2


def _pointing(d_h: np.ndarray, d_v: np.ndarray, cov: np.ndarray, inflate: np.ndarray) -> float:
    """The pointing scatter (degrees, per axis) that makes the median of the shots' squared
    Mahalanobis distances that of a 2-D normal's (2 ln 2): robust to the few shots that moved.
    0 when the sensors' noise alone explains the scatter."""
    def median_m2(p: float) -> float:
        return float(np.median(_mahalanobis2(_scatter(cov, inflate, p), d_h, d_v)))
    target = 2 * math.log(2)
    if len(d_h) == 0 or median_m2(0.0) <= target:
        return 0.0
    lo, hi = 0.0, 5.0
    for _ in range(14):  # to 0.0003 degrees
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if median_m2(mid) > target else (lo, mid)
    return hi


def _limits(cal: np.ndarray, across: np.ndarray, up: np.ndarray, d_h: np.ndarray,
            d_v: np.ndarray, valid: np.ndarray, others: np.ndarray, moved: np.ndarray,
            dev_m: np.ndarray, dev_a: np.ndarray, keep: np.ndarray, bound_rms_deg: float = 0.0
            ) -> tuple[np.ndarray, float, float]:
    """The limits of a session: each at least its stated floor, and wider where the session's
    own shots scatter more (a loose early calibration, a noisy instrument, a shaky hand). The
    field limits are :data:`SPREAD_K` times the robust spread of |M| and :data:`ANGLE_K` times
    that of the G-M angle. The moved limit is each shot's own: :data:`MOVED_K` times the
    scatter expected in the sense it moved, from the sensors' noise (the spreads of |M| and of
    the angle give it) carried to its direction at its orientation, plus the pointing scatter
    the session's shots show."""
    s_m = 1.4826 * float(np.median(np.abs(dev_m[keep])))
    s_a = 1.4826 * float(np.median(np.abs(dev_a[keep])))
    # |M| scatters by the magnetometer's noise along M; the G-M angle by both sensors' across.
    sigma_m = s_m
    sigma_g = math.sqrt(max(math.radians(s_a) ** 2 - s_m ** 2, (0.5 * math.radians(s_a)) ** 2))
    cov = _direction_noise(cal, across, up, sigma_g, sigma_m)
    inflate = 1.0 + 1.0 / np.maximum(others, 1.0)
    use = keep & valid & (moved > 0)
    p = _pointing(d_h[use], d_v[use], cov[use], inflate[use]) if use.sum() >= 6 else 0.0
    u = np.hypot(d_h, d_v)
    uh = np.divide(d_h, u, out=np.zeros_like(u), where=u > 0)
    uv = np.divide(d_v, u, out=np.ones_like(u), where=u > 0)
    # The scatter in the sense of each shot's deviation: 1 / sqrt(u' V^-1 u).
    sense = 1.0 / np.sqrt(np.maximum(_mahalanobis2(_scatter(cov, inflate, p), uh, uv), 1e-12))
    sense = np.where(use.sum() >= 6, sense, 0.0)
    return (np.hypot(np.maximum(MOVED_DEG, MOVED_K * sense), _settling("moved", bound_rms_deg)),
            math.hypot(max(FIELD_STRENGTH, SPREAD_K * s_m),
                       _settling("iron-field", bound_rms_deg)),
            math.hypot(max(FIELD_ANGLE_DEG, ANGLE_K * s_a),
                       _settling("iron-angle", bound_rms_deg)))


CANDIDATES = 6
"""Shots near a limit (over half of it) judged again under a fit without them, at most: a fit
that took a bad shot in absorbs part of its fault."""


CLOSE = 0.05
"""Of the candidates over their limits, those whose removal leaves the other shots' largest
score (deviation over limit) within this of the lowest are judged alike: the furthest off of
them is named first."""


SETTLE_ANGLE = 0.5
"""A shot's G-M angle judged under a calibration of the others carries that calibration's
error at the shot's orientation, about 0.4 times the running bound's RMS (measured in
simulated clean sessions, the fitted angles against the true ones: 0.13 degrees at the fit's
start, bound 0.35, and 0.07 at 56 shots, bound 0.16); the session's spread of the angle
already carries part of it, so the limit is widened in quadrature by half the bound."""


def _settling(code: str, bound_rms_deg: float) -> float:
    """What the running fit's own uncertainty (its bound's RMS, degrees) adds to a problem's
    limit, in the limit's unit: only the G-M angle's is widened. The |M| limit is not: the
    robust spread of the session already carries most of it, and widening it too lost small
    iron mistakes in simulated sessions. Nor is the moved one: in simulated sessions a clean
    shot's distance from its group, over the scatter expected (:func:`_limits`), is the same
    under a loose early fit (bound 0.35 to 0.7 degrees) as under a settled one (below 0.25),
    since the pointing scatter measured from the session's shots carries the fit's error too;
    widened by twice the bound, a 3 degree move was missed at the fit's start."""
    return SETTLE_ANGLE * bound_rms_deg if code == "iron-angle" else 0.0


def _settled_limit(p: Problem, bound_rms_deg: float) -> float:
    """A problem's limit widened in quadrature by the running fit's own uncertainty."""
    return math.hypot(p.limit, _settling(p.code, bound_rms_deg))


def _with_limit(p: Problem, bound_rms_deg: float) -> Problem:
    """The problem with its limit widened by the running fit's uncertainty (as judged)."""
    if _settling(p.code, bound_rms_deg) == 0.0:
        return p
    return Problem(p.code, p.shots, p.text, p.value,
                   round(_settled_limit(p, bound_rms_deg), 4))


def _worst(raw: np.ndarray, cal: np.ndarray, groups: np.ndarray, numbers: list[int],
           held: set[int], bound_rms_deg: float = 0.0, open_: np.ndarray | None = None
           ) -> tuple[int, Problem] | None:
    """The shot that is most over a limit (moved, or near iron), judged under a calibration of
    the others, and its problem; None when every shot not held out is within the limits.
    Only the shots ``open_`` marks (default: all) may be named."""
    keep = np.array([i not in held for i in range(len(cal))])
    if keep.sum() < FIT_FROM - 2:
        return None
    score, moved, dev_m, dev_a, lim = _scores(cal, groups, keep, bound_rms_deg)
    score = np.where(keep if open_ is None else keep & open_, score, 0.0)
    order = [int(i) for i in np.argsort(-score)[:CANDIDATES] if score[i] > 0.5]
    # Each candidate over its limit: (the largest score of the other shots under the fit
    # without it, its own score, the shot, its three deviations).
    rows: list[tuple[float, float, int, float, float, float]] = []
    for i in order:
        c = _quick_fit(raw, groups, held | {i})
        if c is None:  # too few shots for a fit without it: as the fit with it saw it, and
            # only a clear fault (see UNFITTED_K)
            if score[i] > UNFITTED_K:
                rows.append((math.inf, float(score[i]), i, float(moved[i]), float(dev_m[i]),
                             float(dev_a[i])))
            continue
        k2 = keep.copy()
        k2[i] = False
        _, mv, dm, da, _ = _scores(c.apply(raw), groups, k2, bound_rms_deg, limits=False)
        # A fit with the shot in absorbs part of its fault, one without it adds its own
        # uncertainty to the shot's deviation: their geometric mean is the deviation of the
        # shot at the noise of the others (a residual over the root of one less its leverage).
        mv_i = math.sqrt(moved[i] * mv[i])
        dm_i = math.copysign(math.sqrt(abs(dev_m[i] * dm[i])), dm[i])
        da_i = math.copysign(math.sqrt(abs(dev_a[i] * da[i])), da[i])
        own = max(mv_i / lim[0][i], abs(dm_i) / lim[1], abs(da_i) / lim[2])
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
    if mv_i / lim[0][i] >= sc_i:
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


def _relative_rolls(o: dict[str, np.ndarray], idx: np.ndarray, ref: int = 0) -> np.ndarray:
    """The rolls (degrees) of a group's shots from its shot ``ref``'s (a position in ``idx``),
    by gravity or, near the vertical, by the magnetic field."""
    use_g = float(np.mean(o["weight_g"][idx])) >= float(np.mean(o["weight_m"][idx]))
    r = o["roll_g" if use_g else "roll_m"][idx]
    return np.asarray((r - r[ref]) % 360.0)


def _roll_problems(o: dict[str, np.ndarray], groups: np.ndarray, numbers: list[int]
                   ) -> list[Problem]:
    out = []
    for k in np.unique(groups):
        idx = np.flatnonzero(groups == k)
        rolls = _relative_rolls(o, idx)
        if len({roll_slot(float(r)) for r in rolls}) == ROLLS:
            continue  # every roll is there: a shot more at one of them does no harm
        for b in range(1, len(idx)):
            for a in range(b):
                diff = abs((rolls[b] - rolls[a] + 180.0) % 360.0 - 180.0)
                if diff < DOUBLED_ROLL_DEG:
                    out.append(Problem(
                        "doubled-roll", (numbers[idx[a]], numbers[idx[b]]),
                        f"shots {numbers[idx[a]]} and {numbers[idx[b]]} are at the same roll "
                        f"({diff:.0f} deg apart): a roll was skipped; take the group's "
                        "missing roll", diff, DOUBLED_ROLL_DEG))
                    break
    return out


def _place(o: dict[str, np.ndarray], groups: np.ndarray, dirs: list[int | None],
           numbers: list[int], held: set[int], problems: list[Problem], fitted: bool
           ) -> tuple[tuple[Placement, ...], tuple[GroupStatus, ...],
                      tuple[tuple[tuple[int, ...], ...], ...]]:
    placements = []
    status = []
    slots: list[list[list[int]]] = [[[] for _ in range(ROLLS)] for _ in DIRECTIONS]
    named = {s for p in problems for s in p.shots}
    units = _laser_units_from(o)
    for k, d in enumerate(dirs, start=1):
        idx = np.flatnonzero(groups == k)
        keep = [i for i in idx if i not in held]
        ref = next((j for j, i in enumerate(idx) if i not in held), 0)
        rolls = _relative_rolls(o, idx, ref)
        filled: set[int] = set()
        for i, r in zip(idx, rolls, strict=True):
            sl = roll_slot(float(r))
            placements.append(Placement(numbers[i], k, d, sl, float(o["heading"][i]),
                                        float(o["clino"][i]), float(r), i in held))
            if i not in held:
                filled.add(sl)
                if d is not None:
                    slots[d][sl].append(numbers[i])
        spread = None
        if fitted and len(keep) >= 2:
            mean = units[keep].mean(axis=0)
            mean /= np.linalg.norm(mean)
            spread = float(np.degrees(np.sqrt(np.mean(np.arccos(
                np.clip(units[keep] @ mean, -1, 1)) ** 2))))
        nums = tuple(numbers[i] for i in idx)
        status.append(GroupStatus(k, d, nums, tuple(sorted(filled)),
                                  len(filled) == ROLLS and d is not None,
                                  not any(s in named for s in nums), spread,
                                  numbers[idx[ref]] if keep else None))
    return (tuple(placements), tuple(status),
            tuple(tuple(tuple(s) for s in row) for row in slots))


def _laser_units_from(o: dict[str, np.ndarray]) -> np.ndarray:
    return unit_vectors(o["azimuth"], o["clino"]) if len(o["azimuth"]) else np.zeros((0, 3))


def _next(groups: tuple[GroupStatus, ...], slots: tuple[tuple[tuple[int, ...], ...], ...],
          problems: list[Problem], numbers: list[int]) -> tuple[NextShot, tuple[str, ...]]:
    """What to shoot next, and the directions still missing, in words."""
    missing = tuple(DIRECTIONS[d].words for d in ORDER if not any(slots[d]))
    if groups:
        last = groups[-1]
        if last.direction is not None and not last.complete and len(last.shots) < MAX_GROUP:
            free = [s for s in range(ROLLS) if s not in last.rolls]
            slot = free[0]
            repeat = [p for p in problems if p.code in ("moved", "iron-field", "iron-angle")
                      and p.shots[0] in last.shots]
            text = f"same direction, roll {_roll_words(slot)}" if slot else (
                "same direction, the group's first roll again")
            if repeat:
                text = (f"repeat shot {repeat[0].shots[0]}: " + text)
            return NextShot(last.direction, slot, False, text, last.reference), missing
    done = {d: sum(1 for g in groups if g.complete and g.consistent and g.direction == d)
            for d in ORDER}
    # The emptiest direction first, in the design's order; never the last group's own (two
    # groups in one direction one after the other are one group).
    last_dir = groups[-1].direction if groups else None
    todo = sorted((d for d in ORDER if d != last_dir),
                  key=lambda d: (done[d], bool(any(slots[d])), ORDER.index(d)))
    d = todo[0]
    words = DIRECTIONS[d]
    if not groups:
        text = ("first shot: level, any heading (the design's headings count from this one), "
                "any roll")
    elif words.heading is None:
        text = f"new direction: {words.words}, any roll"
    else:
        same = [x for x in ORDER if DIRECTIONS[x].clino == words.clino
                and DIRECTIONS[x].heading is not None and not any(slots[x])]
        kind = ("level" if words.clino == 0 else
                f"{abs(words.clino):.0f} deg {'up' if words.clino > 0 else 'down'}")
        heads = ", ".join(f"{DIRECTIONS[x].heading:.0f}" for x in sorted(
            same, key=lambda x: DIRECTIONS[x].heading or 0.0))
        text = (f"new direction: {kind}, any heading not yet taken (best {words.heading:.0f} "
                f"deg from the first shot's; free: {heads}), any roll")
    return NextShot(d, 0, True, text), missing
