"""The instrument through the workbench, against the simulated instrument: connect, mode, a live
download (server-sent events), coefficients read and written with the warnings and a
confirmation."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from distoxcal.device.coefficients import block_to_image
from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.store import Store
from distoxcal.web import WorkbenchServer

from .conftest import ONE_SET, dump, go, shot


@pytest.fixture
def pty() -> Iterator[tuple[PtyServer, SimulatedInstrument]]:
    sim = SimulatedInstrument("x310", shots=ONE_SET, shot_interval=0.05, retransmit=0.3)
    with PtyServer(sim) as server:
        yield server, sim
        assert server.error is None


def _wait(cond: Any, timeout: float = 20.0) -> None:
    end = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < end, "timed out"
        time.sleep(0.05)


def _events(server: WorkbenchServer, after: int, out: list[tuple[str, dict[str, Any]]],
            wait: float) -> None:
    with httpx.stream("GET", server.base + "/api/device/events",
                      params={"after": after, "wait": wait},
                      headers={"X-Distoxcal-Token": server.token}, timeout=wait + 10) as r:
        kind = None
        for line in r.iter_lines():
            if line.startswith("event: "):
                kind = line[7:]
            elif line.startswith("data: ") and kind:
                out.append((kind, json.loads(line[6:])))


def test_a_session_over_the_serial_transport(client: httpx.Client, server: WorkbenchServer,
                                             pty: tuple[PtyServer, SimulatedInstrument]) -> None:
    port, sim = pty
    assert client.get("/api/device").json()["connected"] is False
    assert client.post("/api/device/mode", json={"on": True}).status_code == 409
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial",
                                                 "port": port.path})
    assert r.status_code == 200, r.text
    st = r.json()
    assert (st["firmware"], st["calibration_mode"], st["nonlinear_supported"]) == \
        ("2.5.0", False, True)
    assert client.post("/api/device/mode", json={"on": True}).json()["calibration_mode"] is True
    assert sim.calibration_mode

    # an instrument the store does not know is added only when asked, as on the command line
    before = dump(server.db_path)
    r = client.post("/api/device/download", json={"new_name": "field", "count": 24})
    assert r.status_code == 409, r.text
    assert r.json()["field"] == "add_instrument"
    assert "does not know" in r.json()["detail"] and "serial 10783" in r.json()["detail"]
    assert dump(server.db_path) == before

    got: list[tuple[str, dict[str, Any]]] = []
    listener = threading.Thread(target=_events, args=(server, st["last_event"], got, 8.0))
    listener.start()
    r = client.post("/api/device/download", json={"new_name": "field", "count": 24,
                                                  "add_instrument": True})
    assert r.status_code == 202, r.text
    assert client.post("/api/device/mode", json={"on": False}).status_code == 409  # busy
    _wait(lambda: any(k == "done" for k, _ in got))
    listener.join()
    shots = [d for k, d in got if k == "shot"]
    assert [d["seq"] for d in shots] == list(range(1, 25))
    cal = client.get("/api/calibrations").json()["calibrations"][0]
    assert (cal["name"], cal["shots"], cal["instrument"]) == ("field", 24, "DistoX-10783")

    # compute it, check the write: the coverage of six groups is under 95 %
    res = client.post(f"/api/calibrations/{cal['id']}/compute",
                      json={"algorithm": "linear"}).json()["result"]
    before = dump(server.db_path)
    refused = client.post("/api/device/upload", json={"result_id": res["id"], "confirm": "x"})
    assert refused.status_code == 409 and dump(server.db_path) == before
    check = client.post("/api/device/upload/check", json={"result_id": res["id"]}).json()
    assert check["errors"] == [] and check["confirm"]
    assert any("coverage" in w for w in check["warnings"]), check["warnings"]
    old_image = sim.image
    w = client.post("/api/device/upload", json={"result_id": res["id"],
                                                "confirm": check["confirm"]}).json()
    assert (w["ok"], w["holds"], w["written"]) == (True, "new", True)
    assert sim.image == block_to_image("x310", bytes.fromhex(res["coeff_hex"]))
    # the instrument's old block is kept as a backup of the instrument, never as a result
    with Store(server.db_path) as st:
        backup = st.backup(w["backup_id"])
        assert backup.block == old_image
        assert [r.id for r in st.results(cal["id"])] == [res["id"]]
        assert st.latest_result(cal["id"]).id == res["id"]
    # the code is good once
    again = client.post("/api/device/upload", json={"result_id": res["id"],
                                                    "confirm": check["confirm"]})
    assert again.status_code == 409
    read = client.post("/api/device/coefficients").json()
    assert read["coeff_hex"] == res["coeff_hex"]
    # the backup written back: the instrument holds its old block again
    back = client.post("/api/device/restore", params={"backup_id": w["backup_id"]}).json()
    assert (back["ok"], back["holds"]) == (True, "new") and sim.image == old_image
    assert client.post("/api/device/disconnect").json() == {"connected": False}


@pytest.mark.parametrize(("family", "title"), [("ble", "DistoX BLE"),
                                               ("cavway", "Cavway X1")])
def test_a_simulated_ble_instrument(client: httpx.Client, family: str, title: str) -> None:
    r = client.post("/api/device/connect", json={"family": family, "transport": "simulated",
                                                 "shot_interval": None})
    assert r.status_code == 200, r.text
    assert r.json()["title"] == title
    r = client.post("/api/device/download", json={"new_name": "ble-1", "count": 8,
                                                  "add_instrument": True})
    assert r.status_code == 202
    _wait(lambda: not client.get("/api/device").json()["download"]["running"])
    st = client.get("/api/device").json()["download"]
    assert (st["taken"], st["reason"]) == (8, "count")


def test_a_port_that_is_no_instrument(client: httpx.Client, server: WorkbenchServer,
                                      monkeypatch: pytest.MonkeyPatch) -> None:
    from distoxcal.workflow import linking

    before = dump(server.db_path)
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial",
                                                 "port": "/nonexistent/rfcomm9"})
    # the instrument the request depends on is unreachable: 424, as the README says (it was 502,
    # a server error, which clients may retry: issue 21, 11)
    assert r.status_code == 424, r.text
    # no port given, and none found that can be an instrument
    monkeypatch.setattr(linking, "list_serial_ports", lambda: [
        {"port": "/dev/ttyS0", "description": "ttyS0", "hwid": "PNP0501"}])
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "port"]
    msg = r.json()["detail"][0]["msg"]
    assert "no Bluetooth serial port found: fill in the serial port" in msg and "--port" not in msg
    assert dump(server.db_path) == before


def test_no_port_given_connects_to_the_one_found(
        client: httpx.Client, server: WorkbenchServer,
        pty: tuple[PtyServer, SimulatedInstrument], monkeypatch: pytest.MonkeyPatch) -> None:
    from distoxcal.workflow import linking

    port, sim = pty
    monkeypatch.setattr(linking, "list_serial_ports", lambda: [
        {"port": "/dev/ttyS0", "description": "ttyS0", "hwid": "PNP0501"},
        {"port": port.path, "description": "DistoX2", "hwid": ""}])
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial"})
    assert r.status_code == 200, r.text
    assert r.json()["link"] == port.path
    # the one found is DistoX-nnnn in the store: not taken for another instrument asked for
    serial = r.json()["identity"]["serial"]
    other = client.post("/api/instruments", json={"name": "other", "family": "x310"}).json()
    client.post("/api/instruments", json={"name": f"DistoX-{serial:04d}", "family": "x310"})
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial",
                                                 "instrument_id": other["id"]})
    assert r.status_code == 409 and f"is DistoX-{serial:04d} in the store, not other" in r.text
    assert client.get("/api/device").json()["connected"] is False
    # connected, it is not given another instrument's backup
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial"})
    assert r.status_code == 200, r.text
    with Store(server.db_path) as st:
        b = st.add_backup("other", b"\x11" * 52, origin="test")
    held = sim.image
    r = client.post("/api/device/restore", params={"backup_id": b.id})
    assert r.status_code == 409 and f"is DistoX-{serial:04d} in the store, not other" in r.text
    assert sim.image == held


def test_a_serial_port_tells_its_family(client: httpx.Client) -> None:
    # No family: on a serial port the instrument's firmware tells it (the command line's rule);
    # a BLE or a simulated instrument needs one
    for fam, title in (("a3", "DistoX A3"), ("x310", "DistoX2 (X310)")):
        with PtyServer(SimulatedInstrument(fam)) as server:
            r = client.post("/api/device/connect", json={"transport": "serial",
                                                         "port": server.path})
            assert r.status_code == 200, r.text
            assert (r.json()["family"], r.json()["title"]) == (fam, title)
            client.post("/api/device/disconnect")
    for transport in ("ble", "simulated"):
        r = client.post("/api/device/connect", json={"transport": transport,
                                                     "address": "AA:BB:CC:DD:EE:FF"})
        assert r.status_code == 422, r.text
        assert r.json()["detail"][0]["loc"] == ["body", "family"]


def test_the_instrument_page(page: Any, server: WorkbenchServer,
                             pty: tuple[PtyServer, SimulatedInstrument]) -> None:
    port, sim = pty
    go(page, server, "/instrument")
    # the family asked of the instrument: its firmware tells a DistoX2
    page.select_option("#connect-form [name=family]", "")
    page.select_option("#connect-form [name=transport]", "serial")
    page.fill("#connect-form [name=port]", port.path)
    page.click("#connect-button")
    page.wait_for_selector("#connected")
    assert "DistoX2 (X310)" in page.text_content("#connected")
    assert "firmware 2.5.0" in page.text_content("#connected")
    page.click("#mode-on")
    page.wait_for_selector("#mode-pill.on")

    # each shot shows as it arrives
    page.fill("#download-form [name=new_name]", "field")
    page.fill("#download-form [name=count]", "24")
    # the store does not know this instrument: refused in words, next to the box to tick
    page.click("#download-start")
    page.wait_for_selector('#download-form .field-error[data-for="add_instrument"]')
    assert "does not know" in page.text_content('#download-form .field-error')
    shot(page, "07-instrument-unknown-refused")
    page.check("#download-form [name=add_instrument]")
    page.click("#download-start")
    seen = set()
    end = time.monotonic() + 20
    while time.monotonic() < end:
        n = page.locator("#live-shots tr.live-shot").count()
        seen.add(n)
        if n == 24:
            break
        page.wait_for_timeout(40)
    assert 24 in seen
    assert any(0 < n < 24 for n in seen), seen
    page.wait_for_selector("#event-log div:has-text('Download finished')")
    shot(page, "07-instrument-downloaded")

    # compute it, then write it: the warnings, a confirmation, the instrument holds it
    token = {"X-Distoxcal-Token": server.token}
    cal = httpx.get(server.base + "/api/calibrations", headers=token).json()["calibrations"][0]
    res = httpx.post(f"{server.base}/api/calibrations/{cal['id']}/compute", headers=token,
                     json={"algorithm": "linear"}).json()["result"]
    go(page, server, f"/instrument?result={res['id']}")
    page.wait_for_selector("#connected")
    page.click("#upload-check")
    page.wait_for_selector("#upload-confirm")
    assert "coverage" in page.text_content("dialog")
    shot(page, "08-instrument-confirm")
    page.click("#upload-confirm")
    page.wait_for_selector("#upload-done")
    assert "holds the new coefficients" in page.text_content("#upload-done")
    assert sim.image == block_to_image("x310", bytes.fromhex(res["coeff_hex"]))
    shot(page, "09-instrument-written")
    page.click("#disconnect")
    page.wait_for_selector("#not-connected")


def test_a_disconnect_waits_for_a_write_under_way(client: httpx.Client, server: WorkbenchServer,
                                                  pty: tuple[PtyServer, SimulatedInstrument],
                                                  ) -> None:
    # A disconnect (or the server's shutdown, which disconnects) during a coefficient write
    # waits for its read-back: closing the link under it would leave part of a block.
    from .conftest import imported

    port, sim = pty
    cal = imported(client)
    res = client.post(f"/api/calibrations/{cal['id']}/compute",
                      json={"algorithm": "linear"}).json()["result"]
    assert client.post("/api/device/connect", json={"family": "x310", "transport": "serial",
                                                    "port": port.path}).status_code == 200
    check = client.post("/api/device/upload/check", json={"result_id": res["id"]}).json()
    assert check["errors"] == [], check
    dev = server.app.state.workbench.device.session.device
    slow_write, started = dev.write_memory, threading.Event()

    def slow(address: int, data: bytes) -> None:  # a slow Bluetooth link
        started.set()
        time.sleep(0.1)
        slow_write(address, data)

    dev.write_memory = slow
    read_image, read_back = dev.read_image, []

    def reading() -> bytes:
        image = read_image()
        read_back.append(time.monotonic())
        return image

    dev.read_image = reading
    got: dict[str, Any] = {}

    def upload() -> None:
        got.update(client.post("/api/device/upload", json={
            "result_id": res["id"], "confirm": check["confirm"]}).json())

    t = threading.Thread(target=upload)
    t.start()
    assert started.wait(10)
    assert client.post("/api/device/disconnect").json() == {"connected": False}
    closed = time.monotonic()
    t.join(10)
    assert (got["ok"], got["holds"]) == (True, "new"), got
    assert read_back and read_back[-1] < closed  # the link closed after the read-back
    assert sim.image == block_to_image("x310", bytes.fromhex(res["coeff_hex"]))


def test_a_download_with_calibration_mode_off_says_why_and_can_switch_it_on(
        client: httpx.Client) -> None:
    # issue 26, 4: it sat at "0 shot(s)" with no hint, and the mode could not be switched
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "simulated",
                                                 "shot_interval": 0.05})
    assert r.json()["calibration_mode"] is False
    r = client.post("/api/device/download", json={"new_name": "off", "add_instrument": True})
    assert r.status_code == 202, r.text
    time.sleep(0.3)
    dl = client.get("/api/device").json()["download"]
    assert dl["running"] and dl["taken"] == 0
    assert "calibration mode is off" in dl["hint"]
    assert client.post("/api/device/download/stop").status_code == 200
    # as the command line's --mode: switched on first, and the shots come
    r = client.post("/api/device/download", json={"new_name": "on", "count": 3, "mode": True})
    assert r.status_code == 202, r.text
    assert r.json()["calibration_mode"] is True
    _wait(lambda: not client.get("/api/device").json()["download"]["running"])
    dl = client.get("/api/device").json()["download"]
    assert (dl["taken"], dl["hint"]) == (3, None)
    # "Stop" after the download ended is no refusal: it tells how the download ended
    r = client.post("/api/device/download/stop")
    assert r.status_code == 200 and r.json()["download"]["taken"] == 3
