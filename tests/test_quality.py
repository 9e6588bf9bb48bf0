"""Judging a calibration: coverage, validation, checks, two sensor sets, diagnostics, reports."""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import distoxcal
from distoxcal import _core
from distoxcal.checks import check_raw, check_survey
from distoxcal.cli.main import main
from distoxcal.coverage import coverage, disc_images
from distoxcal.io.survey import RawChecks
from distoxcal.report.plots import save_coverage_png
from distoxcal.simulate import _rot, simulate
from distoxcal.validation import coefficient_vector, diagnostics, sensor_difference, validate

from .conftest import DATA

CHECKS = DATA / "checks"


def test_coverage_grid() -> None:
    sizes, cells = _core.coverage_grid()
    assert len(sizes) == 61 and sum(sizes) == 4586 and cells.shape == (4586, 3)
    assert sizes[:12] == [1, 6, 13, 19, 25, 31, 37, 43, 49, 54, 60, 65]
    assert sizes[25:36] == [116, 117, 119, 119, 120, 120, 120, 119, 119, 117, 116]
    assert sizes == sizes[::-1]


def four(g: np.ndarray, m: np.ndarray) -> distoxcal.Shots:
    return distoxcal.Shots.from_arrays(np.hstack([g, m]) * 14000.0, groups=[1, 1, 1, 1])


def test_coverage_hand_values() -> None:
    none = distoxcal.Shots.from_arrays(np.zeros((0, 6)))
    assert coverage(none).raw == 0.0
    # Hand computation of 5.4: with the group's mean direction d, coverage is
    # 100 * sum over cells of max(d.cell, 0)^4 / 4586 (the group has 4 shots: weight 1).
    rolls = np.radians([0.0, 90.0, 180.0, 270.0])
    g, m = _rot(np.zeros(4), np.full(4, np.pi / 2), rolls, np.radians(60.0))
    assert coverage(four(g, m)).raw == pytest.approx(10.010727193171466, abs=1e-9)
    g, m = _rot(np.zeros(4), np.zeros(4), rolls, np.radians(60.0))
    assert coverage(four(g, m)).raw == pytest.approx(9.997341243171789, abs=1e-9)
    two = distoxcal.Shots.from_arrays(np.hstack([g, m])[:2] * 14000.0, groups=[1, 1])
    assert coverage(two).raw == pytest.approx(4.9986706215858945, abs=1e-9)


def test_coverage_of_real_sets_and_warning() -> None:
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    r = distoxcal.calibrate(s, algorithm="nonlinear")
    c = coverage(s, r)
    assert c.raw > 95 and c.warning is None
    assert c.calibrated is not None and c.calibrated > 95
    assert 0 < c.roll <= 100 and 0 < c.g <= 100 and 0 < c.m <= 100
    half = coverage(distoxcal.Shots.from_arrays(s.raw[:20], groups=s.groups[:20]))
    assert half.raw < 95 and half.warning is not None and "below 95%" in half.warning
    up, low = disc_images(c.raw_values)
    assert up.shape == (181, 181) and np.isnan(up[0, 0]) and 0 <= np.nanmax(low) <= 1


