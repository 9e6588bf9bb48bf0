"""Is the instrument still calibrated? A check's shots judged against the calibration in force.

A check is a few shots of one or more legs (:mod:`distoxcal.check_protocol`): each leg at
several rolls, forward and (or) back. Under an unchanged instrument every shot of a leg points
one way (its back shots the other), scattered only by the caver's pointing, the sensors' noise
and the calibration's own error, all three measured when it was computed
(:class:`~distoxcal.check_basis.CheckBasis`).

The test (:data:`TEST`): the shots' directions, in the plane across each leg's, have a known
covariance: pointing on each shot, the sensors' noise propagated through each shot's
readings, and the calibration's coefficient covariance propagated through each shot's Jacobian
(the same error on every shot, so correlated between them). Their generalised least-squares
residual (Mahalanobis distance) about one direction per leg and direction shot is the
*roll-spread* statistic, chi-square with two degrees of freedom per shot less two per part;
what one direction per leg adds to it is the *fore-back* statistic, two per leg shot both
ways. Each is chi-square under an unchanged instrument where the pointing is known (given
with ``pointing_deg``). Where it is the calibration's estimate, the chance of the statistic
is averaged over what the pointing may be, given the groups' spread it was measured from (its
posterior under the reference prior of a variance: the F test, where the sensors' noise has no
share in that spread, and on the safe side where it has). A check fails when any test's chance
is below ``alpha / k`` (Bonferroni over the ``k`` fail tests), so an unchanged instrument fails
with chance at most ``alpha``, 1% by default: measured over 2,000 checks of simulated
unchanged instruments (seeds 9000 to 9499, four checks each), 0.80% fail at 0.2 degrees of
pointing and 0.55% at 0.5.

The field each shot reads (|M|, |G| and the G-M angle, as the calibration's verdict measures
them, :mod:`distoxcal.verdict_field`) is judged against the calibration's in two ways. Its
spread from roll to roll within a leg is the sensors' alone (the site's field does not turn
with the instrument): the sum of its squares over the calibration's per-shot spread is an F
test, the third fail test, part of ``roll-spread``. A shift of its median is a new site, iron
nearby, or a sensor: alone it is ``field-anomaly``, ``doubtful``; beside a failing test it
explains it. The likely sensor follows: |M| names the magnetometer, |G| or the dip alone the
accelerometer (turned against the magnetometer); with the field intact, directions off in
azimuth only the magnetometer, off in clino the laser.
"""

from __future__ import annotations

import math
import os
import textwrap
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from distoxcal.check_basis import CheckBasis
from distoxcal.check_judge import evaluate, prepare_angles, prepare_raw
from distoxcal.check_protocol import CheckProtocol
from distoxcal.check_protocol import protocol as protocol_of
from distoxcal.errors import OptionError
from distoxcal.io.survey import RawChecks, read_raw_checks
from distoxcal.verdict_values import Reason

__all__ = ["CHECK_LEVELS", "MEANINGS", "TEST", "CheckAngles", "CheckResult", "judge_check"]

CHECK_LEVELS = ("pass", "doubtful", "fail")
"""A check's verdicts, from best to worst."""

_RANK = {lv: i for i, lv in enumerate(CHECK_LEVELS)}

TEST = ("Mahalanobis (generalised least-squares chi-square) test of the shots' directions "
        "against one direction per leg, with pointing, sensor noise and the calibration's "
        "covariance propagated to each shot, and F test of the field each shot reads (|M|, |G|, "
        "dip) from roll to roll; roll spread, field spread and fore/back each at alpha/k "
        "(Bonferroni); the pointing estimate's uncertainty integrated out")
"""The test's name, one line."""

MEANINGS: dict[str, str] = {
    "roll-spread": "the shots of one leg disagree from roll to roll (in direction, or in the "
                   "field they read): the sensors moved against each other, or the instrument "
                   "took a knock",
    "fore-back": "forward and back shots of a leg disagree: the laser is off its axis, or a "
                 "sensor has an offset",
    "field-anomaly": "the magnetic field or the G-M angle (dip) reads off the calibration's: "
                     "iron nearby, a new battery or a new holster (a new site changes the dip "
                     "too)",
    "no-bound": "the calibration's own uncertainty is not known, so the check cannot be "
                "scored against it",
    "angles-only": "only the instrument's angles were read: the field could not be checked",
    "few-shots": "too few shots to compare: take each leg at several rolls or both ways",
}
"""What each reason usually means, in a caver's words."""

