"""The command line: text and JSON output, exit codes, errors and help."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from distoxcal.cli.main import (
    EXIT_BAD_INPUT,
    EXIT_BAD_VERDICT,
    EXIT_NOT_CONVERGED,
    build_parser,
    main,
)

from .conftest import DATA

A = str(DATA / "real/distox2-a.csv")


def test_text_output(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", A, "--groups", "four", "--algorithm", "linear"]) == 0
    out = capsys.readouterr().out
    assert "Gx   0.0996   1.7192   0.0014  -0.0139" in out
    assert "Average error: 0.4245° (Heeb's delta 0.759)" in out
    assert "Iterations: 37 (converged)" in out
    assert "5709086e17001dff82fe4100" in out
    assert "Error histogram" in out
    # per-shot table: index, group, error, uncalibrated azimuth, clino, roll
    assert "    4      1   1.052    269.53  -85.58   60.69  error>1°" in out


def test_no_shots_table(capsys: pytest.CaptureFixture[str]) -> None:
    main(["calibrate", A, "--no-shots"])
    assert "azimuth°" not in capsys.readouterr().out


def test_not_converged_exit_code(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["calibrate", str(DATA / "real/distox1-c.csv"), "--groups", "four", "--json",
                 "--algorithm", "linear"])
    # Not converged, and its raw G and M frames are mirror images: the bad verdict's exit 4
    # wins over 3 (exit 3 alone: tests/verdict/test_verdict_cli.py).
    assert code == EXIT_BAD_VERDICT != EXIT_NOT_CONVERGED
    cap = capsys.readouterr()
    d = json.loads(cap.out)
    assert d["converged"] is False and d["iterations"] == 200
    assert d["flags"]["saturated"] == [20, 35]
    assert "warning:" in cap.err


def test_bad_file_names_line_and_field(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    p = tmp_path / "bad.csv"
    p.write_text("gx,gy,gz,mx,my,mz,group\n1,2,3,4,5,6,1\n1,2,3,4,5,abc,1\n")
    assert main(["calibrate", str(p)]) == EXIT_BAD_INPUT
    err = capsys.readouterr().err
    assert err.startswith("error: ")
    assert f"{p}:3: field mz" in err


def test_missing_file(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", "/nonexistent/x.csv"]) == EXIT_BAD_INPUT
    assert "no such file" in capsys.readouterr().err


def test_bad_option_is_bad_input(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as ei:
        main(["calibrate", A, "--algorithm", "cubic"])
    assert ei.value.code == EXIT_BAD_INPUT
    assert "error:" in capsys.readouterr().err
    assert main(["calibrate", A, "--eps", "-1"]) == EXIT_BAD_INPUT


def test_eps_warning_goes_to_stderr(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["calibrate", A, "--eps", "1e-9", "--json", "--algorithm", "linear"]) == 0
    cap = capsys.readouterr()
    assert "warning: eps=1e-09" in cap.err
    assert json.loads(cap.out)["eps"] == 1e-6


def test_every_command_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    parser = build_parser()
    sub = next(a for a in parser._actions if a.dest == "command")
    names = list(sub.choices)  # type: ignore[union-attr]
    assert "calibrate" in names
    for name in names:
        with pytest.raises(SystemExit) as ei:
            main([name, "--help"])
        assert ei.value.code == 0
        assert "usage: distoxcal" in capsys.readouterr().out
