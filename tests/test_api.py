"""The Python API: options validated up front, results frozen and serialisable."""

from __future__ import annotations

import dataclasses
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import distoxcal
from distoxcal import _core
from distoxcal.calibrate import resolve_groups
from distoxcal.coefficients import Coefficients
from distoxcal.errors import OptionError, TooFewGroupedError, TooFewShotsError
from distoxcal.result import CalibrationResult

from .conftest import DATA, read_json

A = DATA / "real/distox2-a.csv"


@pytest.fixture(scope="module")
def shots() -> distoxcal.Shots:
    return distoxcal.load(A)


@pytest.mark.parametrize(("kw", "option"), [
    ({"algorithm": "cubic"}, "algorithm"),
    ({"groups": "pairs"}, "groups"),
    ({"groups": [1, 2, 3]}, "groups"),
    ({"eps": 0.0}, "eps"),
    ({"eps": float("nan")}, "eps"),
    ({"max_iterations": 0}, "max_iterations"),
    ({"max_iterations": 2.5}, "max_iterations"),
    ({"sensor_set": 3}, "sensor_set"),
    ({"sensor_set": 2}, "sensor_set"),
])
def test_bad_options_name_option_and_value(shots: distoxcal.Shots, kw: dict[str, object],
                                           option: str) -> None:
    with pytest.raises(OptionError) as ei:
        distoxcal.calibrate(shots, **kw)  # type: ignore[arg-type]
    assert ei.value.option == option
    want = next(iter(kw.values()))
    assert option == "groups" or ei.value.value is want or ei.value.value == want
    assert option in str(ei.value)


def test_algorithm_choices_are_listed(shots: distoxcal.Shots) -> None:
    with pytest.raises(OptionError) as ei:
        distoxcal.calibrate(shots, algorithm="cubic")
    assert ei.value.choices == ("auto", "linear", "nonlinear", "min", "ml")


def test_small_eps_and_iterations_are_raised_with_a_warning(shots: distoxcal.Shots) -> None:
    # the warnings are data on the result: nothing goes through the warnings module (which a
    # thread pool cannot catch safely)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        r = distoxcal.calibrate(shots, algorithm="linear", groups="four", eps=1e-9)
        assert r.eps == 1e-6 and r.iterations == 37
        assert r.warnings == ("eps=1e-09 is below 1e-06: raised to 1e-06",)
        r = distoxcal.calibrate(shots, algorithm="linear", groups="four", max_iterations=3)
    assert r.max_iterations == 10 and r.iterations == 10 and not r.converged
    assert r.warnings == ("max_iterations=3 is below 10: raised to 10",)
    assert r.status == 1 and not r.success and "limit" in r.message


def test_larger_eps_stops_earlier(shots: distoxcal.Shots) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        a = distoxcal.calibrate(shots, algorithm="linear", groups="four", eps=1e-3)
    assert a.converged and a.iterations < 37


def test_default_groups(shots: distoxcal.Shots) -> None:
    r = distoxcal.calibrate(shots, algorithm="linear")
    assert r.policy == "file"
    ungrouped = shots.with_groups(np.zeros(len(shots), dtype=int))
    r2 = distoxcal.calibrate(ungrouped, algorithm="linear")
    assert r2.policy == "four"
    np.testing.assert_array_equal(r2.groups, np.repeat(np.arange(1, 15), 4))
    assert r2.coefficients.block == r.coefficients.block


def test_custom_groups_array(shots: distoxcal.Shots) -> None:
    # The same partition as "four" under other numbers gives the same calibration ...
    g = np.repeat(np.arange(14) * 10 + 7, 4)
    r = distoxcal.calibrate(shots, algorithm="linear", groups=g)
    assert r.policy == "custom"
    np.testing.assert_array_equal(r.groups, g)
    four = distoxcal.calibrate(shots, algorithm="linear", groups="four")
    assert r.coefficients.block == four.coefficients.block
    # ... and shots left at group 0 leave the fit.
    g0 = g.copy()
    g0[:4] = 0
    r0 = distoxcal.calibrate(shots, algorithm="linear", groups=g0)
    assert np.isnan(r0.figures.shot_errors_deg[:4]).all()
    assert r0.coefficients.block != r.coefficients.block


