"""Every sample of tests/data/formats imports into the store as expect.json says, and fits."""

from __future__ import annotations

import shutil
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import distoxcal
from distoxcal.errors import ParseError
from distoxcal.io import topodroid_db
from distoxcal.store import Store
from distoxcal.workflow import compute

from ..conftest import DATA, read_json

F = DATA / "formats"
EXPECT = read_json(F / "expect.json")
TD_DB = F / "topodroid-device10.sqlite"


@pytest.fixture
def st(tmp_path: Path) -> Store:
    s = Store(tmp_path / "s.sqlite")
    yield s  # type: ignore[misc]
    s.close()


def close_to(r: Any, ref: dict[str, Any], *, errors: bool = False) -> None:
    assert abs(r.iterations - ref["iterations"]) <= 1
    for k in ("aG", "bG", "aM", "bM", "nL"):
        np.testing.assert_allclose(getattr(r.coefficients, k), ref[k], atol=1e-4, rtol=0, err_msg=k)
    for k in ("delta_deg", "max_error_deg", "delta_bh"):
        assert getattr(r.figures, k) == pytest.approx(ref[k], abs=1e-3), k
    assert r.figures.dip_deg == pytest.approx(ref["dip_deg"], abs=0.01)
    words = np.frombuffer(r.coefficients.block[:48], "<i2").astype(int)
    ref_words = np.frombuffer(bytes.fromhex(ref["coeff_hex"])[:48], "<i2").astype(int)
    assert np.abs(words - ref_words).max() <= 1
    if errors:
        np.testing.assert_allclose(r.figures.shot_errors_deg, ref["shot_errors_deg"], atol=1e-3)


def test_topodroid_export(st: Store) -> None:
    e = EXPECT["topodroid-export.csv"]
    cal = st.import_shots(distoxcal.load(F / "topodroid-export.csv"), instrument="dx",
                          create_instrument=True)
    assert (cal.name, cal.n_shots) == (e["name"], e["shots"])
    t = st.shots(cal)
    assert np.flatnonzero(t.shots.status).tolist() == e["deleted"]
    assert np.flatnonzero(t.shots.groups < 0).tolist() == e["negative_group"]
    r = compute(st, cal, algorithm="linear").results[0]
    close_to(r, e["linear_fit_of_normal_shots"])


def test_topodroid_export_two_sensors(st: Store) -> None:
    e = EXPECT["topodroid-export-two-sensors.csv"]
    cal = st.import_shots(distoxcal.load(F / "topodroid-export-two-sensors.csv"),
                          instrument="cw", create_instrument=True)
    assert (cal.name, cal.n_shots, cal.sensors) == (e["name"], e["shots"], e["sensor_sets"])
    stored = compute(st, cal)
    assert len(stored.block) == 104  # type: ignore[arg-type]
    for r, key in zip(stored.results, ("set1", "set2"), strict=True):
        close_to(r, read_json(DATA / e[key]), errors=True)


def test_pockettopo(st: Store) -> None:
    e = EXPECT["pockettopo-export.txt"]
    s = distoxcal.load(F / "pockettopo-export.txt")
    cal = st.import_shots(s, name="pt", instrument="dx", create_instrument=True)
    assert cal.n_shots == e["shots"]
    ref = read_json(DATA / e["reference"])
    assert st.shots(cal).shots.groups.tolist() == ref["groups"]
    close_to(compute(st, cal, algorithm="linear").results[0], ref, errors=True)


@pytest.mark.parametrize("policy", ["four", "first16"])
def test_sexytopo(st: Store, policy: str) -> None:
    e = EXPECT["sexytopo-calibration.json"]
    cal = st.import_shots(distoxcal.load(F / "sexytopo-calibration.json"), name="sx",
                          instrument="dx", create_instrument=True)
    assert cal.n_shots == e["shots"]
    ref = read_json(DATA / f"reference/distox2-b.{policy}.linear.json")
    close_to(compute(st, cal, algorithm="linear", groups=policy).results[0], ref, errors=True)
    np.testing.assert_array_equal(st.shots(cal).shots.raw,
                                  distoxcal.load(DATA / "real/distox2-b.csv").raw)


def test_topolinux_is_the_csv_of_its_set(st: Store) -> None:
    a = distoxcal.load(DATA / "real/distox1-c.topolinux.txt")
    b = distoxcal.load(DATA / "real/distox1-c.csv")
    np.testing.assert_array_equal(a.raw, b.raw)
    np.testing.assert_array_equal(a.groups, b.groups)
    assert a.raw[20, 0] == 32767 and a.raw[35, 4] == -32767
    cal = st.import_shots(a, name="c", instrument="a3", create_instrument=True)
    ref = read_json(DATA / "reference/distox1-c.four.linear.json")
    r = compute(st, cal, algorithm="linear").results[0]
    assert not r.converged and r.iterations == ref["iterations"]
    assert r.saturated[[20, 35]].all()


