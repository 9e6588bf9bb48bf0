"""The instrument check through the workbench's API, on the simulated instrument of each family
played by a simulated caver shooting the check protocol with the instrument whose shots
calibrated it: the same session as the command line's, over the instrument's event stream; a
check file judged and kept; the history the page draws."""

from __future__ import annotations

import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any

import httpx
import pytest

from distoxcal.device.sim import PtyServer
from distoxcal.device.sim.caver import Caver
from distoxcal.device.sim.check_caver import CheckCaver
from distoxcal.device.sim.shots_source import simulated_shots, simulated_truth
from distoxcal.web import WorkbenchServer

from ..workflow.check_helpers import calibrated, checking_instrument


def _wait_done(client: httpx.Client, timeout: float = 30.0) -> dict[str, Any]:
    end = time.monotonic() + timeout
    while True:
        c = client.get("/api/device/check").json()
        if not c["running"] and (c["summary"] or c["error"]):
            assert c["error"] is None, c["error"]
            return dict(c["summary"])
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def connect_checking(client: httpx.Client, caver: Caver, stack: ExitStack,
                     inst_id: int | None) -> Any:
    """Connect the workbench to a simulated DistoX2 on a serial port whose shots are the
    caver's check."""
    sim, cc = checking_instrument("x310", caver)
    pty = stack.enter_context(PtyServer(sim))
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial",
                                                 "port": pty.path, "instrument_id": inst_id})
    assert r.status_code == 200, r.text
    return sim, cc


@pytest.mark.parametrize("family", ["a3", "x310", "ble", "cavway"])
def test_a_check_on_the_workbench_s_simulated_instrument(family: str, server: WorkbenchServer,
                                                         client: httpx.Client) -> None:
    # The workbench's own simulated instrument (seed 4): a caver calibrated it with 56 shots of
    # its true calibration; at the check a simulated caver shoots the check with it.
    two = family == "cavway"
    truth = simulated_truth(4, two_sensors=two)
    with server.app.state.workbench.store() as st:
        stored = calibrated(st, family, Caver(41, truth=truth, two_sensors=two, point=0.0))
        inst_id = st.instrument("mine").id
    r = client.post("/api/device/connect", json={"family": family, "transport": "simulated",
                                                 "shot_interval": 0.02, "seed": 4,
                                                 "instrument_id": inst_id})
    assert r.status_code == 200, r.text
    sim = server.app.state.workbench.device.session.simulator
    sim.retransmit = 0.05  # the instruments' 5 s, shortened
    first = client.get("/api/device").json()["last_event"]
    r = client.post("/api/device/check", json={})
    assert r.status_code == 202, r.text
    assert r.json()["shots"] == 8 and r.json()["instrument"] == "mine"
    d = _wait_done(client)
    assert d["stop_reason"] == "done" and d["mode_off"] is True
    assert not sim.calibration_mode
    assert d["check"]["level"] == "pass" and d["result_id"] == stored.id
    expect = CheckCaver.for_truth(truth, two_sensors=two, seed=1, point=0.0)
    assert [tuple(s["raw"]) for s in d["shot_list"]] == [expect.take()[0] for _ in range(8)]
    evs = client.get("/api/device/events", params={"after": first, "wait": 0}).text
    assert evs.count("event: check\n") == 9 and "event: check-done" in evs
    h = client.get("/api/instruments/mine/history")
    assert h.status_code == 200, h.text
    assert [e["level"] for e in h.json()["events"] if e["kind"] == "check"] == ["pass"]
    # afterwards the simulator serves its own shots again: the next ones are its calibration's
    assert next(sim._source)[0] == tuple(
        int(v) for v in simulated_shots(4, two_sensors=two).raw[0])


