"""The instrument's life in the store (issue 25, item 4): checks kept as judged, the firmware
seen over time, the calibration in force, and the migration of a store made before them."""

from __future__ import annotations

import shutil
import sqlite3
from contextlib import closing
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import distoxcal
from distoxcal.device import Settings, connect
from distoxcal.device.identity import identify
from distoxcal.device.sim import SimulatedInstrument, fake_client_factory
from distoxcal.errors import OptionError
from distoxcal.io.survey import RawChecks
from distoxcal.shots import Shots
from distoxcal.store import NotEmptyError, NotFoundError, Store
from distoxcal.store._database import Database
from distoxcal.store._schema import MIGRATIONS, applied_migrations
from distoxcal.workflow import (
    Simulator,
    calibration_in_force,
    compute,
    open_instrument,
    preflight,
    source_from_store,
    store_check,
    write,
)

from ..conftest import DATA

FAST = Settings(read_timeout=0.3, write_timeout=0.3, gap=0.005, retries=4, mode_settle=0.0)

# A judgement of the shape the contract fixes (CheckResult.to_dict()), written out by hand.
CHECK: dict[str, Any] = {
    "level": "pass", "reasons": [], "sensor": None,
    "figures": {"roll_spread_rms_deg": 0.21, "fore_back_deg": 0.12, "m_norm_ratio": 1.001,
                "dip_change_deg": 0.05, "score_deg": 0.31, "predicted_deg": 0.35,
                "limit_deg": 0.72},
    "legs": [{"leg": "1", "shots": 8}], "shots": 8, "protocol": "fore-back", "alpha": 0.01,
    "pointing_deg": 0.3, "test": "chi-square of the shots' directions"}


