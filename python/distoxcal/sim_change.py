"""A change of an instrument after its calibration, for simulations: what spoils a calibration
without a word, applied to raw readings.

Four kinds (:data:`CHANGE_KINDS`), each one physical cause:

- ``hard-iron``: a constant added to raw M (a new battery, a magnetised part);
- ``soft-iron``: raw M multiplied by ``I + t·a·aᵀ`` (a holster with a steel clip along ``a``);
- ``knock``: the accelerometer turned against the magnetometer: raw G rotated by ``t`` degrees
  about ``a``;
- ``laser``: the laser turned against both sensors: raw G and raw M rotated together by ``t``
  degrees about ``a`` (an axis across the laser, X: a turn about the laser itself moves no
  direction).

A change is sized by what it does to survey shots: ``size_deg`` is the RMS, over the sphere
(uniform directions and rolls: a fixed quasi-random set of :data:`ORIENTATIONS` orientations),
of the angle between the direction the unchanged calibration gives a shot's readings before and
after the change. :func:`change_for_size` scales the change's amount ``t`` to that size (a short
root-find), along an axis given or drawn at random. This is the issue's "RMS heading error over
the sphere" read as the angle a shot moves: an error of heading moves a shot by the heading's
error times the cosine of its clino, and the heading's own RMS over the sphere has no finite
value (it grows without bound towards the vertical, where the heading is not defined).

>>> from distoxcal.simulate import simulate
>>> truth = simulate(1).truth
>>> c = change_for_size("hard-iron", 1.0, truth, axis=(0.0, 1.0, 0.0))
>>> round(c.size_deg, 6), round(sphere_error_deg(c, truth), 6), c.kind
(1.0, 1.0, 'hard-iron')
>>> parse_change("knock:0.5")
Change(kind='knock', size_deg=0.5, axis=None)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from distoxcal.errors import OptionError
from distoxcal.fields import unit_angle_deg
from distoxcal.sim_truth import Truth
from distoxcal.standard import sensor_frame

__all__ = ["CHANGE_KINDS", "MAX_SIZE_DEG", "ORIENTATIONS", "Change", "RawChange",
           "apply_change", "change_for_size", "orientations", "parse_change", "realise",
           "sphere_error_deg"]

CHANGE_KINDS = ("hard-iron", "soft-iron", "knock", "laser")
"""The kinds of change: a battery, a holster, a knock, a laser offset."""

MAX_SIZE_DEG = 10.0
"""The largest size a change may have: beyond it the instrument is broken, not changed."""

ORIENTATIONS = 1000
"""Orientations of the fixed quasi-random set over which a change is sized."""

_UNIT = {"hard-iron": "counts", "soft-iron": "fraction", "knock": "degrees", "laser": "degrees"}
_PROBE = {"hard-iron": 100.0, "soft-iron": 0.005, "knock": 0.2, "laser": 0.2}
_LIMIT = {"hard-iron": 12000.0, "soft-iron": 0.5, "knock": 30.0, "laser": 30.0}
"""The most of each kind a change may hold: half the field, half again, 30 degrees."""


@dataclass(frozen=True)
class Change:
    """A change asked for: its kind, its size (degrees of RMS direction error over the sphere)
    and the axis it acts along (device frame; None: drawn at random per seed)."""

    kind: str
    size_deg: float
    axis: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.kind not in CHANGE_KINDS:
            raise OptionError("change", self.kind, CHANGE_KINDS)
        s = self.size_deg
        if isinstance(s, bool) or not isinstance(s, (int, float)) or not (
                math.isfinite(s) and 0 <= s <= MAX_SIZE_DEG):
            raise OptionError("change size", s, f"degrees from 0 to {MAX_SIZE_DEG:g}")
        object.__setattr__(self, "size_deg", float(s))
        if self.axis is not None:
            object.__setattr__(self, "axis", _unit_axis(self.axis))

    def text(self) -> str:
        """``KIND:SIZE`` (and ``:X,Y,Z`` with an axis), as :func:`parse_change` reads it."""
        out = f"{self.kind}:{self.size_deg:g}"
        return out if self.axis is None else out + ":" + ",".join(f"{v:g}" for v in self.axis)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"kind": self.kind, "size_deg": self.size_deg,
                "axis": None if self.axis is None else list(self.axis)}


def _unit_axis(axis: Any) -> tuple[float, float, float]:
    try:
        a = np.asarray(axis, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise OptionError("change axis", axis, "three numbers x,y,z (device frame)") from None
    n = float(np.linalg.norm(a)) if a.shape == (3,) and np.all(np.isfinite(a)) else 0.0
    if n == 0.0:
        raise OptionError("change axis", axis, "three finite numbers x,y,z, not all zero")
    return (float(a[0] / n), float(a[1] / n), float(a[2] / n))


def parse_change(text: str) -> Change:
    """``KIND:SIZE`` or ``KIND:SIZE:X,Y,Z`` (e.g. ``hard-iron:1``, ``laser:0.5:0,0,1``).

    >>> parse_change("hard-iron:1:0,1,0").axis
    (0.0, 1.0, 0.0)
    """
    parts = str(text).strip().split(":")
    if len(parts) not in (2, 3):
        raise OptionError("--change", text, "KIND:SIZE or KIND:SIZE:X,Y,Z, e.g. hard-iron:1 "
                          f"(KIND one of {', '.join(CHANGE_KINDS)})")
    kind = parts[0].strip().lower()
    if kind not in CHANGE_KINDS:
        raise OptionError("--change", text, f"a kind among {', '.join(CHANGE_KINDS)}")
    try:
        size = float(parts[1])
    except ValueError:
        raise OptionError("--change", text, "a size in degrees after the kind, e.g. "
                          f"{kind}:1") from None
    axis = None
    if len(parts) == 3:
        try:
            axis = tuple(float(v) for v in parts[2].split(","))
        except ValueError:
            raise OptionError("--change", text, "an axis X,Y,Z of three numbers") from None
    try:
        return Change(kind, size, axis)  # type: ignore[arg-type]
    except OptionError as e:
        raise OptionError("--change", text, e.expected) from None


@dataclass(frozen=True, eq=False)
class RawChange:
    """A concrete change on raw readings (counts): ``g' = g_matrix·g`` and
    ``m' = m_matrix·m + m_offset``.

    ``amount`` is how much of it there is, in ``unit`` (counts of M offset for ``hard-iron``,
    the fraction of field added along the axis for ``soft-iron``, degrees turned for ``knock``
    and ``laser``), ``axis`` the unit axis it acts along (device frame) and ``size_deg`` the RMS
    direction error it causes over the sphere under the calibration it was sized with.
    """

    kind: str
    size_deg: float
    axis: tuple[float, float, float]
    amount: float
    g_matrix: np.ndarray = field(repr=False)
    m_matrix: np.ndarray = field(repr=False)
    m_offset: np.ndarray = field(repr=False)

    @property
    def unit(self) -> str:
        """What ``amount`` counts: ``counts``, ``fraction`` or ``degrees``."""
        return _UNIT[self.kind]

    @classmethod
    def of(cls, kind: str, axis: tuple[float, float, float], amount: float,
           size_deg: float = math.nan) -> RawChange:
        """The change of ``kind`` by ``amount`` (in its :attr:`unit`) along ``axis``."""
        if kind not in CHANGE_KINDS:
            raise OptionError("change", kind, CHANGE_KINDS)
        a = np.array(_unit_axis(axis))
        g, m, off = np.eye(3), np.eye(3), np.zeros(3)
        if kind == "hard-iron":
            off = amount * a
        elif kind == "soft-iron":
            m = np.eye(3) + amount * np.outer(a, a)
        else:
            r = _rotation(a, math.radians(amount))
            g = r
            if kind == "laser":
                m = r
        for arr in (g, m, off):
            arr.setflags(write=False)
        return cls(kind, float(size_deg), (float(a[0]), float(a[1]), float(a[2])),
                   float(amount), g, m, off)

    def apply(self, raw: npt.ArrayLike) -> np.ndarray:
        """Raw readings (n, 6) or (6,), counts, as the changed instrument reads them (floats)."""
        r = np.asarray(raw, dtype=np.float64)
        flat = r.ndim == 1
        r2 = np.atleast_2d(r)
        g, m = apply_change(r2[:, :3], r2[:, 3:6], self)
        out = np.hstack([g, m])
        return out[0] if flat else out

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict: what ``truth.json`` records of the change."""
        return {"kind": self.kind, "size_deg": self.size_deg, "axis": list(self.axis),
                "amount": self.amount, "unit": self.unit,
                "g_matrix": self.g_matrix.tolist(), "m_matrix": self.m_matrix.tolist(),
                "m_offset": self.m_offset.tolist()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RawChange:
        """Read :meth:`to_dict`'s form back."""
        return cls.of(d["kind"], tuple(d["axis"]), float(d["amount"]),
                      float(d.get("size_deg", math.nan)))


def _rotation(a: np.ndarray, theta: float) -> np.ndarray:
    """Rodrigues: the rotation by ``theta`` radians about unit ``a``."""
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    out: np.ndarray = np.eye(3) + math.sin(theta) * k + (1 - math.cos(theta)) * (k @ k)
    return out


def apply_change(g: npt.ArrayLike, m: npt.ArrayLike,
                 change: RawChange) -> tuple[np.ndarray, np.ndarray]:
    """Raw G and M (counts, shape (n, 3) or (3,)) as the changed instrument reads them."""
    ga, ma = np.asarray(g, dtype=np.float64), np.asarray(m, dtype=np.float64)
    g2: np.ndarray = ga @ change.g_matrix.T
    m2: np.ndarray = ma @ change.m_matrix.T + change.m_offset
    return g2, m2


def orientations(n: int = ORIENTATIONS) -> np.ndarray:
    """A fixed quasi-random set of ``n`` orientations, uniform in direction and roll: azimuth,
    clino and roll in radians, shape (n, 3) (a Fibonacci sphere, the roll stepping by the square
    root of 2 turns)."""
    k = np.arange(n)
    z = 1 - (2 * k + 1) / n
    az = (k * np.pi * (3 - np.sqrt(5))) % (2 * np.pi)
    # the roll steps by an irrational unrelated to the golden angle, so roll and azimuth
    # do not run together
    roll = 2 * np.pi * ((k * np.sqrt(2)) % 1.0)
    return np.stack([az, np.arcsin(z), roll], axis=1)


def _calibration(calibration: Any, dip_deg: float | None) -> Truth:
    """The calibration as a :class:`~distoxcal.simulate.Truth` (its coefficients and dip)."""
    if isinstance(calibration, Truth):
        t = calibration
        return t if dip_deg is None else Truth(t.aG, t.bG, t.aM, t.bM, t.nL, float(dip_deg))
    from distoxcal.coefficients import Coefficients

    c = getattr(calibration, "coefficients", calibration)
    if not isinstance(c, Coefficients):
        v = np.asarray(c, dtype=np.float64).reshape(-1)
        if v.shape == (24,):
            v = np.concatenate([v, np.zeros(3)])
        c = Coefficients.from_vector(v)
    if dip_deg is None:
        figures = getattr(calibration, "figures", None)
        dip_deg = getattr(figures, "dip_deg", None)
    if dip_deg is None or not math.isfinite(float(dip_deg)):
        raise OptionError("dip_deg", dip_deg, "the field's dip in degrees (the calibration "
                          "gives none)")
    return Truth(np.asarray(c.aG), np.asarray(c.bG), np.asarray(c.aM), np.asarray(c.bM),
                 np.asarray(c.nL), float(dip_deg))


def _directions(fields: np.ndarray) -> np.ndarray:
    """Unit laser directions (north, east, up) of calibrated G and M, as ``angles.rs`` finds
    them."""
    g, m = fields[:, :3], fields[:, 3:6]
    gu = g / np.linalg.norm(g, axis=1, keepdims=True)
    w = np.cross(m, gu)
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    n = np.cross(gu, w)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    d = np.stack([n[:, 0], -w[:, 0], -gu[:, 0]], axis=1)
    out: np.ndarray = d / np.linalg.norm(d, axis=1, keepdims=True)
    return out


class _Sphere:
    """The orientation set's raw readings under one calibration, and their directions."""

    def __init__(self, cal: Truth, n: int) -> None:
        o = orientations(n)
        g, m = sensor_frame(o[:, 0], o[:, 1], o[:, 2], math.radians(cal.dip))
        self.cal = cal
        self.raw = cal.raw(g, m)
        self.dirs = _directions(cal.fields(self.raw))

    def error(self, change: RawChange) -> float:
        d = _directions(self.cal.fields(change.apply(self.raw)))
        return float(np.sqrt(np.mean(unit_angle_deg(d, self.dirs) ** 2)))


def sphere_error_deg(change: RawChange, calibration: Any, *, dip_deg: float | None = None,
                     n: int = ORIENTATIONS) -> float:
    """The RMS direction error (degrees) ``change`` causes over ``n`` orientations of the
    sphere, under ``calibration`` (a result, coefficients, a 24/27 vector or a
    :class:`~distoxcal.simulate.Truth`) in a field of its dip (or ``dip_deg``)."""
    return _Sphere(_calibration(calibration, dip_deg), n).error(change)


def _random_axis(kind: str, rng: np.random.Generator) -> tuple[float, float, float]:
    if kind == "laser":  # across the laser: a turn about it moves no direction
        phi = float(rng.uniform(0, 2 * np.pi))
        return (0.0, math.cos(phi), math.sin(phi))
    v = rng.normal(size=3)
    return _unit_axis(v)


def change_for_size(kind: str, size_deg: float, calibration: Any, *,
                    axis: tuple[float, float, float] | None = None,
                    rng: np.random.Generator | int | None = None,
                    dip_deg: float | None = None) -> RawChange:
    """The change of ``kind`` whose RMS direction error over the sphere under ``calibration``
    is ``size_deg``, along ``axis`` (device frame) or one drawn from ``rng``.

    ``calibration``: a :class:`~distoxcal.CalibrationResult` (its dip is the field's unless
    ``dip_deg`` is given), :class:`~distoxcal.coefficients.Coefficients` or a 24/27 vector
    (``dip_deg`` needed), or a :class:`~distoxcal.simulate.Truth`. A random axis is uniform on
    the sphere, for ``laser`` uniform across the laser.
    """
    Change(kind, size_deg, axis)  # validates
    if axis is None:
        if rng is None:
            raise OptionError("axis", None, "an axis, or a random generator (rng) to draw one")
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        axis = _random_axis(kind, gen)
    a = _unit_axis(axis)
    if size_deg == 0:
        return RawChange.of(kind, a, 0.0, 0.0)
    sphere = _Sphere(_calibration(calibration, dip_deg), ORIENTATIONS)

    def err(t: float) -> float:
        return sphere.error(RawChange.of(kind, a, t))

    if kind == "laser" and abs(a[0]) > math.cos(math.radians(5)):
        raise OptionError("change axis", a, "an axis across the laser (a turn about the "
                          "laser, X, moves no direction)")
    t0, e0 = _PROBE[kind], err(_PROBE[kind])
    # Nearly linear for small changes: scale the probe, then refine by the secant.
    t1 = t0 * size_deg / e0
    e1 = err(t1)
    for _ in range(30):
        if abs(e1 - size_deg) <= 1e-9 * size_deg or e1 == e0 or not 0 < t1 <= _LIMIT[kind]:
            break
        t0, e0, t1 = t1, e1, t1 + (size_deg - e1) * (t1 - t0) / (e1 - e0)
        e1 = err(t1)
    if abs(e1 - size_deg) > 1e-6 * size_deg or not 0 < t1 <= _LIMIT[kind]:
        raise OptionError("change size", size_deg, f"a size a {kind} change can reach "
                          f"along this axis (at most {_LIMIT[kind]:g} {_UNIT[kind]} of it)")
    return RawChange.of(kind, a, t1, e1)


def realise(change: Change, calibration: Any, *, rng: np.random.Generator | int | None = None,
            dip_deg: float | None = None) -> RawChange:
    """The concrete :class:`RawChange` of ``change`` under ``calibration`` (its axis, else one
    drawn from ``rng``)."""
    return change_for_size(change.kind, change.size_deg, calibration, axis=change.axis, rng=rng,
                           dip_deg=dip_deg)
