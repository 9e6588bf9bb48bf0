"""A simulated caver: the shots a person takes in a calibration, for the simulated instrument.

The caver holds an instrument of a known true calibration (:mod:`distoxcal.simulate`'s model),
points it with some scatter, and follows the standard design (14 directions x 4 rolls, in the
order the guidance asks for them) by itself. In tests and the benchmark a guided session's
advice can be handed to it in-process (:meth:`Caver.follow`): the instrument's protocol has no
channel for it. It can make the mistakes a caver makes, each of a stated size:

- ``moved``: the instrument moved during a group, 3 to 10 degrees between two rolls;
- ``skipped-roll``: a roll skipped, two shots of a group within 20 degrees of roll;
- ``iron-field``: a shot near iron, |M| off by 2 to 5 percent;
- ``iron-angle``: a shot near iron, the angle between G and M off by 1 to 3 degrees;
- ``doubled-roll``: the same roll taken twice: the shot repeats the one before it (its direction
  and its roll, within 0 to 10 degrees), whichever of the group's four rolls that was, even when
  the group was complete and the guidance had moved on.

It is a shot source of :class:`~distoxcal.device.sim.SimulatedInstrument` (an iterator of rows),
so ``device simulate --user`` serves its shots over the protocol as it takes them.

>>> c = Caver(1)
>>> raw, raw2 = next(iter(c))
>>> len(raw), raw2 is None, c.taken[0].direction
(6, True, 0)
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from distoxcal.errors import OptionError
from distoxcal.guidance.design import DIRECTIONS, ORDER, ROLLS
from distoxcal.sim_truth import Truth, _second_truth, _truth
from distoxcal.standard import sensor_frame as _rot

__all__ = ["MISTAKES", "SIZES", "Caver", "GuidedRun", "Mistake", "Taken", "doubled_roll",
           "guided_session", "one_of_each"]

MISTAKES = ("moved", "skipped-roll", "iron-field", "iron-angle", "doubled-roll")
"""The mistakes a simulated caver can make."""

SIZES: dict[str, tuple[float, float]] = {
    "moved": (3.0, 10.0), "skipped-roll": (0.0, 20.0),
    "iron-field": (0.02, 0.05), "iron-angle": (1.0, 3.0), "doubled-roll": (0.0, 10.0),
}
"""The stated range of each mistake's size: degrees moved, degrees of roll between the two
shots, the fraction |M| is off, degrees the G-M angle is off, degrees of roll between a shot
and its repeat."""


@dataclass(frozen=True)
class Mistake:
    """A mistake at the caver's shot number ``shot`` (1-based), of ``size`` (None: drawn within
    :data:`SIZES`)."""

    kind: str
    shot: int
    size: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in MISTAKES:
            raise OptionError("mistake", self.kind, MISTAKES)
        if self.shot < 1:
            raise OptionError("mistake shot", self.shot, "a shot number from 1")
        if self.size is not None:
            lo, hi = SIZES[self.kind]
            if not lo <= abs(self.size) <= hi:
                raise OptionError(f"{self.kind} size", self.size, f"from {lo} to {hi}")

    @classmethod
    def parse(cls, text: str) -> Mistake:
        """``KIND@SHOT`` or ``KIND@SHOT:SIZE``, e.g. ``moved@23:4``."""
        try:
            kind, rest = text.split("@", 1)
            shot, _, size = rest.partition(":")
            return cls(kind.strip(), int(shot), float(size) if size else None)
        except OptionError:  # well formed, but a kind, shot or size out of range: said as such
            raise
        except ValueError:
            raise OptionError("mistake", text, "KIND@SHOT[:SIZE], KIND one of "
                              + ", ".join(MISTAKES)) from None


def one_of_each(seed: int) -> list[Mistake]:
    """One mistake of each kind, their order drawn from ``10000 + seed``, the first at shot 3 to
    11 and the others every 7 shots after it; sizes drawn by the caver as it makes them (the
    guided benchmark's cases with mistakes, and the tests that replay them)."""
    rng = np.random.default_rng(10_000 + seed)
    kinds = list(MISTAKES[:4])
    rng.shuffle(kinds)
    start = int(rng.integers(3, 12))
    return [Mistake(k, start + 7 * j) for j, k in enumerate(kinds)]


def doubled_roll(seed: int, mistakes: list[Mistake] | tuple[Mistake, ...] = ()) -> Mistake:
    """A doubled roll at a shot drawn from ``20000 + seed`` (2 to 40), two shots or more from
    each of ``mistakes``: the guided benchmark adds one to :func:`one_of_each`'s four."""
    rng = np.random.default_rng(20_000 + seed)
    taken = {m.shot for m in mistakes}
    while True:
        shot = int(rng.integers(2, 41))
        if all(abs(shot - s) >= 2 for s in taken):
            return Mistake("doubled-roll", shot)


@dataclass(frozen=True)
class Taken:
    """A shot the caver took: its number, the design direction and roll slot meant, the true
    azimuth, clino and roll (degrees), and the mistake made in it (None) with its size."""

    number: int
    direction: int
    roll_slot: int
    azimuth: float
    clino: float
    roll: float
    mistake: str | None = None
    size: float | None = None


Advice = Callable[[], Any]
"""What a guided session tells the caver next: a callable returning an object with
``direction`` (the design direction's index) and ``roll_slot`` (0 to 3), or None."""


class Caver:
    """A caver taking calibration shots with an instrument of a known true calibration.

    Parameters
    ----------
    seed : int
        Seed of every random draw (the truth, the pointing, the noise).
    point : float
        Pointing scatter: each shot's azimuth and clino get N(0, point) degrees about the
        direction the caver holds.
    sigma_g, sigma_m : float
        Noise on each raw count.
    two_sensors : bool
        A second sensor set with its own truth in the same field (a Cavway X1).
    mistakes : sequence of Mistake
        The mistakes to make.
    truth : Truth, optional
        The instrument's true calibration (drawn from ``seed`` by default).
    roll_scatter : float
        Each roll lands within +-this many degrees of the quarter turn aimed at.

    """

    def __init__(self, seed: int = 1, *, point: float = 0.3, sigma_g: float = 40.0,
                 sigma_m: float = 40.0, two_sensors: bool = False,
                 mistakes: tuple[Mistake, ...] | list[Mistake] = (), truth: Truth | None = None,
                 roll_scatter: float = 15.0) -> None:
        for name, v in (("point", point), ("sigma_g", sigma_g), ("sigma_m", sigma_m),
                        ("roll_scatter", roll_scatter)):
            if not math.isfinite(v) or v < 0:
                raise OptionError(name, v, "a number >= 0")
        self.rng = np.random.default_rng(seed)
        self.truth = truth if truth is not None else _truth(self.rng, 0.0)
        self.second = _second_truth(self.rng, self.truth, 0.0) if two_sensors else None
        self.point, self.sigma_g, self.sigma_m = point, sigma_g, sigma_m
        self.roll_scatter = roll_scatter
        self.mistakes = {m.shot: m for m in mistakes}
        self.heading0 = float(self.rng.uniform(0, 360))
        self.taken: list[Taken] = []
        self.raws: list[tuple[int, ...]] = []
        """The raw counts of every shot taken (the first sensor set)."""
        self.made: list[Taken] = []
        """The shots in which a mistake was made."""
        self._advice: Advice | None = None
        self._own = 0  # the caver's own place in the design: shots taken by itself
        self._group: dict[str, Any] | None = None
        self._pending_skip = False

    # -- what to shoot -------------------------------------------------------------------------
    def follow(self, advice: Advice | None) -> None:
        """Take the next shots where ``advice()`` says (None: follow the design by itself)."""
        self._advice = advice

    def _target(self) -> tuple[int, int, int | None, bool]:
        """The direction, the roll slot, the shot its roll counts from, and a new group."""
        if self._advice is not None:
            nxt = self._advice()
            if nxt is not None:
                return (int(nxt.direction), int(nxt.roll_slot), getattr(nxt, "reference", None),
                        bool(getattr(nxt, "new_group", False)))
        k = self._own
        return ORDER[(k // ROLLS) % len(ORDER)], k % ROLLS, None, k % ROLLS == 0

    def _holding(self, grp: dict[str, Any], direction: int, reference: int | None) -> bool:
        """Whether advice for the same group's next roll means the group held now: the shot
        its roll counts from is one of this hold's (a caver reads "same direction" and the
        shot named, not the design's direction index, which the guidance may relabel while
        the raw readings settle); without a reference, the direction must match."""
        if reference is not None and self._advice is not None:
            return reference in grp["by_number"]
        return bool(grp["direction"] == direction)

    def _hold(self, direction: int) -> dict[str, Any]:
        """The direction held for a group: the design's, turned a little, as a caver aims."""
        d = DIRECTIONS[direction]
        if d.heading is None:
            az, cl = float(self.rng.uniform(0, 360)), 88.0 * (1 if d.clino > 0 else -1)
        else:
            az = self.heading0 + d.heading + float(self.rng.uniform(-8, 8))
            cl = d.clino + float(self.rng.uniform(-5, 5)) if d.clino else float(
                self.rng.uniform(-3, 3))
        return {"direction": direction, "azimuth": az, "clino": cl,
                "roll0": float(self.rng.uniform(0, 360)), "rolls": [], "by_number": {}}

    # -- taking a shot ---------------------------------------------------------------------------
    def take(self) -> tuple[tuple[int, ...], tuple[int, ...] | None]:
        """Take the next shot: its raw counts (and those of the second sensor set)."""
        number = len(self.taken) + 1
        direction, slot, reference, new = self._target()
        mistake = self.mistakes.get(number)
        kind = mistake.kind if mistake else None
        grp = self._group
        if kind == "doubled-roll" and (grp is None or not grp["rolls"]):
            kind = None  # nothing to repeat yet
        if kind == "doubled-roll" and grp is not None:
            # The shot before, taken again: its direction and slot, whatever the advice.
            direction, slot = grp["direction"], grp["rolls"][-1]
        elif grp is None or new or not self._holding(grp, direction, reference):
            grp = self._group = self._hold(direction)
        direction = grp["direction"]
        if kind == "skipped-roll" and not grp["rolls"]:
            # A roll can only be skipped within a group: the next shot skips it.
            self.mistakes[number + 1] = Mistake("skipped-roll", number + 1, mistake.size
                                                if mistake else None)
            kind = None
        size = 0.0
        if kind is not None:
            lo, hi = SIZES[kind]
            size = mistake.size if mistake and mistake.size is not None else float(
                self.rng.uniform(lo, hi))
        base = grp["roll0"] if reference is None else grp["by_number"].get(reference,
                                                                          grp["roll0"])
        roll = base + 90.0 * slot + float(self.rng.uniform(-self.roll_scatter,
                                                           self.roll_scatter))
        if kind in ("skipped-roll", "doubled-roll"):
            last = grp["last_roll"]
            roll = last + size * float(
                self.rng.choice([-1.0, 1.0]))
        az = grp["azimuth"] + (float(self.rng.normal(0, self.point)) if self.point else 0.0)
        cl = grp["clino"] + (float(self.rng.normal(0, self.point)) if self.point else 0.0)
        if kind == "moved" and abs(cl) > 60:
            cl -= math.copysign(size, cl)  # near the vertical: towards the horizon
        elif kind == "moved":
            turn = float(self.rng.uniform(0, 2 * math.pi))
            # ``size`` degrees on the sphere, in a random sense about the direction held.
            cl += size * math.sin(turn)
            az += size * math.cos(turn) / math.cos(math.radians(cl))
        cl = float(np.clip(cl, -89.9, 89.9))
        grp["rolls"].append(slot)
        grp["last_roll"] = roll
        grp["by_number"][number] = roll
        if self._advice is None and kind != "doubled-roll":
            self._own += 1  # a repeat is no step on in the design
        raw = self._raw(self.truth, az, cl, roll, kind, size)
        raw2 = None if self.second is None else self._raw(self.second, az, cl, roll, kind, size)
        t = Taken(number, direction, slot, az % 360.0, cl, roll % 360.0, kind,
                  size if kind else None)
        self.taken.append(t)
        self.raws.append(raw)
        if kind is not None:
            self.made.append(t)
        return raw, raw2

    def _raw(self, truth: Truth, az: float, cl: float, roll: float, kind: str | None,
             size: float) -> tuple[int, ...]:
        g, m = _rot(np.radians([az]), np.radians([cl]), np.radians([roll]),
                    math.radians(truth.dip))
        if kind == "iron-field":
            m = m * (1.0 + size * float(self.rng.choice([-1.0, 1.0])))
        elif kind == "iron-angle":
            # Turn M about the axis across G and M: the angle between them changes by ``size``.
            axis = np.cross(g[0], m[0])
            axis /= np.linalg.norm(axis)
            a = math.radians(size) * float(self.rng.choice([-1.0, 1.0]))
            v = m[0]
            m = np.array([v * math.cos(a) + np.cross(axis, v) * math.sin(a)])
        raw = truth.raw(g, m)
        raw[:, :3] += self.rng.normal(0, self.sigma_g, 3) if self.sigma_g else 0.0
        raw[:, 3:] += self.rng.normal(0, self.sigma_m, 3) if self.sigma_m else 0.0
        return tuple(int(v) for v in np.clip(np.rint(raw[0]), -32768, 32767))

    def __iter__(self) -> Iterator[tuple[tuple[int, ...], tuple[int, ...] | None]]:
        """Shots, one each time the instrument takes one (a shot source that never runs dry)."""
        while True:
            yield self.take()

    # -- the truth ------------------------------------------------------------------------------
    def score(self, coefficients: Any, *, n: int = 400, seed: int = 12345) -> float:
        """The true RMS direction error (degrees) of a calibration of this caver's instrument:
        noise-free shots in ``n`` uniformly random orientations, calibrated with ``coefficients``
        (a :class:`~distoxcal.coefficients.Coefficients`), against their true directions."""
        rng = np.random.default_rng(seed)
        az = rng.uniform(0, 2 * np.pi, n)
        cl = np.arcsin(rng.uniform(-1, 1, n))
        roll = rng.uniform(0, 2 * np.pi, n)
        g, m = _rot(az, cl, roll, math.radians(self.truth.dip))
        ang = np.radians(np.asarray(coefficients.angles(self.truth.raw(g, m)))[:, :2])

        def unit(a: np.ndarray, c: np.ndarray) -> np.ndarray:
            return np.stack([np.cos(c) * np.cos(a), np.cos(c) * np.sin(a), np.sin(c)], axis=1)

        cos = np.clip(np.sum(unit(ang[:, 0], ang[:, 1]) * unit(az, cl), axis=1), -1, 1)
        return float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2))))


@dataclass(frozen=True)
class GuidedRun:
    """A whole guided session of a simulated caver: every update, why it stopped
    (``target`` or ``max-shots``) and the shots the caver took."""

    updates: tuple[Any, ...]
    stop_reason: str
    taken: int


def guided_session(caver: Caver, guide: Any, *, max_shots: int = 80,
                   delete_named: bool = True) -> GuidedRun:
    """Let ``caver`` follow ``guide`` (a :class:`distoxcal.guidance.Guide`) until the stop rule
    holds or it has taken ``max_shots``: as a careful caver would, each shot a problem names to
    repeat is deleted and taken again (a doubled roll needs only the missing roll)."""
    caver.follow(lambda: guide.next)
    updates = []
    while len(caver.taken) < max_shots:
        raw, raw2 = caver.take()
        u = guide.add(raw, raw2)
        updates.append(u)
        if delete_named:
            for p in u.new_problems:
                if p.code != "doubled-roll" and p.shots[0] in guide.numbers:
                    updates.append(guide.delete(p.shots[0]))
        if guide.last.stop.ready:
            return GuidedRun(tuple(updates), "target", len(caver.taken))
    return GuidedRun(tuple(updates), "max-shots", len(caver.taken))
