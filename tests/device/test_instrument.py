"""Versions, calibration mode by family and firmware, remote commands, and the links."""

from __future__ import annotations

import pytest

from distoxcal.device import (
    DeviceError,
    DisconnectedError,
    Settings,
    UnsupportedError,
    Version,
    connect,
    download,
)
from distoxcal.device.ble_link import BleLink
from distoxcal.device.sim import (
    DEFAULT_FIRMWARE,
    FakeGattClient,
    Faults,
    SimulatedInstrument,
    fake_client_factory,
)
from distoxcal.errors import OptionError

from .conftest import FAMILIES, FAST, RETRANSMIT, served, shots_file


@pytest.mark.parametrize("family", FAMILIES)
def test_versions(family: str) -> None:
    sim = SimulatedInstrument(family, hardware=Version(1, 3))
    with served(sim) as dev:
        assert dev.firmware() == DEFAULT_FIRMWARE[family]
        assert dev.hardware() == Version(1, 3)


@pytest.mark.parametrize("family", FAMILIES)
def test_mode_on_off_read_back(family: str) -> None:
    sim = SimulatedInstrument(family)
    with served(sim) as dev:
        assert dev.calibration_mode() is False
        assert dev.set_calibration_mode(True) is True
        assert sim.calibration_mode and dev.calibration_mode()
        assert dev.set_calibration_mode(True) is True  # already on: nothing sent
        assert dev.set_calibration_mode(False) is False
        assert not sim.calibration_mode


@pytest.mark.parametrize("minor", [1, 3, 5, 8])
def test_x310_status_word_follows_the_firmware(minor: int) -> None:
    sim = SimulatedInstrument("x310", firmware=Version(2, minor))
    with served(sim) as dev:
        dev.set_calibration_mode(True)
        assert dev.status_location() == ({1: 0xC006, 3: 0xC034}.get(minor, 0xC044), 0x20)
        assert dev.calibration_mode()


@pytest.mark.parametrize(("host", "instrument", "works"), [
    ("toggle", "sexytopo", True), ("toggle", "cavwayassistant", True),
    ("sexytopo", "sexytopo", True), ("cavwayassistant", "cavwayassistant", True),
    ("cavwayassistant", "sexytopo", False),
])
def test_cavway_mode_is_read_back_never_assumed(host: str, instrument: str, works: bool) -> None:
    sim = SimulatedInstrument("cavway", cavway_dialect=instrument)
    with served(sim, settings=FAST.with_(cavway_mode=host)) as dev:
        if works:
            assert dev.set_calibration_mode(True) and sim.calibration_mode
            assert not dev.set_calibration_mode(False) and not sim.calibration_mode
        else:
            with pytest.raises(DeviceError, match="reports off"):
                dev.set_calibration_mode(True)


@pytest.mark.parametrize(("family", "trigger"), [("x310", 0x38), ("x310", 0x35), ("ble", 0x38),
                                                 ("cavway", 0x38)])
def test_remote_calibration_shot(family: str, trigger: int) -> None:
    sim = SimulatedInstrument(family, shots=shots_file(family), shot_interval=1000.0,
                              calibration_mode=True, retransmit=RETRANSMIT)
    got = []
    with served(sim, settings=FAST.with_(trigger=trigger)) as dev:
        dev.laser(True)
        dev.trigger()
        download(dev, lambda s, _: got.append(s) if s else None, count=1, idle=2.0)
    assert len(got) == 1 and sim.shots_taken == 1


def test_a3_and_old_x310_refuse_remote_commands() -> None:
    with served(SimulatedInstrument("a3")) as dev:
        with pytest.raises(UnsupportedError):
            dev.trigger()
        with pytest.raises(UnsupportedError):
            dev.laser(True)
    with served(SimulatedInstrument("x310", firmware=Version(2, 2))) as dev, \
            pytest.raises(UnsupportedError, match=r"2\.3"):
        dev.trigger()


def test_reads_survive_noise_and_a_dropped_link() -> None:
    sim = SimulatedInstrument("x310", faults=Faults(garbage_every=3, disconnect_after=5))
    with served(sim) as dev:
        with pytest.raises(DisconnectedError):
            for _ in range(10):
                dev.read_memory(0x8010, 4)
        dev.reconnect()
        assert dev.read_memory(0x8010, 8) == sim.image[:8]


def test_unreachable_port_and_bad_arguments() -> None:
    with pytest.raises(DeviceError, match="cannot open"):
        connect("x310", port="/nonexistent/rfcomm9")
    with pytest.raises(OptionError):
        connect("x310")
    with pytest.raises(OptionError):
        connect("x999", port="/dev/null")


def test_ble_link_drop_and_reconnect() -> None:
    sim = SimulatedInstrument("ble", faults=Faults(disconnect_after=1))
    link = BleLink("SIM", client_factory=fake_client_factory(sim))
    dev = connect("ble", link=link, settings=FAST)
    try:
        with pytest.raises(DisconnectedError):
            for _ in range(3):
                dev.read_memory(0xE000, 4)
        assert not link.is_open
        dev.reconnect()
        assert link.is_open and dev.read_memory(0xE000, 4)[:2] == b"\x02\x07"
    finally:
        dev.close()


def test_ble_link_unreachable() -> None:
    sim = SimulatedInstrument("ble")

    def factory(address: str, *, disconnected_callback: object) -> FakeGattClient:
        c = FakeGattClient(sim, address)
        c.reachable = False
        return c

    with pytest.raises(DeviceError, match="cannot connect"):
        connect("ble", ble="AA:BB", client_factory=factory, settings=Settings())


@pytest.mark.parametrize("family", FAMILIES)
def test_replies_found_among_data_packets(family: str) -> None:
    # an instrument with shots waiting keeps sending them, glued to the replies at times
    sim = SimulatedInstrument(family, shots=shots_file(family), retransmit=0.01,
                              calibration_mode=True)
    with served(sim) as dev:
        for _ in range(5):
            assert dev.firmware() == DEFAULT_FIRMWARE[family]
            dev._firmware = None
        assert dev.calibration_mode()
    assert sim.acks == 0  # nothing was acknowledged by the requests: no shot lost


@pytest.mark.parametrize(("error", "told"), [
    (FileNotFoundError(2, "No such file or directory"),
     "no Bluetooth service to talk to ([Errno 2] No such file or directory): on Linux the "
     "system D-Bus and BlueZ (bluetoothd) must be running"),
    (RuntimeError("The name org.bluez was not provided by any .service files"),
     "BlueZ (bluetoothd) is not running (The name org.bluez was not provided"),
    (RuntimeError("Device with address AA:BB was not found"),
     "cannot connect: Device with address AA:BB was not found")])
def test_ble_failures_say_what_is_missing(error: Exception, told: str) -> None:
    # bleak on a machine without D-Bus or BlueZ says only "No such file or directory"
    def factory(address: str, *, disconnected_callback: object) -> FakeGattClient:
        raise error

    with pytest.raises(DeviceError) as e:
        connect("ble", ble="AA:BB", client_factory=factory, settings=Settings())
    assert told in str(e.value)


def test_a_missing_rfcomm_port_says_how_to_make_it() -> None:
    with pytest.raises(DeviceError, match=r"cannot open: .*\(bind the paired DistoX to it "
                                          r"first: sudo rfcomm bind 97 ADDRESS"):
        connect("x310", port="/dev/rfcomm97", settings=Settings())
    with pytest.raises(DeviceError) as e:  # another port: no such hint
        connect("x310", port="/nonexistent/ttyX", settings=Settings())
    assert "rfcomm" not in str(e.value)
