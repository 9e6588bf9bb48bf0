"""A simulated calibration, from the model of ``beyond.md`` 4: truth, shots and a test set.

For tests, benchmarks and teaching: the truth is known, so the error of any calibration can be
measured on noise-free test shots in random orientations.

>>> sim = simulate(seed=1)
>>> len(sim.shots), sim.shots.groups[:5].tolist(), sim.test_raw.shape
(56, [1, 1, 1, 1, 2], (400, 6))
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from distoxcal.errors import OptionError
from distoxcal.shots import Shots
from distoxcal.standard import STANDARD_DESIGN, sensor_frame

__all__ = ["AXES", "STANDARD_DESIGN", "Simulation", "Truth", "simulate"]

FV = 24000.0

AXES = ("gx", "gy", "gz", "mx", "my", "mz")
"""The raw axes, in the order of a shot's six readings."""


@dataclass(frozen=True)
class Truth:
    """The true calibration of one sensor set, in ``calibration.md`` 3's convention.

    The dip is in degrees.
    """

    aG: np.ndarray  # noqa: N815
    bG: np.ndarray  # noqa: N815
    aM: np.ndarray  # noqa: N815
    bM: np.ndarray  # noqa: N815
    nL: np.ndarray  # noqa: N815
    dip: float

    def to_dict(self) -> dict[str, Any]:
        """The truth as plain lists."""
        return {"aG": self.aG.tolist(), "bG": self.bG.tolist(), "aM": self.aM.tolist(),
                "bM": self.bM.tolist(), "nL": self.nL.tolist(), "dip": self.dip}

    def raw(self, g_unit: np.ndarray, m_unit: np.ndarray) -> np.ndarray:
        """Raw counts (n, 6) that this calibration maps to the unit vectors given."""
        u = np.linalg.solve(self.aG, (g_unit - self.bG).T).T
        n = self.nL
        q = u + 0.5 * n
        with np.errstate(divide="ignore", invalid="ignore"):
            g = 2.0 * q / (1.0 + np.sqrt(np.maximum(1.0 + 4.0 * n * q, 0.0)))
        m = np.linalg.solve(self.aM, (m_unit - self.bM).T).T
        out: np.ndarray = np.hstack([g, m]) * FV
        return out

    def fields(self, raw: np.ndarray) -> np.ndarray:
        """The true calibrated fields (n, 6) of raw counts: the inverse of :meth:`raw`, so
        noisy counts give the fields an instrument's perfect calibration would (unit vectors
        but for the noise). What a check knowing the truth judges a shot by."""
        r = np.atleast_2d(np.asarray(raw, dtype=np.float64)) / FV
        g, m = r[:, :3], r[:, 3:6]
        u = g + self.nL * g * g - 0.5 * self.nL
        out: np.ndarray = np.hstack([(self.aG @ u.T).T + self.bG, (self.aM @ m.T).T + self.bM])
        return out


_rot = sensor_frame
"""The standard module's :func:`~distoxcal.standard.sensor_frame` (the tests' old name)."""


def _truth(rng: np.random.Generator, nl: float) -> Truth:
    a_g = 1.72 * np.eye(3) + np.diag(rng.normal(0, 0.02, 3))
    off = rng.normal(0, 0.01, (3, 3))
    np.fill_diagonal(off, 0)
    a_g += off
    a_g[2, 1] = a_g[1, 2]
    a_m = 1.28 * rng.uniform(0.9, 1.1) * np.eye(3) + rng.normal(0, 0.03, (3, 3))
    return Truth(aG=a_g, bG=rng.normal(0, 0.05, 3), aM=a_m, bM=rng.normal(0, 0.05, 3),
                 nL=rng.normal(0, nl, 3) if nl > 0 else np.zeros(3),
                 dip=float(rng.uniform(45, 70)))