def raw_checks(n: int = 8) -> RawChecks:
    rng = np.random.default_rng(5)
    raw = rng.integers(-20000, 20000, size=(n, 6))
    return RawChecks(Shots.from_arrays(raw), tuple("1" for _ in range(n)),
                     tuple(k >= n // 2 for k in range(n)))


@pytest.fixture
def st(tmp_path: Path) -> Store:
    s = Store(tmp_path / "s.sqlite")
    s.add_instrument("cave", family="ble")
    s.import_shots(distoxcal.load(DATA / "real/distox2-a.csv"), name="jan", instrument="cave")
    s.import_shots(distoxcal.load(DATA / "real/distox2-b.csv"), name="feb", instrument="cave")
    yield s  # type: ignore[misc]
    s.close()


def test_a_store_made_at_0010_gets_checks_and_its_firmware_as_first_seen(tmp_path: Path) -> None:
    # The file was made by distoxcal before this step (schema 0010: an instrument with firmware
    # 2.5, one without, a computed result and a backup); opening it applies 0011 alone.
    p = tmp_path / "old.sqlite"
    shutil.copy(DATA / "stores/store-0010.sqlite", p)
    with closing(sqlite3.connect(p)) as raw:
        assert raw.execute("SELECT name FROM distoxcal_migrations ORDER BY rowid DESC"
                           ).fetchone()[0] == "0010_calibration_file_meta"
        assert raw.execute("PRAGMA user_version").fetchone()[0] == 10
    with Store(p) as s:
        db2 = Database(p)
        assert applied_migrations(db2) == [m.name for m in MIGRATIONS]
        assert applied_migrations(db2)[-1] == "0011_checks"
        db2.close()
        seen = s.firmware_seen("X310-old")
        assert [(f.firmware, f.origin) for f in seen] == [("2.5", "the store (before 0011)")]
        assert seen[0].first_seen == s.instrument("X310-old").created
        assert s.firmware_seen("nofw") == []
        assert s.checks() == []
        res = s.latest_result("jan")
        assert res is not None and len(s.backups(instrument="X310-old")) == 1
        cid = s.add_check("X310-old", CHECK, result_id=res.id, origin="file:check.csv")
        assert s.check(cid).result_id == res.id


def test_a_check_is_kept_as_judged_with_its_raw_shots(st: Store) -> None:
    res = compute(st, "jan", groups="four")
    shots = raw_checks()
    cid = st.add_check("cave", CHECK, shots=shots, result_id=res.id,
                       taken_at="2026-03-01T09:00:00+00:00", origin="file:check.csv")
    fail = {**CHECK, "level": "fail", "sensor": "magnetometer"}  # taken 2026-03-01 09:00 UTC
    cid2 = st.add_check("cave", fail, taken_at=1772355600.0, origin="device:SIM")
    got = st.checks(instrument="cave")
    assert [c.id for c in got] == [cid, cid2]
    c = got[0]
    assert c.level == "pass" and c.protocol == "fore-back" and c.result_id == res.id
    assert dict(c.data) == CHECK and c.origin == "file:check.csv"
    assert c.taken_at == "2026-03-01T09:00:00+00:00" and got[1].taken_at == c.taken_at
    assert c.shots is not None
    np.testing.assert_array_equal(c.shots.shots.raw, shots.shots.raw)
    assert c.shots.legs == shots.legs and c.shots.back == shots.back
    assert got[1].shots is None and got[1].level == "fail" and got[1].result_id is None
    d = c.to_dict(shots=True)
    assert d["check"] == CHECK and d["raw_shots"] == 8 and d["shots"]["back"] == list(shots.back)
    # through the workflow, from a CheckResult-like object
    obj = type("R", (), {"to_dict": lambda self: {**CHECK, "level": "doubtful"}})()
    kept = store_check(st, "cave", obj, None, res.id, "file:x.csv")
    assert kept.level == "doubtful" and st.checks(instrument="cave")[-1].id == kept.id


def test_a_bad_check_is_refused_and_nothing_is_kept(st: Store) -> None:
    other = st.add_instrument("other", family="x310")
    st.import_shots(distoxcal.load(DATA / "real/distox2-a.csv"), name="o", instrument=other.name)
    theirs = compute(st, "o", groups="four")
    before = st.dump()
    with pytest.raises(OptionError) as ei:
        st.add_check("cave", {**CHECK, "level": "ok"}, origin="x")
    assert ei.value.option == "level" and ei.value.value == "ok"
    with pytest.raises(NotFoundError):
        st.add_check("cave", CHECK, result_id=theirs.id, origin="x")
    short = raw_checks()
    with pytest.raises(OptionError):
        st.add_check("cave", CHECK, shots=RawChecks(short.shots, short.legs[:3], short.back),
                     origin="x")
    with pytest.raises(NotFoundError):
        st.add_check("nobody", CHECK, origin="x")
    assert st.dump() == before


def test_firmware_seen_is_one_entry_per_version_and_becomes_the_instruments(st: Store) -> None:
    assert st.note_firmware("cave", "2.4", hardware="1.1", seen_at="2026-01-01T00:00:00+00:00")
    assert not st.note_firmware("cave", "2.4", seen_at="2026-02-01T00:00:00+00:00")
    assert st.note_firmware("cave", "2.5", seen_at="2026-03-01T00:00:00+00:00")
    seen = st.firmware_seen("cave")
    assert [(f.firmware, f.hardware, f.first_seen[:7], f.last_seen[:7]) for f in seen] == [
        ("2.4", "1.1", "2026-01", "2026-02"), ("2.5", None, "2026-03", "2026-03")]
    assert st.instrument("cave").firmware == "2.5"


def test_the_door_records_the_firmware_the_instrument_tells(st: Store) -> None:
    with open_instrument(st, family="ble", simulator=Simulator(shot_interval=None),
                         instrument="cave") as conn:
        told = conn.identity.firmware.short
    seen = st.firmware_seen("cave")
    assert [f.firmware for f in seen] == [told]
    assert seen[0].origin.startswith("simulated") and st.instrument("cave").firmware == told


def test_the_calibration_in_force_is_the_one_last_written_else_the_latest(st: Store) -> None:
    assert calibration_in_force(st, "cave") is None
    jan = compute(st, "jan", groups="four")
    feb = compute(st, "feb", groups="four")
    got = calibration_in_force(st, "cave")
    assert got is not None and got[0].id == feb.id  # no write yet: the latest
    sim = SimulatedInstrument("ble", serial=4321, ble_name="DistoX-4321")
    dev = connect("ble", ble="SIM:one", settings=FAST, client_factory=fake_client_factory(sim))
    try:
        ident = identify(dev)
        pf = preflight(source_from_store(st, "jan"), "ble", sim.firmware)
        assert write(dev, pf, store=st, instrument="cave", identity=ident).ok
    finally:
        dev.close()
    got = calibration_in_force(st, "cave")
    assert got is not None and got[0].id == jan.id
    assert len(got[1]) == len(st.shots("jan")) and got[1].has_groups
    assert [w.outcome for w in st.writes(instrument="cave")] == ["new"]
    # computed again after the write: what the instrument holds is still jan's first block
    compute(st, "feb", groups="four", algorithm="linear")
    again = calibration_in_force(st, "cave")
    assert again is not None and again[0].block == jan.block


def test_an_instrument_with_checks_is_deleted_only_with_force(tmp_path: Path) -> None:
    with Store(tmp_path / "s.sqlite") as s:
        s.add_instrument("lone", family="x310")
        s.add_check("lone", CHECK, origin="file:check.csv")
        s.note_firmware("lone", "2.5")
        before = s.dump()
        with pytest.raises(NotEmptyError, match=r"1 check\(s\)"):
            s.delete_instrument("lone")
        assert s.dump() == before
        s.delete_instrument("lone", force=True)
        assert s.checks() == [] and s.instruments() == []


@pytest.mark.parametrize("family", ["a3", "x310", "ble", "cavway"])
def test_a_written_image_is_matched_to_its_result_in_every_family(family: str) -> None:
    # The journal keeps the image the family stores (the A3's 48 bytes without the non-linear
    # term, the Cavway's two sets padded, with its cali-info); the result keeps the block.
    from types import SimpleNamespace

    from distoxcal.device import block_to_image
    from distoxcal.store import JournalEntry
    from distoxcal.workflow.in_force import written_result

    n = 104 if family == "cavway" else 52
    tail = b"\xff" * 4  # a linear set: no non-linear term
    blocks = [bytes((k * 7 + j) % 251 for j in range(n - 4)) + tail for k in range(3)]
    results: list[Any] = [SimpleNamespace(id=k + 1, block=b, created="2026-01-01T00:00:00+00:00")
                          for k, b in enumerate(blocks)]
    if family == "cavway":  # a Cavway block has its two sets' 52 bytes each
        results = [SimpleNamespace(id=r.id, block=r.block[:48] + tail + r.block[52:100] + tail,
                                   created=r.created) for r in results]
    info = bytes(range(16)) if family == "cavway" else None
    image = block_to_image(family, results[1].block, info)

    def entry(outcome: str, what: str = "a block") -> JournalEntry:
        return JournalEntry(1, "k", 1, "cave", family, "SIM", what, "t", 1, "h", b"", image,
                            "2026-02-01T00:00:00+00:00", "2026-02-01T00:01:00+00:00", outcome)

    assert written_result(entry("new"), results) is results[1]
    assert written_result(entry("finished"), results) is results[1]
    assert written_result(entry("old"), results) is None
    assert written_result(entry("restored"), results) is None
