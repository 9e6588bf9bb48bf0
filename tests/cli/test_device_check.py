"""``distoxcal device check`` end to end on the simulated instrument of each family, played by a
simulated caver who shoots the check protocol with the instrument whose shots calibrated it:
the summary (``--json``), the stream (``--json-lines``), Ctrl-C (130, mode off), and the check
stored and shown by ``instrument history``."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from distoxcal.check_protocol import protocol
from distoxcal.cli.main import main
from distoxcal.device.sim.caver import Caver
from distoxcal.store import Store

from ..device.conftest import cli_link, run_json
from ..workflow.check_helpers import calibrated, checking_instrument

FAST = ["--timeout", "0.3", "--gap", "0.005", "--settle", "0"]


@pytest.mark.parametrize("family", ["a3", "x310", "ble", "cavway"])
def test_device_check_on_each_family(family: str, tmp_path: Path,
                                     monkeypatch: pytest.MonkeyPatch,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    caver = Caver(31, two_sensors=family == "cavway")
    db = tmp_path / "s.db"
    with Store(db) as st:
        stored = calibrated(st, family, caver)
    sim, cc = checking_instrument(family, caver)
    with cli_link(sim, monkeypatch, FAST) as link:
        d = run_json(capsys, ["device", "check", *link, "--instrument", "mine", "--json",
                              "--db", str(db)])
    assert d["stop_reason"] == "done" and d["shots"] == d["total"] == 8
    assert d["mode_off"] is True and not sim.calibration_mode
    assert d["result_id"] == stored.id and d["check"]["level"] == "pass", d["check"]
    assert [tuple(s["raw"]) for s in d["shot_list"]] == cc.raws[:8]
    with Store(db) as st:
        kept = st.checks(instrument="mine")
    assert [c.id for c in kept] == [d["check_id"]] and kept[0].level == "pass"
    # the instrument's history shows it
    h = run_json(capsys, ["instrument", "history", "mine", "--json", "--db", str(db)])
    checks = [e for e in h["events"] if e["kind"] == "check"]
    assert len(checks) == 1 and checks[0]["level"] == "pass"


def test_json_lines_stream_each_prompt_then_the_summary(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    caver = Caver(32)
    db = tmp_path / "s.db"
    with Store(db) as st:
        calibrated(st, "x310", caver)
    sim, _ = checking_instrument("x310", caver, "F2B2")
    with cli_link(sim, monkeypatch, FAST) as link:
        code = main(["device", "check", *link, "--instrument", "mine", "--protocol", "F2B2",
                     "--json-lines", "--db", str(db)])
    *updates, summary = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    steps = protocol("F2B2").steps
    assert code == 0 and updates[0]["event"] == "start"
    assert [u["next"]["words"] for u in updates[:-1]] == [s.words for s in steps]
    assert [u["n_shots"] for u in updates] == list(range(5)) and updates[-1]["next"] is None
    assert summary["protocol"] == "F2B2" and summary["check"]["shots"] == 4


def test_ctrl_c_exits_130_with_calibration_mode_off(tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.cli import device_check_cmd

    caver = Caver(33)
    db = tmp_path / "s.db"
    with Store(db) as st:
        calibrated(st, "ble", caver)
    sim, _ = checking_instrument("ble", caver)
    show = device_check_cmd.show_lines

    def ctrl_c_at_3(u, quiet):  # type: ignore[no-untyped-def]
        if u.n_shots == 3:
            raise KeyboardInterrupt
        show(u, quiet)

    monkeypatch.setattr(device_check_cmd, "show_lines", ctrl_c_at_3)
    with cli_link(sim, monkeypatch, FAST) as link:
        code = main(["device", "check", *link, "--instrument", "mine", "--json",
                     "--db", str(db)])
    out, err = capsys.readouterr()
    d = json.loads(out)
    assert code == 130 and d["paused"] and d["check"] is None and d["shots"] == 3
    assert d["mode_off"] is True and not sim.calibration_mode
    assert "abandoned after 3 of 8 shots" in err
    with Store(db) as st:
        assert st.checks(instrument="mine") == []


def test_an_instrument_without_a_calibration_is_refused(tmp_path: Path,
                                                        monkeypatch: pytest.MonkeyPatch,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    db = tmp_path / "s.db"
    with Store(db) as st:
        st.add_instrument("bare", family="x310")
    sim, _ = checking_instrument("x310", Caver(34))
    with cli_link(sim, monkeypatch, FAST) as link:
        code = main(["device", "check", *link, "--instrument", "bare", "--db", str(db)])
    assert code == 2 and "calibrate it first" in capsys.readouterr().err
    assert not sim.calibration_mode


def test_device_simulate_check_serves_the_caver_s_check(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    # `device simulate --check` plays the caver of `--user --seed 7` shooting a check: judged
    # under a calibration of that caver's instrument, it passes, its shots the caver's own.
    import os
    import subprocess
    import sys

    from distoxcal.device.sim.check_caver import CheckCaver

    db = tmp_path / "s.db"
    with Store(db) as st:
        calibrated(st, "x310", Caver(7))
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen([sys.executable, "-m", "distoxcal.cli.main", "device", "simulate",
                             "--family", "x310", "--check", "--seed", "7", "--interval",
                             "0.02", "--retransmit", "0.05", "--for", "20", "--path",
                             str(tmp_path / "pty")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        d = run_json(capsys, ["device", "check", "--port", path, "--family", "x310", *FAST,
                              "--instrument", "mine", "--json", "--db", str(db)])
    finally:
        proc.terminate()
        proc.communicate(timeout=10)
    expect = CheckCaver.of(7)
    assert [tuple(s["raw"]) for s in d["shot_list"]] == [expect.take()[0] for _ in range(8)]
    assert d["check"]["level"] == "pass", d["check"]
