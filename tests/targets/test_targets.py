"""check-targets: calibrations against known directions (the ponycal targets, simulated ones)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import distoxcal
from distoxcal.cli.main import main
from distoxcal.errors import OptionError, ParseError
from distoxcal.targets import Targets, check_targets, read_group_targets, read_target_shots

from ..conftest import DATA

PONY = DATA / "external" / "ponycal-lwb-rr1"
G_FIX = "gx,-gy,gz,mx,my,mz"  # makes the frames agree, azimuths as surveyed
M_FIX = "gx,gy,gz,mx,-my,mz"  # makes the frames agree too, azimuths mirrored


def test_truth_table_reads() -> None:
    t = read_group_targets(PONY / "truth.csv")
    assert t.by_group and t.groups is not None
    assert t.groups.tolist() == list(range(1, 13))
    assert (t.azimuth[0], t.clino[0]) == (0.0, 21.05)


@pytest.mark.parametrize("algorithm", ["linear", "nonlinear", "ml"])
def test_targets_tell_which_single_axis_fix_is_right(algorithm: str) -> None:
    shots = distoxcal.load(PONY / "LWB-RR1.csv")
    targets = read_group_targets(PONY / "truth.csv")
    cals = {ax: distoxcal.calibrate(shots, algorithm=algorithm, axes=ax)
            for ax in (G_FIX, M_FIX)}
    res = check_targets(shots, targets, cals)
    right, wrong = res.checks
    assert res.best().name == G_FIX
    # SOURCE.md: every method reproduces the surveyed targets to 0.36 deg RMS on the G_y fix.
    assert right.headline.n == 12 and right.headline.rms_deg <= 0.4
    assert right.targets is not None and right.targets.clino_rms_deg < 0.2
    assert abs(right.declination_deg) < 0.2  # surveyed to magnetic north
    assert right.shots.n == 48 and right.shots.rms_deg < 0.6
    # The M_y fix agrees with itself just as well, and its azimuths run backwards.
    assert wrong.headline.rms_deg > 45 and wrong.headline.azimuth_rms_deg > 45
    assert wrong.headline.clino_rms_deg == pytest.approx(right.headline.clino_rms_deg, abs=0.05)


def test_the_published_axes_are_far_off_the_targets() -> None:
    shots = distoxcal.load(PONY / "LWB-RR1.csv")
    r = distoxcal.calibrate(shots, algorithm="ml")
    c = check_targets(shots, read_group_targets(PONY / "truth.csv"), r).checks[0]
    assert c.headline.rms_deg > 45  # SOURCE.md: about 99 deg RMS


def test_given_declination_is_used_not_fitted() -> None:
    sim = distoxcal.simulate(3)
    r = distoxcal.calibrate(sim.shots, algorithm="linear")
    test = distoxcal.Shots.from_arrays(sim.test_raw)
    known = Targets.per_shot((sim.test_angles[:, 0] + 10.0) % 360, sim.test_angles[:, 1])
    fitted = check_targets(test, known, r).checks[0]
    assert fitted.declination_fitted and fitted.declination_deg == pytest.approx(10.0, abs=0.1)
    assert fitted.shots.rms_deg < 0.5
    given = check_targets(test, known, r, declination=10.0).checks[0]
    assert not given.declination_fitted and given.declination_deg == 10.0
    assert given.shots.rms_deg < 0.5
    off = check_targets(test, known, r, declination=0.0).checks[0]
    assert off.shots.azimuth_rms_deg == pytest.approx(10.0, abs=0.5)


@pytest.mark.parametrize("flip", ["gx", "my"])
def test_a_mirrored_simulated_calibration_is_found(flip: str) -> None:
    sim = distoxcal.simulate(21, flip=(flip,))
    r = distoxcal.calibrate(sim.shots, algorithm="linear")
    test = distoxcal.Shots.from_arrays(sim.test_raw)
    known = Targets.per_shot(sim.test_angles[:, 0], sim.test_angles[:, 1])
    c = check_targets(test, known, r).checks[0]
    assert c.shots.rms_deg > 20


def write_target_csv(path: Path, sim: distoxcal.Simulation, n: int = 20) -> None:
    lines = ["gx,gy,gz,mx,my,mz,azimuth,clino"]
    for raw, ang in zip(sim.test_raw[:n], sim.test_angles[:n], strict=True):
        lines.append(",".join(str(round(v)) for v in raw) + f",{ang[0]:.4f},{ang[1]:.4f}")
    path.write_text("\n".join(lines) + "\n")


def test_target_shots_file_and_command(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    sim = distoxcal.simulate(8)
    f = tmp_path / "targets.csv"
    write_target_csv(f, sim)
    shots, targets = read_target_shots(f)
    assert len(shots) == 20 and not targets.by_group
    r = distoxcal.calibrate(sim.shots, algorithm="linear")
    res = tmp_path / "r.json"
    res.write_text(r.to_json())
    assert main(["check-targets", str(f), "--calib", str(res), "--json", "--items"]) == 0
    d = json.loads(capsys.readouterr().out)
    c = d["calibrations"][0]
    assert d["by_group"] is False and c["n"] == 20 and c["rms_deg"] < 0.5
    assert len(c["items"]) == 20 and c["items"][0]["shot"] == 1
    assert main(["check-targets", str(f), "--calib", str(res)]) == 0
    assert "RMS" in capsys.readouterr().out


def test_command_with_group_targets(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    shots = distoxcal.load(PONY / "LWB-RR1.csv")
    files = []
    for k, ax in enumerate((M_FIX, G_FIX)):
        p = tmp_path / f"fix{k}.json"
        p.write_text(distoxcal.calibrate(shots, algorithm="linear", axes=ax).to_json())
        files += ["--calib", str(p)]
    argv = ["check-targets", str(PONY / "LWB-RR1.csv"), "--targets", str(PONY / "truth.csv"),
            *files, "--json"]
    assert main(argv) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["best"].endswith("fix1.json")
    rms = [c["rms_deg"] for c in d["calibrations"]]
    assert rms[1] <= 0.4 < 45 < rms[0]
    assert [c["axes"] for c in d["calibrations"]] == [M_FIX, G_FIX]


def test_another_programs_result_with_axes(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["check-targets", str(PONY / "LWB-RR1.csv"), "--targets", str(PONY / "truth.csv"),
            "--calib", str(PONY / "topodroid/LWB-RR1-gyflip.bh.json"), "--axes", G_FIX, "--json"]
    assert main(argv) == 0
    c = json.loads(capsys.readouterr().out)["calibrations"][0]
    assert c["rms_deg"] == pytest.approx(0.362, abs=0.005)


def test_bad_inputs_name_the_place(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "t.csv"
    f.write_text("gx,gy,gz,mx,my,mz,azimuth\n1,2,3,4,5,6,10\n")
    with pytest.raises(ParseError, match="no clino column"):
        read_target_shots(f)
    f.write_text("gx,gy,gz,mx,my,mz,azimuth,clino\n1,2,3,4,5,6,10,abc\n")
    with pytest.raises(ParseError) as e:
        read_target_shots(f)
    assert (e.value.line, e.value.field, e.value.value) == (2, "clino", "abc")
    f.write_text("gx,gy,gz,mx,my,mz,azimuth,clino\n1,2,3,4,5,6,10,95\n")
    with pytest.raises(ParseError, match="clino is within"):
        read_target_shots(f)
    t = tmp_path / "truth.csv"
    t.write_text("group,azimuth_deg,inclination_deg\n1,10,5\n1,20,5\n")
    with pytest.raises(ParseError, match="appears twice") as e:
        read_group_targets(t)
    assert e.value.line == 3
    t.write_text("group,azimuth_deg,inclination_deg\n99,10,5\n")
    shots = distoxcal.load(PONY / "LWB-RR1.csv")
    r = distoxcal.calibrate(shots, algorithm="linear", axes=G_FIX)
    with pytest.raises(OptionError, match="none of its groups"):
        check_targets(shots, read_group_targets(t), r)
    bad = tmp_path / "bad.json"
    bad.write_text('{"aG": 1}')
    argv = ["check-targets", str(PONY / "LWB-RR1.csv"), "--targets", str(PONY / "truth.csv"),
            "--calib", str(bad)]
    assert main(argv) == 2
    assert "bad.json" in capsys.readouterr().err
    assert main([*argv[:-1], str(tmp_path / "missing.json")]) == 2


def test_result_is_frozen_and_serialisable() -> None:
    shots = distoxcal.load(PONY / "LWB-RR1.csv")
    r = distoxcal.calibrate(shots, algorithm="linear", axes=G_FIX)
    res = check_targets(shots, read_group_targets(PONY / "truth.csv"), [r])
    with pytest.raises(AttributeError):
        res.checks = ()  # type: ignore[misc]
    d = json.loads(json.dumps(res.to_dict(), allow_nan=False))
    assert d["calibrations"][0]["targets"]["n"] == 12
    assert np.isclose(d["calibrations"][0]["rms_deg"], res.checks[0].headline.rms_deg)