@dataclass(frozen=True)
class CheckAngles:
    """A check of the instrument's own angles (degrees), for families that cannot give raw
    readings: each shot's azimuth, clino and roll, its leg and whether it is a back shot."""

    azimuth: np.ndarray
    clino: np.ndarray
    roll: np.ndarray
    legs: tuple[str, ...]
    back: tuple[bool, ...]
    source: str = ""


@dataclass(frozen=True)
class CheckResult:
    """The judgement of one check: ``level`` (:data:`CHECK_LEVELS`), the ``reasons``
    (:class:`~distoxcal.verdict_values.Reason`, each ``doubtful`` or ``fail``, but
    ``angles-only``'s note, ``pass``), the likely ``sensor`` (``magnetometer``,
    ``accelerometer``, ``laser`` or None), the ``figures`` (``score_deg``, the RMS of each
    shot's angle to its leg's mean, back shots reversed; ``predicted_deg`` what the calibration
    predicts for it; ``limit_deg`` about where it fails; ``roll_spread_rms_deg``,
    ``fore_back_deg``, ``m_norm_ratio``, ``dip_change_deg`` and the tests' statistics), per
    leg dicts, the shots, the protocol, ``alpha``, the pointing used and the test's name."""

    level: str
    reasons: tuple[Reason, ...]
    sensor: str | None
    figures: Mapping[str, float | None]
    legs: tuple[Mapping[str, Any], ...]
    shots: int
    protocol: str
    alpha: float
    pointing_deg: float | None
    test: str = TEST
    raw: bool = True

    @property
    def codes(self) -> tuple[str, ...]:
        """The reasons' codes."""
        return tuple(r.code for r in self.reasons)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"level": self.level, "reasons": [r.to_dict() for r in self.reasons],
                "sensor": self.sensor, "figures": {k: _num(v) for k, v in self.figures.items()},
                "legs": [dict(x) for x in self.legs], "shots": self.shots,
                "protocol": self.protocol, "alpha": self.alpha,
                "pointing_deg": _num(self.pointing_deg), "test": self.test, "raw": self.raw}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CheckResult:
        """Read :meth:`to_dict`'s form."""
        return cls(
            level=str(d["level"]),
            reasons=tuple(Reason(str(r["code"]), str(r["level"]), str(r["text"]),
                                 r.get("value"), r.get("limit")) for r in d.get("reasons", ())),
            sensor=d.get("sensor"), figures=dict(d.get("figures", {})),
            legs=tuple(dict(x) for x in d.get("legs", ())), shots=int(d["shots"]),
            protocol=str(d["protocol"]), alpha=float(d["alpha"]),
            pointing_deg=d.get("pointing_deg"), test=str(d.get("test", TEST)),
            raw=bool(d.get("raw", True)))

    def text(self) -> str:
        """The judgement as lines for a terminal, each reason with what it usually means."""
        head = {"pass": "Check: pass - the instrument agrees with its calibration",
                "doubtful": "Check: DOUBTFUL",
                "fail": "Check: FAIL - the instrument no longer matches its calibration: "
                        "recalibrate before surveying"}
        f = self.figures
        lines = [head[self.level],
                 f"  {self.shots} shots ({self.protocol}), at {_pct(self.alpha)} false alarms"]
        if f.get("score_deg") is not None:
            lines.append(f"  score {f['score_deg']:.2f}° RMS about each leg's direction; the "
                         f"calibration predicts {_deg(f.get('predicted_deg'))} and fails "
                         f"above about {_deg(f.get('limit_deg'))}")
        parts = [f"roll spread {_deg(f.get('roll_spread_rms_deg'))} RMS"]
        if f.get("fore_back_deg") is not None:
            parts.append(f"forward/back {_deg(f.get('fore_back_deg'))}")
        if f.get("m_norm_ratio") is not None:
            parts.append(f"field {f['m_norm_ratio']:.3f} of the calibration's")
        if f.get("dip_change_deg") is not None:
            parts.append(f"dip {f['dip_change_deg']:+.2f}°")
        lines.append("  " + ", ".join(parts))
        if self.pointing_deg is not None:
            lines.append(f"  pointing scatter taken as {self.pointing_deg:.2f}° per axis")
        if self.sensor is not None:
            lines.append(f"  likely cause: the {self.sensor}")
        for r in self.reasons:
            lines += textwrap.wrap(f"{r.code} ({r.level}): {r.text}", width=98,
                                   initial_indent="  ", subsequent_indent="    ",
                                   break_on_hyphens=False, break_long_words=False)
            lines += textwrap.wrap(f"what it usually means: {MEANINGS[r.code]}.", width=98,
                                   initial_indent="    ", subsequent_indent="    ")
        lines += textwrap.wrap(f"test: {self.test}", width=98, initial_indent="  ",
                               subsequent_indent="    ")
        return "\n".join(lines)


