"""A simulated caver taking an instrument check: the shots of a check protocol, for the
simulated instrument.

The same person and instrument as :class:`~distoxcal.device.sim.caver.Caver` (its true
calibration, its sensor noise), now shooting a survey leg as a check protocol asks: each leg a
direction a cave leg has (any heading, clino within +-40 degrees), each forward shot along it and
each back shot along its reverse, at the roll the step names (a quarter turn within +-10
degrees; any roll where the step names none), with the caver's pointing scatter. It is a shot
source of :class:`~distoxcal.device.sim.SimulatedInstrument` and runs through the protocol once
per check, then again (a caver checking the next day); a changed instrument is the simulator's
(:meth:`~distoxcal.device.sim.SimulatedInstrument.apply_change`).

>>> from distoxcal.device.sim.caver import Caver
>>> from types import SimpleNamespace as S
>>> steps = [S(leg="1", back=False, roll_deg=0.0), S(leg="1", back=True, roll_deg=0.0)]
>>> c = CheckCaver(Caver(1), steps)
>>> raw, raw2 = next(iter(c))
>>> len(raw), raw2 is None, len(c.taken)
(6, True, 1)
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from distoxcal.device.sim.caver import Caver
from distoxcal.simulate import Truth
from distoxcal.standard import sensor_frame

__all__ = ["CheckCaver", "CheckTaken"]


@dataclass(frozen=True)
class CheckTaken:
    """A check shot the caver took: the leg and whether back, and the true azimuth, clino and
    roll (degrees) it was taken at."""

    leg: str
    back: bool
    azimuth: float
    clino: float
    roll: float


class CheckCaver:
    """The shots of a check protocol taken with ``caver``'s instrument.

    Parameters
    ----------
    caver : Caver
        The caver and instrument (its truth, second sensor set and noise).
    steps : sequence
        The protocol's steps: each with ``leg``, ``back`` and ``roll_deg`` (a
        :class:`distoxcal.check_protocol.CheckStep`).
    point : float, optional
        Pointing scatter of the check's shots in degrees (default: the caver's).
    seed : int
        Seed of the legs' directions and the pointing.

    """

    def __init__(self, caver: Caver, steps: Sequence[Any], *, point: float | None = None,
                 seed: int = 0) -> None:
        self.caver = caver
        self.steps = list(steps)
        self.point = caver.point if point is None else float(point)
        self.rng = np.random.default_rng(seed)
        self.taken: list[CheckTaken] = []
        self.raws: list[tuple[int, ...]] = []
        """The raw counts of every shot taken (the first sensor set)."""
        self._legs: dict[str, tuple[float, float]] = {}

    def _leg(self, name: str) -> tuple[float, float]:
        if name not in self._legs:
            self._legs[name] = (float(self.rng.uniform(0, 360)), float(self.rng.uniform(-40, 40)))
        return self._legs[name]

    def take(self) -> tuple[tuple[int, ...], tuple[int, ...] | None]:
        """Take the protocol's next shot: its raw counts (and the second sensor set's)."""
        k = len(self.taken) % len(self.steps)
        if k == 0:
            self._legs = {}  # each run through the protocol: new legs
        step = self.steps[k]
        az, cl = self._leg(str(step.leg))
        if step.back:
            az, cl = az + 180.0, -cl
        az += float(self.rng.normal(0, self.point)) if self.point else 0.0
        cl += float(self.rng.normal(0, self.point)) if self.point else 0.0
        roll = (float(self.rng.uniform(0, 360)) if step.roll_deg is None
                else float(step.roll_deg) + float(self.rng.uniform(-10, 10)))
        c = self.caver
        raw = self._raw(c.truth, az, cl, roll)
        raw2 = None if c.second is None else self._raw(c.second, az, cl, roll)
        self.taken.append(CheckTaken(str(step.leg), bool(step.back), az % 360.0, cl,
                                     roll % 360.0))
        self.raws.append(raw)
        return raw, raw2

    def _raw(self, truth: Truth, az: float, cl: float, roll: float) -> tuple[int, ...]:
        """The raw counts of a shot at this true azimuth, clino and roll, with the caver's
        sensor noise drawn from this check's own generator (the caver's, shared with its
        calibration shots, is left as it was)."""
        g, m = sensor_frame(np.radians([az]), np.radians([cl]), np.radians([roll]),
                            math.radians(truth.dip))
        raw = truth.raw(g, m)
        c = self.caver
        raw[:, :3] += self.rng.normal(0, c.sigma_g, 3) if c.sigma_g else 0.0
        raw[:, 3:] += self.rng.normal(0, c.sigma_m, 3) if c.sigma_m else 0.0
        return tuple(int(v) for v in np.clip(np.rint(raw[0]), -32768, 32767))

    def __iter__(self) -> Iterator[tuple[tuple[int, ...], tuple[int, ...] | None]]:
        """Shots, one each time the instrument takes one."""
        while True:
            yield self.take()
