"""The command line of axes, targets and the site: calibrate, calib, instrument, check-targets."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import distoxcal
from distoxcal.cli.main import main
from distoxcal.coefficients import Coefficients
from distoxcal.store import Store

from ..conftest import DATA

PONY = DATA / "external" / "ponycal-lwb-rr1"
RR1 = str(PONY / "LWB-RR1.csv")
G_FIX = "gx,-gy,gz,mx,my,mz"


def run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, Any, str]:
    code = main(list(argv))
    out, err = capsys.readouterr()
    try:
        return code, json.loads(out), err
    except ValueError:
        return code, out, err


def test_calibrate_axes(capsys: pytest.CaptureFixture[str]) -> None:
    code, d, _ = run(capsys, "calibrate", RR1, "--algorithm", "linear", "--axes", G_FIX,
                     "--json")
    fixed = distoxcal.calibrate(PONY / "LWB-RR1-gyflip.csv", algorithm="linear")
    assert code == 0 and d["coeff_hex"] == fixed.coefficients.block.hex()
    assert d["settings"]["axes"] == G_FIX
    code, _, err = run(capsys, "calibrate", RR1, "--axes", "gx,gy,gz,mx,mx,mz")
    assert code == 2 and "axes='gx,gy,gz,mx,mx,mz'" in err and "mx is given twice" in err
    code, _, err = run(capsys, "calibrate", RR1, "--axes2", "gx,gy,gz,mx,my,mz")
    assert code == 2 and "axes2" in err


def test_calibrate_site(capsys: pytest.CaptureFixture[str]) -> None:
    argv = ["calibrate", RR1, "--algorithm", "linear", "--axes", G_FIX, "--site",
            "47.5,13.6,1600", "--date", "2022-07-01"]
    code, d, _ = run(capsys, *argv, "--json")
    assert code == 0
    site = d["site"]
    assert site["model"] == "WMM-2020" and site["site"]["altitude_m"] == 1600.0
    assert site["dip_deg"] == pytest.approx(63.91, abs=0.01)
    assert site["calibrated_dip_deg"] == pytest.approx(d["dip_deg"])
    assert site["dip_difference_deg"] == pytest.approx(d["dip_deg"] - site["dip_deg"])
    code, text, _ = run(capsys, *argv, "--no-shots")
    assert code == 0 and "expected at 47.5,13.6,1600 (WMM-2020" in text
    assert "declination for the survey +4.31°" in text
    code, _, err = run(capsys, "calibrate", RR1, "--date", "2022-07-01")
    assert code == 2 and "a site with it" in err
    code, _, err = run(capsys, "calibrate", RR1, "--site", "47.5")
    assert code == 2 and "site='47.5'" in err


def test_the_instruments_map_applies_to_its_calibrations(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = str(tmp_path / "s.sqlite")
    code, _, err = run(capsys, "--db", db, "instrument", "add", "pony", "--axes", "gx,gy")
    assert code == 2 and "axes='gx,gy'" in err
    code, d, _ = run(capsys, "--db", db, "instrument", "add", "pony", "--axes", G_FIX, "--json")
    assert code == 0 and d["axes"] == G_FIX and d["axes2"] is None
    code, text, _ = run(capsys, "--db", db, "instrument", "show", "pony")
    assert f"axes: {G_FIX}" in text
    assert run(capsys, "--db", db, "calib", "import", "--add-instrument",
               RR1, "--name", "rr1", "--instrument",
               "pony")[0] == 0
    fixed = distoxcal.calibrate(PONY / "LWB-RR1-gyflip.csv", algorithm="linear")
    code, d, _ = run(capsys, "--db", db, "calib", "compute", "rr1", "--algorithm", "linear",
                     "--json")
    assert code == 0 and d["coeff_hex"] == fixed.coefficients.block.hex()
    # --axes overrides the instrument's map.
    code, d, _ = run(capsys, "--db", db, "calib", "compute", "rr1", "--algorithm", "linear",
                     "--axes", "gx,gy,gz,mx,my,mz", "--json")
    # As published: not converged, and mirrored (exit 4 where the verdict says so).
    assert code in (3, 4) and d["coeff_hex"] != fixed.coefficients.block.hex()
    # calibrate FILE --instrument takes the map too.
    code, d, _ = run(capsys, "--db", db, "calibrate", RR1, "--instrument", "pony",
                     "--algorithm", "linear", "--json")
    assert code == 0 and d["coeff_hex"] == fixed.coefficients.block.hex()
    # The stored shots stay as read.
    with Store(db) as st:
        assert np.array_equal(st.shots("rr1").shots.raw, distoxcal.load(RR1).raw)
    # The latest stored result checks against the targets with its own map.
    code, d, _ = run(capsys, "--db", db, "check-targets", RR1, "--targets",
                     str(PONY / "truth.csv"), "--calib", "rr1", "--json")
    assert code == 0  # the latest result is the one with the published axes
    assert d["calibrations"][0]["rms_deg"] > 45
    run(capsys, "--db", db, "calib", "compute", "rr1", "--algorithm", "linear")
    code, d, _ = run(capsys, "--db", db, "check-targets", RR1, "--targets",
                     str(PONY / "truth.csv"), "--calib", "rr1", "--json")
    assert d["calibrations"][0]["rms_deg"] <= 0.4 and d["calibrations"][0]["axes"] == G_FIX
    code, d, _ = run(capsys, "--db", db, "instrument", "set", "pony", "--axes", "none",
                     "--json")
    assert code == 0 and d["axes"] is None
    code, _, err = run(capsys, "--db", db, "instrument", "set", "pony", "--axes", "gx,-gz")
    assert code == 2 and "axes='gx,-gz'" in err


def test_a_calibrations_site(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = str(tmp_path / "s.sqlite")
    run(capsys, "--db", db, "instrument", "add", "pony", "--axes", G_FIX)
    run(capsys, "--db", db, "calib", "import", "--add-instrument",
        RR1, "--name", "rr1", "--instrument", "pony")
    code, _, err = run(capsys, "--db", db, "calib", "set", "rr1", "--site", "91,0")
    assert code == 2 and "site='91,0'" in err
    code, d, _ = run(capsys, "--db", db, "calib", "set", "rr1", "--site", "47.5,13.6,1600",
                     "--date", "2022-07-01", "--json")
    assert code == 0 and d["site"] == "47.5,13.6,1600"
    code, d, _ = run(capsys, "--db", db, "calib", "compute", "rr1", "--algorithm", "linear",
                     "--json")
    assert code == 0 and d["site"]["model"] == "WMM-2020"
    assert d["site"]["declination_deg"] == pytest.approx(4.31, abs=0.01)
    code, text, _ = run(capsys, "--db", db, "calib", "compute", "rr1", "--algorithm", "linear",
                        "--no-shots")
    assert "site: 47.5,13.6,1600" in text and "Dip 66.77° against 63.91°" in text
    code, text, _ = run(capsys, "--db", db, "calib", "show", "rr1")
    assert code == 0 and "Dip 66.77° against 63.91°" in text
    code, d, _ = run(capsys, "--db", db, "calib", "show", "rr1", "--json")
    assert d["site"]["dip_deg"] == pytest.approx(63.91, abs=0.01)
    code, d, _ = run(capsys, "--db", db, "calib", "set", "rr1", "--site", "none", "--json")
    assert d["site"] is None


def test_an_imported_block_checks_against_targets(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """A result imported from TopoDroid has only its block: check-targets decodes it."""
    db = str(tmp_path / "s.sqlite")
    assert run(capsys, "--db", db, "import-topodroid",
               str(DATA / "formats/topodroid-device10.sqlite"))[0] == 0
    with Store(db) as st:
        stored = st.latest_result("DX2A")
        assert stored is not None and not stored.results
        shots = st.shots("DX2A").shots
        block = Coefficients.from_block(stored.block[:52])
    known = block.angles(shots.raw_f64)
    known[:, 0] = (known[:, 0] + 5.0) % 360  # surveyed to true north, 5° east of magnetic
    lines = ["gx,gy,gz,mx,my,mz,azimuth,clino"] + [
        ",".join(map(str, shots.raw[i])) + f",{known[i, 0]:.6f},{known[i, 1]:.6f}"
        for i in range(len(shots))]
    f = tmp_path / "t.csv"
    f.write_text("\n".join(lines) + "\n")
    code, d, _ = run(capsys, "--db", db, "check-targets", str(f), "--calib", "DX2A", "--json")
    c = d["calibrations"][0]
    assert code == 0 and c["n"] == len(shots) and c["rms_deg"] < 1e-3
    assert c["declination_deg"] == pytest.approx(5.0, abs=1e-3)


def test_an_instruments_second_map_leaves_a_one_set_file_alone(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = str(tmp_path / "s.sqlite")
    run(capsys, "--db", db, "instrument", "add", "cw", "--family", "cavway", "--axes", G_FIX,
        "--axes2", "gx,gy,gz,mx,-my,mz")
    code, d, _ = run(capsys, "--db", db, "calibrate", RR1, "--instrument", "cw", "--algorithm",
                     "linear", "--json")
    assert code == 0 and d["settings"]["axes"] == G_FIX and "axes2" not in d["settings"]
