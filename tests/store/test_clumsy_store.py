"""A clumsy caver and a busy machine (issue 21 item 11, the store's bullets;
``tests/data/repro/r3-db-path-clumsy.sh``): ``--db ""``, a mistyped path, a store that cannot be
written, a store another process holds, ``calib delete`` without a question."""

from __future__ import annotations

import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

import distoxcal
from distoxcal import notices
from distoxcal.cli.main import main
from distoxcal.store import Store, StoreBusyError, StoreInputError, StoreUnwritableError

from ..conftest import DATA

A = str(DATA / "real/distox2-a.csv")


def test_an_empty_db_is_refused_not_the_default(tmp_path: Path,
                                                monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.delenv("DISTOXCAL_DB", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "share"))
    assert main(["--db", "", "calib", "import", A, "--instrument", "x"]) == 2
    assert "--db ''" in capsys.readouterr().err
    assert list(tmp_path.rglob("*.sqlite")) == []


def test_a_mistyped_folder_is_not_made(tmp_path: Path,
                                       capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "no" / "such" / "s.sqlite"
    assert main(["--db", str(db), "calib", "list"]) == 2
    assert "no folder" in capsys.readouterr().err
    assert not (tmp_path / "no").exists()
    with pytest.raises(StoreInputError, match="a new store is made only in a folder"):
        Store(db)
    # a new store in a folder that exists is made, and said to be new
    assert main(["--db", str(tmp_path / "new.sqlite"), "calib", "list"]) == 0
    assert "a new, empty store" in capsys.readouterr().err
    assert main(["--db", str(tmp_path / "new.sqlite"), "calib", "list"]) == 0
    assert "new, empty" not in capsys.readouterr().err


def test_a_read_only_or_full_store_is_said_to_be_that(tmp_path: Path,
                                                       monkeypatch: pytest.MonkeyPatch) -> None:
    db = tmp_path / "s.sqlite"
    with Store(db) as st:
        st.add_instrument("cave", family="x310")
        st._db.conn.execute("PRAGMA max_page_count = 1")  # the disk is full, as SQLite sees it
        with pytest.raises(StoreUnwritableError, match=r"the disk is full.*intact"):
            st.add_instrument("other", comment="x" * 100_000)
        assert [i.name for i in st.instruments()] == ["cave"]
    # a read-only file (as on a read-only mount): opened, the first write says why it fails
    real = sqlite3.connect

    def read_only(path: str, *a: object, **k: object) -> sqlite3.Connection:
        return real(f"file:{path}?mode=ro", *a, uri=True, **k)  # type: ignore[arg-type]

    monkeypatch.setattr(sqlite3, "connect", read_only)
    with Store(db) as st:
        assert st.instrument("cave").family == "x310"
        with pytest.raises(StoreUnwritableError, match=r"read-only.*intact"):
            st.add_instrument("other")


HOLD = """
import sqlite3, sys, time
c = sqlite3.connect(sys.argv[1], isolation_level=None)
c.execute("BEGIN IMMEDIATE")
print("held", flush=True)
time.sleep(float(sys.argv[2]))
"""


def test_a_store_held_by_another_process_is_waited_for_out_loud(tmp_path: Path) -> None:
    db = tmp_path / "s.sqlite"
    Store(db).close()
    told: list[str] = []
    notices.listeners.append(told.append)
    try:
        holder = subprocess.Popen([sys.executable, "-c", HOLD, str(db), "1.0"],
                                  stdout=subprocess.PIPE, text=True)
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with Store(db, timeout=20) as st:
            t = time.monotonic()
            st.add_instrument("cave")
            assert time.monotonic() - t > 0.4
        holder.wait(10)
        holder.stdout.close()
        assert len(told) == 1 and "waiting for it" in told[0], told
        assert f"process {holder.pid}" in told[0], told
        told.clear()
        holder = subprocess.Popen([sys.executable, "-c", HOLD, str(db), "4"],
                                  stdout=subprocess.PIPE, text=True)
        assert holder.stdout is not None and holder.stdout.readline().strip() == "held"
        with Store(db, timeout=1.0) as st, \
                pytest.raises(StoreBusyError, match=rf"process {holder.pid}.*nothing was changed"):
            st.add_instrument("other")
        holder.kill()
        holder.wait(10)
        holder.stdout.close()
    finally:
        notices.listeners.remove(told.append)


def test_calib_delete_asks(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = str(tmp_path / "s.sqlite")
    with Store(db) as st:
        st.add_instrument("x", family="x310")
        st.import_shots(distoxcal.load(A), name="jan", instrument="x")
    capsys.readouterr()
    assert main(["--db", db, "calib", "delete", "jan"]) == 2  # no terminal, no --yes
    assert "--yes to confirm" in capsys.readouterr().err
    with Store(db) as st:
        assert [c.name for c in st.calibrations()] == ["jan"]
    assert main(["--db", db, "calib", "delete", "jan", "--yes"]) == 0
