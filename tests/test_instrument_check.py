"""The instrument check: its basis, its test and its verdict, against simulated instruments
whose truth is known and scipy's distributions."""

import json
import math
import warnings

import numpy as np
import pytest
from scipy import stats

import distoxcal
from distoxcal.check_basis import CheckBasis, check_basis
from distoxcal.check_stats import (
    chi2_quantile,
    chi2_sf,
    chi2_sf_many,
    f_quantile,
    f_sf,
    pointing_posterior,
)
from distoxcal.errors import OptionError
from distoxcal.instrument_check import (
    CHECK_LEVELS,
    MEANINGS,
    TEST,
    CheckAngles,
    CheckResult,
    judge_check,
)
from distoxcal.sim_change import change_for_size
from distoxcal.sim_check import simulate_check

# Seeds the rules were never tuned on (they were built on 1000-1199 and 2000-2199).
SEEDS = range(5000, 5020)


def _calibrated(seed, point, **kw):
    sim = distoxcal.simulate(seed=seed, point=point, **kw)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = distoxcal.calibrate(sim.shots, crossval=False)
    return sim, check_basis(r, sim.shots)


@pytest.fixture(scope="module")
def instruments():
    """Twenty simulated calibrations at 0.3 deg of pointing, with their bases."""
    return [_calibrated(seed, 0.3) for seed in SEEDS]


# -- the distributions, against scipy ------------------------------------------------------
@pytest.mark.parametrize("d1", [1, 2, 3, 7, 12, 16])
@pytest.mark.parametrize("d2", [4, 30, 63, 500, math.inf])
def test_quantiles_and_tails_match_scipy(d1, d2):
    for q in (0.5, 0.95, 0.99, 0.995, 0.9999):
        want = stats.chi2.ppf(q, d1) / d1 if math.isinf(d2) else stats.f.ppf(q, d1, d2)
        assert f_quantile(q, d1, d2) == pytest.approx(want, rel=1e-9)
        x = want * 1.3
        tail = stats.chi2.sf(x * d1, d1) if math.isinf(d2) else stats.f.sf(x, d1, d2)
        assert f_sf(x, d1, d2) == pytest.approx(tail, rel=1e-9)
    assert chi2_quantile(0.99, d1) == pytest.approx(stats.chi2.ppf(0.99, d1), rel=1e-9)
    x = np.array([0.0, 0.5, 3.0, 20.0, 90.0])
    assert chi2_sf_many(x, d1) == pytest.approx(stats.chi2.sf(x, d1), rel=1e-9, abs=1e-300)
    assert chi2_sf(1e4, d1) == 0.0 or chi2_sf(1e4, d1) < 1e-300


def test_posterior_over_the_pointing_gives_back_the_f_test():
    # No noise in the spread the pointing was measured from: the predictive chance of a
    # statistic is the F test's.
    nu, k, spread = 40, 12, 1.3
    grid, w = pointing_posterior(spread, 0.0, 1.0, nu, points=400)
    for f in (1.0, 2.0, 3.0):
        p = float(np.sum(w * chi2_sf_many(f * k * spread / np.maximum(grid, 1e-300), k)))
        assert p == pytest.approx(stats.f.sf(f, k, nu), rel=1e-3)


# -- the basis, against the simulation's truth ----------------------------------------------
def test_basis_measures_the_noise_and_the_pointing_the_simulation_drew(instruments):
    sg = np.mean([b.sigma_g_unit for _, b in instruments])
    sm = np.mean([b.sigma_m_unit for _, b in instruments])
    # 40 counts on G (1.72 / 24000 of a unit field a count) and on M (1.28 s / 24000).
    assert sg == pytest.approx(40 * 1.72 / 24000, rel=0.1)
    assert sm == pytest.approx(40 * 1.28 / 24000, rel=0.15)
    p = math.sqrt(np.mean([b.pointing_deg ** 2 for _, b in instruments]))
    assert p == pytest.approx(0.3, rel=0.2)
    for _, b in instruments:
        assert b.determined and b.why is None and b.cov.shape == (24, 24)
        assert 10 < b.pointing_dof < 200 and 0.05 < b.bound_rms_deg < 0.4


def test_basis_round_trips_as_json(instruments):
    b = instruments[0][1]
    again = CheckBasis.from_dict(json.loads(json.dumps(b.to_dict())))
    assert again == b and np.array_equal(again.cov, b.cov)


def test_basis_without_a_bound_gives_doubtful():
    # All shots level: the calibration is not pinned down (design far beyond the standard's).
    sim, b = _calibrated(1, 0.3, clino_span=0)
    assert not b.determined and "not determined" in b.why
    res = judge_check(simulate_check(sim.truth, rng=1, point=0.3).checks, b)
    assert res.level == "doubtful" and "no-bound" in res.codes
    from distoxcal.check_judge import FIGURES

    assert set(FIGURES) <= set(res.figures) and res.figures["score_deg"] > 0


# -- the verdict -----------------------------------------------------------------------------
def test_unchanged_instruments_pass_at_the_nominal_rate(instruments):
    levels, p_roll = [], []
    for k, (sim, b) in enumerate(instruments):
        rng = np.random.default_rng(100 + k)
        for _ in range(10):
            res = judge_check(simulate_check(sim.truth, rng=rng, point=0.3).checks, b)
            levels.append(res.level)
            p_roll.append(res.figures["roll_spread_p"])
    fails = levels.count("fail")
    # 1% nominal over 200 checks: 2 expected, 8 is beyond the binomial's 99.9% at 1.5%.
    assert fails <= 8
    assert levels.count("pass") >= 180
    # The chance of the roll spread is about uniform on unchanged instruments.
    assert 0.04 < np.mean(np.array(p_roll) < 0.1) < 0.2


