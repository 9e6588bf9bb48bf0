"""A simulated caver taking an instrument check, shot by shot, for the simulated instrument.

The same person and instrument as :class:`~distoxcal.device.sim.caver.Caver` (its true
calibration, its second sensor set, its sensor noise and pointing), shooting a check protocol
as :func:`distoxcal.sim_check.simulate_check` draws it (each leg a direction a cave leg has,
forward and back, at the rolls the steps name). It is a shot source of
:class:`~distoxcal.device.sim.SimulatedInstrument`: one shot each time the instrument takes one,
through the protocol once, then again with new legs (a caver checking the next day). A changed
instrument is the simulator's (:meth:`~distoxcal.device.sim.SimulatedInstrument.apply_change`).
Its draws come from its own generator: the caver's, shared with the calibration shots, is left
as it was.

>>> from distoxcal.device.sim.caver import Caver
>>> c = CheckCaver(Caver(1), "F1B1")
>>> raw, raw2 = next(iter(c))
>>> len(raw), raw2 is None, c.taken[0].leg, c.taken[0].back
(6, True, '1', False)
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from distoxcal.check_protocol import CheckProtocol, protocol
from distoxcal.device.sim.caver import Caver
from distoxcal.sim_check import simulate_check

__all__ = ["CheckCaver", "CheckTaken"]

Row = tuple[tuple[int, ...], tuple[int, ...] | None]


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
        The caver and instrument (its truth, second sensor set, noise and pointing).
    spec : str or CheckProtocol
        The protocol (:func:`distoxcal.check_protocol.protocol`; default ``fore-back``).
    point : float, optional
        Pointing scatter of the check's shots in degrees (default: the caver's).
    seed : int
        Seed of the legs, the rolls, the pointing and the noise.

    """

    def __init__(self, caver: Caver, spec: str | CheckProtocol = "fore-back", *,
                 point: float | None = None, seed: int = 0) -> None:
        self.caver = caver
        self.protocol = protocol(spec)
        self.point = caver.point if point is None else float(point)
        self.rng = np.random.default_rng(seed)
        self.taken: list[CheckTaken] = []
        self.raws: list[tuple[int, ...]] = []
        """The raw counts of every shot taken (the first sensor set)."""
        self._pending: list[tuple[Row, CheckTaken]] = []

    @classmethod
    def of(cls, seed: int, spec: str | CheckProtocol = "fore-back", *, point: float = 0.3,
           two_sensors: bool = False) -> CheckCaver:
        """The check of the caver ``device simulate --user --seed SEED`` plays (the same
        instrument and truth), its draws seeded by ``seed`` too."""
        return cls(Caver(seed, point=point, two_sensors=two_sensors), spec, seed=seed)

    @classmethod
    def for_truth(cls, truth: Any, spec: str | CheckProtocol = "fore-back", *,
                  two_sensors: bool = False, seed: int = 0, point: float = 0.3) -> CheckCaver:
        """The check of an instrument of true calibration ``truth`` (a simulated instrument's
        :attr:`~distoxcal.device.sim.SimulatedInstrument.truth`), shot by a caver of pointing
        scatter ``point`` and the benchmark's sensor noise; a second sensor set's truth is
        drawn about it from ``seed``."""
        return cls(Caver(seed, point=point, two_sensors=two_sensors, truth=truth), spec,
                   seed=seed)

    @property
    def truth(self) -> Any:
        """The instrument's true calibration (the caver's): what a change is sized under."""
        return self.caver.truth

    def _run(self) -> None:
        """One run through the protocol: the same draws for both sensor sets (one orientation
        per shot; a Cavway's second set reads it with its own truth)."""
        c = self.caver
        seed = int(self.rng.integers(2**63))
        sets = [simulate_check(t, protocol_spec=self.protocol, rng=seed, point=self.point,
                               sigma_g=c.sigma_g, sigma_m=c.sigma_m)
                for t in (c.truth, c.second) if t is not None]
        one = sets[0]
        for i, (leg, back) in enumerate(zip(one.checks.legs, one.checks.back, strict=True)):
            raw = tuple(int(v) for v in one.checks.shots.raw[i])
            raw2 = tuple(int(v) for v in sets[1].checks.shots.raw[i]) if len(sets) > 1 \
                else None
            a = one.angles[i]
            self._pending.append(((raw, raw2), CheckTaken(leg, bool(back), float(a[0]),
                                                          float(a[1]), float(a[2]))))

    def take(self) -> Row:
        """Take the protocol's next shot: its raw counts (and the second sensor set's)."""
        if not self._pending:
            self._run()
        row, taken = self._pending.pop(0)
        self.taken.append(taken)
        self.raws.append(row[0])
        return row

    def __iter__(self) -> Iterator[Row]:
        """Shots, one each time the instrument takes one."""
        while True:
            yield self.take()