def _second_truth(rng: np.random.Generator, first: Truth, nl: float) -> Truth:
    """The second sensor set's truth of an instrument with two (a Cavway X1): sensors of their
    own, in the same site's field as the first (one dip, as both read one Earth)."""
    return replace(_truth(rng, nl), dip=first.dip)


def _fibonacci(n: int) -> list[tuple[float, float]]:
    k = np.arange(n)
    z = 1 - (2 * k + 1) / n
    az = np.degrees((k * np.pi * (3 - np.sqrt(5))) % (2 * np.pi))
    return [(float(a), float(np.degrees(np.arcsin(c)))) for a, c in zip(az, z, strict=True)]


def _field(az: np.ndarray, cl: np.ndarray, roll: np.ndarray, dip: float, groups: np.ndarray,
           iron: Sequence[tuple[int, float, float]]) -> tuple[np.ndarray, np.ndarray]:
    """Unit g and the field m each shot reads: the site's, or near iron the strength and dip
    of ``iron`` (direction, fraction, degrees) for every shot of that direction."""
    g, m = sensor_frame(az, cl, roll, dip)
    for k, frac, ddip in iron:
        at = groups == int(k)
        _, m_at = sensor_frame(az[at], cl[at], roll[at], dip + np.radians(ddip))
        m[at] = m_at * (1.0 + frac)
    return g, m


def _miswire(raw: np.ndarray, flip: tuple[str, ...], swap: tuple[str, str] | None) -> np.ndarray:
    """Raw readings with the axes ``flip`` negated, then the two of ``swap`` exchanged."""
    out = raw.copy()
    for a in flip:
        out[:, AXES.index(a)] *= -1
    if swap is not None:
        i, j = AXES.index(swap[0]), AXES.index(swap[1])
        out[:, [i, j]] = out[:, [j, i]]
    return out


@dataclass(frozen=True)
class Simulation:
    """A simulated calibration: the shots, the truth and a noise-free test set."""

    shots: Shots
    truth: Truth
    second: Truth | None
    test_raw: np.ndarray
    test_angles: np.ndarray
    outlier_shots: tuple[int, ...]
    settings: dict[str, Any] = field(default_factory=dict)

    def truth_dict(self) -> dict[str, Any]:
        """``truth.json``'s content."""
        d = self.truth.to_dict()
        d.update({k: self.settings[k] for k in ("seed", "sigma_g", "sigma_m", "point")})
        if self.settings.get("iron"):
            d["iron"] = self.settings["iron"]
        d["outlier_shots"] = list(self.outlier_shots)
        if self.second is not None:
            d["second"] = self.second.to_dict()
        return d

    def score(self, calibrated_angles: npt.ArrayLike) -> float:
        """RMS angle in degrees between calibrated test directions and the true ones.

        ``calibrated_angles`` holds azimuth and clino in degrees, shape (n, 2) or more columns.
        """
        a = np.radians(np.asarray(calibrated_angles)[:, :2])
        t = np.radians(self.test_angles[:, :2])

        def unit(x: np.ndarray) -> np.ndarray:
            return np.stack([np.cos(x[:, 1]) * np.cos(x[:, 0]), np.cos(x[:, 1]) * np.sin(x[:, 0]),
                             np.sin(x[:, 1])], axis=1)

        cos = np.clip(np.sum(unit(a) * unit(t), axis=1), -1, 1)
        return float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2))))

    def save(self, outdir: str | os.PathLike[str]) -> list[Path]:
        """Write ``calib.csv``, ``truth.json`` and ``test.csv`` into ``outdir``; returns them."""
        from distoxcal.io import atomic_write, save

        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        save(self.shots, out / "calib.csv", format="csv")
        atomic_write(out / "truth.json", json.dumps(self.truth_dict(), indent=1) + "\n")
        lines = ["gx,gy,gz,mx,my,mz,azimuth,clino,roll"]
        for r, a in zip(self.test_raw, self.test_angles, strict=True):
            lines.append(",".join(f"{v:.3f}" for v in r) + "," + ",".join(f"{v:.6f}" for v in a))
        atomic_write(out / "test.csv", "\n".join(lines) + "\n")
        return [out / "calib.csv", out / "truth.json", out / "test.csv"]