# -- TopoDroid's device database -------------------------------------------------------------
def test_topodroid_database_keeps_everything(st: Store) -> None:
    rep = st.import_topodroid(TD_DB)
    assert rep.shots == 224 and len(rep.calibrations) == 4
    assert {i.name: (i.family, i.address) for i in st.instruments()} == {
        "DistoX-1234": ("x310", "00:13:43:0B:2A:1F"),
        "CavwayX1-0042": ("cavway", "F4:12:FA:33:44:55"),
    }
    raw_db = sqlite3.connect(TD_DB)
    for e in EXPECT["topodroid-device10.sqlite"]["calibrations"]:
        cal = st.calibration(e["name"])
        inst = st.instrument(cal.instrument)
        assert inst.address == e["device"]
        assert cal.algorithm == {0: "auto", 1: "linear", 2: "nonlinear"}[e["algo"]]
        assert (cal.sensors, cal.n_shots) == (e["sensors"], e["shots"])
        t = st.shots(cal)
        assert np.flatnonzero(t.shots.status).tolist() == e["deleted"]
        rows = raw_db.execute(
            "SELECT id, gx, gy, gz, mx, my, mz, grp, status, gxt, gyt, gzt, mxt, myt, mzt, time,"
            " error FROM gms WHERE calibId = ? ORDER BY id", (e["id"],)).fetchall()
        a = np.array(rows, dtype=float)
        np.testing.assert_array_equal(t.seq, a[:, 0])
        np.testing.assert_array_equal(t.shots.raw, a[:, 1:7])
        np.testing.assert_array_equal(t.shots.groups, a[:, 7])
        np.testing.assert_array_equal(t.shots.status, a[:, 8])
        if e["sensors"] == 2:
            np.testing.assert_array_equal(t.shots.raw2, a[:, 9:15])  # type: ignore[arg-type]
        else:
            assert t.shots.raw2 is None
        np.testing.assert_array_equal(t.time, a[:, 15])
        np.testing.assert_allclose(t.error_deg, np.degrees(a[:, 16]))
        stored = st.latest_result(cal)
        if e["coeff_hex"] is None:
            assert stored is None
            continue
        assert stored is not None and stored.origin.startswith("topodroid:")
        assert stored.coeff_hex == e["coeff_hex"]  # byte for byte
        assert len(stored.block) == (104 if e["sensors"] == 2 else 52)  # type: ignore[arg-type]
    raw_db.close()
    nl = st.latest_result("SYNNL")
    assert nl is not None and np.any(nl.coefficients()[0]["nL"] != 0)
    dx2a = st.latest_result("DX2A")
    assert dx2a is not None
    assert dx2a.figures["iterations"] == 37 and dx2a.figures["dip_deg"] == pytest.approx(67.775452)


def test_topodroid_database_dx2b_fit(st: Store) -> None:
    st.import_topodroid(TD_DB)
    fit = EXPECT["topodroid-device10.sqlite"]["DX2B_linear_fit_of_normal_shots"]
    stored = compute(st, "DX2B", algorithm="linear")
    close_to(stored.results[0], fit)
    assert stored.coeff_hex == fit["coeff_hex"]


def test_topodroid_database_is_not_changed_and_import_is_once(st: Store, tmp_path: Path) -> None:
    db = tmp_path / "device10.sqlite"
    shutil.copy(TD_DB, db)
    before = db.read_bytes()
    st.import_topodroid(db)
    assert db.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["device10.sqlite", "s.sqlite",
                                                          "s.sqlite-shm", "s.sqlite-wal"]
    snapshot = st.dump()
    with pytest.raises(distoxcal.DistoxcalError, match="already exists"):
        st.import_topodroid(db)
    assert st.dump() == snapshot  # nothing half-imported
    rep = st.import_topodroid(db, skip_existing=True)
    assert len(rep.skipped) == 4 and rep.calibrations == [] and rep.instruments == []


def old_schema(tmp_path: Path, calibs: list[str], gms: list[str], devices: bool = True) -> Path:
    p = tmp_path / "old.sqlite"
    shutil.copy(TD_DB, p)
    conn = sqlite3.connect(p)
    for c in calibs:
        conn.execute(f"ALTER TABLE calibs DROP COLUMN {c}")
    for c in gms:
        conn.execute(f"ALTER TABLE gms DROP COLUMN {c}")
    if not devices:
        conn.execute("DROP TABLE devices")
    conn.commit()
    conn.close()
    return p


ADDED_LATER_CALIBS = ["coeff", "error", "max_error", "iterations", "algo", "stddev", "delta_bh",
                      "dip", "roll", "sensors"]
ADDED_LATER_GMS = ["status", "gxt", "gyt", "gzt", "mxt", "myt", "mzt", "time"]


