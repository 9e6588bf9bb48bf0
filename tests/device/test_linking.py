"""Which link a device verb opens when none is given: the store's address, else a scan; and the
address the store keeps once an instrument is reached by BLE."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import pytest

from distoxcal.cli.main import EXIT_BAD_INPUT, main
from distoxcal.device import DeviceError
from distoxcal.device.coefficients import block_to_image
from distoxcal.device.identity import IdentityError
from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.instruments import family
from distoxcal.store import Store
from distoxcal.workflow import linking
from distoxcal.workflow.linking import LinkNotFoundError, choose_link

from .conftest import FAST_CLI, cli_link, run_json

RFCOMM = {"port": "/dev/rfcomm0", "description": "Bluetooth RFCOMM", "hwid": ""}
TTYS = {"port": "/dev/ttyS0", "description": "ttyS0", "hwid": "PNP0501"}
# a Windows Bluetooth serial port names the address in its hardware id
COM5 = {"port": "COM5", "description": "Standard Serial over Bluetooth link (COM5)",
        "hwid": "BTHENUM\\{00001101-0000-1000-8000-00805F9B34FB}_LOCALMFG&0002\\7&2C1&0&"
                "00134350D9A1_C00000000"}
COM6 = {**COM5, "port": "COM6", "description": "Standard Serial over Bluetooth link (COM6)",
        "hwid": COM5["hwid"].replace("00134350D9A1", "0013435012AB")}


def never(*_: Any) -> Any:
    raise AssertionError("no scan was expected")


@pytest.fixture
def st(tmp_path: Path) -> Any:
    with Store(tmp_path / "s.db") as s:
        s.add_instrument("club-ble", family="ble", address="C4:BE:84:12:34:56")
        s.add_instrument("club-x310", family="x310", address="00:13:43:50:D9:A1")
        s.add_instrument("new-ble", family="ble")
        s.new_calibration("c-ble", instrument="club-ble")
        yield s


def test_a_link_given_wins(st: Store) -> None:
    c = choose_link(st, family("ble"), ble="AA:BB:CC:DD:EE:FF", instrument="club-ble",
                    ble_scan=never, serial_ports=never)
    assert (c.port, c.ble, c.how) == (None, "AA:BB:CC:DD:EE:FF", "given")
    assert c.option() == "--ble AA:BB:CC:DD:EE:FF"


@pytest.mark.parametrize("by", [{"instrument": "club-ble"}, {"instrument": "CLUB-BLE"},
                                {"calibration": "c-ble"}])
def test_a_ble_instrument_is_reached_at_the_address_the_store_keeps(st: Store,
                                                                      by: dict) -> None:
    c = choose_link(st, family("ble"), ble_scan=never, serial_ports=never, **by)
    assert (c.port, c.ble) == (None, "C4:BE:84:12:34:56")
    assert "club-ble" in c.how


def test_without_an_address_the_ble_scan_finds_it(st: Store) -> None:
    told: list[str] = []
    one = [{"address": "AA:00:00:00:00:01", "name": "DistoX-BLE-2345", "rssi": -60}]
    c = choose_link(st, family("ble"), instrument="new-ble", ble_scan=lambda t: one,
                    on_scan=told.append)
    assert c.ble == "AA:00:00:00:00:01" and "DistoX-BLE-2345" in c.how and "5 s" in told[0]
    # of several in range, the one that names the instrument
    two = [*one, {"address": "AA:00:00:00:00:02", "name": "new-ble", "rssi": -70}]
    assert choose_link(st, family("ble"), instrument="new-ble",
                       ble_scan=lambda t: two).ble == "AA:00:00:00:00:02"
    # several and none named: each listed, none taken
    two[1]["name"] = "DistoX-BLE-0042"
    with pytest.raises(LinkNotFoundError, match="2 BLE instruments could be it") as e:
        choose_link(st, family("ble"), instrument="new-ble", ble_scan=lambda t: two)
    assert e.value.candidates == ("AA:00:00:00:00:01 DistoX-BLE-2345",
                                  "AA:00:00:00:00:02 DistoX-BLE-0042")
    assert "--ble ADDRESS" in str(e.value) and e.value.exit_code == EXIT_BAD_INPUT
    with pytest.raises(LinkNotFoundError, match="no BLE instrument found"):
        choose_link(st, family("ble"), instrument="new-ble", ble_scan=lambda t: [])

    def no_adapter(t: float) -> Any:
        raise DeviceError("BLE scan failed: no adapter")

    with pytest.raises(LinkNotFoundError, match="no link given, and BLE scan failed: no adapter"):
        choose_link(st, family("ble"), instrument="new-ble", ble_scan=no_adapter)


def test_a_serial_instrument_is_found_among_the_ports(st: Store) -> None:
    fam = family("x310")
    # the one Bluetooth port there is (a PC's own serial port is not an instrument)
    c = choose_link(st, fam, ble_scan=never, serial_ports=lambda: [TTYS, RFCOMM])
    assert (c.port, c.ble) == ("/dev/rfcomm0", None) and "/dev/rfcomm0" in c.how
    # of two Bluetooth ports, the one whose hardware id holds the stored address
    c = choose_link(st, fam, instrument="club-x310", serial_ports=lambda: [COM6, COM5, TTYS])
    assert c.port == "COM5"
    with pytest.raises(LinkNotFoundError, match=r"2 Bluetooth serial ports could be it \(COM6, "
                                                r"COM5\)"):
        choose_link(st, fam, serial_ports=lambda: [COM6, COM5, TTYS])
    with pytest.raises(LinkNotFoundError, match="no Bluetooth serial port found") as e:
        choose_link(st, fam, instrument="club-x310", serial_ports=lambda: [TTYS])
    if sys.platform.startswith("linux"):  # told how to make one for the stored address
        assert "sudo rfcomm bind 0 00:13:43:50:D9:A1, then --port /dev/rfcomm0" in str(e.value)


def test_the_command_line_reaches_a_ble_instrument_by_its_stored_address(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    sim = SimulatedInstrument("ble")
    db = str(tmp_path / "s.db")
    with Store(db) as s:
        s.add_instrument("mine", family="ble")  # no address yet
    monkeypatch.setattr(linking, "scan_ble", never)
    with cli_link(sim, monkeypatch) as link:
        # reached by --ble, the instrument keeps the address
        run_json(capsys, ["device", "download", *link, "--instrument", "mine", "--calib", "d",
                          "--db", db, "--json"])
        with Store(db) as s:
            assert s.instrument("mine").address == "SIM-ble"
        # and is then reached by its name alone, family and address from the store
        main(["device", "info", "--instrument", "mine", *FAST_CLI, "--db", db, "--json"])
        out, err = capsys.readouterr()
        assert "link: --ble SIM-ble (the address the store keeps for mine)" in err
        assert '"family": "ble"' in out


def test_the_command_line_finds_the_one_port_and_refuses_another_instrument(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    sim = SimulatedInstrument("x310")
    db = str(tmp_path / "s.db")
    with PtyServer(sim) as server:
        port = {"port": server.path, "description": "DistoX2 (simulated)", "hwid": ""}
        monkeypatch.setattr(linking, "list_serial_ports", lambda: [TTYS, port])
        d = run_json(capsys, ["device", "info", "--family", "x310", *FAST_CLI, "--json"])
        assert d["family"] == "x310"
        serial = d["serial"]
        # the instrument found is DistoX-nnnn in the store: not the one asked for
        with Store(db) as s:
            s.add_instrument("other", family="x310")
            s.add_instrument(f"DistoX-{serial:04d}", family="x310")
        assert main(["device", "mode", "on", "--instrument", "other", *FAST_CLI,
                     "--db", db]) == IdentityError.exit_code
        err = capsys.readouterr().err
        assert f"is DistoX-{serial:04d} in the store, not other" in err
        assert not sim.calibration_mode
        # nothing to go by: told what to give
        assert main(["device", "info", "--db", db]) == EXIT_BAD_INPUT
        assert "--port PATH or --ble ADDRESS" in capsys.readouterr().err


def test_an_instrument_is_named_by_its_whole_name_only(st: Store) -> None:
    # an instrument called "a" is not named by every port with an "a" in its text: a PC's USB
    # port is not taken for it, and the one Bluetooth port is
    st.add_instrument("a", family="x310")
    acm = {"port": "/dev/ttyACM0", "description": "USB ACM data", "hwid": "USB VID:PID=2341:43"}
    c = choose_link(st, family("x310"), instrument="a",
                    serial_ports=lambda: [{**RFCOMM, "description": "Bluetooth RFCOMM a"}, acm])
    assert c.port == "/dev/rfcomm0"
    # a name between other signs is still a word: "DistoX-BLE-2345" names "2345", and
    # "DistoX-BLE-12345" does not
    st.add_instrument("2345", family="ble")
    ble = [{"address": "AA:00:00:00:00:02", "name": "DistoX-BLE-12345", "rssi": -60},
           {"address": "AA:00:00:00:00:01", "name": "DistoX-BLE-2345", "rssi": -60}]
    assert choose_link(st, family("ble"), instrument="2345",
                       ble_scan=lambda t: ble).ble == "AA:00:00:00:00:01"


def test_a_backup_is_written_back_to_its_own_instrument_only(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # the restore command a failed write's message gives (`--restore ID`, nothing else) finds
    # the backup's instrument, its family and its link in the store
    sim = SimulatedInstrument("ble")
    sim.set_image(block_to_image("ble", bytes(range(1, 53))))  # a calibration of its own
    db = str(tmp_path / "s.db")
    old = sim.image
    with Store(db) as s:
        s.add_instrument("mine", family="ble", address="SIM-ble")
    monkeypatch.setattr(linking, "scan_ble", never)
    with cli_link(sim, monkeypatch):
        assert main(["device", "reset", "--instrument", "mine", "--store", "--yes", *FAST_CLI,
                     "--db", db]) == 0
        assert sim.image != old
        with Store(db) as s:
            (b,) = s.backups(instrument="mine")
        capsys.readouterr()
        d = run_json(capsys, ["device", "write-coeff", "--restore", str(b.id), "--yes",
                              *FAST_CLI, "--db", db, "--json"])
        assert d["ok"] and sim.image == old
    # a backup of one DistoX2 is not written into another that the store knows by its serial
    sim2 = SimulatedInstrument("x310")
    with PtyServer(sim2) as server:
        d = run_json(capsys, ["device", "info", "--port", server.path, "--family", "x310",
                              *FAST_CLI, "--json"])
        with Store(db) as s:
            s.add_instrument(f"DistoX-{d['serial']:04d}", family="x310")
            s.add_instrument("club-a", family="x310")
            a = s.add_backup("club-a", b"\x11" * 52, origin="test")
        held = sim2.image
        assert main(["device", "write-coeff", "--restore", str(a.id), "--port", server.path,
                     "--yes", *FAST_CLI, "--db", db]) == IdentityError.exit_code
        err = capsys.readouterr().err
        assert f"is DistoX-{d['serial']:04d} in the store, not club-a" in err
        assert sim2.image == held
