"""A simulated calibration, from the model of ``beyond.md`` 4: truth, shots and a test set.

For tests, benchmarks and teaching: the truth is known, so the error of any calibration can be
measured on noise-free test shots in random orientations. Asked for, it also takes check shots
after the calibration (:mod:`distoxcal.sim_check`), with the instrument changed in between
(:mod:`distoxcal.sim_change`): a battery, a holster, a knock or a laser offset.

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

from distoxcal.check_protocol import CheckProtocol
from distoxcal.errors import OptionError
from distoxcal.shots import Shots
from distoxcal.sim_change import Change, RawChange, parse_change, realise
from distoxcal.sim_check import SimulatedCheck, check_csv, simulate_check
from distoxcal.sim_truth import FV as FV
from distoxcal.sim_truth import Truth
from distoxcal.sim_truth import _second_truth as _second_truth
from distoxcal.sim_truth import _truth as _truth
from distoxcal.standard import STANDARD_DESIGN, sensor_frame

__all__ = ["AXES", "STANDARD_DESIGN", "Simulation", "Truth", "simulate"]

AXES = ("gx", "gy", "gz", "mx", "my", "mz")
"""The raw axes, in the order of a shot's six readings."""


_rot = sensor_frame
"""The standard module's :func:`~distoxcal.standard.sensor_frame` (the tests' old name)."""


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
    """A simulated calibration: the shots, the truth and a noise-free test set; and where asked
    for, the ``check`` shots taken after it with the instrument's ``change`` (None: unchanged)."""

    shots: Shots
    truth: Truth
    second: Truth | None
    test_raw: np.ndarray
    test_angles: np.ndarray
    outlier_shots: tuple[int, ...]
    settings: dict[str, Any] = field(default_factory=dict)
    check: SimulatedCheck | None = None
    change: RawChange | None = None

    def truth_dict(self) -> dict[str, Any]:
        """``truth.json``'s content."""
        d = self.truth.to_dict()
        d.update({k: self.settings[k] for k in ("seed", "sigma_g", "sigma_m", "point")})
        if self.settings.get("iron"):
            d["iron"] = self.settings["iron"]
        d["outlier_shots"] = list(self.outlier_shots)
        if self.second is not None:
            d["second"] = self.second.to_dict()
        if self.change is not None:
            d["change"] = {**self.change.to_dict(), "asked": self.settings["change"]}
        if self.check is not None:
            d["check"] = {k: v for k, v in self.check.to_dict().items() if k != "change"}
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
        """Write ``calib.csv``, ``truth.json`` and ``test.csv`` (and ``check.csv``, the raw check
        shots, when there are some) into ``outdir``; returns them."""
        from distoxcal.io import atomic_write, save

        out = Path(outdir)
        out.mkdir(parents=True, exist_ok=True)
        save(self.shots, out / "calib.csv", format="csv")
        atomic_write(out / "truth.json", json.dumps(self.truth_dict(), indent=1) + "\n")
        lines = ["gx,gy,gz,mx,my,mz,azimuth,clino,roll"]
        for r, a in zip(self.test_raw, self.test_angles, strict=True):
            lines.append(",".join(f"{v:.3f}" for v in r) + "," + ",".join(f"{v:.6f}" for v in a))
        atomic_write(out / "test.csv", "\n".join(lines) + "\n")
        files = [out / "calib.csv", out / "truth.json", out / "test.csv"]
        if self.check is not None:
            atomic_write(out / "check.csv", check_csv(self.check.checks))
            files.append(out / "check.csv")
        return files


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
    change: Change | RawChange | str | None = None,
    check_protocol: str | CheckProtocol | None = None,
    check_point: float | None = None,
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
    change : Change, RawChange or str, optional
        A change of the instrument after its calibration (``"hard-iron:1"``, a
        :class:`~distoxcal.sim_change.Change` sized under the truth, its axis drawn from the
        seed unless given, or a concrete :class:`~distoxcal.sim_change.RawChange`). The
        calibration shots and the test set are of the unchanged instrument; the check shots
        carry the change.
    check_protocol : str or CheckProtocol, optional
        Take check shots after the calibration following this protocol
        (:func:`~distoxcal.check_protocol.protocol`); the default ``fore-back`` when only
        ``change`` or ``check_point`` asks for a check. The check is in the site's true field,
        miswired as the calibration is, and of the first sensor set (a raw check holds one).
    check_point : float, optional
        Pointing scatter of the check shots (default ``point``).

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
    if check_point is not None and (not np.isfinite(check_point) or check_point < 0):
        raise OptionError("check_point", check_point, "a number >= 0")
    if isinstance(change, str):
        change = parse_change(change)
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
    check, concrete = None, None
    if change is not None or check_protocol is not None or check_point is not None:
        # The check's own stream: the calibration and test set stay those of the seed alone.
        crng = np.random.default_rng([seed, 25])
        concrete = change if isinstance(change, RawChange) or change is None else realise(
            change, t1, rng=crng)
        cpoint = point if check_point is None else float(check_point)
        check = simulate_check(t1, protocol_spec=check_protocol, rng=crng, point=cpoint,
                               sigma_g=sigma_g, sigma_m=sigma_m, change=concrete)
        wired = check.checks.shots.raw if not (flip or swap) else _miswire(
            check.checks.shots.raw, flip, swap)
        check = replace(check, checks=replace(check.checks, shots=Shots.from_arrays(
            wired, source=check.checks.shots.source)))
        asked = change.to_dict() if isinstance(change, Change) else None
        settings.update({"change": asked if concrete is None or asked else concrete.to_dict(),
                         "check_protocol": check.protocol, "check_point": cpoint})
    return Simulation(shots=shots, truth=t1, second=t2,
                      test_raw=_miswire(t1.raw(tg, tm), flip, swap),
                      test_angles=np.degrees(np.stack([taz, tcl, troll], axis=1)),
                      outlier_shots=tuple(int(i) for i in bad), settings=settings,
                      check=check, change=concrete)
