"""What the command line says of files it cannot take, and text from files that is never read
as markup (issue 21 item 8; issue 26 item 10)."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from .conftest import TD, A, run


@pytest.mark.parametrize("suffix", [".pdf", ".html"])
def test_a_name_with_mathtext_makes_a_report(tmp_path: Path, db: str, suffix: str,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    """r3-pdf-mathtext-name.sh: a file named ``$\\foo$.csv`` crashed the PDF report with
    matplotlib's mathtext ("Unknown symbol: \\foo"); the name is text, never markup."""
    src = tmp_path / "$\\foo$.csv"
    shutil.copy(A, src)
    out = tmp_path / f"out{suffix}"
    code, _, err = run(capsys, db, "calibrate", str(src), "--algorithm", "linear", "--no-shots",
                       "--no-crossval", "--report", str(out))
    assert code == 0, err
    assert "Traceback" not in err
    head = out.read_bytes()[:5]
    assert head == (b"%PDF-" if suffix == ".pdf" else b"<!DOC")
    if suffix == ".html":
        assert "$\\foo$" in out.read_text(encoding="utf-8")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([src.name, out.name])


def test_calibrate_on_a_topodroid_database_points_to_import_topodroid(
        db: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, db, "calibrate", TD)
    assert code == 2
    assert "not a UTF-8" not in err
    assert f"{TD}: a SQLite database" in err and "distoxcal import-topodroid FILE" in err


def test_calibrate_on_a_folder_says_it_is_a_folder(tmp_path: Path, db: str,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, db, "calibrate", str(tmp_path))
    assert code == 2
    assert err == f"error: {tmp_path}: is a folder, not a file: name a file in it\n"
