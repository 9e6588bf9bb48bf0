"""The guided session's checks judge again, together, the shots named one at a time: a shot
named while a worse fault still dragged the fit is cleared; the fault stays named."""

from __future__ import annotations

import numpy as np
import pytest

from distoxcal.device.sim.caver import Caver, Mistake
from distoxcal.guidance.checks import rejudged, worst_shot
from distoxcal.guidance.fitting import quick_refit
from distoxcal.guidance.values import Problem


def _named(code: str, n: int) -> Problem:
    return Problem(code, (n,), f"shot {n}", 1.0, 0.5)


@pytest.mark.parametrize("seed", [1, 2, 3, 4])
def test_a_clean_shot_named_beside_a_fault_is_cleared_and_the_fault_kept(seed: int) -> None:
    # A careful caver's 28 shots (seven groups of the design, taken by itself), shot 10 turned
    # 3 deg in its G-M angle (iron near). Named in either order beside any clean shot, the
    # clean one is cleared and the fault kept: the truth is the caver's own record.
    caver = Caver(seed, mistakes=[Mistake("iron-angle", 10, 3.0)])
    raw = np.array([caver.take()[0] for _ in range(28)], dtype=np.float64)
    groups = np.repeat(np.arange(1, 8), 4)
    numbers = list(range(1, 29))
    fault = 9
    assert [t.number for t in caver.made] == [10]
    # the fault alone is named by the checks, as the session would first name it
    c = quick_refit(raw, groups, set())
    assert c is not None
    first = worst_shot(raw, c.apply(raw), groups, numbers, set())
    assert first is not None and first[0] == fault and first[1].code == "iron-angle"
    for clean in (0, 13, 22, 27):
        for order in ([clean, fault], [fault, clean]):
            problems = [_named("iron-angle", numbers[i]) for i in order]
            kept, named = rejudged(raw, groups, numbers, order, problems)
            assert kept == [fault], (clean, order)
            assert named[0].code == "iron-angle" and abs(named[0].value) > named[0].limit


def test_a_single_named_shot_is_left_as_named() -> None:
    caver = Caver(5)
    raw = np.array([caver.take()[0] for _ in range(20)], dtype=np.float64)
    p = _named("moved", 3)
    assert rejudged(raw, np.repeat(np.arange(1, 6), 4), list(range(1, 21)), [2], [p]) == (
        [2], [p])


def test_the_quick_fit_with_the_instrument_s_non_linear_terms_judges_the_dip_nearer_the_truth(
) -> None:
    # DistoX2s whose sensors have Heeb's non-linear terms (sd 0.01 per axis, as real sets fit
    # up to about 0.009), 56 shots of the design each: the quick fit that judges each shot's
    # G-M angle, with the terms the instrument accepts, leaves that angle nearer the truth's
    # than Heeb's linear fit does, in every one of ten instruments (the linear fit keeps the
    # non-linearity in the dip, orientation by orientation).
    from distoxcal.fields import gm_angle
    from distoxcal.sim_truth import _truth

    errors = []
    for seed in range(10, 20):
        truth = _truth(np.random.default_rng(30_000 + seed), 0.01)
        caver = Caver(seed, truth=truth)
        raw = np.array([caver.take()[0] for _ in range(56)], dtype=np.float64)
        groups = np.repeat(np.arange(1, 15), 4)
        true = gm_angle(truth.fields(raw))
        true -= np.median(true)
        row = []
        for nonlinear in (False, True):
            c = quick_refit(raw, groups, set(), nonlinear)
            assert c is not None
            a = gm_angle(c.apply(raw))
            row.append(float(np.sqrt(np.mean((a - np.median(a) - true) ** 2))))
        errors.append(row)
    e = np.array(errors)
    assert np.all(e[:, 1] < e[:, 0]), e
    assert e[:, 1].mean() < 0.9 * e[:, 0].mean(), e


def test_a_shot_judged_again_after_its_window_is_named_only_well_over_its_limit() -> None:
    # A fault just over its limit is named while its shot is fresh; judged again only because
    # the update before named another shot (its own window closed), it must lie REOPEN_K
    # times over; one far over is still named.
    from distoxcal.guidance.checks import REOPEN_K

    def judged(seed: int, size: float, reopened: bool) -> tuple[int, Problem] | None:
        caver = Caver(seed, mistakes=[Mistake("iron-angle", 10, size)])
        raw = np.array([caver.take()[0] for _ in range(28)], dtype=np.float64)
        groups = np.repeat(np.arange(1, 8), 4)
        c = quick_refit(raw, groups, set())
        assert c is not None
        mask = np.zeros(28, dtype=bool)
        mask[9] = reopened
        return worst_shot(raw, c.apply(raw), groups, list(range(1, 29)), set(), reopened=mask)

    def ratio(w: tuple[int, Problem] | None) -> float:
        return 0.0 if w is None or w[0] != 9 else abs(w[1].value) / w[1].limit

    ratios = {seed: ratio(judged(seed, 1.0, False)) for seed in range(1, 31)}
    near = [s for s, r in ratios.items() if 1.02 < r < 0.95 * REOPEN_K]
    assert len(near) >= 2, ratios
    for seed in near[:2]:
        assert judged(seed, 1.0, True) is None
        assert ratio(judged(seed, 3.0, False)) > 1.1 * REOPEN_K
        w = judged(seed, 3.0, True)
        assert w is not None and w[0] == 9 and w[1].code == "iron-angle"