@pytest.mark.parametrize("kind,sensor", [("hard-iron", "magnetometer"),
                                          ("soft-iron", "magnetometer"),
                                          ("knock", "accelerometer"), ("laser", "laser")])
def test_a_known_change_fails_and_names_its_sensor(instruments, kind, sensor):
    sim, b = instruments[3]
    change = change_for_size(kind, 2.0, sim.truth, rng=7)
    named = []
    for seed in range(3):
        res = judge_check(simulate_check(sim.truth, rng=seed, point=0.3, change=change).checks,
                          b)
        assert res.level == "fail"
        assert {"roll-spread", "fore-back"} & set(res.codes)
        named.append(res.sensor)
    assert named.count(sensor) >= 2


def test_a_battery_along_y_fails_with_the_field_naming_the_magnetometer(instruments):
    sim, b = instruments[5]
    change = change_for_size("hard-iron", 1.0, sim.truth, axis=(0.0, 1.0, 0.0))
    res = judge_check(simulate_check(sim.truth, rng=2, point=0.3, change=change).checks, b)
    assert res.level == "fail" and res.sensor == "magnetometer"
    assert res.codes == ("roll-spread",)
    # This leg's directions hardly move, but the field's strength changes from roll to roll.
    assert "field's strength varies" in res.reasons[0].text
    assert res.figures["m_spread_ratio"] > 3 and res.figures["field_spread_p"] < 1e-6


def test_pointing_given_is_used_and_more_of_it_forgives_more(instruments):
    sim, b = instruments[0]
    checks = simulate_check(sim.truth, rng=4, point=0.3).checks
    small = judge_check(checks, b, pointing_deg=0.1)
    large = judge_check(checks, b, pointing_deg=0.6)
    assert small.pointing_deg == 0.1 and large.pointing_deg == 0.6
    assert large.figures["roll_spread_p"] > small.figures["roll_spread_p"]
    assert large.figures["predicted_deg"] > small.figures["predicted_deg"]
    assert math.isinf(large.figures["pointing_dof"])


def test_field_alone_is_doubtful(instruments):
    # A new site: the field 4% stronger and the dip 3 degrees steeper for every shot, the
    # directions as good as ever.
    sim, b = instruments[1]
    from dataclasses import replace

    site = replace(sim.truth, dip=sim.truth.dip + 3.0)
    checks = simulate_check(site, rng=3, point=0.3).checks
    res = judge_check(checks, b)
    assert res.level == "doubtful" and res.codes == ("field-anomaly",)
    assert res.sensor is None and res.figures["dip_change_deg"] == pytest.approx(3.0, abs=0.5)


def test_angles_only_cannot_test_the_field(instruments):
    sim, b = instruments[2]
    c = simulate_check(sim.truth, rng=5, point=0.3)
    r = distoxcal.calibrate(sim.shots, crossval=False)
    ang = r.angles(c.checks.shots.raw_f64)
    res = judge_check(CheckAngles(ang[:, 0], ang[:, 1], ang[:, 2], c.checks.legs,
                                  c.checks.back), b)
    assert "angles-only" in res.codes and not res.raw
    assert res.figures["m_norm_ratio"] is None
    raw = judge_check(c.checks, b)
    # The same shots: the same directions, so about the same score.
    assert res.figures["score_deg"] == pytest.approx(raw.figures["score_deg"], rel=0.02)


def test_one_shot_a_leg_is_too_few(instruments):
    sim, b = instruments[0]
    res = judge_check(simulate_check(sim.truth, rng=1, point=0.3,
                                     protocol_spec="F1,F1").checks, b)
    assert res.level == "doubtful" and "few-shots" in res.codes


def test_result_round_trips_and_its_text_says_what_each_reason_means(instruments):
    sim, b = instruments[4]
    change = change_for_size("hard-iron", 2.0, sim.truth, axis=(0.0, 1.0, 0.0))
    res = judge_check(simulate_check(sim.truth, rng=1, point=0.3, change=change).checks, b)
    assert res.level in CHECK_LEVELS and res.test == TEST
    again = CheckResult.from_dict(json.loads(json.dumps(res.to_dict())))
    assert again.to_dict() == res.to_dict() and again.reasons == res.reasons
    text = " ".join(res.text().split())
    assert text.startswith("Check: FAIL")
    for code in res.codes:
        assert " ".join(MEANINGS[code].split()) in text
    assert "magnetometer" in text and res.protocol == "fore-back"


def test_bad_options_name_the_value(instruments):
    _, b = instruments[0]
    sim = instruments[0][0]
    checks = simulate_check(sim.truth, rng=1).checks
    with pytest.raises(OptionError) as e:
        judge_check(checks, b, alpha=1.5)
    assert e.value.option == "alpha"
    with pytest.raises(OptionError) as e:
        judge_check(checks, b, pointing_deg=-1)
    assert e.value.option == "pointing_deg"
    with pytest.raises(OptionError):
        judge_check(checks, b, protocol="X9")
