"""The stop rule of a guided session: when the shots are enough."""

from __future__ import annotations

from distoxcal.guidance.fitting import FIT_FROM
from distoxcal.guidance.values import FitStatus, GroupStatus, StopStatus

__all__ = ["MIN_CONSISTENT_GROUPS", "stop_status"]

MIN_CONSISTENT_GROUPS = 6
"""Complete groups (a shot at each of the 4 rolls) with no problem named that the stop rule
asks for: fewer, and the check of every group against the others rests on too little."""


def stop_status(fit: FitStatus | None, groups: tuple[GroupStatus, ...], target: float,
                n_shots: int) -> StopStatus:
    """The stop rule for a running fit, the groups and a target (degrees), with ``n_shots``
    kept."""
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
        need.append(f"the worst direction's bound is {fit.bound_worst_deg:.2f} deg, above "
                    f"the target {target:g}")
    elif not bound_ok:
        need.append(f"the RMS error may still be {fit.bound_rms95_deg:.2f} deg (19 times "
                    f"in 20), above the target {target:g}")
    if not groups_ok:
        need.append(f"{good} of {MIN_CONSISTENT_GROUPS} complete consistent groups")
    if fit is not None and not verdict_ok:
        need.append(f"the verdict is {fit.verdict.level} ("
                    + ", ".join(fit.verdict.codes) + ")")
    ready = bound_ok and groups_ok and verdict_ok
    text = ("enough: the worst direction and the RMS error (19 times in 20) are within "
            f"the target, {good} groups are complete and consistent, and the verdict is good"
            if ready else "not yet: " + "; ".join(need))
    return StopStatus(ready, bound_ok, groups_ok, verdict_ok, good, text)
