"""The verdict on the command line: exit 4 for a bad one, shown in the text and the JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from distoxcal.cli.main import EXIT_BAD_VERDICT, EXIT_OK, main

DATA = Path(__file__).parent.parent / "data"
EXT = DATA / "external"
ALGORITHMS = ("auto", "linear", "ml")


def test_cli_exit_codes(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", str(EXT / "ponycal-lwb-rr1/LWB-RR1.csv"), "--no-shots"]) \
        == EXIT_BAD_VERDICT
    cap = capsys.readouterr()
    assert "Verdict: BAD" in cap.out and "mirrored-axes" in cap.err
    assert main(["calibrate", str(DATA / "real/distox2-a.csv"), "--json"]) == EXIT_OK
    v = json.loads(capsys.readouterr().out)["verdict"]
    assert v["level"] == "good" and v["reasons"] == [] and 0.9 < v["design_ratio"] < 1.1
    # A set the project never saw, written by the simulator with one axis negated.
    for k, change in enumerate((["--flip", "mz"], ["--swap", "mx,my"], ["--flip", "gx"])):
        out = tmp_path / f"sim{k}"
        assert main(["simulate", str(out), "--seed", str(4801 + k), *change]) == 0
        capsys.readouterr()
        for algorithm in ALGORITHMS:
            assert main(["calibrate", str(out / "calib.csv"), "--algorithm", algorithm,
                         "--json"]) == EXIT_BAD_VERDICT
            d = json.loads(capsys.readouterr().out)
            assert "mirrored-axes" in [x["code"] for x in d["verdict"]["reasons"]]


def test_calib_compute_exits_4_on_a_bad_verdict(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    db = str(tmp_path / "t.sqlite")
    assert main(["--db", db, "instrument", "add", "pony", "--family", "other"]) == 0
    assert main(["--db", db, "calib", "import", "--add-instrument",
                 str(EXT / "ponycal-lwb-rr1/LWB-RR1.csv"),
                 "--name", "rr1", "--instrument", "pony"]) == 0
    capsys.readouterr()
    assert main(["--db", db, "calib", "compute", "rr1", "--json"]) == EXIT_BAD_VERDICT
    d = json.loads(capsys.readouterr().out)
    assert d["result"]["sets"][0]["verdict"]["level"] == "bad"


def test_not_converged_alone_exits_3(capsys: pytest.CaptureFixture[str]) -> None:
    """SAP's pu.csv does not converge with Heeb's linear fit in 200 iterations; its verdict is
    doubtful (its design), not bad, so the exit code stays 3."""
    code = main(["calibrate", str(EXT / "sap5-calibration-tests/pu.csv"), "--algorithm",
                 "linear", "--json"])
    assert code == 3
    d = json.loads(capsys.readouterr().out)
    assert d["converged"] is False and d["verdict"]["level"] == "doubtful"


def test_simulate_names_its_outliers_from_1(tmp_path: Path,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    """As ml and every shot table number them (the text once said "[12, 17]", 0-based)."""
    assert main(["simulate", str(tmp_path), "--seed", "4961", "--outliers", "2"]) == 0
    out = capsys.readouterr().out
    truth = json.loads((tmp_path / "truth.json").read_text())
    first, second = (i + 1 for i in truth["outlier_shots"])
    assert f"outlier shots {first}, {second};" in out


def test_simulate_refuses_a_swap_across_sensors(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["simulate", str(tmp_path), "--seed", "1", "--swap", "gx,mx"]) == 2
    assert "swap" in capsys.readouterr().err


def test_the_report_shows_the_verdict(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "r.html"
    assert main(["calibrate", str(EXT / "ponycal-lwb-rr1/LWB-RR1.csv"), "--no-shots",
                 "--report", str(out)]) == EXIT_BAD_VERDICT
    text = out.read_text()
    assert "<th>verdict</th><td>bad: mirrored-axes</td>" in text
    assert "<h2>Verdict: bad</h2>" in text and "--axes gx,-gy,gz,mx,my,mz" in text


def _angles_deg(text: str) -> list[float]:
    import re

    return [float(x) for x in re.findall(r"(-?\d+(?:\.\d+)?)°", text)]


def test_a_stopped_fit_is_bad_and_shows_no_meaningless_angle(
        capsys: pytest.CaptureFixture[str]) -> None:
    """SAP's ab.json (24 shots, two groups): ml stopped at 5.7° mean error with a bound of
    234°, and its leave-one-group-out RMS (0.72°) came out below its in-sample RMS (6.2°), which
    made auto choose it. Auto now takes linear (which also stops, at 1.4°) and says bad."""
    ab = str(DATA / "real/sap/cal_data/ab.json")
    assert main(["calibrate", ab, "--no-shots"]) == EXIT_BAD_VERDICT
    cap = capsys.readouterr()
    assert "Algorithm: linear" in cap.out and "cross-validation failed for ml" in cap.err
    assert "not-converged (bad)" in cap.out
    assert max(abs(a) for a in _angles_deg(cap.out)) <= 180.0
    assert main(["calibrate", ab, "--no-shots", "--algorithm", "ml"]) == EXIT_BAD_VERDICT
    out = capsys.readouterr().out
    assert "Uncertainty (Cramér-Rao bound): not determined" in out
    assert max(abs(a) for a in _angles_deg(out)) <= 180.0
    assert main(["calibrate", ab, "--algorithm", "ml", "--json"]) == EXIT_BAD_VERDICT
    d = json.loads(capsys.readouterr().out)
    assert d["bound_determined"] is False and d["bound_rms_deg"] is None


def test_simulate_a_station_near_iron_from_the_command_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "iron"
    assert main(["simulate", str(out), "--seed", "4340", "--iron", "5:0.04:2.5", "--sigma-g",
                 "30", "--sigma-m", "60", "--point", "0.2"]) == EXIT_OK
    capsys.readouterr()
    assert json.loads((out / "truth.json").read_text())["iron"] == [[5, 0.04, 2.5]]
    assert main(["calibrate", str(out / "calib.csv"), "--algorithm", "linear", "--json"]) == 0
    v = json.loads(capsys.readouterr().out)["verdict"]
    assert v["level"] == "doubtful"
    assert any(r["code"] == "field-anomaly" and "group 5 (shots 17, 18, 19, 20)" in r["text"]
               for r in v["reasons"])
    assert main(["simulate", str(out), "--seed", "1", "--iron", "5:x"]) == 2