def test_coverage_png(tmp_path: Path) -> None:
    s = distoxcal.load(DATA / "real/distox2-b.csv")
    save_coverage_png(coverage(s), tmp_path / "c.png")
    assert (tmp_path / "c.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _accuracy_numpy(shots: distoxcal.Shots, groups: np.ndarray, c: np.ndarray) -> np.ndarray:
    """calibration.md 5.3 written out independently: turn onto the first, sum, no Opt."""
    a_g, b_g = c[:9].reshape(3, 3), c[9:12]
    a_m, b_m = c[12:21].reshape(3, 3), c[21:24]
    big_g = shots.raw[:, :3] / 24000.0 @ a_g.T + b_g
    big_m = shots.raw[:, 3:] / 24000.0 @ a_m.T + b_m

    def direction(g: np.ndarray, m: np.ndarray) -> np.ndarray:
        g = g / np.linalg.norm(g)
        m = m / np.linalg.norm(m)
        w = np.cross(m, g)
        w /= np.linalg.norm(w)
        n = np.cross(g, w)
        n /= np.linalg.norm(n)
        return np.array([n[0], -w[0], -g[0]])

    errs = []
    for grp in np.unique(groups[groups > 0]):
        idx = np.flatnonzero(groups == grp)
        gf, mf = big_g[idx[0]], big_m[idx[0]]
        gs, ms = np.zeros(3), np.zeros(3)
        for i in idx:
            vg, vm = big_g[i], big_m[i]
            s = gf[2] * vg[1] - gf[1] * vg[2] + mf[2] * vm[1] - mf[1] * vm[2]
            k = gf[1] * vg[1] + gf[2] * vg[2] + mf[1] * vm[1] + mf[2] * vm[2]
            s, k = s / np.hypot(s, k), k / np.hypot(s, k)
            gs += [vg[0], k * vg[1] - s * vg[2], k * vg[2] + s * vg[1]]
            ms += [vm[0], k * vm[1] - s * vm[2], k * vm[2] + s * vm[1]]
        v0 = direction(gs, ms)
        errs += [np.linalg.norm(direction(big_g[i], big_m[i]) - v0) for i in idx]
    return np.degrees(errs)


def test_validation_matches_a_hand_computation() -> None:
    a = simulate(11, point=0.3).shots
    b = simulate(12, point=0.3).shots
    a = distoxcal.Shots.from_arrays(a.raw[:16], groups=a.groups[:16])
    b = distoxcal.Shots.from_arrays(b.raw[:16], groups=b.groups[:16])
    ra = distoxcal.calibrate(a, algorithm="linear")
    rb = distoxcal.calibrate(b, algorithm="linear")
    v = validate(a, ra, b, rb)
    e = _accuracy_numpy(a, ra.groups, coefficient_vector(rb))
    assert v.b_on_a["mean_deg"] == pytest.approx(e.mean(), abs=1e-9)
    assert v.b_on_a["stddev_deg"] == pytest.approx(e.std(), abs=1e-9)
    assert v.b_on_a["max_deg"] == pytest.approx(e.max(), abs=1e-9)
    e2 = _accuracy_numpy(b, rb.groups, coefficient_vector(ra))
    assert v.a_on_b["mean_deg"] == pytest.approx(e2.mean(), abs=1e-9)
    # the two calibrations of different instruments disagree by degrees
    assert v.difference["mean_deg"] > 0.5 and len(v.difference["values_deg"]) == 32
    same = validate(a, ra, a, ra)
    assert same.difference["max_deg"] < 1e-9
    json.dumps(v.to_dict())


def test_two_sensor_sets() -> None:
    s = distoxcal.load(DATA / "synthetic/two-sensors/calib.csv")
    r1 = distoxcal.calibrate(s, algorithm="linear", sensor_set=1)
    r2 = distoxcal.calibrate(s, algorithm="linear", sensor_set=2)
    d = sensor_difference(s, r1, r2)
    assert d["shot_deg"].shape == (56,)
    assert 0 < d["mean_deg"] < 1.5 and d["max_deg"] >= d["mean_deg"] and d["stddev_deg"] > 0


def test_two_sensor_sets_from_the_command_line(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", str(DATA / "synthetic/two-sensors/calib.csv"), "--algorithm",
                 "linear", "--json", "--no-crossval"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["sensor_set"] == 1 and d["second"]["sensor_set"] == 2
    assert set(d["sensor_difference"]) >= {"mean_deg", "stddev_deg", "max_deg", "shot_deg"}


def test_diagnostics_flag_the_disturbed_shots() -> None:
    s = distoxcal.load(DATA / "synthetic/outliers/calib.csv")
    d = diagnostics(s, distoxcal.calibrate(s, algorithm="ml"))
    assert np.allclose(np.median(d.g_norm), 1, atol=0.01)
    assert np.allclose(np.median(d.m_norm), 1, atol=0.01)
    flagged = set(np.flatnonzero(d.m_flag | d.angle_flag))
    assert {2, 34} <= flagged and len(flagged) <= 4
    assert "|M|>3σ" in d.flags()[2] or "G-M>3σ" in d.flags()[2]


def test_survey_checks_flag_exactly_the_bad_legs() -> None:
    good = check_survey(CHECKS / "survey-good.csv")
    assert good.flagged == [] and len(good.legs) == 4 and len(good.triangles) == 1
    assert good.triangles[0]["percent"] < 0.1
    bad = check_survey(CHECKS / "survey-bad.csv")
    assert bad.flagged == ["B-C", "C-D"]
    bc, cd = bad.legs[1], bad.legs[3]
    assert bc["roll_flagged"] and not bc["back_flagged"]
    assert cd["back_flagged"] and not cd["roll_flagged"]
    assert cd["back_deg"] == pytest.approx(1.5, abs=0.1)
    svx = check_survey(CHECKS / "survey-bad.svx")
    assert svx.flagged == ["B-C", "C-D"]
    loose = check_survey(CHECKS / "survey-bad.csv", roll_spread_deg=2.0, back_deg=2.0)
    assert loose.flagged == []


def test_check_command(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["check", str(CHECKS / "survey-bad.csv"), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["flagged"] == ["B-C", "C-D"]
    assert main(["check", str(CHECKS / "survey-good.csv")]) == 0
    assert "flagged: none" in capsys.readouterr().out


def _raw_checks() -> tuple[RawChecks, distoxcal.simulate.Truth]:
    """Check legs simulated under a known calibration: 4 legs of 4 rolls and a back shot; a
    forward shot of leg 2 is 2 degrees off, the back shot of leg 3 1.5 degrees off."""
    truth = simulate(21).truth
    rng = np.random.default_rng(3)
    az, cl, roll, legs, back = [], [], [], [], []
    for k, (a, c) in enumerate([(20, 5), (100, -10), (200, 30), (300, -40)]):
        for r in range(4):
            d = 2.0 if (k == 1 and r == 2) else 0.0
            az.append(a)
            cl.append(c + d)
            roll.append(90 * r + rng.uniform(-10, 10))
            legs.append(f"L{k + 1}")
            back.append(False)
        d = 1.5 if k == 2 else 0.0
        az.append((a + 180) % 360)
        cl.append(-c + d)
        roll.append(rng.uniform(0, 360))
        legs.append(f"L{k + 1}")
        back.append(True)
    g, m = _rot(np.radians(az), np.radians(cl), np.radians(roll), np.radians(truth.dip))
    raw = np.rint(truth.raw(g, m)).astype(np.int64)
    return RawChecks(distoxcal.Shots.from_arrays(raw), tuple(legs), tuple(back)), truth


def test_raw_checks_rank_the_calibrations_and_flag_the_legs(tmp_path: Path) -> None:
    checks, truth = _raw_checks()
    shifted = truth.bM + np.array([0.02, 0, 0])
    wrong = SimpleNamespace(aG=truth.aG, bG=truth.bG, aM=truth.aM, bM=shifted, nL=truth.nL)
    rep = check_raw(checks, {"wrong": wrong, "truth": truth})
    assert [r["name"] for r in rep.ranking] == ["truth", "wrong"]
    best = rep.ranking[0]
    assert best["flagged"] == ["L2", "L3"]
    legs = {leg["leg"]: leg for leg in best["legs"]}
    assert legs["L3"]["back_deg"] == pytest.approx(1.5, abs=0.05)
    assert legs["L1"]["spread_rms_deg"] < 0.05
    # the same through the command line, with result files
    path = tmp_path / "checks.csv"
    lines = ["gx,gy,gz,mx,my,mz,leg,back"] + [
        ",".join(map(str, row)) + f",{leg},{int(b)}"
        for row, leg, b in zip(checks.shots.raw.tolist(), checks.legs, checks.back, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    res = tmp_path / "a.json"
    res.write_text(distoxcal.calibrate(s, algorithm="linear").to_json())
    assert main(["check-raw", str(path), "--calib", str(res), "--json"]) == 0


def test_report_html_and_pdf(tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    assert main(["calibrate", str(DATA / "synthetic/outliers/calib.csv"), "--algorithm", "ml",
                 "--no-shots", "--report", str(out)]) == 0
    text = out.read_text()
    for want in ("Coefficients", "cross-validated", "Coverage", "data:image/png;base64",
                 "outliers", "3, 35", "<table class=\"shots\">"):
        assert want in text, want
    pdf = tmp_path / "r.pdf"
    from distoxcal.report.calibration import report_data, write_report

    s = distoxcal.load(DATA / "real/distox2-a.csv")
    write_report(report_data(s, distoxcal.calibrate(s, algorithm="linear")), pdf)
    data = pdf.read_bytes()
    import re

    # the summary, the figures (histogram and both coverages), the shot table (45 shots a page)
    assert data[:5] == b"%PDF-" and len(re.findall(rb"/Type\s*/Page(?!s)", data)) == 4