def _num(x: Any) -> float | None:
    if x is None:
        return None
    v = float(x)
    return v if math.isfinite(v) else None


def _deg(x: float | None) -> str:
    return "-" if x is None or not math.isfinite(x) else f"{x:.2f}°"


def _pct(a: float) -> str:
    return f"{a * 100:g}%"


def _protocol_name(legs: tuple[str, ...], back: np.ndarray) -> str:
    spec = []
    for leg in dict.fromkeys(legs):
        f = sum(1 for x, b in zip(legs, back, strict=True) if x == leg and not b)
        b_ = sum(1 for x, b in zip(legs, back, strict=True) if x == leg and b)
        spec.append((f"F{f}" if f else "") + (f"B{b_}" if b_ else ""))
    name = ",".join(spec)
    return "fore-back" if name == "F4B4" else name


def judge_check(check: RawChecks | CheckAngles | str | os.PathLike[str], basis: CheckBasis, *,
                pointing_deg: float | None = None, alpha: float = 0.01,
                protocol: str | CheckProtocol | None = None) -> CheckResult:
    """Judge a check's shots against a calibration (:func:`~distoxcal.check_basis.check_basis`).

    ``check`` is raw check shots (:class:`~distoxcal.io.survey.RawChecks` or the raw check CSV
    to read) or the instrument's angles (:class:`CheckAngles`). ``pointing_deg`` overrides the
    pointing scatter (per axis, degrees) the calibration's groups showed; ``alpha`` is the
    chance that an unchanged instrument fails; ``protocol`` names the protocol followed (by
    default the shots' own shape, as ``"F4B4"``: ``fore-back``).
    """
    if not isinstance(alpha, (int, float)) or not 0 < alpha < 0.5:
        raise OptionError("alpha", alpha, "a false-alarm rate between 0 and 0.5, e.g. 0.01")
    if pointing_deg is not None and (not isinstance(pointing_deg, (int, float))
                                     or not 0 <= pointing_deg <= 10):
        raise OptionError("pointing_deg", pointing_deg, "degrees from 0 to 10")
    if not isinstance(basis, CheckBasis):
        raise OptionError("basis", type(basis).__name__, "a CheckBasis (distoxcal.check_basis)")
    c = check if isinstance(check, (RawChecks, CheckAngles)) else read_raw_checks(check)
    if isinstance(c, RawChecks):
        s = prepare_raw(c.shots.raw_f64, c.shots.status, c.legs, c.back, basis)
    else:
        s = prepare_angles(c.azimuth, c.clino, c.roll, c.legs, c.back, basis)
    name = (protocol_of(protocol).name if protocol is not None
            else _protocol_name(s.legs, s.back))
    j = evaluate(s, basis, pointing_deg=pointing_deg, alpha=float(alpha))
    reasons = tuple(sorted(j.reasons, key=lambda r: -_RANK[r.level]))
    level = reasons[0].level if reasons else "pass"
    return CheckResult(level=level, reasons=reasons, sensor=j.sensor, figures=j.figures,
                       legs=j.legs, shots=len(s.legs), protocol=name, alpha=float(alpha),
                       pointing_deg=j.pointing_deg, raw=s.fields is not None)
