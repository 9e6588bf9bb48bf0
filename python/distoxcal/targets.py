"""Absolute checks: calibrated directions against directions surveyed independently.

A calibration's own figures only say how well its groups agree with themselves. A mirrored
sensor frame, or both sensors reversed alike, is consistent with itself and shows in none of
them. Shots taken at targets whose azimuth and clino are known (surveyed with a theodolite, or
with another instrument) show it at once: this module compares each calibration's directions
with theirs, after one constant azimuth offset (the declination, fitted or given).

Two inputs are read:

- shots with their own known directions: the simple CSV with two more columns ``azimuth`` and
  ``clino`` (degrees), read by :func:`read_target_shots`; each shot is compared with its own;
- a calibration file and a table of its groups' targets, ``group,azimuth_deg,inclination_deg``
  (:func:`read_group_targets`); each target is compared with the mean calibrated direction of its
  group's shots, and each shot with its group's target too.
"""

from __future__ import annotations

import csv
import json
import math
import os
import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from distoxcal.axes import Axes, apply_axes, parse_optional
from distoxcal.coefficients import Coefficients
from distoxcal.errors import DistoxcalError, OptionError, ParseError
from distoxcal.result import CalibrationResult
from distoxcal.shots import NORMAL, Shots

__all__ = ["CalibrationCheck", "Spread", "TargetCheck", "Targets", "check_targets",
           "load_calibration_file", "read_group_targets", "read_target_shots"]

_AZ = ("azimuth", "azimuth_deg", "az")
_CL = ("clino", "clino_deg", "inclination", "inclination_deg", "inc")


@dataclass(frozen=True)
class Targets:
    """Known directions, in degrees: one per shot, or one per group.

    ``azimuth`` and ``clino`` have one entry per shot (NaN: no target) when ``by_group`` is
    False; otherwise ``groups`` names the group of each entry.
    """

    azimuth: np.ndarray
    clino: np.ndarray
    groups: np.ndarray | None = None
    source: str | None = None

    @property
    def by_group(self) -> bool:
        """Whether the targets are those of groups rather than of single shots."""
        return self.groups is not None

    @classmethod
    def per_shot(cls, azimuth: npt.ArrayLike, clino: npt.ArrayLike, *,
                 source: str | None = None) -> Targets:
        """One known direction per shot (NaN where a shot has none)."""
        az = np.array(azimuth, dtype=np.float64)
        cl = np.array(clino, dtype=np.float64)
        if az.shape != cl.shape or az.ndim != 1:
            raise OptionError("targets", f"shapes {az.shape} and {cl.shape}",
                              "one azimuth and one clino per shot")
        az.setflags(write=False)
        cl.setflags(write=False)
        return cls(azimuth=az, clino=cl, source=source)

    @classmethod
    def per_group(cls, table: Mapping[int, tuple[float, float]], *,
                  source: str | None = None) -> Targets:
        """One known direction (azimuth, clino) per group number."""
        keys = sorted(table)
        g = np.array(keys, dtype=np.int64)
        az = np.array([table[k][0] for k in keys], dtype=np.float64)
        cl = np.array([table[k][1] for k in keys], dtype=np.float64)
        for a in (g, az, cl):
            a.setflags(write=False)
        return cls(azimuth=az, clino=cl, groups=g, source=source)