def test_oldest_schema_imports_with_defaults(st: Store, tmp_path: Path) -> None:
    p = old_schema(tmp_path, ADDED_LATER_CALIBS, [*ADDED_LATER_GMS, "error"], devices=False)
    td = topodroid_db.read(p)
    assert set(td.missing_columns["calibs"]) == set(ADDED_LATER_CALIBS)
    for c in td.calibrations:
        assert (c.algo, c.sensors, c.dip, c.iterations, c.block) == (1, 1, 999.0, 0, None)
        assert not c.shots.status.any() and c.shots.raw2 is None
        assert (c.times == 0).all() and (c.errors_rad == 0).all()
    rep = st.import_topodroid(p)
    assert len(rep.calibrations) == 4 and rep.shots == 224
    # no devices table: instruments are named by the calibrations' addresses
    assert sorted(i.name for i in st.instruments()) == ["00:13:43:0B:2A:1F",
                                                        "F4:12:FA:33:44:55"]
    assert all(c.algorithm == "linear" for c in st.calibrations())
    assert all(st.latest_result(c) is None for c in st.calibrations())
    fit = EXPECT["topodroid-device10.sqlite"]["DX2B_linear_fit_of_normal_shots"]
    # with no status column DX2B's two deleted shots are normal: the fit differs
    r = compute(st, "DX2B", algorithm="linear").results[0]
    assert r.figures.delta_deg != pytest.approx(fit["delta_deg"], abs=1e-4)


def test_middle_schema_keeps_blocks(st: Store, tmp_path: Path) -> None:
    p = old_schema(tmp_path, ["sensors", "roll", "dip"], ["gxt", "gyt", "gzt", "mxt", "myt",
                                                          "mzt", "time"])
    st.import_topodroid(p)
    e = EXPECT["topodroid-device10.sqlite"]["calibrations"]
    for x in e:
        stored = st.latest_result(x["name"])
        if x["coeff_hex"] is None:
            assert stored is None
        else:
            assert stored is not None and stored.coeff_hex == x["coeff_hex"]
    assert st.latest_result("DX2A").figures["dip_deg"] is None  # type: ignore[union-attr]
    assert st.shots("DX2B").shots.status.sum() == 2


def test_coefficient_string_forms() -> None:
    block = bytes(range(0, 256, 5))[:52]
    text = "".join(chr(b if b < 0x80 else 0xFF00 | b) for b in block)
    assert topodroid_db.decode_coeff(text) == block
    assert topodroid_db.decode_coeff(text.encode("utf-8")) == block
    # Java's modified UTF-8 writes NUL as C0 80
    assert topodroid_db.decode_coeff(text.encode("utf-8").replace(b"\x00", b"\xc0\x80")) == block
    assert topodroid_db.decode_coeff(block, stored_as="blob") == block
    assert topodroid_db.decode_coeff(block.hex()) == block
    assert topodroid_db.decode_coeff(None) is None and topodroid_db.decode_coeff("") is None
    for bad in ("x" * 51, "\U0001f600" * 52):
        with pytest.raises(ParseError):
            topodroid_db.decode_coeff(bad)
    with pytest.raises(ParseError):
        topodroid_db.decode_coeff(b"\xff" * 60)


def test_bad_databases_are_parse_errors(tmp_path: Path) -> None:
    p = tmp_path / "x.sqlite"
    p.write_bytes(b"SQLite format 3\x00" + b"\x00" * 200)
    with pytest.raises(ParseError) as ei:
        topodroid_db.read(p)
    assert ei.value.path == str(p)
    conn = sqlite3.connect(tmp_path / "empty.sqlite")
    conn.execute("CREATE TABLE calibs (id INTEGER, name TEXT)")
    conn.commit()
    conn.close()
    with pytest.raises(ParseError, match="no table 'gms'"):
        topodroid_db.read(tmp_path / "empty.sqlite")
    q = old_schema(tmp_path, [], [])
    conn = sqlite3.connect(q)
    conn.execute("UPDATE gms SET grp = 'abc' WHERE calibId = 2 AND id = 5")
    conn.commit()
    conn.close()
    with pytest.raises(ParseError) as ei:
        topodroid_db.read(q)
    assert ei.value.field == "gms.grp" and "calibId 2 id 5" in str(ei.value)
    with pytest.raises(FileNotFoundError):
        topodroid_db.read(tmp_path / "missing.sqlite")


def test_topodroid_database_from_bytes(tmp_path: Path) -> None:
    """An upload is read in memory, no file written; a database in WAL mode too."""
    a = topodroid_db.read(TD_DB)
    b = topodroid_db.read(TD_DB.read_bytes(), name="up.sqlite")
    assert b.path == "up.sqlite"
    assert [c.name for c in b.calibrations] == [c.name for c in a.calibrations]
    for x, y in zip(a.calibrations, b.calibrations, strict=True):
        np.testing.assert_array_equal(x.shots.raw, y.shots.raw)
        assert x.block == y.block
    wal = tmp_path / "wal.sqlite"
    shutil.copy(TD_DB, wal)
    conn = sqlite3.connect(wal)
    assert conn.execute("PRAGMA journal_mode=WAL").fetchone()[0] == "wal"
    conn.close()
    data = wal.read_bytes()
    assert data[18:20] == b"\x02\x02"
    c = topodroid_db.read(data, name="wal.sqlite")
    assert [x.name for x in c.calibrations] == [x.name for x in a.calibrations]
    with pytest.raises(ParseError) as e:
        topodroid_db.read(b"not a database" * 100, name="junk.sqlite")
    assert e.value.path == "junk.sqlite"