def test_too_few_shots_carry_the_counts(shots: distoxcal.Shots) -> None:
    few = distoxcal.Shots.from_arrays(shots.raw[:12], groups=shots.groups[:12])
    with pytest.raises(TooFewShotsError) as ei:
        distoxcal.calibrate(few)
    assert (ei.value.found, ei.value.needed) == (12, 16)
    assert isinstance(ei.value, distoxcal.DistoxcalError)
    g = np.zeros(len(shots), dtype=int)
    g[:8] = 1
    with pytest.raises(TooFewGroupedError) as ei2:
        distoxcal.calibrate(shots, groups=g)
    assert ei2.value.found == 8


def test_deleted_shots_leave_the_fit(shots: distoxcal.Shots) -> None:
    status = np.zeros(len(shots), dtype=np.int8)
    status[3] = 1
    r = distoxcal.calibrate(shots.replace(status=status), algorithm="linear")
    assert np.isnan(r.figures.shot_errors_deg[3]) and r.to_dict()["shot_errors_deg"][3] is None
    full = distoxcal.calibrate(shots, algorithm="linear")
    assert r.coefficients.block != full.coefficients.block


def test_result_is_frozen_and_round_trips(shots: distoxcal.Shots) -> None:
    r = distoxcal.calibrate(shots, algorithm="nonlinear", groups="first16")
    with pytest.raises(dataclasses.FrozenInstanceError):
        r.iterations = 1  # type: ignore[misc]
    with pytest.raises(ValueError, match="read-only"):
        r.coefficients.aG[0, 0] = 0
    back = CalibrationResult.from_json(r.to_json())
    assert back == r
    assert CalibrationResult.from_dict(r.to_dict()).to_dict() == r.to_dict()


def test_legacy_reference_files_are_read() -> None:
    ref = read_json(DATA / "reference/distox2-a.four.linear.json")
    r = CalibrationResult.from_dict(ref)
    assert r.iterations == 37 and r.coefficients.block.hex() == ref["coeff_hex"]
    np.testing.assert_allclose(r.coefficients.aG, ref["aG"])


def test_apply_gives_the_fitted_directions(shots: distoxcal.Shots) -> None:
    r = distoxcal.calibrate(shots, algorithm="linear", groups="four")
    ang = r.angles(shots.raw)
    # the four rolls of a group point the same way: azimuth and clino agree to about a degree
    for g in range(14):
        a = ang[4 * g:4 * g + 4]
        u = np.stack([np.cos(np.radians(a[:, 1])) * np.cos(np.radians(a[:, 0])),
                      np.cos(np.radians(a[:, 1])) * np.sin(np.radians(a[:, 0])),
                      np.sin(np.radians(a[:, 1]))], axis=1)
        spread = np.degrees(np.arccos(np.clip(u @ u.mean(0) / np.linalg.norm(u.mean(0)), -1, 1)))
        assert spread.max() < 1.2
    gm = r.apply(shots.raw)
    np.testing.assert_allclose(np.linalg.norm(gm[:, :3], axis=1).mean(), 1.0, atol=0.02)


def test_block_decodes_to_the_coefficients(shots: distoxcal.Shots) -> None:
    r = distoxcal.calibrate(shots, algorithm="nonlinear", groups="four")
    d = Coefficients.from_block(r.coefficients.block)
    np.testing.assert_allclose(d.aG, r.coefficients.aG, atol=1 / 16384)
    np.testing.assert_allclose(d.bM, r.coefficients.bM, atol=1 / 24000)
    np.testing.assert_allclose(d.nL, r.coefficients.nL, atol=1e-12)
    assert d.block == r.coefficients.block
    assert Coefficients.from_blocks(r.coefficients.block * 2) == (d, d)


def test_neutral_block() -> None:
    b = Coefficients.identity().block
    want = bytearray(52)
    for at in (2, 12, 22, 26, 36, 46):
        want[at + 1] = 0x40
    want[48:] = b"\xff\xff\xff\xff"
    assert b == bytes(want)


@given(st.lists(st.integers(-32767, 32767), min_size=24, max_size=24),
       st.lists(st.integers(-127, 127), min_size=3, max_size=3))
