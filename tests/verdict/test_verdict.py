"""The verdict: real sets are good and clear of every limit, broken ones are judged right.

The simulated sets use seeds of this file's own (4100 on), never those of the benchmark.
"""

from __future__ import annotations

import importlib
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import distoxcal
from distoxcal.result import CalibrationResult
from distoxcal.simulate import AXES, simulate
from distoxcal.verdict import (
    ANGLE_LIMIT,
    BAD_ROTATION_DEG,
    DESIGN_DOUBTFUL,
    FIELD_ANGLE_DEG,
    FIELD_SHOTS,
    FIELD_STRENGTH,
    SINGULAR_CONDITION,
    Verdict,
    angle_consistency,
    design_bound,
    frame_rotation_deg,
    judge,
    turn_agreement,
)

calibrate_module = importlib.import_module("distoxcal.calibrate")
DATA = Path(__file__).parent.parent / "data"
EXT = DATA / "external"
GOOD = [DATA / "real/distox2-a.csv", DATA / "real/distox2-b.csv",
        *sorted((DATA / "synthetic").glob("*/calib.csv")),
        EXT / "topolinux-log-2012/tl2012-a.csv", EXT / "topolinux-log-2012/tl2012-b.csv",
        EXT / "ponycal-lwb-rr1/LWB-RR1-gyflip.csv"]
ALGORITHMS = ("auto", "linear", "ml")


def _calibrate(shots: Any, algorithm: str, **kw: Any) -> CalibrationResult:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return distoxcal.calibrate(shots, algorithm=algorithm, **kw)


LINEAR_GOOD = [p for p in GOOD if p.parent.name != "nonlinear"]


@pytest.mark.parametrize("path", LINEAR_GOOD, ids=lambda p: f"{p.parent.name}/{p.name}")
@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_real_and_clean_sets_are_good(path: Path, algorithm: str) -> None:
    r = _calibrate(path, algorithm)
    assert r.verdict is not None
    if path.parent.name == "outliers" and r.algorithm == "linear":
        # Its two planted outliers at full weight: doubtful, naming them (1-based).
        assert r.verdict.level == "doubtful" and r.verdict.codes == ("outlier-shots",)
        assert "Shots 3, 35 " in r.verdict.reasons[0].text
        return
    assert r.verdict.level == "good", r.verdict.text()


