"""Checks of a calibration: survey legs shot at several rolls and forward and back, triangle
closures (``calibration.md`` 5.2, done right), and raw check shots judged under calibrations.

>>> from distoxcal.io.survey import Survey
>>> import numpy as np
>>> s = Survey(("A", "A", "B"), ("B", "B", "A"), np.array([10.0] * 3),
...            np.array([30.0, 30.2, 210.0]), np.array([20.0, 20.0, -20.0]),
...            np.full(3, np.nan), "example")
>>> c = check_survey(s)
>>> [round(x, 2) for x in (c.legs[0]["spread_max_deg"], c.legs[0]["back_deg"])]
[0.09, 0.09]
"""

from __future__ import annotations

import gc
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from distoxcal import _core
from distoxcal.errors import OptionError
from distoxcal.io.survey import RawChecks, Survey, read_raw_checks, read_survey
from distoxcal.result import CalibrationResult
from distoxcal.validation import coefficient_vector

if TYPE_CHECKING:
    from distoxcal.instrument_check import CheckResult
    from distoxcal.shots import Shots

__all__ = ["RawCheckReport", "SurveyCheck", "check_raw", "check_survey"]


@dataclass(frozen=True)
class SurveyCheck:
    """The checks of survey shots.

    ``legs``: per leg ``from to shots length spread_deg spread_rms_deg spread_max_deg
    roll_flagged back back_deg back_flagged``; ``triangles``: ``stations closure loop_length
    percent closure_deg flagged``. A leg is flagged when a shot is more than
    ``roll_spread_deg`` from the leg's mean direction, or the leg and its reverse disagree by
    more than ``back_deg``.
    """

    legs: list[dict[str, Any]]
    triangles: list[dict[str, Any]]
    roll_spread_deg: float
    back_deg: float

    @property
    def flagged(self) -> list[str]:
        """Names ``FROM-TO`` of the flagged legs."""
        return [f"{leg['from']}-{leg['to']}" for leg in self.legs
                if leg["roll_flagged"] or leg["back_flagged"]]

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"legs": self.legs, "triangles": self.triangles, "flagged": self.flagged,
                "roll_spread_deg": self.roll_spread_deg, "back_deg": self.back_deg}


def check_survey(survey: Survey | str | os.PathLike[str], *, roll_spread_deg: float = 0.5,
                 back_deg: float = 1.0) -> SurveyCheck:
    """Check survey shots: a :class:`~distoxcal.io.survey.Survey` or a file to read."""
    for name, v in (("roll_spread_deg", roll_spread_deg), ("back_deg", back_deg)):
        if not isinstance(v, (int, float)) or not v > 0:
            raise OptionError(name, v, "a positive number of degrees")
    s = survey if isinstance(survey, Survey) else read_survey(survey)
    # Hundreds of thousands of small objects at once: the collector, run again and again over
    # the growing heap, made this several times slower at 500,000 legs (none holds a cycle).
    collecting = gc.isenabled()
    gc.disable()
    try:
        d = _core.check_survey(list(s.from_), list(s.to), s.length.tolist(),
                               s.azimuth.tolist(), s.clino.tolist(),
                               roll_spread_deg=float(roll_spread_deg), back_deg=float(back_deg))
        legs = [leg._asdict() for leg in d.legs]
        triangles = [t._asdict() for t in d.triangles]
    finally:
        if collecting:
            gc.enable()
    return SurveyCheck(legs=legs, triangles=triangles,
                       roll_spread_deg=float(roll_spread_deg), back_deg=float(back_deg))


@dataclass(frozen=True)
class RawCheckReport:
    """Raw check shots under each calibration, best first.

    ``ranking``: per calibration its ``name``, ``score_deg`` (RMS of all legs' spreads and
    forward/back angles), ``spread_rms_deg``, ``back_rms_deg``, ``legs`` and ``judgement``: the
    check judged against that calibration (:meth:`~distoxcal.CheckResult.to_dict`, pass,
    doubtful or fail at the false-alarm rate ``alpha``). ``judgements`` holds the
    :class:`~distoxcal.CheckResult` of each name.
    """

    ranking: list[dict[str, Any]]
    judgements: Mapping[str, CheckResult] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict."""
        return {"ranking": self.ranking}


def check_raw(checks: RawChecks | str | os.PathLike[str],
              calibrations: Mapping[str, CalibrationResult | Any], *,
              roll_spread_deg: float = 0.5, back_deg: float = 1.0,
              shots: Mapping[str, Shots] | None = None, pointing_deg: float | None = None,
              alpha: float = 0.01, protocol: str | None = None) -> RawCheckReport:
    """Judge raw check shots under each named calibration, ranked by their agreement.

    A calibration is a :class:`~distoxcal.CalibrationResult` or anything with its ``aG bG aM
    bM nL``. A leg is flagged where its forward shots' RMS spread exceeds ``roll_spread_deg`` or
    its back shots disagree by more than ``back_deg``. Each calibration whose own shots are in
    ``shots`` (by name) also judges the check (:func:`~distoxcal.judge_check`, with
    ``pointing_deg``, ``alpha`` and ``protocol``); without them the judgement is ``doubtful``
    (``no-bound``: nothing to score the check against).
    """
    from distoxcal.check_basis import check_basis, undetermined_basis
    from distoxcal.instrument_check import judge_check

    if not calibrations:
        raise OptionError("calibrations", dict(calibrations), "at least one calibration")
    for name, v in (("roll_spread_deg", roll_spread_deg), ("back_deg", back_deg)):
        if not isinstance(v, (int, float)) or not v > 0:
            raise OptionError(name, v, "a positive number of degrees")
    c = checks if isinstance(checks, RawChecks) else read_raw_checks(checks)
    out = []
    judged: dict[str, CheckResult] = {}
    for name, r in calibrations.items():
        rc = _core.raw_check(c.shots.raw_f64, c.shots.status, list(c.legs), list(c.back),
                             coefficient_vector(r))
        d: dict[str, Any] = rc._asdict()
        d["legs"] = [leg._asdict() for leg in rc.legs]
        for leg in d["legs"]:
            leg["roll_flagged"] = leg["spread_rms_deg"] > roll_spread_deg
            leg["back_flagged"] = leg["back_deg"] is not None and leg["back_deg"] > back_deg
        d["flagged"] = [leg["leg"] for leg in d["legs"]
                        if leg["roll_flagged"] or leg["back_flagged"]]
        own = None if shots is None else shots.get(name)
        basis = (check_basis(r, own) if own is not None else undetermined_basis(
            r, "its own shots are not at hand (a result's file has none: name a stored "
               "calibration)"))
        judged[name] = judge_check(c, basis, pointing_deg=pointing_deg, alpha=alpha,
                                   protocol=protocol)
        d["judgement"] = judged[name].to_dict()
        out.append({"name": name, **d})
    out.sort(key=lambda x: x["score_deg"])
    return RawCheckReport(out, judged)
