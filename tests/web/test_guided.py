"""The guided calibration through the workbench's API, against the simulated instrument played
by a simulated caver: the same session as the command line's, over the instrument's event
stream; stopped halfway, resumed with the calibration, written through the upload check."""

from __future__ import annotations

import time
from typing import Any

import httpx
import pytest

from distoxcal.device import image_to_block
from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.device.sim.caver import Caver
from distoxcal.device.sim.shots_source import rows
from distoxcal.store import Store
from distoxcal.web import WorkbenchServer


def _wait_done(client: httpx.Client, timeout: float = 90.0) -> dict[str, Any]:
    end = time.monotonic() + timeout
    while True:
        g = client.get("/api/device/guided").json()
        if not g["running"] and (g["summary"] or g["error"]):
            assert g["error"] is None, g["error"]
            return dict(g["summary"])
        assert time.monotonic() < end, "timed out"
        time.sleep(0.1)


def _connect(client: httpx.Client, server: WorkbenchServer, family: str, caver: Caver,
             stack: Any) -> SimulatedInstrument:
    if family in ("a3", "x310"):
        sim = SimulatedInstrument(family, shots=caver, shot_interval=0.06, retransmit=0.05)
        pty = stack(PtyServer(sim))
        r = client.post("/api/device/connect", json={"family": family, "transport": "serial",
                                                     "port": pty.path})
    else:
        r = client.post("/api/device/connect", json={"family": family,
                                                     "transport": "simulated",
                                                     "shot_interval": 0.06})
        sim = server.app.state.workbench.device.session.simulator
        sim._source = rows(caver)  # the workbench's simulator, played by the caver
    assert r.status_code == 200, r.text
    return sim


@pytest.mark.parametrize("family", ["a3", "x310", "ble", "cavway"])
def test_a_guided_session_through_the_api(family: str, server: WorkbenchServer,
                                          client: httpx.Client) -> None:
    from contextlib import ExitStack

    caver = Caver(12, two_sensors=family == "cavway")
    with ExitStack() as stack:
        sim = _connect(client, server, family, caver, stack.enter_context)
        before = sim.image
        first = client.get("/api/device").json()["last_event"]
        r = client.post("/api/device/guided", json={"new_name": "web", "add_instrument": True,
                                                    "max_shots": 20})
        assert r.status_code == 202, r.text
        half = _wait_done(client)
        assert half["stop_reason"] == "max-shots" and half["shots"] == 20
        assert not sim.calibration_mode and sim.image == before
        # Resumed with the calibration: the 20 come back, the session goes on to the stop rule.
        cal_id = half["calibration_id"]
        r = client.post("/api/device/guided", json={"calibration_id": cal_id})
        assert r.status_code == 202, r.text
        d = _wait_done(client)
        assert d["stop_reason"] == "target" and d["result"]["verdict"]["level"] == "good"
        # the events carried every update, as the page reads them
        evs = client.get("/api/device/events", params={"after": first, "wait": 0}).text
        assert evs.count("event: guided\n") >= d["shots"] and "event: guided-done" in evs
        # written through the instrument's one upload check and confirmation
        chk = client.post("/api/device/upload/check", json={"result_id": d["result_id"]})
        assert chk.status_code == 200 and not chk.json()["errors"], chk.text
        up = client.post("/api/device/upload", json={"result_id": d["result_id"],
                                                     "confirm": chk.json()["confirm"]})
        assert up.status_code == 200, up.text
        assert image_to_block(family, sim.image).hex() == d["result"]["coeff_hex"]
        assert not sim.calibration_mode
    with Store(server.app.state.workbench.db_path) as st:
        table = st.shots(cal_id)
        assert [tuple(x) for x in table.shots.raw.tolist()] == caver.raws[:len(table.seq)]


def test_stop_and_delete_through_the_api(server: WorkbenchServer, client: httpx.Client) -> None:
    from contextlib import ExitStack

    caver = Caver(13)
    with ExitStack() as stack:
        _connect(client, server, "x310", caver, stack.enter_context)
        assert client.post("/api/device/guided/stop").status_code == 409
        r = client.post("/api/device/guided", json={"new_name": "w2", "add_instrument": True})
        assert r.status_code == 202, r.text
        while (client.get("/api/device/guided").json()["update"] or {}).get("n_shots", 0) < 24:
            time.sleep(0.05)
        assert client.post("/api/device/guided/delete-last").status_code == 200
        assert client.post("/api/device/guided/delete", params={"number": 3}).status_code == 200
        r = client.post("/api/device/guided/compute")
        d = r.json()
        assert r.status_code == 200, (r.text, client.get("/api/device/guided").json()["error"])
        assert d["stop_reason"] == "user" and d["result_id"] is not None
        assert 3 not in [p["number"] for p in client.get("/api/device/guided").json()[
            "update"]["placements"]]
        assert d["mode_off"] is True