def test_block_round_trip(w: list[int], nl: list[int]) -> None:
    a = np.array(w, dtype=float).reshape(2, 3, 4)
    aG, bG = a[0, :, 1:] / 16384, a[0, :, 0] / 24000
    aM, bM = a[1, :, 1:] / 16384, a[1, :, 0] / 24000
    n = np.array(nl, dtype=float) / 2796
    b = Coefficients(aG=aG, bG=bG, aM=aM, bM=bM, nL=n).block
    d = Coefficients.from_block(b)
    np.testing.assert_array_equal(d.aG, aG)
    np.testing.assert_array_equal(d.bM, bM)
    np.testing.assert_array_equal(d.nL, n)
    (v,) = _core.decode_block(b)
    np.testing.assert_array_equal(v, d.vector)


def test_decode_words() -> None:
    w = np.array([0, 0x7FFF, 0x8000, 0x8001, 0xFFFF], dtype=np.uint16)
    assert _core.decode_words(w).tolist() == [0, 32767, 32768, -32767, -1]


def test_shots_are_immutable(shots: distoxcal.Shots) -> None:
    with pytest.raises(ValueError, match="read-only"):
        shots.raw[0, 0] = 1
    g = shots.grouped("first16")
    assert g.groups[:17].tolist() == [1] * 4 + [2] * 4 + [3] * 4 + [4] * 4 + [5]
    assert shots.groups[16] == 5


def test_uncalibrated_angles(shots: distoxcal.Shots) -> None:
    ang = shots.uncalibrated()
    # the TopoDroid export of this set lists them: shot 1 is 231.82, -83.02, 5.79
    np.testing.assert_allclose(ang[0], [231.82, -83.02, 5.79], atol=0.006)


def _sixteen(tmp_path: Path) -> tuple[distoxcal.Shots, Path]:
    """The least TopoDroid accepts: 16 shots in four groups of four (distox2-b's first 16)."""
    full = distoxcal.load(DATA / "real/distox2-b.csv")
    s = full.replace(raw=full.raw[:16], groups=full.groups[:16], status=full.status[:16],
                     raw2=None)
    p = tmp_path / "sixteen.csv"
    distoxcal.save(s, p)
    return s, p


def test_sixteen_shots_in_four_groups_compute_with_the_defaults(tmp_path: Path) -> None:
    # issue 10 finding 5: leaving a group out left 12 shots, and that failed the calibration
    s, _ = _sixteen(tmp_path)
    assert sorted(set(s.groups.tolist())) == [1, 2, 3, 4]
    r = distoxcal.calibrate(s)
    assert r.algorithm == "linear" and r.converged and r.crossval is None
    assert r.choice is not None and "simplest candidate" in r.choice
    assert "cannot run" in r.choice
    assert any("cross-validation could not run" in w for w in r.warnings)
    off = distoxcal.calibrate(s, crossval=False)
    assert off.algorithm == "linear" and "cross-validation is off" in (off.choice or "")
    assert off.warnings == () and off.coefficients.block == r.coefficients.block
    # an explicit algorithm with cross-validation asked for: null figures and a warning
    ml = distoxcal.calibrate(s, algorithm="ml", crossval=True)
    assert ml.crossval is None and ml.to_dict()["crossval"] is None
    assert any("could not run" in w for w in ml.warnings)


def test_sixteen_shots_on_the_command_line(tmp_path: Path) -> None:
    from distoxcal.cli.main import main

    _, p = _sixteen(tmp_path)
    # computed: 0, or 4 where the verdict finds it bad (four directions are few); never 1
    assert main(["calibrate", str(p), "--no-shots"]) in (0, 4)
    assert main(["calibrate", str(p), "--no-shots", "--no-crossval"]) in (0, 4)
    assert main(["calibrate", str(p), "--no-shots", "--json"]) in (0, 4)


def test_auto_takes_what_the_instrument_accepts_when_it_cannot_cross_validate(
        tmp_path: Path) -> None:
    s, _ = _sixteen(tmp_path)
    r = distoxcal.calibrate(s, crossval=False, family="ble")
    assert r.algorithm == "linear" and "DistoX BLE accepts" in (r.choice or "")