@pytest.mark.parametrize("path", GOOD, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_real_sets_stay_clear_of_the_limits(path: Path) -> None:
    """Each limit with the margin the module's docs claim, on every good set."""
    shots = distoxcal.load(path)
    r = _calibrate(shots, "linear")
    assert turn_agreement(shots.raw_f64, r.groups) > 0.99
    assert angle_consistency(shots.raw_f64) < 0.4 < ANGLE_LIMIT
    angle, det = frame_rotation_deg(r.coefficients.aG, r.coefficients.aM)
    assert det > 0 and angle < 3.0 < BAD_ROTATION_DEG
    assert np.linalg.det(r.coefficients.aG) > 0 and np.linalg.det(r.coefficients.aM) > 0
    c = r.coefficients
    assert max(np.linalg.cond(c.aG), np.linalg.cond(c.aM)) < 1.2 < SINGULAR_CONDITION
    assert design_bound(shots, r.groups, r).ratio < 1.25 < DESIGN_DOUBTFUL
    assert design_bound(shots, r.groups).ratio < 1.25
    gm = r.apply(shots.raw_f64[r.groups > 0])
    mag = np.linalg.norm(gm[:, 3:], axis=1)
    ang = np.degrees(np.arccos(np.sum(gm[:, :3] * gm[:, 3:], axis=1)
                               / np.linalg.norm(gm[:, :3], axis=1) / mag))
    off = (np.abs(mag / np.median(mag) - 1) > FIELD_STRENGTH) \
        | (np.abs(ang - np.median(ang)) > FIELD_ANGLE_DEG)
    # Only the outliers set's two planted outliers are off, and two are fewer than several.
    assert off.sum() <= (2 if path.parent.name == "outliers" else 0) < FIELD_SHOTS


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_ponycal_as_published_is_bad_with_mirrored_axes(algorithm: str) -> None:
    r = _calibrate(EXT / "ponycal-lwb-rr1/LWB-RR1.csv", algorithm)
    assert r.verdict is not None and r.verdict.level == "bad"
    reason = next(x for x in r.verdict.reasons if x.code == "mirrored-axes")
    # The two single-axis fixes: G_y (the right one, as the targets show) or M_y.
    assert "--axes gx,-gy,gz,mx,my,mz" in reason.text
    assert "--axes gx,gy,gz,mx,-my,mz" in reason.text


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_pufine_is_underdetermined(algorithm: str) -> None:
    r = _calibrate(EXT / "sap5-calibration-tests/pufine.csv", algorithm)
    assert r.verdict is not None and r.verdict.level != "good"
    assert "underdetermined" in r.verdict.codes


@pytest.mark.parametrize("name", ["pu", "will2", "will4"])
def test_sap_24_shot_layout_is_doubtful_by_its_design(name: str) -> None:
    """8 single shots and two groups of 8 rolls: twice the standard's uncertainty or a little
    more, and two groups. Doubtful, not bad: no limit was chosen to fit these files."""
    shots = distoxcal.load(EXT / f"sap5-calibration-tests/{name}.csv")
    r = _calibrate(shots, "ml")
    assert r.verdict is not None and r.verdict.level == "doubtful"
    assert {"underdetermined", "few-groups"} <= set(r.verdict.codes)
    assert 2.0 < design_bound(shots, r.groups, r).ratio < 2.5  # calibrated orientations
    assert 2.5 < design_bound(shots, r.groups).ratio < 4.5  # raw ones: the verdict's
    assert r.verdict.design_ratio == pytest.approx(design_bound(shots, r.groups).ratio)


@pytest.mark.parametrize("algorithm", ALGORITHMS)
def test_random_readings_are_a_degenerate_fit(algorithm: str) -> None:
    # Before the verdict these came out at about 0.01 degrees with a dip of -90, exit 0.
    r = _calibrate(DATA / "verdict/random-readings.csv", algorithm)
    assert r.verdict is not None and r.verdict.level == "bad"
    assert "degenerate-fit" in r.verdict.codes


MIRRORS = [{"flip": (a,)} for a in AXES] + [{"swap": ("mx", "my")}, {"swap": ("gx", "gz")},
                                            {"swap": ("gy", "gz")}]


@pytest.mark.parametrize("case", MIRRORS, ids=lambda c: "-".join(next(iter(c.values()))))
@pytest.mark.parametrize("seed", [4101, 4102])
def test_simulated_mirrored_sets_are_bad_whether_or_not_the_fit_compensated(
        case: dict[str, Any], seed: int) -> None:
    sim = simulate(seed, **case)
    for algorithm in ALGORITHMS:
        r = _calibrate(sim.shots, algorithm)
        assert r.verdict is not None and r.verdict.level == "bad", (algorithm, r.verdict)
        assert "mirrored-axes" in r.verdict.codes, (algorithm, r.verdict.codes)


@pytest.mark.parametrize("design", [{"roll_span": 120, "clino_span": 0},
                                    {"directions": 4, "clino_span": 0}],
                         ids=["third-of-a-turn-level", "four-level-directions"])
@pytest.mark.parametrize("seed", [4201, 4202, 4203])
def test_poorly_determined_designs_are_not_good(design: dict[str, Any], seed: int) -> None:
    sim = simulate(seed, **design)
    for algorithm in ALGORITHMS:
        r = _calibrate(sim.shots, algorithm)
        assert r.verdict is not None and r.verdict.level != "good"
        assert "underdetermined" in r.verdict.codes


def test_sixteen_shots_in_four_groups_are_judged_by_their_design() -> None:
    sim = simulate(4301, directions=4)
    assert len(sim.shots) == 16
    for algorithm in ALGORITHMS:
        r = _calibrate(sim.shots, algorithm)
        assert r.verdict is not None
        assert r.verdict.level == "doubtful" and "few-groups" in r.verdict.codes


def test_noisy_instrument_with_a_good_design_is_not_underdetermined() -> None:
    sim = simulate(4401, sigma_g=200, sigma_m=200)
    r = _calibrate(sim.shots, "linear")
    assert r.verdict is not None and "underdetermined" not in r.verdict.codes


def test_clean_simulated_sets_are_good_and_their_error_small() -> None:
    for seed in range(4501, 4506):
        sim = simulate(seed)
        r = _calibrate(sim.shots, "auto")
        assert r.verdict is not None and r.verdict.level == "good"
        assert sim.score(r.angles(sim.test_raw)) < 0.5


def test_dip_mismatch_only_with_a_known_site() -> None:
    sim = simulate(4601)
    r = _calibrate(sim.shots, "linear")
    assert "dip-mismatch" not in judge(sim.shots, r).codes
    assert "dip-mismatch" not in judge(sim.shots, r, expected_dip=sim.truth.dip + 1).codes
    v = judge(sim.shots, r, expected_dip=sim.truth.dip - 12)
    assert v.level == "doubtful" and v.codes == ("dip-mismatch",)


def test_field_anomaly_from_iron_near_several_shots() -> None:
    sim = simulate(4701)
    raw = sim.shots.raw.copy()
    raw[10:16, 3:] = (raw[10:16, 3:] * 1.15).astype(raw.dtype)
    shots = sim.shots.replace(raw=raw)
    r = _calibrate(shots, "ml")
    assert r.verdict is not None and "field-anomaly" in r.verdict.codes
    reason = next(x for x in r.verdict.reasons if x.code == "field-anomaly")
    # Shots 11 to 16 are most of groups 3 and 4: both are named, and left out by ml.
    assert "group 4 (shots 13, 14, 15, 16)" in reason.text
    assert "group 3 (shots 9, 10, 11, 12)" in reason.text and "left out" in reason.text


def test_verdict_round_trips_in_the_result_json() -> None:
    r = _calibrate(EXT / "ponycal-lwb-rr1/LWB-RR1.csv", "linear")
    d = json.loads(r.to_json())
    assert d["verdict"]["level"] == "bad"
    assert {"code", "level", "text", "value", "limit"} <= set(d["verdict"]["reasons"][0])
    back = CalibrationResult.from_json(r.to_json())
    assert back.verdict == r.verdict and back == r
    assert Verdict.from_dict(d["verdict"]) == r.verdict


def test_auto_never_chooses_a_bad_candidate(monkeypatch: pytest.MonkeyPatch) -> None:
    """With linear (the first candidate weighed, and auto's usual choice here) judged bad from
    its fit, auto takes ml."""
    real = calibrate_module.fit_reasons
    calls: list[int] = []

    def first_bad(*a: Any) -> Any:
        out = list(real(*a))
        if not calls:
            from distoxcal.verdict import Reason

            out.append(Reason("mirrored-axes", "bad", "test"))
        calls.append(1)
        return out

    assert _calibrate(DATA / "real/distox2-a.csv", "auto").algorithm == "linear"
    monkeypatch.setattr(calibrate_module, "fit_reasons", first_bad)
    r = _calibrate(DATA / "real/distox2-a.csv", "auto")
    assert r.algorithm == "ml"
    assert r.candidates is not None and r.candidates["linear"]["verdict"] == "bad"


def test_one_huge_group_is_judged_in_linear_memory() -> None:
    """20,000 shots in one group: comparing every pair would need 2e8 cross products (gigabytes);
    the turn test takes each shot with the next ones of its group."""
    from distoxcal.shots import Shots

    sim = simulate(4951, directions=200, rolls=100)
    shots = Shots.from_arrays(sim.shots.raw, groups=np.ones(len(sim.shots), dtype=np.int64))
    assert len(shots) == 20000
    agree = turn_agreement(shots.raw_f64, shots.groups)
    assert agree is not None and -1.0 <= agree <= 1.0


def test_a_mirrored_second_sensor_set_names_axes2() -> None:
    sim = simulate(5001, two_sensors=True)
    raw2 = sim.shots.raw2.copy()  # type: ignore[union-attr]
    raw2[:, 4] *= -1  # M_y of the second set reversed
    shots = sim.shots.replace(raw2=raw2)
    assert _calibrate(shots, "linear", sensor_set=1).verdict.level == "good"  # type: ignore[union-attr]
    r = _calibrate(shots, "linear", sensor_set=2)
    assert r.verdict is not None and r.verdict.level == "bad"
    assert "--axes2 gx,gy,gz,mx,-my,mz" in r.verdict.reasons[0].text


SAP_FILES = sorted([*(DATA / "real/sap/SAP6").glob("*.json"),
                    *(DATA / "real/sap/cal_data").glob("*.json")])


@pytest.mark.parametrize("path", SAP_FILES, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_sap_calibration_files_are_doubtful_by_their_layout_never_mirrored(path: Path) -> None:
    """SAP's 24-shot layout, from its own files: clear of every mirrored-axes test, doubtful for
    its design (2.3 to 4.3 times the standard's bound) and its two roll groups."""
    shots = distoxcal.load(path)
    r = _calibrate(shots, "ml")
    assert len(shots) == 24 and r.verdict is not None
    assert turn_agreement(shots.raw_f64, r.groups) > 0.99
    assert angle_consistency(shots.raw_f64) < 1.0
    assert frame_rotation_deg(r.coefficients.aG, r.coefficients.aM)[0] < 6.0
    # ab.json's ml fit stops at its iteration limit 5.7° off: bad (not-converged) besides.
    assert r.verdict.level == ("bad" if path.name == "ab.json" else "doubtful")
    assert {"underdetermined", "few-groups"} <= set(r.verdict.codes)
    assert r.verdict.design_ratio is not None and 2.0 < r.verdict.design_ratio < 4.5


def test_simulate_spans_and_miswiring_do_what_they_say() -> None:
    sim = simulate(5101, roll_span=120, clino_span=0)
    g = sim.truth.fields(sim.shots.raw_f64)[:, :3]
    clino = np.degrees(np.arcsin(-g[:, 0] / np.linalg.norm(g, axis=1)))
    assert np.max(np.abs(clino)) < 0.5  # level, to the noise
    roll = np.degrees(np.arctan2(g[:, 1], g[:, 2]))
    for k in range(1, 15):
        r = np.unwrap(np.radians(roll[sim.shots.groups == k]))
        assert 119 < np.degrees(np.ptp(r)) < 121.5
    clean = simulate(5102)
    flipped = simulate(5102, flip=("gy",), swap=("mx", "mz"))
    a, b = clean.shots.raw_f64, flipped.shots.raw_f64
    assert np.array_equal(b[:, 1], -a[:, 1]) and np.array_equal(b[:, [3, 5]], a[:, [5, 3]])
    assert np.array_equal(flipped.test_raw[:, 1], -clean.test_raw[:, 1])
    with pytest.raises(distoxcal.errors.OptionError):
        simulate(1, swap=("gx", "mx"))
    with pytest.raises(distoxcal.errors.OptionError):
        simulate(1, roll_span=400)


def test_fit_reasons_of_broken_coefficients() -> None:
    from distoxcal.verdict import fit_reasons

    good = {"aG": np.eye(3) * 1.7, "bG": np.zeros(3), "aM": np.eye(3) * 1.3, "bM": np.zeros(3),
            "nL": np.zeros(3)}
    assert fit_reasons(good, 60.0, True) == []
    nan = {**good, "bM": np.array([0.0, np.nan, 0.0])}
    (r,) = fit_reasons(nan, 60.0, True)
    assert r.code == "non-finite" and r.level == "bad" and "bM" in r.text
    flat = {**good, "aM": np.diag([1.3, 1.3, 1e-4])}
    assert [x.code for x in fit_reasons(flat, 60.0, True)] == ["degenerate-fit"]
    assert [x.code for x in fit_reasons(good, -89.5, False)] == ["degenerate-fit", "not-converged"]
    mirror = {**good, "aG": np.diag([1.7, -1.7, 1.7])}
    assert [x.code for x in fit_reasons(mirror, 60.0, True)] == ["mirrored-axes"]
    upside_down = {**good, "aG": np.diag([1.7, -1.7, -1.7])}  # turned 180° about the laser
    (r,) = fit_reasons(upside_down, -60.0, True)
    assert r.code == "mirrored-axes" and r.value == pytest.approx(180.0)


def test_the_bound_and_its_95_percent_limit_hold_over_many_calibrations() -> None:
    # 200 calibrations (maximum likelihood, the standard 56 shots held without pointing
    # scatter) of one simulated instrument, 40 counts of noise on every axis: their true RMS
    # direction errors (the simulator's truth, over 400 random orientations) against the
    # design bound at that noise. The bound is the mean error squared; one calibration stays
    # within ``rms_upper(0.95)`` 19 times in 20.
    import math

    from distoxcal.device.sim.caver import Caver
    from distoxcal.simulate import _truth

    truth = _truth(np.random.default_rng(5), 0.0)
    inside, ratio = [], []
    for seed in range(200):
        caver = Caver(seed, truth=truth, point=0.0)
        rows = [caver.take()[0] for _ in range(56)]
        shots = distoxcal.Shots.from_arrays(np.array(rows),
                                            groups=np.repeat(np.arange(1, 15), 4))
        r = distoxcal.calibrate(shots, algorithm="ml", crossval=False)
        assert r.verdict is not None and r.verdict.design is not None
        b, c = r.verdict.design, r.coefficients
        gain_g = abs(np.linalg.det(c.aG)) ** (1 / 3)
        gain_m = abs(np.linalg.det(c.aM)) ** (1 / 3)
        sigma = math.hypot(40 * gain_g, 40 * gain_m) / math.sqrt(2) / 24000
        true = caver.score(c)
        inside.append(true <= math.degrees(b.rms_upper(0.95) * sigma))
        ratio.append((true / math.degrees(b.rms * sigma)) ** 2)
        assert 8 < b.dof < 30
    assert 0.91 <= np.mean(inside) <= 0.99
    assert 0.85 <= np.mean(ratio) <= 1.2


def test_the_chi_square_quantile() -> None:
    from distoxcal.verdict import chi2_quantile

    # scipy.stats.chi2.ppf: 7.8147, 18.307, 43.773 (q = 0.95), 3.9403 (q = 0.05, 10 dof)
    assert chi2_quantile(0.95, 3) == pytest.approx(7.8147, rel=0.01)
    assert chi2_quantile(0.95, 10) == pytest.approx(18.307, rel=0.002)
    assert chi2_quantile(0.95, 30) == pytest.approx(43.773, rel=0.001)
    assert chi2_quantile(0.05, 10) == pytest.approx(3.9403, rel=0.01)


def test_the_simulated_cavway_reads_one_field_in_both_sets() -> None:
    """Both sensor sets of one instrument see one site's field: their calibrated dips agree
    within the noise (about 0.1° here). The second truth drew a dip of its own before: 66.7°
    against 52.9° at one site."""
    from distoxcal.device.sim.caver import Caver

    sim = simulate(4301, two_sensors=True)
    assert sim.second is not None and sim.second.dip == sim.truth.dip
    one = _calibrate(sim.shots, "linear")
    two = _calibrate(sim.shots, "linear", sensor_set=2)
    assert abs(one.figures.dip_deg - sim.truth.dip) < 0.5
    assert abs(one.figures.dip_deg - two.figures.dip_deg) < 0.5
    caver = Caver(4302, two_sensors=True)
    assert caver.second is not None and caver.second.dip == caver.truth.dip


@pytest.mark.parametrize("path", GOOD, ids=lambda p: f"{p.parent.name}/{p.name}")
def test_no_station_of_a_good_set_is_near_iron(path: Path) -> None:
    """Each group's field against the fit of the others: the real sets' groups hold within
    a third of the limits in strength and dip (LWB-RR1: 1.4% of 1.5%, the closest)."""
    from distoxcal.calibrate import resolve_groups
    from distoxcal.verdict_field import GROUP_DIP_DEG, GROUP_STRENGTH, group_fields

    shots = distoxcal.load(path)
    _, g = resolve_groups(shots, None)
    assert group_fields(shots.raw_f64, g, shots.status) == []
    assert GROUP_STRENGTH == 0.015 and GROUP_DIP_DEG == 1.75


def test_a_station_near_iron_is_named_and_left_out() -> None:
    """One group with |M| 4% stronger and the dip 2.5° steeper: linear keeps TopoDroid's
    numbers and names it (doubtful); auto and ml leave it out and say what that changed, and
    their calibration is then better than linear's."""
    sim = simulate(4310, sigma_g=30, sigma_m=60, point=0.2, iron=[(6, 0.04, 2.5)])
    lin = _calibrate(sim.shots, "linear")
    assert lin.verdict is not None and lin.verdict.level == "doubtful"
    (reason,) = [x for x in lin.verdict.reasons if x.code == "field-anomaly"]
    assert "group 6 (shots 21, 22, 23, 24)" in reason.text and "--algorithm auto" in reason.text
    assert lin.groups.tolist() == sim.shots.groups.tolist()  # TopoDroid's fit, all shots
    for algorithm in ("auto", "ml"):
        r = _calibrate(sim.shots, algorithm)
        assert r.verdict is not None and r.verdict.level == "good", r.verdict.text()
        (reason,) = [x for x in r.verdict.reasons if x.code == "field-anomaly"]
        assert "group 6 (shots 21, 22, 23, 24)" in reason.text and "left out" in reason.text
        assert "directions moved by" in reason.text
        assert np.all(r.groups[20:24] == 0) and np.all(r.groups[sim.shots.groups != 6] > 0)
        assert sim.score(r.angles(sim.test_raw)) < 0.8 * sim.score(lin.angles(sim.test_raw))


def test_a_model_too_simple_is_doubtful_and_names_the_way_out() -> None:
    """The synthetic non-linear set (true non-linear terms 0.038, 0.030, 0.005): its linear
    calibration is 0.53° off the truth and was judged good. Without an instrument, auto cannot
    use non-linear terms: doubtful, naming --instrument; with a DistoX2 of firmware 2.5 auto
    uses them and it is good (0.12° off the truth)."""
    path = DATA / "synthetic/nonlinear/calib.csv"
    for algorithm in ALGORITHMS:
        r = _calibrate(path, algorithm)
        assert r.verdict is not None and r.verdict.level == "doubtful"
        assert r.verdict.codes == ("model-too-simple",), r.verdict.text()
        assert "--instrument" in r.verdict.reasons[0].text
    r = _calibrate(path, "auto", family="distox2", firmware="2.5")
    assert r.settings["nonlinear"] and r.verdict is not None and r.verdict.level == "good"
    r = _calibrate(path, "linear", family="distox2", firmware="2.1")
    assert r.verdict is not None and "update its firmware" in r.verdict.reasons[0].text
    r = _calibrate(path, "nonlinear")
    assert r.verdict is not None and r.verdict.level == "good" and r.verdict.reasons == ()


def test_two_sensor_sets_that_see_different_fields_are_doubtful() -> None:
    """A second sensor set whose field dips 5° less than the first's (what the simulator's
    second truth drew before, by up to 14°): one set is faulty, and the verdict of either says
    so; the simulated Cavway's own two sets agree."""
    sim = simulate(4330, two_sensors=True)
    assert sim.second is not None
    for s in (1, 2):
        r = _calibrate(sim.shots, "linear", sensor_set=s)
        assert r.verdict is not None and r.verdict.level == "good", r.verdict.text()
    f = sim.truth.fields(sim.shots.raw_f64)
    g = f[:, :3] / np.linalg.norm(f[:, :3], axis=1, keepdims=True)
    m = f[:, 3:] / np.linalg.norm(f[:, 3:], axis=1, keepdims=True)
    axis = np.cross(g, m)
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    t = np.radians(5.0)  # turn m away from g: the angle between them grows, the dip shrinks
    along = axis * np.sum(axis * m, axis=1, keepdims=True)
    m2 = m * np.cos(t) + np.cross(axis, m) * np.sin(t) + along * (1 - np.cos(t))
    raw2 = np.rint(sim.second.raw(g, m2)).astype(np.int64)
    shots = sim.shots.replace(raw2=raw2)
    for s in (1, 2):
        r = _calibrate(shots, "linear", sensor_set=s)
        assert r.verdict is not None and r.verdict.level == "doubtful"
        (reason,) = [x for x in r.verdict.reasons if x.code == "sensor-sets-disagree"]
        assert "a dip of" in reason.text and "in set 2" in reason.text


def test_a_non_linear_laser_axis_is_found_by_its_term() -> None:
    """A non-linear term on the laser's axis depends on the clino alone: the shots of a group
    disagree little (F ratio 2.5, under its limit), yet the linear calibration is 1.3° off.
    The non-linear fit finds the term (over 0.012), so the verdict is doubtful, and auto with
    a DistoX2 of firmware 2.5 uses the terms."""
    from dataclasses import replace

    from distoxcal.simulate import _truth
    from distoxcal.verdict_model import NONLINEAR_LIMIT, NONLINEAR_TERM, nonlinearity

    truth = replace(_truth(np.random.default_rng(4353), 0.0), nL=np.array([-0.06, 0.0, 0.0]))
    sim = simulate(4353, sigma_g=30, sigma_m=60, point=0.2, truth=truth)
    test = nonlinearity(sim.shots.raw_f64, sim.shots.groups, sim.shots.status)
    assert test is not None and test.ratio < NONLINEAR_LIMIT and test.term > NONLINEAR_TERM
    lin = _calibrate(sim.shots, "linear")
    assert sim.score(lin.angles(sim.test_raw)) > 1.0
    assert lin.verdict is not None and lin.verdict.codes == ("model-too-simple",)
    r = _calibrate(sim.shots, "auto", family="distox2", firmware="2.5")
    assert r.settings["nonlinear"]
    assert sim.score(r.angles(sim.test_raw)) < 0.6 * sim.score(lin.angles(sim.test_raw))


@pytest.mark.parametrize("seed", [4375, 4400])
def test_wild_shots_do_not_make_a_model_too_simple(seed: int) -> None:
    """Two wild shots at full weight bend Heeb's non-linear fit into a term of 0.02 on a
    linear sensor: the model test leaves such shots out (ml is then good, linear only names
    the shots)."""
    from distoxcal.verdict_model import nonlinearity

    sim = simulate(seed, outliers=2)
    test = nonlinearity(sim.shots.raw_f64, sim.shots.groups, sim.shots.status)
    assert test is not None and not test.too_simple
    for algorithm in ("linear", "ml"):
        r = _calibrate(sim.shots, algorithm)
        assert r.verdict is not None and "model-too-simple" not in r.verdict.codes
