"""Shared pieces of the device tests: fast settings, the data sets, a served simulator."""

from __future__ import annotations

import json
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import pytest

from distoxcal.cli import connecting
from distoxcal.cli.main import main
from distoxcal.device import Device, Settings, connect
from distoxcal.device.sim import PtyServer, SimulatedInstrument, fake_client_factory

DATA = Path(__file__).parents[1] / "data"
ONE_SET = DATA / "real/distox2-a.csv"
OTHER_SET = DATA / "real/distox2-b.csv"
TWO_SETS = DATA / "synthetic/two-sensors/calib.csv"

FAMILIES = ("a3", "x310", "ble", "cavway")

# Short time-outs: the simulator answers in microseconds, a lost reply costs one of these.
FAST = Settings(read_timeout=0.15, write_timeout=0.15, gap=0.005, retries=4, mode_settle=0.0,
                reconnect_delay=0.02, reconnect_attempts=20)
RETRANSMIT = 0.05  # the instruments' 5 s, shortened
FAST_CLI = ["--timeout", "0.2", "--gap", "0.01", "--settle", "0"]
"""The same short time-outs as command-line options."""


@contextmanager
def cli_link(sim: SimulatedInstrument, monkeypatch: pytest.MonkeyPatch,
             fast: Sequence[str] = tuple(FAST_CLI)) -> Iterator[list[str]]:
    """The link options that reach ``sim``: a pty for the SPP families, the fake GATT link
    behind ``--ble`` for the BLE ones."""
    fam = sim.family.name
    if sim.family.link == "serial":
        with PtyServer(sim) as server:
            yield ["--port", server.path, "--family", fam, *fast]
    else:
        monkeypatch.setattr(connecting, "CLIENT_FACTORY", fake_client_factory(sim))
        yield ["--ble", f"SIM-{fam}", "--family", fam, *fast]


def run_json(capsys: pytest.CaptureFixture[str], argv: list[str], code: int = 0) -> dict:
    """Run the command line, check its exit code, and read its ``--json`` output."""
    got = main(argv)
    out = capsys.readouterr()
    assert got == code, out.err
    return dict(json.loads(out.out)) if out.out.strip() else {}


def shots_file(family: str) -> Path:
    """The calibration shots a family's simulator holds in the tests."""
    return TWO_SETS if family == "cavway" else ONE_SET


@contextmanager
def served(sim: SimulatedInstrument, *, over: str = "native",
           settings: Settings = FAST) -> Iterator[Device]:
    """An open device talking to ``sim``: through a pty pair with the real serial transport
    (SPP families, or any family with ``over="pty"``), else through BleLink on the fake GATT."""
    fam = sim.family.name
    if sim.family.link == "serial" or over == "pty":
        with PtyServer(sim) as server:
            dev = connect(fam, port=server.path, settings=settings)
            try:
                yield dev
            finally:
                dev.close()
            assert server.error is None
    else:
        dev = connect(fam, ble="SIM:" + fam, settings=settings,
                      client_factory=fake_client_factory(sim))
        try:
            yield dev
        finally:
            dev.close()


def wait_for(cond: Callable[[], bool], timeout: float = 2.0) -> bool:
    """Poll ``cond`` until it holds or ``timeout`` passes."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if cond():
            return True
        time.sleep(0.01)
    return cond()
