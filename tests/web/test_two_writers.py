"""One writer per instrument (issue 21, item 2): the workbench's write and ``device write-coeff``
on one instrument at once, many times; and two writers of one instrument over two links.

The reproduction is ``tests/data/repro/r3-two-frontends-write.sh``: there both opened the port,
both talked to the instrument, and it ended with a mixed block while one side said "written and
read back". Now the port is opened exclusively and the store holds a write lock per instrument:
the instrument always holds one whole block, the writer that wrote it says so, and the other is
refused with words that name the first.
"""

from __future__ import annotations

import random
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import httpx
import pytest

from distoxcal.cli.main import main
from distoxcal.device import block_to_image, connect
from distoxcal.device.identity import identify
from distoxcal.device.sim import PtyServer, SimulatedInstrument, fake_client_factory
from distoxcal.store import Store, WriterBusyError
from distoxcal.web import WorkbenchServer
from distoxcal.workflow import WriteSource, preflight, write

from .conftest import DATA, FAST, imported

ROUNDS = 6
CLI = "import sys; from distoxcal.cli.main import main; sys.exit(main(sys.argv[1:]))"


def test_the_workbench_and_write_coeff_at_once(client: httpx.Client, server: WorkbenchServer,
                                               tmp_path: Path) -> None:
    # The command line runs as its own process (a fork of this one, whose threads hold the
    # web server's locks, could deadlock); the workbench's write starts at a random moment of
    # its start-up and connection, so that in some rounds both talk at once.
    cals = [imported(client, DATA / "real/distox2-a.csv", name="jan"),
            imported(client, DATA / "real/distox2-b.csv", name="feb")]
    results = [client.post(f"/api/calibrations/{c['id']}/compute",
                           json={"algorithm": "linear"}).json()["result"] for c in cals]
    images = [block_to_image("x310", bytes.fromhex(r["coeff_hex"])) for r in results]
    sim = SimulatedInstrument("x310")
    rng = random.Random(21)
    with PtyServer(sim, tick=0.0005) as pty:
        r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial",
                                                     "port": pty.path})
        assert r.status_code == 200, r.text
        for k in range(ROUNDS):
            web, cli = k % 2, 1 - k % 2
            check = client.post("/api/device/upload/check",
                                json={"result_id": results[web]["id"]}).json()
            proc = subprocess.Popen(
                [sys.executable, "-c", CLI, "device", "write-coeff", cals[cli]["name"],
                 "--port", pty.path, "--db", str(server.db_path), "--yes", "--timeout", "0.3",
                 "--gap", "0.002"], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                text=True)
            time.sleep(rng.uniform(0.0, 1.5))
            got = client.post("/api/device/upload", json={
                "result_id": results[web]["id"], "confirm": check["confirm"]}).json()
            _, said = proc.communicate(timeout=60)
            # exactly one whole block, and only its writer says it wrote it
            assert sim.image in images, (k, got, said)
            assert got.get("ok") is True and got.get("holds") == "new", (k, got)
            assert sim.image == images[web], (k, got, said)
            assert proc.returncode != 0, (k, said)
            assert "the workbench" in said and "nothing was sent" in said, (k, said)
        assert pty.error is None
    with Store(server.db_path) as st:
        assert st.open_writes() == []


def test_a_second_writer_over_another_link_is_refused_naming_the_first(
        tmp_path: Path) -> None:
    # Two links to one DistoX BLE (what no port lock can see): the store's write lock refuses
    # the second writer while the first writes, and names it.
    sim = SimulatedInstrument("ble", serial=4321, ble_name="DistoX-4321")
    one = connect("ble", ble="SIM:one", settings=FAST, client_factory=fake_client_factory(sim))
    # the second writer's link: one that cannot send (it must be refused before it would)
    two: Any = SimpleNamespace(family=one.family, link=SimpleNamespace(name="SIM:two"))
    new = bytes(range(48)) + b"\xff" * 4
    pf = preflight(WriteSource(new, "the new block"), "ble", sim.firmware)
    refused: list[str] = []
    with Store(tmp_path / "s.sqlite") as st, Store(tmp_path / "s.sqlite") as st2:
        inst = st.add_instrument("cave", family="ble")
        slow = one.write_memory
        ident = identify(one)

        def second_writer(address: int, data: bytes) -> None:
            try:  # while the first writes: the second is refused before it sends anything
                write(two, pf, store=st2, instrument=inst.id, identity=ident,
                      writer="distoxcal device write-coeff")
            except WriterBusyError as e:
                refused.append(str(e))
            slow(address, data)

        one.write_memory = second_writer  # type: ignore[method-assign]
        r = write(one, pf, store=st, instrument=inst.id, identity=ident,
                  writer="the workbench")
        assert r.ok and sim.image == new
        assert len(refused) == 1 and "the workbench" in refused[0], refused
        assert "busy" in refused[0] and "the new block" in refused[0]
        assert st.open_writes() == []
    one.close()


