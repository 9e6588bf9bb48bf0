"""Check shots of a simulated instrument: the shots a caver takes before a trip, following a
check protocol, with the instrument perhaps changed since its calibration.

Each leg of the protocol is a survey leg between two stations: its azimuth uniform, its clino
uniform within +-:data:`CHECK_CLINO_DEG` degrees. A forward shot points along the leg, a back
shot against it; the roll is the step's (display up 0, right 90) within +-15 degrees as a caver
holds it, or uniform where the step leaves it free. Pointing scatter and sensor noise follow
``beyond.md`` 4: each shot's azimuth and clino get N(0, point) degrees, each raw count
N(0, sigma) counts; the change (:mod:`distoxcal.sim_change`) acts on the raw readings before
the noise.

>>> from distoxcal.simulate import simulate
>>> sim = simulate(1)
>>> c = simulate_check(sim.truth, rng=5, point=0.3)
>>> len(c.checks.legs), c.checks.back[:5], c.protocol
(8, (False, False, False, False, True), 'fore-back')
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from distoxcal.check_protocol import CheckProtocol, protocol
from distoxcal.errors import OptionError
from distoxcal.io.survey import RawChecks
from distoxcal.shots import Shots
from distoxcal.sim_change import RawChange
from distoxcal.sim_truth import Truth
from distoxcal.standard import sensor_frame

__all__ = ["CHECK_CLINO_DEG", "ROLL_SCATTER_DEG", "SimulatedCheck", "check_csv",
           "simulate_check"]

CHECK_CLINO_DEG = 30.0
"""A check leg's clino is drawn uniformly within +-this many degrees: a leg between stations."""

ROLL_SCATTER_DEG = 15.0
"""A check shot's roll lands within +-this many degrees of the step's (as the calibration's)."""


@dataclass(frozen=True, eq=False)
class SimulatedCheck:
    """Check shots taken with a simulated instrument: ``checks`` (what ``check.csv`` holds),
    each shot's true ``angles`` (azimuth, clino and roll in degrees, shape (n, 3)), each leg's
    true direction ``legs`` (leg name to azimuth and clino of its forward shots), the protocol's
    name, the pointing scatter and the change the instrument carried (None: unchanged)."""

    checks: RawChecks
    angles: np.ndarray = field(repr=False)
    legs: dict[str, tuple[float, float]]
    protocol: str
    point: float
    change: RawChange | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: what ``truth.json`` records of the check."""
        return {"protocol": self.protocol, "point": self.point,
                "legs": {k: {"azimuth": a, "clino": c} for k, (a, c) in self.legs.items()},
                "shots": [{"leg": leg, "back": back, "azimuth": float(a[0]),
                           "clino": float(a[1]), "roll": float(a[2])}
                          for leg, back, a in zip(self.checks.legs, self.checks.back,
                                                  self.angles, strict=True)],
                "change": None if self.change is None else self.change.to_dict()}


def check_csv(checks: RawChecks) -> str:
    """The raw check format :func:`~distoxcal.io.survey.read_raw_checks` reads: ``gx gy gz mx
    my mz leg back``, one shot a line."""
    lines = ["gx,gy,gz,mx,my,mz,leg,back"]
    for r, leg, back in zip(checks.shots.raw, checks.legs, checks.back, strict=True):
        lines.append(",".join(str(int(v)) for v in r) + f",{leg},{int(back)}")
    return "\n".join(lines) + "\n"


def simulate_check(truth: Truth, *, protocol_spec: str | CheckProtocol | None = None,
                   rng: np.random.Generator | int = 0, point: float = 0.0,
                   sigma_g: float = 40.0, sigma_m: float = 40.0,
                   change: RawChange | None = None) -> SimulatedCheck:
    """Check shots of the instrument of true calibration ``truth`` following ``protocol_spec``
    (a protocol or its spec, :func:`~distoxcal.check_protocol.protocol`; the default
    ``fore-back``), with ``change`` on its raw readings.

    ``rng`` (a generator or a seed) draws the legs, the rolls, the pointing and the noise;
    ``point`` is the pointing scatter (degrees), ``sigma_g`` and ``sigma_m`` the noise on each
    raw count.
    """
    for name, v in (("point", point), ("sigma_g", sigma_g), ("sigma_m", sigma_m)):
        if not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
            raise OptionError(name, v, "a number >= 0")
    p = protocol(protocol_spec)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    legs = {leg: (float(gen.uniform(0, 360)), float(gen.uniform(-CHECK_CLINO_DEG,
                                                                CHECK_CLINO_DEG)))
            for leg in p.legs}
    n = len(p.steps)
    az, cl, roll = np.empty(n), np.empty(n), np.empty(n)
    for i, step in enumerate(p.steps):
        a, c = legs[step.leg]
        az[i], cl[i] = ((a + 180.0) % 360.0, -c) if step.back else (a, c)
        roll[i] = (float(gen.uniform(0, 360)) if step.roll_deg is None else
                   step.roll_deg + float(gen.uniform(-ROLL_SCATTER_DEG, ROLL_SCATTER_DEG)))
    if point > 0:
        az = az + gen.normal(0, point, n)
        cl = np.clip(cl + gen.normal(0, point, n), -90, 90)
    roll %= 360.0
    g, m = sensor_frame(np.radians(az), np.radians(cl), np.radians(roll),
                        math.radians(truth.dip))
    raw = truth.raw(g, m)
    if change is not None:
        raw = change.apply(raw)
    raw[:, :3] += gen.normal(0, sigma_g, (n, 3)) if sigma_g > 0 else 0.0
    raw[:, 3:] += gen.normal(0, sigma_m, (n, 3)) if sigma_m > 0 else 0.0
    counts = np.clip(np.rint(raw), -32768, 32767).astype(np.int64)
    shots = Shots.from_arrays(counts, source=f"simulated check ({p.name})")
    checks = RawChecks(shots, tuple(s.leg for s in p.steps), tuple(s.back for s in p.steps))
    angles = np.stack([az % 360.0, cl, roll], axis=1)
    return SimulatedCheck(checks, angles, legs, p.name, float(point), change)
