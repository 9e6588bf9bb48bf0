"""The store's contract with the device layer and the front ends: lookups by id, backups kept
apart from results, download state beside the shots, families as the registry's keys."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

import distoxcal
from distoxcal.errors import OptionError
from distoxcal.shots import Shots
from distoxcal.store import NotFoundError, Store, StoreError
from distoxcal.store import _schema as schema
from distoxcal.workflow import compute

from ..conftest import DATA

A = DATA / "real/distox2-a.csv"


@pytest.fixture
def st(tmp_path: Path) -> Store:
    s = Store(tmp_path / "s.sqlite")
    s.add_instrument("X310-1", family="DistoX2", firmware="2.5")
    yield s  # type: ignore[misc]
    s.close()


def test_lookups_by_name_and_by_id(st: Store) -> None:
    inst = st.instrument("x310-1")
    assert inst.family == "x310" and st.instrument(inst.id) == inst
    cal = st.import_shots(distoxcal.load(A), name="jan", instrument=inst.id)
    assert st.calibration(cal.id) == st.calibration("JAN") == st.calibration(cal)
    assert st.calibration(cal.id, instrument="X310-1").id == cal.id
    with pytest.raises(NotFoundError):
        st.calibration(cal.id + 1)
    other = st.add_instrument("other-1")
    with pytest.raises(NotFoundError):
        st.calibration(cal.id, instrument=other.id)


def test_a_backup_is_never_the_latest_result(st: Store) -> None:
    """Issue 10 finding 1, issue 13 defect 1: a block read from the instrument before a write
    stays a backup; the calibration's latest (computed) result is still the computed one."""
    st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    computed = compute(st, "jan", algorithm="linear")
    old = bytes(range(52))
    b = st.add_backup("X310-1", old, calibration="jan", origin="backup:serial before result",
                      read_at=0)
    assert (b.block, b.read_at, b.calibration_id) == (old, "1970-01-01T00:00:00+00:00",
                                                      computed.calibration_id)
    latest = st.latest_result("jan")
    assert latest is not None and latest.id == computed.id and latest.block == computed.block
    assert [r.id for r in st.results("jan")] == [computed.id]
    assert st.backups(instrument="X310-1") == st.backups(calibration="jan") == [b]
    assert st.backup(b.id) == b and b.to_dict()["coeff_hex"] == old.hex()
    with pytest.raises(OptionError):
        st.add_backup("X310-1", b"short", origin="x")


def _old_store(path: Path) -> None:
    """A store made by the schema before backups: its backup kept as an imported result."""
    every = schema.MIGRATIONS
    schema.MIGRATIONS = every[:4]
    try:
        with Store(path) as old:
            old._db.conn.execute("INSERT INTO instruments (name, family, firmware, created) "
                                "VALUES ('X1', 'X310', '2.5', '')")
            old.import_shots(distoxcal.load(A), name="jan", instrument="X1")
            compute(old, "jan", algorithm="linear")
            old._db.conn.execute(
                "INSERT INTO results (calibration_id, created, origin, block) SELECT id, "
                "'2025-01-02T03:04:05+00:00', 'backup:serial before result 1', "
                "randomblob(52) FROM calibrations")
    finally:
        schema.MIGRATIONS = every


def test_migration_makes_families_keys_and_moves_backups(tmp_path: Path) -> None:
    _old_store(tmp_path / "old.sqlite")
    conn = sqlite3.connect(tmp_path / "old.sqlite")
    backup_block = conn.execute("SELECT block FROM results WHERE origin LIKE 'backup:%'"
                                ).fetchone()[0]
    conn.close()
    with Store(tmp_path / "old.sqlite") as st:
        assert st.instrument("X1").family == "x310"
        assert [r.origin for r in st.results("jan")] == ["distoxcal"]
        (b,) = st.backups(calibration="jan")
        assert (b.block, b.read_at, b.origin) == (backup_block, "2025-01-02T03:04:05+00:00",
                                                  "backup:serial before result 1")
        names = schema.applied_migrations(st._db)
        assert names[4:8] == ["0005_canonical_families", "0006_backups", "0007_downloads",
                              "0008_axes_and_site"]


