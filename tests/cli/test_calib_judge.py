"""``calib coverage|validate|crossval|report`` and ``calib compute``'s algorithm options."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from distoxcal.cli.main import main

DATA = Path(__file__).resolve().parent.parent / "data"


@pytest.fixture
def db(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> str:
    path = str(tmp_path / "j.sqlite")
    assert main(["--db", path, "import-topodroid",
                 str(DATA / "formats/topodroid-device10.sqlite")]) == 0
    for name, alg in (("DX2A", "linear"), ("DX2B", "ml")):
        assert main(["--db", path, "calib", "compute", name, "--algorithm", alg, "--no-shots",
                     "--json"]) == 0
    capsys.readouterr()
    return path


def run(db: str, capsys: pytest.CaptureFixture[str], *argv: str) -> dict:
    assert main(["--db", db, *argv, "--json"]) == 0
    return json.loads(capsys.readouterr().out)


def test_coverage(db: str, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    png = tmp_path / "c.png"
    d = run(db, capsys, "calib", "coverage", "DX2A", "--png", str(png))
    assert d["raw"] > 95 and d["calibrated"] > 95 and d["warning"] is None
    assert png.read_bytes()[:4] == b"\x89PNG"


def test_validate(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    d = run(db, capsys, "calib", "validate", "DX2A", "DX2B")
    assert 0 < d["difference"]["mean_deg"] < 1 and len(d["difference"]["values_deg"]) == 110
    assert d["a_on_b"]["mean_deg"] > 0 and d["b_on_a"]["max_deg"] >= d["b_on_a"]["mean_deg"]


def test_crossval_reproduces_the_honest_figures(db: str,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    d = run(db, capsys, "calib", "crossval", "DX2A")
    assert d["in_sample"]["rms_deg"] == pytest.approx(0.478, abs=0.002)
    assert d["crossval"]["rms_deg"] == pytest.approx(0.552, abs=0.002)
    assert d["crossval"]["mean_deg"] == pytest.approx(0.483, abs=0.002)
    assert d["crossval"]["max_deg"] == pytest.approx(1.174, abs=0.002)


def test_report(db: str, capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    out = tmp_path / "r.html"
    assert run(db, capsys, "calib", "report", "DX2B", "-o", str(out))["report"] == str(out)
    text = out.read_text()
    assert "DistoX-1234 (DistoX2 (X310)" in text and "leave one group out" in text


def test_compute_takes_calibrates_options(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    d = run(db, capsys, "calib", "compute", "DX2A", "--algorithm", "min", "--beta", "1.5",
            "--no-shots")
    assert d["result"]["algorithm"] == "min"
    assert main(["--db", db, "instrument", "set", "DistoX-1234", "--firmware", "2.1"]) == 0
    capsys.readouterr()
    d = run(db, capsys, "calib", "compute", "DX2A", "--algorithm", "auto", "--no-shots")
    assert "lacks non-linear" in json.dumps(d)


def test_shots_without_groups_are_covered_as_they_are_computed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Downloaded shots carry no groups in the store; the fit groups them in fours. Their
    # coverage, before and after the computation, and the write's check are of those groups:
    # it was 0 % in the write's check ("angle coverage 0.0% is below 95%" on every download).
    import distoxcal
    from distoxcal.coverage import coverage
    from distoxcal.store import Store
    from distoxcal.workflow import preflight, source_from_store

    real = distoxcal.load(DATA / "real/distox2-a.csv")
    bare = distoxcal.Shots.from_arrays(real.raw)  # as downloaded: no groups
    fours = coverage(real.with_groups(distoxcal.calibrate(bare).groups)).raw
    assert fours > 95
    db = str(tmp_path / "d.sqlite")
    with Store(db) as st:
        st.add_instrument("club", family="x310")
        st.new_calibration("dl", instrument="club")
        st.add_shots("dl", bare)
    assert run(db, capsys, "calib", "coverage", "dl")["raw"] == pytest.approx(fours, abs=1e-9)
    assert main(["--db", db, "calib", "compute", "dl", "--json"]) == 0
    capsys.readouterr()
    d = run(db, capsys, "calib", "coverage", "dl")
    assert d["raw"] == pytest.approx(fours, abs=1e-9) and d["warning"] is None
    with Store(db) as st:
        pf = preflight(source_from_store(st, "dl"), "x310", "2.5")
    assert not [w for w in pf.warnings if "coverage" in w], pf.warnings