@pytest.mark.parametrize("family", ["x310"])
def test_a_second_open_of_a_port_is_refused_before_anything_is_sent(family: str) -> None:
    # Issue 26 item 10: two downloads on one port printed pyserial's "device reports readiness
    # to read but returned no data"; now the second open is refused, naming the first holder.
    from distoxcal.device import PortBusyError, set_port_holder

    sim = SimulatedInstrument(family)
    with PtyServer(sim) as pty:
        set_port_holder("distoxcal device download")
        first = connect(family, port=pty.path, settings=FAST)
        first.firmware()
        with pytest.raises(PortBusyError, match="distoxcal device download"):
            connect(family, port=pty.path, settings=FAST)
        first.close()
        connect(family, port=pty.path, settings=FAST).close()  # free again


def test_the_workbench_finds_an_unfinished_write_and_settles_it(
        client: httpx.Client, server: WorkbenchServer) -> None:
    # A write-coeff killed mid-write (as tests/device/test_write_journal.py does it): its row
    # stays open, its lock is gone, and the instrument holds a mix of the two images.
    from distoxcal.store import instrument_key

    cal = imported(client, DATA / "real/distox2-a.csv", name="jan")
    res = client.post(f"/api/calibrations/{cal['id']}/compute",
                      json={"algorithm": "linear"}).json()["result"]
    sim = SimulatedInstrument("x310")
    old = sim.image
    new = block_to_image("x310", bytes.fromhex(res["coeff_hex"]))
    with PtyServer(sim) as pty:
        with Store(server.db_path) as st:
            c = st.claim_instrument(instrument_key("x310", sim.serial, pty.path),
                                    instrument=None, family="x310", link=pty.path,
                                    writer="distoxcal device write-coeff")
            c.begin("result 1 of jan")
            c.record_images(old, new)
            c.release()  # the writer is gone
        sim.set_image(new[:20] + old[20:])
        r = client.post("/api/device/connect", json={"family": "x310", "transport": "serial",
                                                     "port": pty.path})
        (unfinished,) = r.json()["unfinished_writes"]
        assert "unfinished" in unfinished["message"], unfinished
        assert "distoxcal device write-coeff" in unfinished["message"]
        check = client.post("/api/device/upload/check", json={"result_id": res["id"]}).json()
        assert check["confirm"] is None and any("unfinished" in e for e in check["errors"])
        r = client.post("/api/device/unfinished", json={"action": "restore"})
        assert r.status_code == 200, r.text
        (done,) = r.json()["settled"]
        assert done["holds"] == "old" and done["wrote"] is True, done
        assert sim.image == old
        assert r.json()["unfinished_writes"] == []
        check = client.post("/api/device/upload/check", json={"result_id": res["id"]}).json()
        assert check["errors"] == [] and check["confirm"], check


def test_a_second_download_on_a_busy_port_stores_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Issue 26 item 10: the second download printed pyserial's "device reports readiness to
    # read but returned no data" and left an empty calibration behind.
    from distoxcal.device import set_port_holder

    sim = SimulatedInstrument("x310")
    db = tmp_path / "s.sqlite"
    Store(db).close()
    with PtyServer(sim) as pty:
        set_port_holder("distoxcal device download")
        first = connect("x310", port=pty.path, settings=FAST)
        code = main(["device", "download", "--calib", "two", "--add-instrument", "--port",
                     pty.path, "--family", "x310", "--db", str(db), "--idle", "1"])
        first.close()
    err = capsys.readouterr().err
    assert code == 1 and "in use by distoxcal device download" in err, err
    assert "readiness" not in err
    with Store(db) as st:
        assert st.calibrations() == [] and st.instruments() == []
