"""A caver's words where a program's were (issue 26, 11): what the verdict, the command line and
the report say of a calibration."""

from __future__ import annotations

import pytest

import distoxcal
from distoxcal.cli.main import main

from .conftest import DATA


def test_the_verdict_says_what_the_design_leaves_in_words() -> None:
    r = distoxcal.calibrate(distoxcal.load(DATA / "real/distox2-a.csv"), algorithm="linear")
    assert r.verdict is not None and r.verdict.design_ratio is not None
    text = r.verdict.text()
    assert "design leaves" not in text and " x the uncertainty" not in text
    assert f"leave the calibration {r.verdict.design_ratio:.2f} times as uncertain as the " \
           "standard 56 shots (14 directions at 4 rolls)" in text


def test_calibrate_names_its_figures_in_words(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", str(DATA / "formats/topodroid-export-two-sensors.csv"),
                 "--algorithm", "linear", "--no-shots", "--no-crossval"]) == 0
    out = capsys.readouterr().out
    assert "Dir. diff." not in out and "BH delta" not in out
    assert "Direction difference of the two sensor sets: " in out
    assert "(Heeb's delta " in out


def test_the_simulator_says_how_many_shots_it_holds(capsys: pytest.CaptureFixture[str]) -> None:
    # it said "112 packet(s) waiting", then "112 shot(s)": a DistoX2 sends each calibration
    # shot as a G and an M packet, and the simulated caver takes the design's 14 x 4 = 56
    for family in ("x310", "cavway"):
        assert main(["device", "simulate", "--family", family, "--seed", "1", "--for",
                     "0.05"]) == 0
        err = capsys.readouterr().err
        assert "packet(s) waiting" not in err and "56 shot(s) in its memory to download" in err