def test_coverage_uses_the_groups_the_fit_used() -> None:
    # issue 10 finding 3: a file without groups is fitted in fours, but coverage counted none
    from distoxcal.coverage import coverage

    s = distoxcal.load(DATA / "formats/sexytopo-calibration.json")
    assert not s.has_groups
    r = distoxcal.calibrate(s, algorithm="linear")
    assert r.policy == "four"
    cov = coverage(s, r)
    want = coverage(s.with_groups(r.groups), r)
    assert cov.calibrated == want.calibrated and cov.raw == want.raw
    assert cov.calibrated is not None and cov.calibrated > 90


def test_groups_by_angle_through_calibrate() -> None:
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    blank = s.with_groups(np.zeros(len(s), dtype=np.int64))
    r = distoxcal.calibrate(blank, algorithm="linear", groups="angle")
    assert r.policy == "angle"
    np.testing.assert_array_equal(r.groups, s.groups)
    with pytest.raises(OptionError, match="tolerance"):
        resolve_groups(blank, "angle", tolerance=200)


def test_max_iterations_above_the_engine_limit_is_not_below_10() -> None:
    # issue 13 defect 13: 99999999999999999999 warned "is below 10: raised to 4294967295"
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    r = distoxcal.calibrate(s, algorithm="linear", max_iterations=99999999999999999999)
    texts = list(r.warnings)
    assert not any("below" in t for t in texts), texts
    assert any("above the engine's limit: lowered to 4294967295" in t for t in texts), texts
    assert r.max_iterations == 4294967295 and r.warnings


def test_many_groups_skip_cross_validation_with_a_warning() -> None:
    # issue 13 defect 6: a 100,000-shot file with the defaults ran for over 900 s; above 200
    # groups cross-validation (one refit per group) is skipped, and auto says so
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    k = 15  # 15 x 14 = 210 groups
    many = s.replace(raw=np.tile(s.raw, (k, 1)), status=np.zeros(56 * k, np.int8), raw2=None,
                     groups=np.tile(s.groups, k) + np.repeat(np.arange(k) * 14, 56))
    r = distoxcal.calibrate(many)
    assert any("skipped: 210 groups" in w for w in r.warnings)
    assert r.algorithm == "linear" and r.crossval is None
    assert "skipped for 210 groups" in (r.choice or "")
    assert any("more than 200" in w for w in r.warnings)


def test_verdict_is_judged_once_when_first_read(monkeypatch: pytest.MonkeyPatch) -> None:
    """A calibration costs its fit; the verdict (a hundred times a linear fit) is judged the
    first time it is read, once, and is the verdict of the shots and the result."""
    import sys

    from distoxcal.verdict import judge

    calls: list[int] = []

    def counted(*a: object, **kw: object) -> object:
        calls.append(1)
        return judge(*a, **kw)  # type: ignore[arg-type]

    monkeypatch.setattr(sys.modules["distoxcal.calibrate"], "judge", counted)
    shots = distoxcal.load(A)
    r = distoxcal.calibrate(shots, algorithm="linear", groups="four")
    assert calls == []
    v = r.verdict
    assert calls == [1] and v is not None and r.verdict is v and r.summary().endswith(v.text())
    assert r.to_dict()["verdict"] == v.to_dict() == judge(shots, r).to_dict()
    assert calls == [1]
    again = distoxcal.calibrate(shots, algorithm="linear", groups="four")
    assert again == r and calls == [1, 1]  # equal results have equal verdicts
    assert CalibrationResult.from_json(r.to_json()).verdict == v


def test_shots_without_a_group_are_left_out_and_told() -> None:
    # TopoDroid leaves a shot of group 0 out of the fit; so does distoxcal, and it says so (four
    # shots downloaded after the others were grouped were left out without a word).
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    groups = np.array(s.groups)
    groups[-4:] = 0
    r = distoxcal.calibrate(s.with_groups(groups), algorithm="linear")
    assert len(r.warnings) == 1 and r.warnings[0].startswith("4 shot(s) have no group")
    # the same fit as of the grouped shots alone
    alone = distoxcal.calibrate(distoxcal.Shots.from_arrays(s.raw[:-4], groups=s.groups[:-4]),
                                algorithm="linear")
    assert r.coefficients.block == alone.coefficients.block
    # grouped, or grouped by a policy, nothing is told
    assert distoxcal.calibrate(s, algorithm="linear").warnings == ()
    assert distoxcal.calibrate(s.with_groups(groups), algorithm="linear",
                               groups="four").warnings == ()
