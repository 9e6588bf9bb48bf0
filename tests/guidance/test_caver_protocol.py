"""The simulated caver over the instruments' protocol: ``device simulate --user``'s shots.

The caver is the simulated instrument's shot source: it takes a shot when the instrument does
(every ``shot_interval`` in calibration mode, or on a remote trigger), and the shots arrive over
the real transport. Placed by the guidance, they fall where the caver meant them.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import AbstractContextManager

import pytest

from distoxcal.device import (
    CalibrationShot,
    Device,
    DownloadState,
    Settings,
    connect,
    download,
)
from distoxcal.device.sim import SimulatedInstrument, fake_client_factory
from distoxcal.device.sim.caver import Caver
from distoxcal.guidance import Guide

from ..device.conftest import served as served_with

FAST = Settings(read_timeout=0.15, write_timeout=0.15, gap=0.005, retries=4, mode_settle=0.0,
                reconnect_delay=0.02, reconnect_attempts=20)


def served(sim: SimulatedInstrument) -> AbstractContextManager[Device]:
    """An open device on ``sim``, with these tests' settings."""
    return served_with(sim, settings=FAST)


@pytest.mark.parametrize("family", ["a3", "x310", "ble", "cavway"])
def test_the_caver_shoots_over_the_protocol_in_calibration_mode(family: str) -> None:
    caver = Caver(3, two_sensors=family == "cavway")
    sim = SimulatedInstrument(family, shots=caver, shot_interval=0.01, retransmit=0.05,
                              calibration_mode=True)
    got: list[CalibrationShot] = []

    def sink(shot: CalibrationShot | None, state: DownloadState) -> None:
        if shot is not None:
            got.append(shot)

    with served(sim) as dev:
        download(dev, sink, count=20, idle=5.0)
    assert len(got) == 20
    guide = Guide()
    for s in got:
        u = guide.add(s.raw, s.raw2)
    assert [p.direction for p in u.placements] == [t.direction for t in caver.taken[:20]]
    if family == "cavway":
        assert all(s.raw2 is not None for s in got)


def test_out_of_calibration_mode_the_caver_takes_no_shot() -> None:
    caver = Caver(4)
    sim = SimulatedInstrument("x310", shots=caver, shot_interval=0.01, retransmit=0.05)
    time.sleep(0.05)
    sim.poll()
    assert caver.taken == [] and sim.pending == 0


def test_a_remote_trigger_takes_the_cavers_next_shot() -> None:
    caver = Caver(5)
    sim = SimulatedInstrument("ble", shots=caver, shot_interval=3600.0, retransmit=0.05,
                              calibration_mode=True)
    dev = connect("ble", ble="SIM:ble", settings=FAST, client_factory=fake_client_factory(sim))
    got: list[CalibrationShot] = []
    try:
        for _ in range(3):
            dev.trigger()
            download(dev, lambda s, st: got.append(s) if s else None, count=1, idle=2.0)
    finally:
        dev.close()
    assert len(got) == 3 and len(caver.taken) == 3


def test_device_simulate_user_serves_the_caver(tmp_path) -> None:  # type: ignore[no-untyped-def]
    link = tmp_path / "pty"
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "distoxcal.cli.main", "device", "simulate",
                             "--family", "x310", "--user", "--interval", "0.02", "--seed", "2",
                             "--calibration-mode", "--retransmit", "0.05", "--for", "20",
                             "--path", str(link)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        dev = connect("x310", port=path, settings=FAST)
        got: list[CalibrationShot] = []
        try:
            download(dev, lambda s, st: got.append(s) if s else None, count=8, idle=5.0)
        finally:
            dev.close()
    finally:
        proc.terminate()
        proc.communicate(timeout=10)
    # the caver's first eight shots: one level group and the first of 45 up, as it meant them
    expect = Caver(2)
    rows = [expect.take()[0] for _ in range(8)]
    assert [s.raw for s in got] == rows