def simulate(
    seed: int,
    *,
    sigma_g: float = 40.0,
    sigma_m: float = 40.0,
    point: float = 0.0,
    outliers: int = 0,
    nl: float = 0.0,
    directions: int = 14,
    rolls: int = 4,
    two_sensors: bool = False,
    test_shots: int = 400,
    truth: Truth | None = None,
    flip: tuple[str, ...] = (),
    swap: tuple[str, str] | None = None,
    roll_span: float = 360.0,
    clino_span: float = 180.0,
    iron: Sequence[tuple[int, float, float]] = (),
) -> Simulation:
    """Simulate a calibration.

    Parameters
    ----------
    seed : int
        Seed of the random draws; the same seed gives the same files.
    sigma_g, sigma_m : float
        Gaussian noise on each raw count, counts.
    point : float
        Pointing scatter: each shot's azimuth and clino get N(0, point) degrees.
    outliers : int
        Shots (drawn without replacement) whose M reading gets N(0, 1500) counts per component.
    nl : float
        Standard deviation of the true non-linear G terms (0: linear instrument).
    directions : int
        14 is the standard design; another number spreads that many directions evenly.
    rolls : int
        Rolls per direction, evenly spaced, each with U(-15, 15) degrees of scatter.
    two_sensors : bool
        Add a second sensor set with its own truth (as a Cavway X1 has), in the same field.
    test_shots : int
        Noise-free test shots in uniformly random orientations.
    truth : Truth, optional
        Use this truth instead of drawing one (for many calibrations of one instrument).
    flip : tuple of str
        Raw axes of sensor set 1 (``gx`` ... ``mz``) to negate, as a miswired sensor would. The
        truth stays that of the correct wiring; the test set's raw readings are miswired alike, so
        :meth:`Simulation.score` measures what the calibration does to real directions.
    swap : (str, str), optional
        Two raw axes of one sensor of set 1 to exchange, after ``flip``.
    roll_span : float
        Degrees the rolls of each direction span: 360 (default) spreads them around the circle
        with scatter; less puts them evenly from a random start over that arc, without scatter.
    clino_span : float
        Degrees the clinos span: 180 (default) is the design as it is; less scales every clino
        into +-span/2 (0: all shots level).
    iron : sequence of (direction, strength, dip)
        Stations near iron: every shot of that direction (1-based, its group) reads a field
        whose strength is off by the fraction ``strength`` and whose dip is off by ``dip``
        degrees, in both sensor sets. The test set stays in the site's true field.

    """
    for name, v in (("sigma_g", sigma_g), ("sigma_m", sigma_m), ("point", point), ("nl", nl)):
        if not np.isfinite(v) or v < 0:
            raise OptionError(name, v, "a number >= 0")
    for name, iv, lo in (("directions", directions, 2), ("rolls", rolls, 1),
                         ("test_shots", test_shots, 1), ("outliers", outliers, 0)):
        if not isinstance(iv, (int, np.integer)) or iv < lo:
            raise OptionError(name, iv, f"an integer >= {lo}")
    for name, fv, hi in (("roll_span", roll_span, 360.0), ("clino_span", clino_span, 180.0)):
        if not np.isfinite(fv) or not 0 <= fv <= hi:
            raise OptionError(name, fv, f"degrees from 0 to {hi:.0f}")
    for a in (*flip, *(swap or ())):
        if a not in AXES:
            raise OptionError("flip" if a in flip else "swap", a, AXES)
    if swap is not None and (len(swap) != 2 or swap[0] == swap[1] or swap[0][0] != swap[1][0]):
        raise OptionError("swap", ",".join(swap), "two different axes of one sensor, e.g. mx,my")
    for st in iron:
        if len(st) != 3 or not 1 <= int(st[0]) <= directions or not all(
                np.isfinite(v) for v in st) or not -0.5 < st[1] < 0.5 or abs(st[2]) > 30:
            raise OptionError("iron", st, f"(direction 1 to {directions}, strength off by under "
                              "0.5, dip off by at most 30 degrees)")
    if outliers > directions * rolls:
        raise OptionError("outliers", outliers, f"at most {directions * rolls} (the shots)")
    rng = np.random.default_rng(seed)
    t1 = truth if truth is not None else _truth(rng, nl)
    t2 = _second_truth(rng, t1, nl) if two_sensors else None
    design = list(STANDARD_DESIGN) if directions == 14 else _fibonacci(directions)
    az, cl, roll, grp = [], [], [], []
    scale = clino_span / 180.0
    for k, (a, c) in enumerate(design):
        turn = rng.uniform(-20, 20)
        start = rng.uniform(0, 360) if roll_span < 360 else 0.0
        for r in range(rolls):
            az.append(a + turn)
            cl.append(c * scale)
            if roll_span < 360:
                roll.append(start + (roll_span * r / (rolls - 1) if rolls > 1 else 0.0))
            else:
                roll.append(360.0 * r / rolls + rng.uniform(-15, 15))
            grp.append(k + 1)
    n = len(az)
    az_a = np.radians(np.array(az) + rng.normal(0, point, n) if point > 0 else np.array(az))
    cl_a = np.array(cl) + (rng.normal(0, point, n) if point > 0 else 0.0)
    cl_a = np.radians(np.clip(cl_a, -90, 90))
    roll_a = np.radians(np.array(roll))
    dip = np.radians(t1.dip)
    g, m = _field(az_a, cl_a, roll_a, dip, np.array(grp), iron)
    raw = t1.raw(g, m)
    raw[:, :3] += rng.normal(0, sigma_g, (n, 3)) if sigma_g > 0 else 0.0
    raw[:, 3:] += rng.normal(0, sigma_m, (n, 3)) if sigma_m > 0 else 0.0
    bad = np.sort(rng.choice(n, size=outliers, replace=False)) if outliers else np.array([], int)
    for i in bad:
        raw[i, 3:] += rng.normal(0, 1500, 3)
    raw = _miswire(raw, flip, swap)
    raw2 = None
    if t2 is not None:
        raw2 = t2.raw(g, m)
        raw2[:, :3] += rng.normal(0, sigma_g, (n, 3)) if sigma_g > 0 else 0.0
        raw2[:, 3:] += rng.normal(0, sigma_m, (n, 3)) if sigma_m > 0 else 0.0
        raw2 = np.clip(np.rint(raw2), -32768, 32768).astype(np.int64)
    shots = Shots.from_arrays(np.clip(np.rint(raw), -32768, 32768).astype(np.int64), groups=grp,
                              raw2=raw2, source=f"simulate(seed={seed})")
    # Test set: uniformly random orientations (direction uniform on the sphere, roll uniform).
    taz = rng.uniform(0, 2 * np.pi, test_shots)
    tcl = np.arcsin(rng.uniform(-1, 1, test_shots))
    troll = rng.uniform(0, 2 * np.pi, test_shots)
    tg, tm = _rot(taz, tcl, troll, dip)
    settings = {"seed": seed, "sigma_g": float(sigma_g), "sigma_m": float(sigma_m),
                "point": float(point), "outliers": outliers, "nl": float(nl),
                "directions": directions, "rolls": rolls, "two_sensors": two_sensors,
                "flip": list(flip), "swap": None if swap is None else list(swap),
                "roll_span": float(roll_span), "clino_span": float(clino_span),
                "iron": [[int(k), float(f), float(d)] for k, f, d in iron]}
    return Simulation(shots=shots, truth=t1, second=t2,
                      test_raw=_miswire(t1.raw(tg, tm), flip, swap),
                      test_angles=np.degrees(np.stack([taz, tcl, troll], axis=1)),
                      outlier_shots=tuple(int(i) for i in bad), settings=settings)
