"""The instrument's history (issue 25, items 4 and 5): one timeline built through the real flows
(import, compute, a simulated write through the workflow with its backup, checks, the firmware
the door reads), the drift between calibrations against a known truth, "changed since its
calibration" on sequences of checks, the marks of ``calib list``, and the command line's JSON
against the workbench's."""

from __future__ import annotations

import datetime as _dt
import itertools
import json
import math
import types
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

import distoxcal
from distoxcal.cli.main import main
from distoxcal.device import Settings, connect
from distoxcal.device.identity import identify
from distoxcal.device.sim import SimulatedInstrument, fake_client_factory
from distoxcal.drift import drift
from distoxcal.io.survey import RawChecks
from distoxcal.shots import Shots
from distoxcal.sim_change import change_for_size
from distoxcal.simulate import FV, Truth, simulate
from distoxcal.standard import sensor_frame
from distoxcal.store import Store
from distoxcal.web import WorkbenchServer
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
from distoxcal.workflow.history import calibration_marks, instrument_history

from ..conftest import DATA

FAST = Settings(read_timeout=0.3, write_timeout=0.3, gap=0.005, retries=4, mode_settle=0.0)
START = _dt.datetime(2026, 3, 1, 8, 0, tzinfo=_dt.UTC)


@pytest.fixture
def clock(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The store's clock moves on a minute at each reading: the flows of a test, run within a
    second, become a day's events in the order they happened."""
    ticks = itertools.count()

    def epoch() -> float:
        return (START + _dt.timedelta(minutes=next(ticks))).timestamp()

    def now() -> str:
        return _dt.datetime.fromtimestamp(epoch(), _dt.UTC).isoformat(timespec="seconds")

    from distoxcal.store import _backups, _checks, _instruments, _journal, _results
    from distoxcal.workflow import writing

    for mod in (_backups, _checks, _instruments, _journal, _results):
        monkeypatch.setattr(mod, "now", now)
    monkeypatch.setattr(writing, "time", types.SimpleNamespace(time=epoch))
    yield


def check(level: str, sensor: str | None = None, *codes: str) -> dict[str, Any]:
    """A judgement of the contract's shape (CheckResult.to_dict()), written out by hand."""
    return {"level": level, "sensor": sensor, "shots": 8, "protocol": "fore-back",
            "alpha": 0.01, "pointing_deg": 0.3, "test": "chi-square",
            "reasons": [{"code": c, "level": level, "text": c} for c in codes], "legs": [],
            "figures": {"score_deg": 0.3 if level == "pass" else 1.4, "predicted_deg": 0.35,
                        "limit_deg": 0.8, "roll_spread_rms_deg": 0.2, "fore_back_deg": 0.1,
                        "m_norm_ratio": 1.0, "dip_change_deg": 0.0}}


RAW = RawChecks(Shots.from_arrays(np.arange(48).reshape(8, 6) * 100),
                tuple("1" for _ in range(8)), tuple(k >= 4 for k in range(8)))


def write_latest(st: Store, cal: str, sim: SimulatedInstrument) -> None:
    """Write the calibration's latest result through the workflow, to the simulated DistoX BLE
    (the backup is kept and the write journaled, as for a real one)."""
    dev = connect("ble", ble="SIM:one", settings=FAST, client_factory=fake_client_factory(sim))
    try:
        pf = preflight(source_from_store(st, cal), "ble", sim.firmware)
        assert write(dev, pf, store=st, instrument="cave", identity=identify(dev)).ok
    finally:
        dev.close()


def judged(st: Store, level: str, sensor: str | None = None, *codes: str) -> int:
    """A check stored through the workflow, under the calibration in force."""
    found = calibration_in_force(st, "cave")
    assert found is not None
    return store_check(st, "cave", check(level, sensor, *codes), RAW, found[0].id,
                       "file:check.csv").id


@pytest.fixture
def lived(tmp_path: Path, clock: None) -> Iterator[Store]:
    """An instrument's life: connected (firmware), calibrated (jan), written, checked (pass),
    a battery changed (the check fails naming the magnetometer), recalibrated (feb), written,
    checked (pass)."""
    st = Store(tmp_path / "s.sqlite")
    st.add_instrument("cave", family="ble")
    with open_instrument(st, family="ble", simulator=Simulator(shot_interval=None),
                         instrument="cave"):
        pass
    st.import_shots(distoxcal.load(DATA / "real/distox2-a.csv"), name="jan", instrument="cave")
    compute(st, "jan", groups="four")
    sim = SimulatedInstrument("ble", serial=4321, ble_name="DistoX-4321")
    write_latest(st, "jan", sim)
    judged(st, "pass")
    judged(st, "fail", "magnetometer", "roll-spread", "field-anomaly")
    st.import_shots(distoxcal.load(DATA / "real/distox2-b.csv"), name="feb", instrument="cave")
    compute(st, "feb", groups="four")
    write_latest(st, "feb", sim)
    judged(st, "pass")
    yield st
    st.close()


def test_the_timeline_follows_the_instrument_through_its_life(lived: Store) -> None:
    h = instrument_history(lived, "cave")
    kinds = [e.kind for e in h.events]
    assert kinds == ["firmware", "calibration", "result", "backup", "write", "check", "check",
                     "calibration", "result", "backup", "write", "check"]
    assert [e.at for e in h.events] == sorted(e.at for e in h.events)
    jan, feb = lived.latest_result("jan"), lived.latest_result("feb")
    assert jan is not None and feb is not None
    writes = [e.data for e in h.events if e.kind == "write"]
    assert [(w["result_id"], w["calibration"], w["outcome"]) for w in writes] == [
        (jan.id, "jan", "new"), (feb.id, "feb", "new")]
    backups = [e.data for e in h.events if e.kind == "backup"]
    # the second write's backup is the block the first one left: jan's result
    assert backups[0]["result_id"] is None and backups[1]["result_id"] == jan.id
    checks = [e.data for e in h.events if e.kind == "check"]
    assert [(c["level"], c["sensor"], c["result_id"]) for c in checks] == [
        ("pass", None, jan.id), ("fail", "magnetometer", jan.id), ("pass", None, feb.id)]
    assert checks[1]["reasons"] == ["roll-spread", "field-anomaly"]
    assert checks[0]["score_deg"] == 0.3 and checks[0]["limit_deg"] == 0.8
    results = [e.data for e in h.events if e.kind == "result"]
    assert results[0]["verdict"] == jan.results[0].verdict.level
    fw = next(e.data for e in h.events if e.kind == "firmware")
    assert fw["firmware"] == lived.instrument("cave").firmware
    assert h.in_force is not None and h.in_force["result_id"] == feb.id and h.in_force["written"]
    assert h.changed is None  # recalibrated and written: the failed check was of jan
    assert len(h.drift) == 1 and h.drift[0].from_calibration == "jan"
    assert h.drift[0].drift is not None and h.drift[0].drift.rms_deg > 0
    text = h.text()
    assert text.count("\n") == len(h.events) + 2 + 1  # the name, the drift, in force, no change
    assert "result " + str(jan.id) + " of jan written on SIM:one" in text
    assert "fail (roll-spread, field-anomaly), likely the magnetometer" in text
    assert "a survey shot moves" in text and "in force: result" in text


def test_the_history_says_changed_and_names_the_sensor(tmp_path: Path, clock: None) -> None:
    st = Store(tmp_path / "s.sqlite")
    st.add_instrument("cave", family="ble")
    st.import_shots(distoxcal.load(DATA / "real/distox2-a.csv"), name="jan", instrument="cave")
    compute(st, "jan", groups="four", algorithm="linear")
    write_latest(st, "jan", SimulatedInstrument("ble", serial=4321, ble_name="DistoX-4321"))
    said = []
    # pass, then fail; a pass after one fail clears it; two of the last three failed, even
    # with the last one passing; passes again
    for level in ("pass", "fail", "pass", "fail", "fail", "pass", "pass"):
        judged(st, level, "magnetometer" if level == "fail" else None,
               *(("roll-spread",) if level == "fail" else ()))
        h = instrument_history(st, "cave")
        said.append(None if h.changed is None else (h.changed.failed, len(h.changed.checks)))
        if level == "fail" and len(said) == 2:
            c = h.changed
            assert c is not None and c.sensor == "magnetometer" and c.reasons == ("roll-spread",)
            assert "Recalibrate" in c.advice and "magnetometer" in c.advice
            assert ("CHANGED since calibration jan: 1 of the last 2 checks failed, likely the "
                    "magnetometer. Recalibrate cave") in h.text()
            d = h.to_dict()["changed"]
            assert d["rule"] == "the last check failed, or two of the last three did"
            marks = calibration_marks(st)
            assert marks[st.calibration("jan").id] == {"written": True, "failed_by_checks": True}
    assert said == [None, (1, 2), None, (2, 3), (2, 3), (2, 3), None]
    st.close()


def test_calib_list_marks_the_written_calibration_its_checks_failed(
        tmp_path: Path, clock: None, capsys: pytest.CaptureFixture[str]) -> None:
    db = tmp_path / "s.sqlite"
    with Store(db) as st:
        st.add_instrument("cave", family="ble")
        for name, f in (("jan", "distox2-a"), ("feb", "distox2-b"), ("mar", "distox2-a")):
            st.import_shots(distoxcal.load(DATA / f"real/{f}.csv"), name=name, instrument="cave")
            compute(st, name, groups="four", algorithm="linear")
        sim = SimulatedInstrument("ble", serial=4321, ble_name="DistoX-4321")
        write_latest(st, "jan", sim)
        judged(st, "fail", "accelerometer", "roll-spread")
        write_latest(st, "feb", sim)
        judged(st, "pass")
    assert main(["--db", str(db), "calib", "list", "--json"]) == 0
    got = {c["name"]: (c["written"], c["failed_by_checks"])
           for c in json.loads(capsys.readouterr().out)["calibrations"]}
    assert got == {"jan": (True, True), "feb": (True, False), "mar": (False, False)}
    assert main(["--db", str(db), "calib", "list"]) == 0
    rows = {ln.split()[1]: ln for ln in capsys.readouterr().out.splitlines()[1:]}
    assert rows["jan"].rstrip().endswith("FAILED its checks")
    assert rows["feb"].rstrip().endswith("yes") and rows["mar"].rstrip().endswith("-")


def test_the_cli_json_is_the_web_apis_history(lived: Store,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    db = lived.path
    assert main(["--db", db, "instrument", "history", "cave", "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    assert main(["--db", db, "instrument", "history", "cave"]) == 0
    assert capsys.readouterr().out.strip() == instrument_history(lived, "cave").text()
    with WorkbenchServer(db) as server, httpx.Client(
            base_url=server.base, headers={"X-Distoxcal-Token": server.token},
            timeout=30) as api:
        by_name = api.get("/api/instruments/cave/history")
        assert by_name.status_code == 200, by_name.text
        assert by_name.json() == cli
        inst = lived.instrument("cave")
        assert api.get(f"/api/instruments/{inst.id}/history").json() == cli
        assert api.get("/api/instruments/nobody/history").status_code == 404
        listed = api.get("/api/calibrations").json()["calibrations"]
        assert [(c["name"], c["written"], c["failed_by_checks"]) for c in listed] == [
            ("feb", True, False), ("jan", True, True)]
    assert cli == instrument_history(lived, "cave").to_dict()
    assert [e["kind"] for e in cli["events"]][:2] == ["firmware", "calibration"]


def _sphere_rms(a: Truth, b: Truth, rng: np.random.Generator, n: int = 20000
                ) -> tuple[float, float]:
    """RMS and worst, over random uniform directions and rolls, of the angle between the
    directions two calibrations give the readings ``a`` maps to each orientation."""
    v = rng.normal(size=(n, 3))
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    g, m = sensor_frame(np.arctan2(v[:, 1], v[:, 0]), np.arcsin(v[:, 2]),
                        rng.uniform(0, 2 * np.pi, n), math.radians(a.dip))
    raw = a.raw(g, m)

    def laser(fields: np.ndarray) -> np.ndarray:
        gu = fields[:, :3] / np.linalg.norm(fields[:, :3], axis=1, keepdims=True)
        east = np.cross(fields[:, 3:], gu)
        east /= np.linalg.norm(east, axis=1, keepdims=True)
        north = np.cross(gu, east)
        d = np.stack([north[:, 0], -east[:, 0], -gu[:, 0]], axis=1)
        return d / np.linalg.norm(d, axis=1, keepdims=True)

    da, db = laser(a.fields(raw)), laser(b.fields(raw))
    ang = np.degrees(np.arctan2(np.linalg.norm(np.cross(da, db), axis=1),
                                np.sum(da * db, axis=1)))
    return float(np.sqrt(np.mean(ang ** 2))), float(ang.max())


@pytest.mark.parametrize("seed", [31, 32])
def test_the_drift_is_how_far_shots_move_over_the_sphere(seed: int) -> None:
    # Two calibrations of known truth: one instrument before and after a battery (a hard-iron
    # shift along Y worth 1 degree); each computed from its own simulated shots.
    sim = simulate(seed)
    t = sim.truth
    c = change_for_size("hard-iron", 1.0, t, axis=(0.0, 1.0, 0.0))
    sa = sim.shots.grouped("four")
    sb = sa.replace(raw=np.rint(c.apply(sa.raw)).astype(np.int64))
    ra = distoxcal.calibrate(sa, groups="four", algorithm="linear")
    rb = distoxcal.calibrate(sb, groups="four", algorithm="linear")
    after = Truth(t.aG, t.bG, t.aM, t.bM - t.aM @ c.m_offset / FV, t.nL, t.dip)
    rms, worst = _sphere_rms(t, after, np.random.default_rng(seed))
    assert rms == pytest.approx(1.0, abs=0.01)  # the truths: the change's own size
    d = drift(ra, rb, shots_a=sa, shots_b=sb)
    assert d.rms_deg == pytest.approx(rms, abs=0.03)
    assert d.max_deg == pytest.approx(worst, rel=0.05)
    # the validation figure over their 56 shots: its mean and worst, of the same order
    assert d.shots_mean_deg is not None and d.shots_max_deg is not None
    assert 0.5 * rms < d.shots_mean_deg <= rms and d.shots_max_deg == pytest.approx(worst,
                                                                                    rel=0.1)


def test_a_turn_of_both_sensors_moves_every_shot_by_the_turn() -> None:
    # Both sensors turned together by 1 degree about an axis across the laser: every shot moves
    # by exactly the turn; about the laser itself, none moves.
    t = simulate(33).truth
    a = distoxcal.coefficients.Coefficients(aG=t.aG, bG=t.bG, aM=t.aM, bM=t.bM, nL=t.nL)

    def turned(axis: int) -> Any:
        r = np.eye(3)
        i, j = [k for k in range(3) if k != axis]
        th = math.radians(1.0)
        r[i, i] = r[j, j] = math.cos(th)
        r[i, j], r[j, i] = -math.sin(th), math.sin(th)
        # fields' = R·fields: aG' = R·aG, bG' = R·bG, the same for M
        return distoxcal.coefficients.Coefficients(aG=r @ t.aG, bG=r @ t.bG, aM=r @ t.aM,
                                                   bM=r @ t.bM, nL=t.nL)

    for axis in (1, 2):
        d = drift(a, turned(axis), dip_deg=t.dip)
        assert d.rms_deg == pytest.approx(1.0, abs=1e-6)
        assert d.max_deg == pytest.approx(1.0, abs=1e-6)
    assert drift(a, turned(0), dip_deg=t.dip).max_deg < 1e-6


def test_the_history_of_imported_and_older_stores_reads(tmp_path: Path) -> None:
    # TopoDroid's blocks (imported results: no fit, no shots of their own computed here) and a
    # store made before 0011 (its firmware as first seen): the drift still comes from the
    # blocks, and the JSON is strict.
    import shutil

    st = Store(tmp_path / "s.sqlite")
    st.import_topodroid(DATA / "formats/topodroid-device10.sqlite")
    for inst in st.instruments():
        h = instrument_history(st, inst.name)
        json.dumps(h.to_dict(), allow_nan=False)
        assert h.text().splitlines()[0].startswith(inst.name)
        imported = [e for e in h.events if e.kind == "result" and e.data["imported"]]
        assert all(e.data["verdict"] is None for e in imported)
        for step in h.drift:
            assert step.drift is None or (step.drift.shots_mean_deg is None
                                          and step.drift.rms_deg >= 0)
    st.close()
    p = tmp_path / "old.sqlite"
    shutil.copy(DATA / "stores/store-0010.sqlite", p)
    with Store(p) as old:
        h = instrument_history(old, "X310-old")
        # the backup was read on 2026-01-02, before the store was made
        assert [e.kind for e in h.events] == ["backup", "firmware", "calibration", "result"]
        assert h.events[0].data["result_id"] == h.events[-1].data["result_id"]
        assert h.in_force is not None and not h.in_force["written"] and h.changed is None


def test_real_judgements_stored_make_the_history_say_the_magnetometer(tmp_path: Path,
                                                                     clock: None) -> None:
    # A simulated instrument's calibration, written; its check judged (pass), then a battery
    # (hard iron along Y, 2 degrees over the sphere) and the check judged again: stored as the
    # CheckResult gives it, the history says changed, naming the magnetometer.
    from distoxcal.check_basis import check_basis
    from distoxcal.instrument_check import judge_check
    from distoxcal.sim_check import simulate_check

    sim = simulate(41, point=0.3)
    st = Store(tmp_path / "s.sqlite")
    st.add_instrument("cave", family="ble")
    st.import_shots(sim.shots, name="sim", instrument="cave")
    compute(st, "sim", groups="four", algorithm="ml")
    write_latest(st, "sim", SimulatedInstrument("ble", serial=4321, ble_name="DistoX-4321"))
    found = calibration_in_force(st, "cave")
    assert found is not None
    basis = check_basis(found[0].results[0], found[1])
    battery = change_for_size("hard-iron", 2.0, sim.truth, axis=(0.0, 1.0, 0.0))
    levels = []
    for change in (None, battery):
        c = simulate_check(sim.truth, rng=7, point=0.3, change=change)
        res = judge_check(c.checks, basis)
        levels.append(res.level)
        store_check(st, "cave", res, c.checks, found[0].id, "simulated")
    assert levels == ["pass", "fail"]
    h = instrument_history(st, "cave")
    assert h.changed is not None and h.changed.sensor == "magnetometer"
    kept = st.checks(instrument="cave")
    assert [k.level for k in kept] == levels and all(k.shots is not None for k in kept)
    score = [e.data["score_deg"] for e in h.events if e.kind == "check"]
    assert score[1] > score[0] and all(isinstance(s, float) for s in score)
    st.close()