def _number(text: str, path: str, line: int, name: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise ParseError("not a number", path=path, line=line, field=name, value=text) from None
    if not math.isfinite(v):
        raise ParseError("not a finite number", path=path, line=line, field=name, value=text)
    return v


def _check_direction(az: float, cl: float, path: str, line: int, names: tuple[str, str]) -> None:
    if not -360.0 <= az <= 360.0:
        raise ParseError("an azimuth is within -360..360 degrees", path=path, line=line,
                         field=names[0], value=az)
    if not -90.0 <= cl <= 90.0:
        raise ParseError("a clino is within -90..90 degrees", path=path, line=line,
                         field=names[1], value=cl)


def _column(cols: list[str], names: tuple[str, ...], path: str, what: str) -> int:
    for n in names:
        if n in cols:
            return cols.index(n)
    raise ParseError(f"no {what} column (one of {', '.join(names)})", path=path, line=1,
                     field=names[0])


def read_target_shots(path: str | os.PathLike[str]) -> tuple[Shots, Targets]:
    """Shots with their known directions: the simple CSV plus ``azimuth`` and ``clino`` columns.

    A ``group`` column is optional here. Raises ParseError naming the file, line and field.
    """
    p = os.fspath(path)
    with open(p, encoding="utf-8") as f:
        lines = f.read().splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if start is None:
        raise ParseError("empty file", path=p, line=1)
    cols = [c.strip().lower() for c in lines[start].split(",")]
    ia = _column(cols, _AZ, p, "azimuth")
    ic = _column(cols, _CL, p, "clino")
    keep = [k for k in range(len(cols)) if k not in (ia, ic)]
    no_group = "group" not in cols
    out = [",".join([cols[k] for k in keep] + (["group"] if no_group else []))]
    az: list[float] = []
    cl: list[float] = []
    lineno: list[int] = []
    for k, ln in enumerate(lines[start + 1:], start=start + 2):
        if not ln.strip() or ln.lstrip().startswith("#"):
            out.append("")
            continue
        vals = [v.strip() for v in ln.split(",")]
        if len(vals) != len(cols):
            raise ParseError(f"expected {len(cols)} fields, got {len(vals)}", path=p, line=k)
        a = _number(vals[ia], p, k, cols[ia])
        c = _number(vals[ic], p, k, cols[ic])
        _check_direction(a, c, p, k, (cols[ia], cols[ic]))
        az.append(a)
        cl.append(c)
        lineno.append(k)
        out.append(",".join([vals[j] for j in keep] + (["0"] if no_group else [])))
    from distoxcal.io import simple_csv

    shots = simple_csv.read(p, "\n".join([""] * start + out) + "\n")
    return shots, Targets.per_shot(az, cl, source=p)


def read_group_targets(path: str | os.PathLike[str]) -> Targets:
    """A table of groups' targets: ``group,azimuth_deg,inclination_deg``, one group a line."""
    p = os.fspath(path)
    with open(p, encoding="utf-8", newline="") as f:
        rows = list(csv.reader(f))
    rows = [r for r in rows if r and any(c.strip() for c in r)]
    if not rows:
        raise ParseError("empty file", path=p, line=1)
    cols = [c.strip().lower() for c in rows[0]]
    if "group" not in cols:
        raise ParseError("no group column", path=p, line=1, field="group")
    ig = cols.index("group")
    ia = _column(cols, _AZ, p, "azimuth")
    ic = _column(cols, _CL, p, "clino")
    table: dict[int, tuple[float, float]] = {}
    for k, r in enumerate(rows[1:], start=2):
        if r[0].lstrip().startswith("#"):
            continue
        if len(r) != len(cols):
            raise ParseError(f"expected {len(cols)} fields, got {len(r)}", path=p, line=k)
        g = _number(r[ig], p, k, "group")
        if g != int(g) or g <= 0:
            raise ParseError("a group is a positive whole number", path=p, line=k,
                             field="group", value=r[ig])
        if int(g) in table:
            raise ParseError("a group appears twice", path=p, line=k, field="group", value=int(g))
        a = _number(r[ia], p, k, cols[ia])
        c = _number(r[ic], p, k, cols[ic])
        _check_direction(a, c, p, k, (cols[ia], cols[ic]))
        table[int(g)] = (a, c)
    if not table:
        raise ParseError("no targets", path=p, line=len(rows))
    return Targets.per_group(table, source=p)


@dataclass(frozen=True)
class Spread:
    """Errors against the targets, degrees: the angle, and the azimuth and clino apart."""

    n: int
    rms_deg: float
    max_deg: float
    azimuth_rms_deg: float
    azimuth_max_deg: float
    clino_rms_deg: float
    clino_max_deg: float

    @classmethod
    def of(cls, angle: np.ndarray, daz: np.ndarray, dcl: np.ndarray) -> Spread:
        """The spread of per-item errors (degrees; signed azimuth and clino differences)."""
        def rms(x: np.ndarray) -> float:
            return float(np.sqrt(np.mean(x ** 2)))

        return cls(n=len(angle), rms_deg=rms(angle), max_deg=float(np.max(angle)),
                   azimuth_rms_deg=rms(daz), azimuth_max_deg=float(np.max(np.abs(daz))),
                   clino_rms_deg=rms(dcl), clino_max_deg=float(np.max(np.abs(dcl))))

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"n": self.n, "rms_deg": self.rms_deg, "max_deg": self.max_deg,
                "azimuth_rms_deg": self.azimuth_rms_deg,
                "azimuth_max_deg": self.azimuth_max_deg, "clino_rms_deg": self.clino_rms_deg,
                "clino_max_deg": self.clino_max_deg}


