"""Downloads: 56 shots, each exactly once and in order, under every fault, for every family;
the real serial transport through a pty pair, the BLE layer through the fake GATT link."""

from __future__ import annotations

import time

import pytest

from distoxcal.device import CalibrationShot, DownloadState, download
from distoxcal.device.sim import Faults, SimulatedInstrument, rows

from .conftest import FAMILIES, RETRANSMIT, served, shots_file, wait_for

# One byte in N dropped: N scaled to the packet, so that most packets still get through.
DROP = {"a3": 40, "x310": 40, "ble": 80, "cavway": 250}

FAULTS = {
    "none": lambda fam: Faults(),
    "drop": lambda fam: Faults(drop_one_in=DROP[fam], seed=3),
    "garbage": lambda fam: Faults(garbage_every=5, seed=4),
    "twice": lambda fam: Faults(send_twice=True),
    "disconnect": lambda fam: Faults(disconnect_after=31),
    "silence": lambda fam: Faults(silent_after=21, silent_for=0.4),
}


def expected(family: str) -> list[tuple[tuple[int, ...], tuple[int, ...] | None]]:
    return list(rows(shots_file(family)))


class Collect:
    """A sink that keeps the shots and the last state, as the store would."""

    def __init__(self) -> None:
        self.shots: list[CalibrationShot] = []
        self.state = DownloadState()

    def __call__(self, shot: CalibrationShot | None, state: DownloadState) -> None:
        if shot is not None:
            self.shots.append(shot)
        self.state = state

    def rows(self) -> list[tuple[tuple[int, ...], tuple[int, ...] | None]]:
        return [(s.raw, s.raw2) for s in self.shots]


@pytest.mark.parametrize("fault", list(FAULTS))
@pytest.mark.parametrize("family", FAMILIES)
def test_every_shot_once_in_order(family: str, fault: str) -> None:
    sim = SimulatedInstrument(family, shots=shots_file(family), retransmit=RETRANSMIT,
                              calibration_mode=True, faults=FAULTS[fault](family))
    sink = Collect()
    with served(sim) as dev:
        report = download(dev, sink, count=56, idle=3.0)
        assert wait_for(lambda: sim.pending == 0)  # the instrument has nothing left to send
    assert report.reason == "count" and report.shots == 56
    assert sink.rows() == expected(family)
    assert [s.index for s in sink.shots] == list(range(56))
    if fault == "twice":
        assert report.repeats > 0
    if fault in ("drop", "garbage"):
        assert report.rejected > 0
    if fault == "disconnect":
        assert report.reconnects == 1
    if family == "x310":
        assert [s.number for s in sink.shots] == [(i + 1) & 0xFF for i in range(56)]


@pytest.mark.parametrize("family", ["x310", "ble"])
def test_ble_protocol_over_a_pty_too(family: str) -> None:
    # the simulate command serves every family on a pty; the BLE framing works over a stream
    sim = SimulatedInstrument(family, shots=ONE_SET_SHOTS, retransmit=RETRANSMIT,
                              calibration_mode=True, faults=Faults(send_twice=True))
    sink = Collect()
    with served(sim, over="pty") as dev:
        download(dev, sink, count=56, idle=3.0)
    assert sink.rows() == expected(family)


ONE_SET_SHOTS = shots_file("x310")


def test_resume_after_a_stop() -> None:
    sim = SimulatedInstrument("x310", shots=ONE_SET_SHOTS, retransmit=RETRANSMIT,
                              calibration_mode=True)
    first = Collect()
    with served(sim) as dev:
        r1 = download(dev, first, count=20)
    assert r1.state.count == 20
    state = DownloadState.from_dict(r1.state.to_dict())  # as it would be stored
    second = Collect()
    with served(sim) as dev:
        r2 = download(dev, second, state=state, idle=0.5)
    assert r2.reason == "idle" and r2.shots == 36
    assert first.rows() + second.rows() == expected("x310")
    assert [s.index for s in second.shots] == list(range(20, 56))


@pytest.mark.parametrize("family", FAMILIES)
def test_resume_after_a_crash_before_the_ack(family: str) -> None:
    # the sink stored shot 10 with its state, then the host died before acknowledging it:
    # the instrument sends that packet again and the resumed download drops it as a repeat
    sim = SimulatedInstrument(family, shots=shots_file(family), retransmit=RETRANSMIT,
                              calibration_mode=True)
    sink = Collect()

    def dying(shot: CalibrationShot | None, state: DownloadState) -> None:
        sink(shot, state)
        if shot is not None and shot.index == 10:
            raise KeyboardInterrupt

    with served(sim) as dev, pytest.raises(KeyboardInterrupt):
        download(dev, dying)
    with served(sim) as dev:
        r = download(dev, sink, state=sink.state, idle=0.5)
    assert r.repeats >= 1
    assert sink.rows() == expected(family)


def test_shots_kept_while_disconnected() -> None:
    # shots taken with no host connected arrive, in order, when one connects
    sim = SimulatedInstrument("x310", shots=ONE_SET_SHOTS, shot_interval=0.02,
                              retransmit=RETRANSMIT, calibration_mode=True)
    from distoxcal.device.sim import PtyServer

    with PtyServer(sim) as server:
        time.sleep(0.3)
        assert sim.shots_taken >= 5 and sim.acks == 0
        from distoxcal.device import connect

        from .conftest import FAST

        sink = Collect()
        with connect("x310", port=server.path, settings=FAST) as dev:
            download(dev, sink, count=56, idle=3.0)
    assert sink.rows() == expected("x310")


def test_survey_shots_are_acknowledged_not_stored() -> None:
    sim = SimulatedInstrument("x310", retransmit=RETRANSMIT)
    seen = []
    sink = Collect()
    with served(sim) as dev:
        dev.trigger()  # not in calibration mode: a survey shot (measurement + vector)
        r = download(dev, sink, idle=0.5, on_measurement=seen.append)
    assert r.measurements == 2 and len(seen) == 2 and sink.shots == []
    assert seen[0].kind == "measurement" and seen[1].kind == "vector"


def test_a_shot_dropped_before_the_download_listened_still_comes(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # The instrument sends a shot as soon as it has one; a request (the mode read back) drops
    # it unacknowledged, and the instrument sends it again only after its resend interval (5 s;
    # here 0.6 s, and the first-packet wait 1.2 s). An idle shorter than that must not end the
    # download before it comes again.
    import importlib

    mod = importlib.import_module("distoxcal.device.download")

    monkeypatch.setattr(mod, "FIRST_PACKET_WAIT", 1.2)
    sim = SimulatedInstrument("x310", shots=shots_file("x310"), retransmit=0.6,
                              calibration_mode=True)
    sink = Collect()
    with served(sim) as dev:
        time.sleep(0.1)  # the first shot is sent now, while nobody listens
        assert dev.calibration_mode()
        report = download(dev, sink, count=2, idle=0.3)
    assert (report.reason, report.shots) == ("count", 2)
    assert sink.rows() == expected("x310")[:2]
    # with nothing to send, it still ends: after the first-packet wait, then as asked
    empty = SimulatedInstrument("x310", calibration_mode=True)
    with served(empty) as dev:
        t0 = time.monotonic()
        report = download(dev, Collect(), idle=0.3)
    assert report.reason == "idle" and time.monotonic() - t0 >= 1.2
