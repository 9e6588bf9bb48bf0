"""Shots for the simulated instrument.

From a file, a :class:`~distoxcal.Shots`, any iterable of raw rows, a function returning one of
these, or a run of :func:`distoxcal.simulate.simulate` (:func:`simulated_shots`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any, Union

import numpy as np

from distoxcal.shots import Shots

__all__ = ["Row", "ShotSource", "rows", "simulated_shots", "simulated_truth"]

Row = tuple[tuple[int, ...], tuple[int, ...] | None]
"""One shot: six raw counts ``gx gy gz mx my mz`` and those of a second sensor set, or None."""

ShotSource = Union[Shots, str, "os.PathLike[str]", Iterable[Any], Callable[[], Iterable[Any]]]
"""Anything :func:`rows` reads."""


def _row(item: Any) -> Row:
    if isinstance(item, tuple) and len(item) == 2 and not isinstance(item[0], (int, np.integer)):
        r1, r2 = item
        return tuple(int(v) for v in r1), None if r2 is None else tuple(int(v) for v in r2)
    vals = [int(v) for v in item]
    if len(vals) == 6:
        return tuple(vals), None
    if len(vals) == 12:
        return tuple(vals[:6]), tuple(vals[6:])
    raise ValueError(f"a shot has 6 or 12 raw counts, not {len(vals)}")


def rows(source: ShotSource | None) -> Iterator[Row]:
    """The shots of ``source``, one :data:`Row` each; deleted shots of a file are left out."""
    if source is None:
        return iter(())
    if isinstance(source, (str, os.PathLike)):
        from distoxcal.io import load

        source = load(source)
    if isinstance(source, Shots):
        keep = source.status == 0
        raw = source.raw[keep].astype(np.int64)
        raw2 = None if source.raw2 is None else source.raw2[keep].astype(np.int64)
        return iter([(tuple(int(v) for v in raw[i]),
                      None if raw2 is None else tuple(int(v) for v in raw2[i]))
                     for i in range(len(raw))])
    if callable(source):
        return rows(source())
    if hasattr(source, "shots") and isinstance(source.shots, Shots):  # a distoxcal.simulate run
        return rows(source.shots)
    return (_row(item) for item in source)


def simulated_shots(seed: int = 1, *, two_sensors: bool = False, **kw: Any) -> Shots:
    """Shots from :func:`distoxcal.simulate.simulate` (the benchmark model), for the simulator.

    >>> len(simulated_shots(1))
    56
    """
    from distoxcal.simulate import simulate

    return simulate(seed, two_sensors=two_sensors, **kw).shots


def simulated_truth(seed: int = 1, *, two_sensors: bool = False, **kw: Any) -> Any:
    """The true calibration (:class:`distoxcal.simulate.Truth`) of :func:`simulated_shots`'
    instrument of that seed: what a change of it is sized under."""
    from distoxcal.simulate import simulate

    return simulate(seed, two_sensors=two_sensors, test_shots=1, **kw).truth