def test_a_check_file_is_judged_and_kept(server: WorkbenchServer, client: httpx.Client,
                                         tmp_path: Path) -> None:
    caver = Caver(42)
    with server.app.state.workbench.store() as st:
        stored = calibrated(st, "x310", caver)
    _, cc = checking_instrument("x310", caver)
    taken = [cc.take() for _ in range(8)]
    lines = ["gx,gy,gz,mx,my,mz,leg,back"] + [
        ",".join(map(str, raw)) + f",1,{int(t.back)}" for (raw, _), t in zip(taken, cc.taken,
                                                                              strict=True)]
    r = client.post("/api/instruments/mine/checks",
                    files={"file": ("check.csv", "\n".join(lines).encode())})
    assert r.status_code == 201, r.text
    d = r.json()
    assert d["check"]["level"] == "pass" and d["result_id"] == stored.id
    assert d["check"]["shots"] == 8
    with server.app.state.workbench.store() as st:
        kept = st.checks(instrument="mine")
    assert [c.id for c in kept] == [d["check_id"]]
    assert [tuple(x) for x in kept[0].shots.shots.raw.tolist()] == cc.raws
    # a file that names no leg column is refused with its line and field
    bad = client.post("/api/instruments/mine/checks",
                      files={"file": ("bad.csv", b"gx,gy,gz,mx,my,mz,back\n1,2,3,4,5,6,0\n")})
    assert bad.status_code == 422 and "leg" in bad.text


def test_a_check_needs_a_calibration(server: WorkbenchServer, client: httpx.Client) -> None:
    with server.app.state.workbench.store() as st:
        inst_id = st.add_instrument("bare", family="x310").id
    with ExitStack() as stack:
        sim, _ = connect_checking(client, Caver(43), stack, inst_id)
        r = client.post("/api/device/check", json={})
        assert r.status_code == 409 and "calibrate it first" in r.text
        bad = client.post("/api/device/check", json={"protocol": "F0"})
        assert bad.status_code == 422
        assert not sim.calibration_mode


def test_retake_and_stop_through_the_api(server: WorkbenchServer, client: httpx.Client) -> None:
    caver = Caver(44)
    with server.app.state.workbench.store() as st:
        calibrated(st, "x310", caver)
        inst_id = st.instrument("mine").id
    sim, cc = checking_instrument("x310", caver, interval=0.05)
    # The caver takes two shots, then waits for the retake to be seen: on a clock, a third shot
    # could replace the retake's update before a poll saw it (a loaded make test did so).
    allowed = [2]
    sim.shot_ready = lambda: len(cc.raws) < allowed[0]
    with PtyServer(sim) as pty:
        r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial",
                                                     "port": pty.path,
                                                     "instrument_id": inst_id})
        assert r.status_code == 200, r.text
        assert client.post("/api/device/check/stop").status_code == 409  # none running
        assert client.post("/api/device/check", json={"protocol": "F4"}).status_code == 202
        end = time.monotonic() + 60
        while (client.get("/api/device/check").json()["update"] or {}).get("n_shots") != 2:
            assert time.monotonic() < end
            time.sleep(0.02)
        assert client.post("/api/device/check/retake").json() == {"queued": "retake"}
        while (client.get("/api/device/check").json()["update"] or {}).get("event") != "retake":
            assert time.monotonic() < end
            time.sleep(0.02)
        allowed[0] = 3
        assert client.post("/api/device/check/stop").json() == {"queued": "stop"}
        d = _wait_done(client)
    # the second shot dropped; stopped before the fourth: the shots taken are judged and kept
    assert d["stop_reason"] == "user" and d["mode_off"] is True and not sim.calibration_mode
    kept = [tuple(s["raw"]) for s in d["shot_list"]]
    assert 1 <= len(kept) < 4 and kept[0] == cc.raws[0] and cc.raws[1] not in kept
    assert d["check"] is not None and d["check"]["shots"] == len(kept)


def test_a_second_check_on_the_simulated_instrument_is_its_own(server: WorkbenchServer,
                                                               client: httpx.Client) -> None:
    # The simulator's clock takes shots until calibration mode goes off: those beyond the
    # first check were sent at the start of the second, which judged the first's leg.
    truth = simulated_truth(5)
    with server.app.state.workbench.store() as st:
        calibrated(st, "x310", Caver(45, truth=truth, point=0.0))
        inst_id = st.instrument("mine").id
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "simulated",
                                                 "shot_interval": 0.01, "seed": 5,
                                                 "instrument_id": inst_id})
    assert r.status_code == 200, r.text
    server.app.state.workbench.device.session.simulator.retransmit = 0.05  # 5 s, shortened
    for k in (1, 2):
        assert client.post("/api/device/check", json={"protocol": "F2B2"}).status_code == 202
        d = _wait_done(client)
        expect = CheckCaver.for_truth(truth, "F2B2", seed=k, point=0.0)
        assert [tuple(s["raw"]) for s in d["shot_list"]] == [expect.take()[0]
                                                             for _ in range(4)]