def test_too_few_shots_to_compute_still_switch_the_mode_off(server: WorkbenchServer,
                                                           client: httpx.Client) -> None:
    from contextlib import ExitStack

    with ExitStack() as stack:
        sim = _connect(client, server, "x310", Caver(14), stack.enter_context)
        r = client.post("/api/device/guided", json={"new_name": "w3", "add_instrument": True})
        assert r.status_code == 202, r.text
        while (client.get("/api/device/guided").json()["update"] or {}).get("n_shots", 0) < 5:
            time.sleep(0.05)
        d = client.post("/api/device/guided/compute").json()
        assert d["result"] is None and d["result_id"] is None
        assert any("not computed" in n and "too few" in n for n in d["notes"])
        assert d["mode_off"] is True and not sim.calibration_mode


def test_a_ble_instrument_keeps_its_address_and_is_reached_by_it(
        server: WorkbenchServer, client: httpx.Client, monkeypatch: pytest.MonkeyPatch) -> None:
    # Over the BLE transport (the simulator behind the fake GATT client): a guided session on
    # a new instrument adds it with the address it was reached at, and a connection that names
    # the instrument and no address reaches it there.
    from distoxcal.device.sim import fake_client_factory
    from distoxcal.web import device_session

    sim = SimulatedInstrument("ble", shots=Caver(16), shot_interval=0.06, retransmit=0.05)
    monkeypatch.setattr(device_session, "CLIENT_FACTORY", fake_client_factory(sim))
    address = "C4:BE:84:00:11:22"
    r = client.post("/api/device/connect", json={"family": "ble", "transport": "ble",
                                                 "address": address})
    assert r.status_code == 200, r.text
    r = client.post("/api/device/guided", json={"new_name": "b1", "add_instrument": True,
                                                "max_shots": 16})
    assert r.status_code == 202, r.text
    assert _wait_done(client)["stop_reason"] == "max-shots"
    [inst] = client.get("/api/instruments").json()["instruments"]
    assert inst["address"] == address and inst["family"] == "ble"
    client.post("/api/device/disconnect")
    r = client.post("/api/device/connect", json={"family": "ble", "transport": "ble",
                                                 "instrument_id": inst["id"]})
    assert r.status_code == 200, r.text
    assert r.json()["link"] == address and r.json()["instrument_id"] == inst["id"]


def test_a_remote_shot_the_instrument_does_not_take_is_refused_before_anything_is_made(
        server: WorkbenchServer, client: httpx.Client) -> None:
    from contextlib import ExitStack

    with ExitStack() as stack:
        sim = SimulatedInstrument("a3", shots=Caver(18), shot_interval=0.06, retransmit=0.05)
        pty = stack.enter_context(PtyServer(sim))
        r = client.post("/api/device/connect", json={"family": "a3", "transport": "serial",
                                                     "port": pty.path})
        assert r.status_code == 200, r.text
        r = client.post("/api/device/guided", json={"new_name": "r", "add_instrument": True,
                                                    "remote_shot": True})
        assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "remote_shot"]
        assert client.get("/api/calibrations").json()["calibrations"] == []
        assert client.get("/api/instruments").json()["instruments"] == []
        assert not sim.calibration_mode


def test_a_new_session_never_goes_on_with_an_old_calibration(server: WorkbenchServer,
                                                             client: httpx.Client) -> None:
    # Unnamed, a session's calibration is named after the instrument and the minute, made
    # unique; a name that is taken is refused (choosing that calibration goes on with it).
    from contextlib import ExitStack

    with ExitStack() as stack:
        _connect(client, server, "x310", Caver(19), stack.enter_context)
        names = []
        for _ in range(2):
            r = client.post("/api/device/guided", json={"add_instrument": True,
                                                        "max_shots": 16})
            assert r.status_code == 202, r.text
            names.append(r.json()["calibration"])
            assert _wait_done(client)["shots"] == 16
        assert names[0].startswith("DistoX-10783-2") and names[1] != names[0]
        assert names[1] == names[0] + "-2" or names[1][:-5] == names[0][:-5]  # a later minute
        r = client.post("/api/device/guided", json={"new_name": names[0].upper()})
        assert r.status_code == 409 and "already exists" in r.text, r.text
        cals = client.get("/api/calibrations").json()["calibrations"]
        assert sorted((c["name"], c["shots"]) for c in cals) == sorted((n, 16) for n in names)