def test_downloaded_shots_and_their_state_in_one_transaction(st: Store) -> None:
    cal = st.new_calibration("dl", instrument="X310-1")
    assert st.download_state(cal) is None
    shots = distoxcal.load(A)
    one = Shots.from_arrays(shots.raw[:2])
    seqs = st.add_downloaded_shots(cal, one, [1.0e9, None], {"next": 2, "pending": "ab"})
    assert seqs == [1, 2] and st.download_state("dl") == {"next": 2, "pending": "ab"}
    assert st.shots("dl").time[0] == 1.0e9
    two = Shots.from_arrays(shots.raw[:1], raw2=shots.raw[:1])  # wrong sensor sets: refused
    with pytest.raises(StoreError):
        st.add_downloaded_shots(cal, two, None, {"next": 3})
    with pytest.raises(OptionError):
        st.add_downloaded_shots(cal, one, None, {"bad": float("nan")})
    assert len(st.shots("dl")) == 2 and st.download_state(cal) == {"next": 2, "pending": "ab"}


def test_names_with_control_characters_are_refused(st: Store) -> None:
    """Issue 13 defect 13: an upload's file name with NUL became a calibration name."""
    for bad in ("a\x00b", "tab\there", "new\nline"):
        with pytest.raises(OptionError):
            st.new_calibration(bad, instrument="X310-1")
        with pytest.raises(OptionError):
            st.add_instrument(bad)


def test_tampered_values_give_clear_errors(st: Store) -> None:
    """Issue 13 defect 12: settings that are a JSON list gave TypeError."""
    st.new_calibration("c", instrument="X310-1")
    st._db.conn.execute("UPDATE calibrations SET settings = '[1, 2]'")
    with pytest.raises(StoreError, match="settings are damaged"):
        st.calibrations()


def test_topodroid_names_differing_in_case_both_come_in(tmp_path: Path) -> None:
    """Issue 13 defect 13: two TopoDroid calibrations "DX2A" and "dx2a" could not be imported
    together; the second is renamed with a suffix, and the import says so."""
    td = tmp_path / "device10.sqlite"
    td.write_bytes((DATA / "formats/topodroid-device10.sqlite").read_bytes())
    conn = sqlite3.connect(td)
    with conn:
        conn.execute("UPDATE calibs SET name = 'dx2a' WHERE id = 2")
    conn.close()
    with Store(tmp_path / "s.sqlite") as st:
        rep = st.import_topodroid(td)
        assert [r[1:] for r in rep.renamed] == [("dx2a", "dx2a (2)")]
        assert any("dx2a (2)" in w for w in rep.warnings)
        names = [c.name for c in st.calibrations(instrument=rep.renamed[0][0])]
        assert "DX2A" in names and "dx2a (2)" in names
        again = st.import_topodroid(td, skip_existing=True)
        assert again.calibrations == [] and not again.renamed


def test_text_in_an_integer_column_gives_a_clear_error(st: Store) -> None:
    """Issue 13 defect 12: text in an integer column gave ValueError from numpy."""
    st.import_shots(distoxcal.load(A), name="jan", instrument="X310-1")
    st._db.conn.execute("UPDATE shots SET grp = 'four' WHERE seq = 3")
    with pytest.raises(StoreError, match=r"jan.*damaged"):
        st.shots("jan")


def test_topodroid_time_beyond_any_date_imports(tmp_path: Path) -> None:
    """Issue 13 defect 12: a TopoDroid shot time of 2^63-1 crashed the import."""
    with Store(tmp_path / "s.sqlite") as st:
        rep = st.import_topodroid(DATA / "repro/topodroid-huge-time.sqlite")
        assert rep.calibrations and rep.warnings
        (inst, name), *_ = rep.calibrations
        t = st.shots(name, instrument=inst).time
        assert len(t) and not np.isinf(t).any()


def test_a_damaged_download_state_is_no_state(st: Store) -> None:
    """Issue 13 defect 12: a corrupt downloads file broke every later download; the state now
    lives in the database, and one that does not parse (or is not a dict) reads as none."""
    cal = st.new_calibration("dl", instrument="X310-1")
    st.add_downloaded_shots(cal, Shots.from_arrays(np.zeros((0, 6))), [], {"next": 1})
    for bad in ("{truncated", "[1, 2]", "zz"):
        st._db.conn.execute("UPDATE downloads SET state = ?", (bad,))
        assert st.download_state(cal) is None
    st.add_downloaded_shots(cal, Shots.from_arrays(np.zeros((0, 6))), [], {"next": 2})
    assert st.download_state(cal) == {"next": 2}
