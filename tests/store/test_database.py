"""The store's file: paths, pragmas, migrations and transactions (commit, rollback, savepoints)."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pytest

from distoxcal.store import SchemaError, default_path, resolve_path
from distoxcal.store._database import Database
from distoxcal.store._schema import MIGRATIONS, applied_migrations

from ..conftest import DATA


def names(db: Database) -> list[str]:
    return [r[0] for r in db.conn.execute("SELECT name FROM instruments ORDER BY id")]


def add(conn: sqlite3.Connection, name: str) -> None:
    conn.execute("INSERT INTO instruments (name, created) VALUES (?, '')", (name,))


@pytest.fixture
def db(tmp_path: Path) -> Database:
    d = Database(tmp_path / "s.sqlite")
    yield d  # type: ignore[misc]
    d.close()


def test_path_order(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv("DISTOXCAL_DB", raising=False)
    assert resolve_path() == default_path()
    assert default_path().name == "calibrations.sqlite"
    assert "distoxcal" in str(default_path())
    monkeypatch.setenv("DISTOXCAL_DB", str(tmp_path / "env.sqlite"))
    assert resolve_path() == tmp_path / "env.sqlite"
    assert resolve_path(tmp_path / "arg.sqlite") == tmp_path / "arg.sqlite"


def test_folder_is_made_and_pragmas_set(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the default place's folder is made; any other missing folder is a mistyped path
    # (issue 21 item 11), refused
    from distoxcal.store import StoreInputError, default_path

    monkeypatch.delenv("DISTOXCAL_DB", raising=False)
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "a" / "b"))
    with pytest.raises(StoreInputError, match="no folder"):
        Database(tmp_path / "c" / "s.sqlite")
    assert not (tmp_path / "c").exists()
    with Database() as d:
        assert d.path == default_path() and d.path.parent.is_dir()
        assert d.conn.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        assert d.conn.execute("PRAGMA foreign_keys").fetchone()[0] == 1
        assert d.conn.execute("PRAGMA busy_timeout").fetchone()[0] >= 10_000


def test_every_migration_is_recorded_once(tmp_path: Path) -> None:
    p = tmp_path / "s.sqlite"
    with Database(p) as d:
        assert applied_migrations(d) == [m.name for m in MIGRATIONS]
        assert d.conn.execute("PRAGMA user_version").fetchone()[0] == len(MIGRATIONS)
    with Database(p) as d:  # reopening applies nothing
        assert applied_migrations(d) == [m.name for m in MIGRATIONS]


def test_migration_steps_are_separate_transactions(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    """A step that fails leaves the earlier steps applied and itself not at all."""
    from distoxcal.store import _schema as schema

    bad = schema.Migration("0099_broken", ("CREATE TABLE half (x)", "THIS IS NOT SQL"))
    monkeypatch.setattr(schema, "MIGRATIONS", (*MIGRATIONS, bad))
    p = tmp_path / "s.sqlite"
    with pytest.raises(SchemaError):
        Database(p)
    conn = sqlite3.connect(p)
    done = [r[0] for r in conn.execute("SELECT name FROM distoxcal_migrations")]
    assert done == [m.name for m in MIGRATIONS]
    assert conn.execute("SELECT count(*) FROM sqlite_master WHERE name = 'half'").fetchone()[0] \
        == 0
    conn.close()
    monkeypatch.setattr(schema, "MIGRATIONS", MIGRATIONS)
    Database(p).close()


def test_newer_schema_is_refused(db: Database) -> None:
    db.conn.execute("INSERT INTO distoxcal_migrations VALUES ('9999_future', '')")
    with pytest.raises(SchemaError, match="newer distoxcal"):
        Database(db.path)


def test_other_programs_databases_are_refused(tmp_path: Path) -> None:
    td = tmp_path / "device10.sqlite"
    td.write_bytes((DATA / "formats/topodroid-device10.sqlite").read_bytes())
    before = td.read_bytes()
    with pytest.raises(SchemaError, match="import-topodroid"):
        Database(td)
    assert td.read_bytes() == before
    junk = tmp_path / "junk.sqlite"
    junk.write_text("not a database at all, just text " * 100)
    with pytest.raises(SchemaError, match="not a usable"):
        Database(junk)


def test_atomic_commits(db: Database) -> None:
    with db.atomic() as c:
        add(c, "a")
        assert db.in_transaction
    assert not db.in_transaction
    other = sqlite3.connect(db.path)
    assert other.execute("SELECT count(*) FROM instruments").fetchone()[0] == 1
    other.close()


@pytest.mark.parametrize("exc", [RuntimeError, KeyboardInterrupt, SystemExit])
def test_atomic_rolls_back_on_any_exception(db: Database, exc: type[BaseException]) -> None:
    with pytest.raises(exc), db.atomic() as c:
        add(c, "a")
        raise exc()
    assert names(db) == []
    assert not db.conn.in_transaction
    with db.atomic() as c:  # usable afterwards
        add(c, "b")
    assert names(db) == ["b"]


def test_nested_atomic_is_a_savepoint(db: Database) -> None:
    with db.atomic() as c:
        add(c, "outer")
        with pytest.raises(ValueError), db.atomic():
            add(c, "inner")
            raise ValueError
        with db.atomic():
            add(c, "inner2")
            with db.atomic():
                add(c, "deep")
    assert names(db) == ["outer", "inner2", "deep"]


def test_inner_failure_propagating_rolls_back_everything(db: Database) -> None:
    with pytest.raises(ValueError), db.atomic() as c:
        add(c, "outer")
        with db.atomic():
            add(c, "inner")
            raise ValueError
    assert names(db) == []


def test_constraint_violation_rolls_back(db: Database) -> None:
    with pytest.raises(sqlite3.IntegrityError), db.atomic() as c:
        add(c, "a")
        add(c, "A")  # names are unique ignoring case
    assert names(db) == []


def test_foreign_keys_cascade(db: Database) -> None:
    with db.atomic() as c:
        add(c, "a")
        c.execute("INSERT INTO calibrations (instrument_id, name, created) VALUES (1, 'x', '')")
        c.execute("INSERT INTO shots (calibration_id, seq, gx, gy, gz, mx, my, mz) "
                  "VALUES (1, 1, 1, 2, 3, 4, 5, 6)")
    with pytest.raises(sqlite3.IntegrityError), db.atomic() as c:
        c.execute("INSERT INTO calibrations (instrument_id, name, created) VALUES (7, 'y', '')")
    with db.atomic() as c:
        c.execute("DELETE FROM instruments")
    assert db.conn.execute("SELECT count(*) FROM shots").fetchone()[0] == 0
