"""Findings of issues 10 and 13 on the store's commands, each reproduced as it was reported."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from distoxcal.cli.main import build_parser, main

from ..conftest import DATA
from .conftest import TD, A, js, run, subcommands

B = str(DATA / "real/distox2-b.csv")


def test_shot_group_set_before_or_after_the_shots(db: str,
                                                  capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 10 finding 7: the README's ``shot group DX2B --set 7 5-8`` failed."""
    js(capsys, db, "import-topodroid", TD)
    g = js(capsys, db, "shot", "group", "DX2B", "--set", "7", "5-8")["groups"]
    assert [g[str(s)] for s in range(5, 9)] == [7, 7, 7, 7]
    g = js(capsys, db, "shot", "group", "DX2B", "9-10", "--set", "8")["groups"]
    assert [g[str(s)] for s in (9, 10)] == [8, 8]
    code, _, err = run(capsys, db, "shot", "group", "DX2B", "--set", "x", "1")
    assert code == 2 and "--set" in err


def test_a_huge_shot_range_is_clipped_to_the_shots(db: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 13 defect 5: ``shot delete NAME 1-99999999999`` built the whole range (24 GB)."""
    js(capsys, db, "import-topodroid", TD)
    d = js(capsys, db, "shot", "delete", "DX2A", "50-99999999999")
    assert d["deleted"] == list(range(50, 57)) and d["changed"] == 7
    code, _, err = run(capsys, db, "shot", "undelete", "DX2A", "1-99999999999999999999")
    assert code == 2 and "SHOT" in err


def test_validate_is_headed_a_against_b(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 10 finding 7: ``calib validate jan feb`` was headed "feb against jan"."""
    run(capsys, db, "instrument", "add", "dx", "--family", "x310")
    for name, f in (("jan", A), ("feb", B)):
        run(capsys, db, "calib", "import", "--add-instrument",
            f, "--name", name, "--instrument", "dx")
        assert run(capsys, db, "calib", "compute", name, "--algorithm", "linear")[0] in (0, 3)
    code, out, _ = run(capsys, db, "calib", "validate", "jan", "feb")
    assert code == 0 and out.splitlines()[0] == "Validation of jan against feb"


def test_help_cites_no_spec_section(capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 10 finding 7: help texts cited "calibration.md 5.3" and "beyond.md 2"."""
    p = build_parser()
    bad = []
    for cmd in subcommands(p):
        with pytest.raises(SystemExit):
            main([*cmd, "--help"])
        text = capsys.readouterr().out
        if re.search(r"\b(calibration|beyond|instruments)\.md\b", text):
            bad.append(" ".join(cmd))
    assert not bad


def test_database_errors_name_the_file_from_the_environment(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 13 defect 13: errors read "database : ..." when the path came from DISTOXCAL_DB."""
    junk = tmp_path / "junk.sqlite"
    junk.write_bytes(b"SQLite format 3\x00" + b"\xff" * 200)
    monkeypatch.setenv("DISTOXCAL_DB", str(junk))
    code = main(["calib", "list"])
    err = capsys.readouterr().err
    assert code == 1 and str(junk) in err and "database :" not in err


def test_listings_survive_non_finite_values(db: str, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 13 defect 12: TopoDroid's Infinity values made every listing crash."""
    js(capsys, db, "import-topodroid", str(DATA / "repro/topodroid-inf-figures.sqlite"))
    js(capsys, db, "import-topodroid", str(DATA / "repro/topodroid-inf-shot-error.sqlite"),
       "--skip-existing")
    for cal in js(capsys, db, "calib", "list")["calibrations"]:
        js(capsys, db, "calib", "show", cal["name"], "--instrument", cal["instrument"])
        js(capsys, db, "calib", "results", cal["name"], "--instrument", cal["instrument"])
        js(capsys, db, "shot", "list", cal["name"], "--instrument", cal["instrument"])


def test_main_maps_errors_by_their_exit_code(db: str, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 10 item 6: the command line's exit code is the error class's ``exit_code``."""
    from distoxcal.cli import instrument_cmd
    from distoxcal.errors import DistoxcalError

    class OddError(DistoxcalError):
        exit_code = 7

    def boom(args: object) -> int:
        raise OddError("odd")

    monkeypatch.setattr(instrument_cmd, "run_list", boom)
    code, _, err = run(capsys, db, "instrument", "list")
    assert code == 7 and "error: odd" in err
    code, _, err = run(capsys, db, "calib", "show", "nothing")  # NotFoundError: exit 2
    assert code == 2 and "no calibration 'nothing'" in err


def test_after_a_backup_the_commands_use_the_computed_result(
        db: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    """Issue 10 finding 1 / issue 13 defect 1: after write-coeff kept the instrument's old
    block, report and crossval failed, coverage showed "calibrated -", show and export gave the
    old block as the calibration's coefficients."""
    from distoxcal.store import Store

    run(capsys, db, "instrument", "add", "dx", "--family", "x310", "--firmware", "2.5")
    run(capsys, db, "calib", "import", "--add-instrument", A, "--name", "jan", "--instrument", "dx")
    computed = js(capsys, db, "calib", "compute", "jan", "--algorithm", "linear")["result"]
    with Store(db) as st:  # as device write-coeff keeps the block it replaces
        st.add_backup("dx", bytes(52), calibration="jan", origin="backup:serial before result")
    shown = js(capsys, db, "calib", "show", "jan")
    assert shown["coeff_hex"] == computed["coeff_hex"] != bytes(52).hex()
    assert js(capsys, db, "calib", "coverage", "jan")["calibrated"] is not None
    assert js(capsys, db, "calib", "crossval", "jan")["crossval"]["rms_deg"] > 0
    assert js(capsys, db, "calib", "report", "jan", "-o", str(tmp_path / "r.html"))
    js(capsys, db, "calib", "export", "jan", str(tmp_path / "jan.csv"))
    assert "# GA" in (tmp_path / "jan.csv").read_text()
    assert [r["id"] for r in js(capsys, db, "calib", "results", "jan")["results"]] == [
        computed["id"]]
