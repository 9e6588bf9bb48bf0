"""One instrument's life end to end, through the command line on a simulated DistoX2 played by a
simulated caver: calibrate (download, compute), write, check (pass), a battery change (a
hard-iron shift of the magnetometer along the instrument's Y axis, worth 2 deg of RMS heading
error over the sphere under that calibration), check (fail, naming the magnetometer),
recalibrate with the changed instrument, write, check (pass); then its timeline, through the
command line (``instrument history --json``) and the web API, as the same object."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
import pytest

from distoxcal.cli.main import main
from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.device.sim.caver import Caver
from distoxcal.device.sim.check_caver import CheckCaver
from distoxcal.sim_change import change_for_size
from distoxcal.web import WorkbenchServer

FAST = ["--timeout", "0.3", "--gap", "0.005", "--settle", "0"]


def _run(capsys: pytest.CaptureFixture[str], argv: list[str], code: int = 0) -> Any:
    got = main(argv)
    out = capsys.readouterr()
    assert got == code, out.err
    return json.loads(out.out) if out.out.strip() else None


def test_calibrate_write_check_change_check_recalibrate_check(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = ["--db", str(tmp_path / "s.db")]
    caver = Caver(61)
    image = None

    def calibrate(name: str, change: Any) -> None:
        nonlocal image
        rows = [caver.take() for _ in range(56)]
        sim = SimulatedInstrument("x310", shots=rows, retransmit=0.05, image=image,
                                  change=change)
        with PtyServer(sim) as pty:
            link = ["--port", pty.path, "--family", "x310", *FAST]
            _run(capsys, ["device", "download", *link, "--calib", name, "--count", "56",
                          "--instrument", "mine", "--add-instrument", "--json", *db])
            _run(capsys, ["calib", "compute", name, "--json", *db])
            _run(capsys, ["device", "write-coeff", name, *link, "--yes", "--json", *db])
        image = sim.image

    def check(cc: CheckCaver, code: int = 0, change: Any = None) -> dict[str, Any]:
        sim = SimulatedInstrument("x310", shots=cc, shot_interval=0.02, retransmit=0.05,
                                  image=image)
        sim.apply_change(change)  # the simulator's own: its readings from now on carry it
        with PtyServer(sim) as pty:
            d = _run(capsys, ["device", "check", "--port", pty.path, "--family", "x310", *FAST,
                              "--instrument", "mine", "--json", *db], code)
        assert d["mode_off"] is True and not sim.calibration_mode
        return dict(d)

    calibrate("before", None)
    first = check(CheckCaver(caver, "fore-back", seed=1))
    assert first["check"]["level"] == "pass", first["check"]
    # a new battery: the magnetometer's readings shift along Y, 2 deg over the sphere
    battery = change_for_size("hard-iron", 2.0, caver.truth, axis=(0.0, 1.0, 0.0))
    failed = check(CheckCaver(caver, "fore-back", seed=2), code=4, change=battery)
    assert failed["check"]["level"] == "fail", failed["check"]
    assert failed["check"]["sensor"] == "magnetometer", failed["check"]
    assert failed["result_id"] == first["result_id"]
    calibrate("after", battery)
    last = check(CheckCaver(caver, "fore-back", seed=3), change=battery)
    assert last["check"]["level"] == "pass", last["check"]
    assert last["result_id"] != first["result_id"]  # judged under the new calibration in force
    # the timeline: the same object through the command line and the web API
    cli = _run(capsys, ["instrument", "history", "mine", "--json", *db])
    with WorkbenchServer(tmp_path / "s.db") as server, \
            httpx.Client(base_url=server.base, headers={"X-Distoxcal-Token": server.token},
                         timeout=30) as c:
        web = c.get("/api/instruments/mine/history")
    assert web.status_code == 200, web.text
    assert web.json() == cli
    kinds = [e["kind"] for e in cli["events"]]
    checks = [e for e in cli["events"] if e["kind"] == "check"]
    assert [e["level"] for e in checks] == ["pass", "fail", "pass"]
    assert kinds.count("write") == 2
    # each check comes after the write it was judged under
    assert kinds.index("write") < kinds.index("check")
    assert len(kinds) - 1 - kinds[::-1].index("write") < len(kinds) - 1 - kinds[::-1].index(
        "check")