@dataclass(frozen=True)
class CalibrationCheck:
    """One calibration against the targets.

    ``declination_deg`` is added to every calibrated azimuth before comparing (fitted when
    ``declination_fitted``). ``targets`` compares each target with its group's mean direction
    (None when every shot has its own target); ``shots`` compares every shot with its target.
    ``items`` lists, per target (or per shot), the calibrated and the known direction and the
    error.
    """

    name: str
    axes: str | None
    axes2: str | None
    declination_deg: float
    declination_fitted: bool
    targets: Spread | None
    shots: Spread
    items: tuple[Mapping[str, Any], ...] = field(default=())

    @property
    def headline(self) -> Spread:
        """The figures to quote: per target where targets are those of groups, else per shot."""
        return self.targets if self.targets is not None else self.shots

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"name": self.name, "axes": self.axes, "axes2": self.axes2,
                "declination_deg": self.declination_deg,
                "declination_fitted": self.declination_fitted,
                **self.headline.to_dict(),
                "targets": None if self.targets is None else self.targets.to_dict(),
                "shots": self.shots.to_dict(), "items": [dict(i) for i in self.items]}


@dataclass(frozen=True)
class TargetCheck:
    """Every calibration checked against one set of targets; see :func:`check_targets`."""

    source: str | None
    by_group: bool
    checks: tuple[CalibrationCheck, ...]

    def best(self) -> CalibrationCheck:
        """The calibration closest to the targets (lowest RMS angle)."""
        return min(self.checks, key=lambda c: c.headline.rms_deg)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: ``{"source", "by_group", "best", "calibrations": [...]}``."""
        return {"source": self.source, "by_group": self.by_group, "best": self.best().name,
                "calibrations": [c.to_dict() for c in self.checks]}

    def summary(self) -> str:
        """One line per calibration, the closest last marked."""
        unit = "targets (group means)" if self.by_group else "shots"
        lines = [f"Against {self.checks[0].headline.n} {unit}:"]
        best = self.best().name
        for c in self.checks:
            h = c.headline
            decl = f"{c.declination_deg:+.2f}° {'fitted' if c.declination_fitted else 'given'}"
            lines.append(f"  {c.name}: RMS {h.rms_deg:.3f}° (max {h.max_deg:.3f}°), azimuth "
                         f"RMS {h.azimuth_rms_deg:.3f}° (max {h.azimuth_max_deg:.3f}°), clino "
                         f"RMS {h.clino_rms_deg:.3f}° (max {h.clino_max_deg:.3f}°), declination "
                         f"{decl}" + (" <- closest" if len(self.checks) > 1 and c.name == best
                                      else ""))
        return "\n".join(lines)


def _unit(az: np.ndarray, cl: np.ndarray) -> np.ndarray:
    a, c = np.radians(az), np.radians(cl)
    out: np.ndarray = np.stack([np.cos(c) * np.cos(a), np.cos(c) * np.sin(a), np.sin(c)], -1)
    return out


def _angles_of(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    az = np.degrees(np.arctan2(v[:, 1], v[:, 0])) % 360.0
    cl = np.degrees(np.arctan2(v[:, 2], np.hypot(v[:, 0], v[:, 1])))
    return az, cl


def _turn(v: np.ndarray, deg: float) -> np.ndarray:
    """Directions turned by ``deg`` in azimuth (clockwise seen from above, as azimuths run)."""
    a = math.radians(deg)
    # Azimuth runs from north (x) to east (y): adding to the azimuth is a turn from x to y.
    x = v[:, 0] * math.cos(a) - v[:, 1] * math.sin(a)
    y = v[:, 0] * math.sin(a) + v[:, 1] * math.cos(a)
    return np.stack([x, y, v[:, 2]], -1)


def _fit_declination(cal: np.ndarray, known: np.ndarray) -> float:
    """The azimuth offset that brings ``cal`` closest to ``known`` (least squares, closed form)."""
    c = float(np.sum(known[:, 0] * cal[:, 0] + known[:, 1] * cal[:, 1]))
    s = float(np.sum(known[:, 1] * cal[:, 0] - known[:, 0] * cal[:, 1]))
    return math.degrees(math.atan2(s, c))


def _errors(cal: np.ndarray, known: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ang = np.degrees(np.arccos(np.clip(np.sum(cal * known, axis=1), -1.0, 1.0)))
    caz, ccl = _angles_of(cal)
    kaz, kcl = _angles_of(known)
    daz = (caz - kaz + 180.0) % 360.0 - 180.0
    return ang, daz, ccl - kcl


@dataclass(frozen=True)
class _Calib:
    """What a check needs of a calibration: its coefficients, axis maps and sensor set."""

    coefficients: Coefficients
    settings: Mapping[str, Any]
    sensor_set: int


_KEYS = ("aG", "bG", "aM", "bM", "nL")


def _as_calib(r: Any, name: str) -> _Calib:
    """A calibration from a result, a result's dict (a JSON file's) or coefficient arrays."""
    if isinstance(r, Mapping):
        missing = [k for k in _KEYS[:4] if k not in r]
        if missing:
            raise ParseError(f"calibration {name}: no {missing[0]} (not a calibration result)",
                             field=missing[0])
        src: Any = types.SimpleNamespace(**{k: r.get(k, [0.0, 0.0, 0.0]) for k in _KEYS})
        settings, sensor_set = r.get("settings") or {}, r.get("sensor_set") or 1
    else:
        c = getattr(r, "coefficients", None)
        src = c if c is not None and hasattr(c, "aG") else r
        if not all(hasattr(src, k) for k in _KEYS):
            raise OptionError("calibrations", type(r).__name__,
                              "CalibrationResult objects or their to_dict() form")
        settings, sensor_set = getattr(r, "settings", None) or {}, getattr(r, "sensor_set", 1)
    if isinstance(src, Coefficients):
        coefficients = src
    else:
        try:
            coefficients = Coefficients(**{k: np.asarray(getattr(src, k), dtype=np.float64)
                                           for k in _KEYS})
        except (TypeError, ValueError, DistoxcalError) as e:
            raise ParseError(f"calibration {name}: not a calibration's coefficients ({e})") \
                from None
    return _Calib(coefficients=coefficients, settings=dict(settings),
                  sensor_set=int(sensor_set))


def _named(calibrations: Any) -> list[tuple[str, _Calib]]:
    if isinstance(calibrations, CalibrationResult):
        return [("calibration", _as_calib(calibrations, "calibration"))]
    if isinstance(calibrations, Mapping) and "aG" not in calibrations:
        items = [(str(k), _as_calib(v, str(k))) for k, v in calibrations.items()]
    elif isinstance(calibrations, Mapping):
        items = [("calibration", _as_calib(calibrations, "calibration"))]
    elif isinstance(calibrations, Sequence):
        items = [(f"calibration {k}", _as_calib(v, f"calibration {k}"))
                 for k, v in enumerate(calibrations, start=1)]
    else:
        raise OptionError("calibrations", type(calibrations).__name__,
                          "a CalibrationResult, a list of them, or a mapping name -> result")
    if not items:
        raise OptionError("calibrations", "none", "at least one calibration")
    return items


def check_targets(
    shots: Shots,
    targets: Targets,
    calibrations: CalibrationResult | Sequence[Any] | Mapping[str, Any],
    *,
    declination: float | None = None,
    axes: str | Axes | None = None,
) -> TargetCheck:
    """Check calibrations against known directions.

    Parameters
    ----------
    shots : Shots
        The raw shots taken at the targets, as read (each calibration's own axis map, in its
        ``settings``, is applied to them).
    targets : Targets
        Their known directions: per shot, or per group (:func:`read_target_shots`,
        :func:`read_group_targets`).
    calibrations : CalibrationResult, list or mapping name -> result
        The calibrations to check; results or their ``to_dict()`` form (a result JSON file).
    declination : float, optional
        Degrees added to every calibrated azimuth (east positive). Default: the offset that
        brings each calibration closest to the targets, fitted.
    axes : str or Axes, optional
        The axis map of the first sensor set for calibrations whose settings record none (a
        result of another program, computed on shots already mapped).

    Returns
    -------
    TargetCheck
        Each calibration's errors, per target and per shot; ``best()`` names the closest.

    Raises
    ------
    OptionError
        No shot has a target, or the options are bad.

    Examples
    --------
    >>> import distoxcal
    >>> from distoxcal.targets import Targets, check_targets
    >>> sim = distoxcal.simulate(seed=1)
    >>> r = distoxcal.calibrate(sim.shots, algorithm="linear")
    >>> test = distoxcal.Shots.from_arrays(sim.test_raw)
    >>> known = Targets.per_shot(sim.test_angles[:, 0], sim.test_angles[:, 1])
    >>> c = check_targets(test, known, r, declination=0.0).checks[0]
    >>> c.shots.n, c.shots.rms_deg < 0.5
    (400, True)

    """
    if declination is not None and (not isinstance(declination, (int, float))
                                    or not math.isfinite(declination)):
        raise OptionError("declination", declination, "a number of degrees")
    default_axes = parse_optional(axes, "axes")
    named = _named(calibrations)
    n = len(shots)
    use = shots.status == NORMAL
    if targets.by_group:
        assert targets.groups is not None
        where = {int(g): k for k, g in enumerate(targets.groups)}
        idx = np.array([where.get(int(g), -1) for g in shots.groups])
        use &= idx >= 0
        shot_known = np.full((n, 3), np.nan)
        sel = idx >= 0
        shot_known[sel] = _unit(targets.azimuth[idx[sel]], targets.clino[idx[sel]])
        groups = [int(g) for g in targets.groups if np.any(use & (shots.groups == g))]
        if not groups:
            raise OptionError("targets", targets.source or "the table",
                              "groups that the shots have (none of its groups has a shot)")
    else:
        if len(targets.azimuth) != n:
            raise OptionError("targets", f"{len(targets.azimuth)} directions",
                              f"one per shot ({n})")
        shot_known = _unit(targets.azimuth, targets.clino)
        use &= np.isfinite(targets.azimuth) & np.isfinite(targets.clino)
        groups = []
    if not np.any(use):
        raise OptionError("targets", targets.source or "the targets",
                          "at least one normal shot with a known direction")
    checks = []
    for name, r in named:
        st = r.settings
        mapped = apply_axes(shots, st.get("axes", default_axes),
                            st.get("axes2") if shots.raw2 is not None else None)
        raw2 = mapped.raw2_f64
        raw = raw2 if r.sensor_set == 2 and raw2 is not None else mapped.raw_f64
        ang = r.coefficients.angles(raw)
        cal = _unit(ang[:, 0], ang[:, 1])
        if targets.by_group:
            assert targets.groups is not None
            means = np.array([cal[use & (shots.groups == g)].mean(axis=0) for g in groups])
            means /= np.linalg.norm(means, axis=1, keepdims=True)
            known = _unit(*(np.array([(targets.azimuth[where[g]], targets.clino[where[g]])
                                      for g in groups]).T))
            fit_on = (means, known)
        else:
            fit_on = (cal[use], shot_known[use])
        decl = _fit_declination(*fit_on) if declination is None else float(declination)
        shot_err = _errors(_turn(cal[use], decl), shot_known[use])
        items: list[dict[str, Any]] = []
        target_spread = None
        if targets.by_group:
            t_err = _errors(_turn(fit_on[0], decl), fit_on[1])
            target_spread = Spread.of(*t_err)
            caz, ccl = _angles_of(_turn(fit_on[0], decl))
            for k, g in enumerate(groups):
                items.append({"group": g, "azimuth_deg": float(caz[k]),
                              "clino_deg": float(ccl[k]),
                              "known_azimuth_deg": float(targets.azimuth[where[g]]),
                              "known_clino_deg": float(targets.clino[where[g]]),
                              "error_deg": float(t_err[0][k])})
        else:
            caz, ccl = _angles_of(_turn(cal[use], decl))
            for k, i in enumerate(np.flatnonzero(use)):
                items.append({"shot": int(i) + 1, "azimuth_deg": float(caz[k]),
                              "clino_deg": float(ccl[k]),
                              "known_azimuth_deg": float(targets.azimuth[i]),
                              "known_clino_deg": float(targets.clino[i]),
                              "error_deg": float(shot_err[0][k])})
        checks.append(CalibrationCheck(
            name=name, axes=st.get("axes", None if default_axes is None else str(default_axes)),
            axes2=st.get("axes2"), declination_deg=decl,
            declination_fitted=declination is None, targets=target_spread,
            shots=Spread.of(*shot_err), items=tuple(items)))
    return TargetCheck(source=targets.source, by_group=targets.by_group, checks=tuple(checks))


def load_calibration_file(path: str | os.PathLike[str]) -> dict[str, Any]:
    """A result JSON file (``calibrate FILE --json``'s output, or a saved result) as a dict.

    Raises ParseError naming the file when it is not JSON or holds no coefficients.
    """
    p = os.fspath(path)
    with open(p, encoding="utf-8") as f:
        text = f.read()
    try:
        d = json.loads(text)
    except json.JSONDecodeError as e:
        raise ParseError(e.msg, path=p, line=e.lineno) from None
    if not isinstance(d, dict):
        raise ParseError("not a calibration result (a JSON object)", path=p, line=1)
    try:
        _as_calib(d, p)
    except ParseError as e:
        raise ParseError(e.message.removeprefix(f"calibration {p}: "), path=p,
                         field=e.field) from None
    return d