def test_a_disconnect_pauses_the_session_and_switches_the_mode_off(
        server: WorkbenchServer, client: httpx.Client) -> None:
    from contextlib import ExitStack

    caver = Caver(22)
    with ExitStack() as stack:
        sim = _connect(client, server, "x310", caver, stack.enter_context)
        r = client.post("/api/device/guided", json={"add_instrument": True})
        assert r.status_code == 202, r.text
        cal_id = r.json()["calibration_id"]
        while (client.get("/api/device/guided").json()["update"] or {}).get("n_shots", 0) < 6:
            time.sleep(0.05)
        assert sim.calibration_mode
        assert client.post("/api/device/disconnect").json() == {"connected": False}
        g = client.get("/api/device/guided").json()
        assert not g["running"] and g["error"] is None
        assert g["summary"]["paused"] and g["summary"]["mode_off"] is True
        assert g["summary"]["result"] is None  # paused: nothing computed
        assert not sim.calibration_mode
        kept = g["summary"]["shots"]
        with Store(server.app.state.workbench.db_path) as st:
            assert len(st.shots(cal_id).seq) == kept >= 6


def test_remote_shots_from_the_workbench(server: WorkbenchServer, client: httpx.Client) -> None:
    # A simulated DistoX BLE that takes a shot only when told: every shot of the session is
    # one the workbench asked for.
    r = client.post("/api/device/connect", json={"family": "ble", "transport": "simulated",
                                                 "shot_interval": 60})
    assert r.status_code == 200, r.text
    sim = server.app.state.workbench.device.session.simulator
    caver = Caver(24)
    sim._source = rows(caver)
    r = client.post("/api/device/guided", json={"new_name": "remote", "add_instrument": True,
                                                "remote_shot": True, "max_shots": 16})
    assert r.status_code == 202, r.text
    d = _wait_done(client, timeout=60)
    assert d["stop_reason"] == "max-shots" and d["shots"] == 16
    assert len(caver.taken) == 16 and not sim.calibration_mode


def test_a_delete_at_the_stop_counts_and_one_too_late_is_refused(
        server: WorkbenchServer, client: httpx.Client, monkeypatch: pytest.MonkeyPatch) -> None:
    # A caver clicks "Delete shot N" just as the stop rule is met: the delete came before the
    # result, so it counts (and if the rule no longer holds, shots go on). One that comes while
    # the result is computed is refused in words: it used to be queued, answered 200, and lost.
    from contextlib import ExitStack

    from distoxcal.web import guided_session as mod

    take, compute = mod.GuidedSession.take, mod.GuidedSession.compute
    late: list[httpx.Response] = []
    at_stop: list[int] = []

    def take_then_click(self: Any, **kw: Any) -> str | None:
        reason = take(self, **kw)
        if reason == "target" and not at_stop:
            at_stop.append(self.guide.numbers[0])
            server.app.state.guided.act("delete", self.guide.numbers[0])
        return reason

    def click_then_compute(self: Any) -> Any:
        late.append(client.post("/api/device/guided/delete",
                                params={"number": self.guide.numbers[0]}))
        return compute(self)

    monkeypatch.setattr(mod.GuidedSession, "take", take_then_click)
    monkeypatch.setattr(mod.GuidedSession, "compute", click_then_compute)
    with ExitStack() as stack:
        _connect(client, server, "x310", Caver(14), stack.enter_context)
        r = client.post("/api/device/guided", json={"new_name": "w3", "add_instrument": True})
        assert r.status_code == 202, r.text
        d = _wait_done(client)
    assert d["stop_reason"] == "target" and at_stop
    assert late[0].status_code == 409 and "stopped taking shots" in late[0].text
    with Store(server.db_path) as st:
        table = st.shots("w3")
        deleted = [int(n) for n, k in zip(table.seq, table.shots.status, strict=True) if k]
    assert deleted == at_stop  # the one at the stop, not the one too late
