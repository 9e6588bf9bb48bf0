"""The stop rule of a guided session: when the shots are enough, the one rule for it.

Enough is four things at once: the bound (the RMS direction error over all directions within
the target 19 times in 20, and the error expected in the worst-determined direction within it
too), 6 complete groups with no shot named, a good verdict, and TopoDroid's angle coverage of
95% (:data:`distoxcal.coverage.WARN_BELOW`, the figure a write warns under). The bound alone
carries the geometry only as far as the model fitted is the instrument's: over simulated cavers
whose instrument has non-linear terms of sd 0.01 (the running fit then had none), stopping on the
bound alone left the true error within the target in 70% of sessions, and the coverage asked
too in 85%, for some 15 shots more (BENCHMARKS.md, "One rule for enough"). So the coverage is
asked, and a session that stops with "enough" never meets a coverage warning at the write.
"""

from __future__ import annotations

from distoxcal.coverage import WARN_BELOW
from distoxcal.guidance.fitting import FIT_FROM
from distoxcal.guidance.values import FitStatus, GroupStatus, StopStatus
from distoxcal.guidance.words import coverage_words, enough_words

__all__ = ["MIN_CONSISTENT_GROUPS", "stop_status"]

MIN_CONSISTENT_GROUPS = 6
"""Complete groups (a shot at each of the 4 rolls) with no problem named that the stop rule
asks for: fewer, and the check of every group against the others rests on too little."""


def stop_status(fit: FitStatus | None, groups: tuple[GroupStatus, ...], target: float,
                n_shots: int, coverage: float | None = None) -> StopStatus:
    """The stop rule for a running fit, the groups, a target (degrees) and the kept shots'
    angle coverage (percent), with ``n_shots`` kept."""
    good = sum(1 for g in groups if g.complete and g.consistent)
    groups_ok = good >= MIN_CONSISTENT_GROUPS
    bound_ok = fit is not None and fit.bound_worst_deg <= target \
        and fit.bound_rms95_deg <= target
    verdict_ok = fit is not None and fit.verdict.level == "good"
    need = []
    if fit is None:
        need.append(f"the running calibration starts at {FIT_FROM} shots" + (
            ", a named shot left out of them" if n_shots >= FIT_FROM else ""))
    elif fit.bound_worst_deg > target:
        need.append(f"the error expected in the worst-determined direction is "
                    f"{fit.bound_worst_deg:.2f} deg, above the target {target:g}")
    elif not bound_ok:
        need.append(f"the RMS error over all directions may still be "
                    f"{fit.bound_rms95_deg:.2f} deg (19 calibrations in 20 stay within it), "
                    f"above the target {target:g}")
    if not groups_ok:
        need.append(f"{good} of {MIN_CONSISTENT_GROUPS} complete consistent groups")
    if fit is not None and not verdict_ok:
        need.append(f"the verdict is {fit.verdict.level} ("
                    + ", ".join(fit.verdict.codes) + ")")
    coverage_ok = coverage is not None and coverage >= WARN_BELOW
    if coverage is not None and not coverage_ok:
        need.append(coverage_words(coverage))
    ready = bound_ok and groups_ok and verdict_ok and coverage_ok
    text = enough_words(target, good, coverage) if ready and coverage is not None \
        else "not yet: " + "; ".join(need)
    return StopStatus(ready, bound_ok, groups_ok, verdict_ok, good, text, coverage_ok,
                      coverage)
