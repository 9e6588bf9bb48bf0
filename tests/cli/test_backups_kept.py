"""An instrument's coefficient backups: listed (issue 26 item 8), and never deleted without a
word (issue 21 item 3; ``tests/data/repro/r3-delete-instrument-drops-backups.sh``: deleting an
instrument removed its backups, with no ``--force`` needed and nothing said)."""

from __future__ import annotations

import pytest

from distoxcal.store import Store

from .conftest import js, run

OLD = bytes(range(52))


@pytest.fixture
def kept(db: str) -> str:
    """A store with instrument cave, no calibration, and two backups read from it."""
    with Store(db) as st:
        st.add_instrument("cave", family="x310")
        st.add_backup("cave", OLD, origin="read from /dev/rfcomm0 before writing jan",
                      read_at="2026-12-20T10:00:00+00:00")
        st.add_backup("cave", OLD[::-1], origin="read from /dev/rfcomm0",
                      read_at="2026-12-21T10:00:00+00:00")
    return db


def test_deleting_an_instrument_with_backups_needs_force_and_names_them(
        kept: str, capsys: pytest.CaptureFixture[str]) -> None:
    code, _, err = run(capsys, kept, "instrument", "delete", "cave")
    assert code == 2
    assert "2 coefficient backup(s) (backups 1, 2" in err and "--force" in err, err
    with Store(kept) as st:
        assert len(st.backups(instrument="cave")) == 2
    code, out, _ = run(capsys, kept, "instrument", "delete", "cave", "--force")
    assert code == 0 and "and 2 coefficient backup(s)" in out, out


def test_backups_are_listed(kept: str, capsys: pytest.CaptureFixture[str]) -> None:
    got = js(capsys, kept, "instrument", "backups", "cave")
    assert [b["id"] for b in got["backups"]] == [1, 2]
    assert got["backups"][0]["coeff_hex"] == OLD.hex()
    shown = js(capsys, kept, "instrument", "show", "cave")
    assert [b["read_at"] for b in shown["backup_list"]] == ["2026-12-20T10:00:00+00:00",
                                                           "2026-12-21T10:00:00+00:00"]
    assert shown["backups"] == 2 and shown["unfinished_writes"] == []
    code, out, _ = run(capsys, kept, "instrument", "show", "cave")
    assert code == 0 and "2 coefficient backup(s)" in out
    assert "before writing jan" in out and "write-coeff --restore ID" in out, out
