"""Whether a calibration may be trusted: a verdict (good, doubtful, bad) with its reasons.

A calibration can be consistent with its own shots and still be wrong: mirrored sensor axes, a
design of shots that does not pin the coefficients down, a model that collapsed onto a trivial
answer. :func:`judge` looks at the shots, their design and the fitted result and says what is
wrong and what to do, in a caver's words. Each limit below says why it is where it is; the real
calibration sets in ``tests/data`` stay clear of every one (``tests/verdict``).

The verdict's rooms: its values (:mod:`distoxcal.verdict_values`), the mirror tests
(:mod:`distoxcal.verdict_mirror`), the design bound (:mod:`distoxcal.verdict_design`), the
field of each station and of each sensor set (:mod:`distoxcal.verdict_field`), the model test
(:mod:`distoxcal.verdict_model`) and here the judge, which also gives the public names of the
first three.

>>> import distoxcal
>>> r = distoxcal.calibrate("tests/data/real/distox2-a.csv", algorithm="linear")
>>> r.verdict.level, [x.code for x in r.verdict.reasons]
('good', [])
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from distoxcal.fields import gm_angle
from distoxcal.verdict_design import (
    DESIGN_BAD,
    DESIGN_DOUBTFUL,
    SINGULAR_CONDITION,
    DesignBound,
    chi2_quantile,
    design_bound,
    sane,
)
from distoxcal.verdict_field import GroupField, field_reason, group_fields, sensor_sets_reason
from distoxcal.verdict_mirror import (
    ANGLE_LIMIT,
    BAD_ROTATION_DEG,
    MIRROR_LIMIT,
    angle_consistency,
    axis_fixes,
    frame_rotation_deg,
    turn_agreement,
)
from distoxcal.verdict_model import model_reason, nonlinearity
from distoxcal.verdict_values import LEVELS, Reason, Verdict, _median

if TYPE_CHECKING:
    from distoxcal.coefficients import Coefficients
    from distoxcal.result import CalibrationResult
    from distoxcal.shots import Shots

__all__ = [
    "ANGLE_LIMIT",
    "BAD_ROTATION_DEG",
    "DESIGN_BAD",
    "DESIGN_DOUBTFUL",
    "DIP_LIMIT_DEG",
    "DIP_MISMATCH_DEG",
    "FIELD_ANGLE_DEG",
    "FIELD_SHOTS",
    "FIELD_STRENGTH",
    "LEVELS",
    "MIN_GROUPS",
    "MIRROR_LIMIT",
    "SINGULAR_CONDITION",
    "UNCONVERGED_ERROR_DEG",
    "DesignBound",
    "Reason",
    "Verdict",
    "angle_consistency",
    "axis_fixes",
    "chi2_quantile",
    "design_bound",
    "fit_reasons",
    "frame_rotation_deg",
    "judge",
    "turn_agreement",
]


DIP_LIMIT_DEG = 88.0
"""A calibrated dip beyond this is a collapsed fit: the magnetic field is nowhere on Earth
steeper than about 87 degrees outside the magnetic poles, where nobody calibrates."""

DIP_MISMATCH_DEG = 5.0
"""Calibrated dip against the geomagnetic model's, beyond which the site or the calibration is
off: the model is good to well under a degree away from local anomalies, and a good calibration's
dip to about one."""

FIELD_STRENGTH = 0.05
"""Relative deviation of a shot's calibrated |M| from the median beyond which it is anomalous:
a good calibration holds |M| within 1-2% (real sets here: under 3%); iron nearby changes it by
more."""

FIELD_ANGLE_DEG = 3.0
"""Deviation of a shot's calibrated G-M angle from the median beyond which it is anomalous:
good calibrations hold it within about 1 degree (real sets here: under 2)."""

FIELD_SHOTS = 3
"""Anomalous shots needed for ``field-anomaly``: one or two wild shots are outliers (ml names and
down-weights them); iron near the site disturbs several."""

UNCONVERGED_ERROR_DEG = 1.0
"""Mean error (TopoDroid's average error) above which a fit that did not converge is bad: a
good calibration's shots agree within about half a degree, and a fit stopped at its iteration
limit with over a degree left has not found the instrument's calibration (SAP's ``ab.json``:
5.7° and 1.4°, where TopoDroid's and ml's limits stopped it)."""

MIN_GROUPS = 8
"""Roll groups (two or more shots) below which the calibration rests on too few directions: with
fewer, one bad group tips the fit and leaving one group out says little. The standard design
has 14."""


def fit_reasons(coefficients: Mapping[str, Any] | Coefficients, dip_deg: float, converged: bool,
                iterations: int | None = None, mean_error_deg: float | None = None
                ) -> list[Reason]:
    """The reasons that come from a fit alone (its coefficients, dip, convergence and mean
    error, TopoDroid's average error).

    ``coefficients`` gives ``aG bG aM bM nL`` by name, as a result's coefficients or a dict do.
    ``auto`` uses these to pass over a candidate that is bad.
    """
    out: list[Reason] = []
    arrays = {k: np.asarray(coefficients[k], dtype=np.float64) for k in
              ("aG", "bG", "aM", "bM", "nL")}
    if not all(np.all(np.isfinite(a)) for a in arrays.values()) or not math.isfinite(dip_deg):
        bad = [k for k, a in arrays.items() if not np.all(np.isfinite(a))] or ["dip"]
        return [Reason("non-finite", "bad",
                       f"The fit produced a coefficient that is not a number ({', '.join(bad)}): "
                       "the shots cannot be calibrated as they are. Check them for damaged "
                       "readings and take the calibration again.")]
    a_g, a_m = arrays["aG"], arrays["aM"]
    cond = max(float(np.linalg.cond(a_g)), float(np.linalg.cond(a_m)))
    if cond > SINGULAR_CONDITION:
        out.append(Reason("degenerate-fit", "bad",
                          "A fitted sensor matrix is near singular: the fit collapsed onto a "
                          "trivial answer, and its small error means nothing. The readings do "
                          "not look like a calibration; check the file and take the shots again.",
                          cond, SINGULAR_CONDITION))
    if abs(dip_deg) > DIP_LIMIT_DEG:
        out.append(Reason("degenerate-fit", "bad",
                          f"The calibrated dip is {dip_deg:.1f}°: the fit made the magnetic field "
                          "point straight down or up, which no calibration site has. The "
                          "calibration is worthless whatever its error; take the shots again.",
                          dip_deg, DIP_LIMIT_DEG))
    if cond <= SINGULAR_CONDITION:
        angle, det = frame_rotation_deg(a_g, a_m)
        if det < 0:
            out.append(Reason("mirrored-axes", "bad",
                              "The fitted G and M frames are mirror images of each other (their "
                              "matrices' determinants differ in sign): one raw axis of one sensor "
                              "is reversed or two are swapped.", -1.0, 0.0))
        elif angle > BAD_ROTATION_DEG:
            out.append(Reason("mirrored-axes", "bad",
                              f"The fit turned the G frame {angle:.0f}° against the M frame, so "
                              "that gravity came out upside down and the dip changed sign: one "
                              "raw axis of one sensor is reversed.", angle, BAD_ROTATION_DEG))
    if not converged:
        it = f" after {iterations} iterations" if iterations is not None else ""
        if mean_error_deg is not None and not mean_error_deg <= UNCONVERGED_ERROR_DEG:
            out.append(Reason("not-converged", "bad",
                              f"The fit did not converge{it}, and its shots still disagree by "
                              f"{mean_error_deg:.2f}° on average: the coefficients are not a "
                              "calibration but where the fit stopped, and every figure of it "
                              "means nothing. Look for bad shots or groups, or take the "
                              "calibration again.", mean_error_deg, UNCONVERGED_ERROR_DEG))
        else:
            out.append(Reason("not-converged", "doubtful",
                              f"The fit did not converge{it}: the coefficients may be far from "
                              "the best. Look for bad shots or groups, or take the calibration "
                              "again."))
    return out


def _field_reason(shots: Shots, result: CalibrationResult,
                  named: set[int] | frozenset[int] = frozenset()) -> Reason | None:
    """``outlier-shots`` or ``field-anomaly`` from single shots, those of groups already
    ``named`` by the group test aside."""
    use = (np.asarray(result.groups) > 0) & (np.asarray(shots.status) == 0)
    if not sane(result.coefficients.aG, result.coefficients.aM) or use.sum() < 8:
        return None
    gm = result.apply(shots.raw_f64[use])
    mag = np.linalg.norm(gm[:, 3:], axis=1)
    ang = gm_angle(gm)
    dev_m = np.abs(mag / _median(mag) - 1)
    dev_a = np.abs(ang - _median(ang))
    off = ((dev_m > FIELD_STRENGTH) | (dev_a > FIELD_ANGLE_DEG)) \
        & ~np.isin(np.flatnonzero(use), list(named))
    count = int(off.sum())
    if count == 0:
        return None
    index = np.flatnonzero(use)[off]
    numbers = (index + 1).tolist()
    shown = ", ".join(map(str, numbers[:8])) + (" ..." if len(numbers) > 8 else "")
    if count < FIELD_SHOTS:
        if set(index.tolist()) <= set(() if result.ml is None else result.ml.outliers):
            return None  # the fit has named and down-weighted them already
        return Reason("outlier-shots", "doubtful",
                      f"Shot{'s' if count > 1 else ''} {shown} see{'' if count > 1 else 's'} a "
                      f"magnetic field whose strength or angle to gravity is far off the rest "
                      f"(over {FIELD_STRENGTH:.0%} or {FIELD_ANGLE_DEG:.0f}°), and the fit took "
                      "them at full weight. Delete them, or compute with --algorithm ml, which "
                      "names and down-weights such shots.", float(count), 1.0)
    return Reason("field-anomaly", "doubtful",
                  f"{count} shots ({shown}) see a magnetic field whose strength or angle to "
                  f"gravity is far off the rest (over {FIELD_STRENGTH:.0%} or "
                  f"{FIELD_ANGLE_DEG:.0f}°): iron or a current near the calibration site. "
                  "Move away from metal (car, rails, reinforced concrete, headlamp batteries) "
                  "and take those shots again.", float(count), float(FIELD_SHOTS))


def judge(shots: Shots, result: CalibrationResult, *, expected_dip: float | None = None,
          fixes: bool = True, left_out: Sequence[GroupField] = (), changed: str = "",
          nonlinear: tuple[bool | None, str] = (None, "no instrument given")) -> Verdict:
    """The verdict on a calibration result of these shots.

    Parameters
    ----------
    shots : Shots
        The shots the result was computed from (sensor set 1, or the result's sensor set).
    result : CalibrationResult
        The result.
    expected_dip : float, optional
        The site's dip from a geomagnetic model, degrees: adds ``dip-mismatch``.
    fixes : bool
        Name the ``--axes`` changes that would unmirror mirrored frames (a dozen quick linear
        fits; only run when the frames are mirrored).
    left_out, changed : optional
        The groups :func:`distoxcal.calibrate` left out of the fit for their field
        (:mod:`distoxcal.verdict_field`), and what leaving them out changed, in words.
    nonlinear : (bool or None, str)
        Whether the instrument accepts non-linear terms (None: no instrument given) and why,
        for ``model-too-simple``'s way out.

    """
    raw2 = shots.raw2_f64
    both = None if raw2 is None else (shots.raw_f64, raw2)
    if result.sensor_set == 2 and shots.raw2 is not None:
        shots = shots.replace(raw=shots.raw2, raw2=None)
    groups = np.asarray(result.groups)
    reasons = fit_reasons(result.coefficients, float(result.figures.dip_deg),
                          bool(result.converged), int(result.iterations),
                          result.figures.delta_deg)
    fatal = any(r.code in ("non-finite", "degenerate-fit") for r in reasons)
    mirrored = [r for r in reasons if r.code == "mirrored-axes"]
    # The design is judged from the raw orientations (raw axes are the device's within some
    # degrees: plenty for a design) and, where the fit converged and is sound, from the
    # calibrated ones too; the worse of the two counts, so that a fit that wandered cannot make a
    # design look better (nor one that stopped half-way worse).
    design = design_bound(shots, groups, None)
    if not (fatal or mirrored) and result.converged:
        calibrated = design_bound(shots, groups, result)
        if not calibrated.ratio <= design.ratio:
            design = calibrated
    if mirrored and design.ratio > DESIGN_BAD:
        # A fit of shots that do not pin it down wanders anywhere, mirrored frames included:
        # that is the design's fault, which ``underdetermined`` says; the raw test below stands.
        reasons = [r for r in reasons if r.code != "mirrored-axes"]
        mirrored = []
    use = (groups > 0) & (np.asarray(shots.status) == 0)
    # The raw tests need no fit: they run even where the fit collapsed (a collapse is often what
    # mirrored frames leave), not where the readings themselves are not numbers.
    finite = bool(np.all(np.isfinite(shots.raw_f64)))
    agree = turn_agreement(shots.raw_f64, np.where(use, groups, 0)) if finite else None
    steady = angle_consistency(shots.raw_f64[use]) if finite else None
    raw_reason = None
    if agree is not None and agree < MIRROR_LIMIT:
        raw_reason = Reason("mirrored-axes", "bad",
                            f"Within each group G and M turn in opposite senses (agreement "
                            f"{agree:+.2f}; a sound instrument gives +1): the raw G and M frames "
                            "are mirror images, one raw axis of one sensor is reversed or two "
                            "are swapped.", agree, MIRROR_LIMIT)
    elif steady is not None and steady > ANGLE_LIMIT:
        raw_reason = Reason("mirrored-axes", "bad",
                            "The angle between raw G and raw M wanders from shot to shot, and "
                            f"holds {steady:.1f} times steadier with one axis of one sensor "
                            "reversed or two swapped: the raw G and M frames are mirror images.",
                            steady, ANGLE_LIMIT)
    if raw_reason is not None:
        reasons = [r for r in reasons if r.code != "mirrored-axes"]
        mirrored = [raw_reason]
        reasons.append(raw_reason)
    if mirrored:
        advice = (" Directions can then be tens of degrees wrong even where the error looks "
                  "small, and calibration shots cannot tell which sensor is reversed, so "
                  "azimuths may run backwards. Do not write this calibration.")
        names = axis_fixes(shots, np.where(use, groups, 0)) if fixes else []
        option = "--axes2" if result.sensor_set == 2 else "--axes"
        if names:
            advice += (" Compute it again with " + " or ".join(f"{option} {n}" for n in names[:2])
                       + " and check the results against a few surveyed directions (distoxcal "
                       "check-targets) to tell which is right.")
        else:
            advice += f" Check the instrument's axis map ({option}) and its wiring."
        reasons = [Reason(r.code, r.level, r.text + advice, r.value, r.limit)
                   if r.code == "mirrored-axes" else r for r in reasons]
    if design.ratio > DESIGN_DOUBTFUL:
        from distoxcal import _core

        try:
            cov, _ = _core.coverage(shots.raw_f64, groups, shots.status, "raw")
            cov_txt = f", with {cov:.0f}% of the directions covered"
        except Exception:  # coverage is a comment here, never a failure
            cov_txt = ""
        level = "bad" if design.ratio > DESIGN_BAD else "doubtful"
        how = ("cannot determine some coefficients at all" if not math.isfinite(design.ratio)
               else f"leave directions {design.ratio:.1f} times as uncertain as the standard "
               "14 directions x 4 rolls at the same noise")
        reasons.append(Reason(
            "underdetermined", level,
            f"The shots {how}{cov_txt}: whatever the error says, the calibration is poorly "
            "pinned down. Take the standard set: 14 directions (4 level, 4 up and 4 down at "
            "45°, straight up and straight down), each at 4 rolls a quarter turn apart.",
            design.ratio, DESIGN_BAD if level == "bad" else DESIGN_DOUBTFUL))
    counted = groups[(groups > 0) & (np.asarray(shots.status) == 0)]
    _, sizes = np.unique(counted, return_counts=True)
    n_groups = int(np.sum(sizes >= 2))
    if n_groups < MIN_GROUPS:
        reasons.append(Reason(
            "few-groups", "doubtful",
            f"Only {n_groups} groups of two or more shots: one bad group can tip the fit and "
            f"checking each group against the others says little. Take at least {MIN_GROUPS} "
            "directions, each at several rolls (the standard set has 14).",
            float(n_groups), float(MIN_GROUPS)))
    sat = np.asarray(result.saturated)
    if sat.any():
        idx = (np.flatnonzero(sat) + 1).tolist()
        reasons.append(Reason(
            "saturated", "doubtful",
            f"Shots {', '.join(map(str, idx[:8]))} have a reading at the sensor's limit: their "
            "value is clipped and wrong. Delete them or take them again away from magnetic "
            "disturbances.", float(len(idx)), 0.0))
    if left_out:
        reasons.append(field_reason(left_out, left_out=True, changed=changed))
    if not fatal and not mirrored:
        named = group_fields(shots.raw_f64, groups, shots.status,
                             nonlinear=bool(result.settings.get("nonlinear")))
        if named:
            reasons.append(field_reason(
                named, left_out=False, suggest=result.choice is None and result.algorithm != "ml"))
        near_iron = {i for x in named for i in x.shots}
        # A design that does not pin the linear calibration down pins three more terms less:
        # the model is then not what is judged (underdetermined says why).
        if not result.settings.get("nonlinear") and design.ratio <= DESIGN_DOUBTFUL:
            clean = np.where(np.isin(groups, [x.group for x in named]), 0, groups)
            test = nonlinearity(shots.raw_f64, clean, shots.status)
            if test is not None and test.too_simple:
                reasons.append(model_reason(test, *nonlinear))
        shot_reason = _field_reason(shots, result, near_iron)
        if shot_reason is not None:
            reasons.append(shot_reason)
    if both is not None and not fatal and not mirrored:
        sets = sensor_sets_reason(*both, groups, shots.status,
                                  nonlinear=bool(result.settings.get("nonlinear")))
        if sets is not None:
            reasons.append(sets)
    if expected_dip is not None and not fatal and math.isfinite(result.figures.dip_deg):
        diff = abs(float(result.figures.dip_deg) - float(expected_dip))
        if diff > DIP_MISMATCH_DEG:
            reasons.append(Reason(
                "dip-mismatch", "doubtful",
                f"The calibrated dip {result.figures.dip_deg:.1f}° is {diff:.1f}° from the site's "
                f"{expected_dip:.1f}°: the calibration or the site is off. Check the site and "
                "the date, then look for iron near where the shots were taken.",
                diff, DIP_MISMATCH_DEG))
    return Verdict.of(reasons, design.ratio, design)

