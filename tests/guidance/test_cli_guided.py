"""``distoxcal device calibrate`` end to end, against the simulated instrument played by a
simulated caver (following the standard design by itself: the protocol has no channel for the
guidance), for every family that takes calibrations; and a session killed halfway that resumes."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from distoxcal.cli.main import main
from distoxcal.device import image_to_block, neutral_block
from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.device.sim.caver import Caver, Mistake
from distoxcal.store import Store

from ..device.conftest import cli_link, run_json

FAST = ["--timeout", "0.3", "--gap", "0.005", "--settle", "0"]
INTERVAL = 0.06  # a shot every 0.06 s: the guidance (some 30 ms a shot) keeps up


def _check_written(d: dict, sim: SimulatedInstrument, caver: Caver, db: Path,
                   before: bytes) -> None:
    assert d["stop_reason"] == "target" and d["written"] is True, d
    assert d["write"]["ok"] and d["mode_off"] is True
    assert not sim.calibration_mode
    fam = sim.family.name
    assert d["result"]["coeff_hex"] == image_to_block(fam, sim.image).hex()
    assert d["result"]["verdict"]["level"] == "good"
    assert d["backup"] == image_to_block(fam, before).hex()
    with Store(db) as st:
        table = st.shots(d["calibration"])
        # each shot stored once, in the order the caver took them
        assert [tuple(r) for r in table.shots.raw.tolist()] == caver.raws[:len(table.seq)]
        assert len(table.seq) == len(set(table.seq.tolist())) >= 16
        assert st.backups(calibration=d["calibration"])[0].block.hex() == d["backup"]


def test_json_lines_stream_every_update_then_the_summary(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # A script follows the session from its JSON lines: each update as it comes, with what to
    # shoot next. --json printed only the summary at the end, without any next direction, and
    # its problems were only those still open.
    caver = Caver(5, mistakes=[Mistake("moved", 21, 6.0)])
    sim = SimulatedInstrument("x310", shots=caver, shot_interval=INTERVAL, retransmit=0.05)
    with cli_link(sim, monkeypatch, FAST) as link:
        code = main(["device", "calibrate", *link, "--instrument", "mine", "--add-instrument",
                     "--calib", "jl", "--yes", "--json-lines", "--db", str(tmp_path / "s.db")])
    *updates, summary = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert code == 0 and updates[0]["event"] == "start" and updates[0]["n_shots"] == 0
    assert [u["n_shots"] for u in updates[1:]] == list(range(1, len(updates)))
    assert all(u["next"]["text"] and "direction" in u["next"] for u in updates)
    assert updates[-1]["stop"]["ready"] and summary["stop_reason"] == "target"
    assert summary["written"] and summary["shots"] == len(updates) - 1
    moved = [p for p in summary["named"] if p["code"] == "moved"]
    assert [p["shots"] for p in moved] == [[21]] and 21 <= moved[0]["named_at"] <= 23


@pytest.mark.parametrize("family", ["a3", "x310", "ble", "cavway"])
def test_device_calibrate_a_whole_session(family: str, tmp_path: Path,
                                          monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    caver = Caver(7, two_sensors=family == "cavway")
    sim = SimulatedInstrument(family, shots=caver, shot_interval=INTERVAL, retransmit=0.05)
    before = sim.image
    assert image_to_block(family, before) == neutral_block(family)
    db = tmp_path / "s.db"
    with cli_link(sim, monkeypatch, FAST) as link:
        d = run_json(capsys, ["device", "calibrate", *link, "--instrument", "mine",
                          "--add-instrument", "--calib", "c1", "--yes", "--json",
                          "--db", str(db)])
    _check_written(d, sim, caver, db, before)
    assert d["shots"] <= 64 and d["guidance"]["stop"]["ready"]
    # one rule for enough: a session stopped by it meets no coverage warning at the write
    # (it stopped at 30 shots, and the write then warned "angle coverage 67.6% is below 95%")
    stop = d["guidance"]["stop"]
    assert stop["coverage_ok"] and stop["coverage"] >= 95.0 and "coverage" in stop["text"]
    assert not [w for w in d["preflight"]["warnings"] if "coverage" in w], d["preflight"]


def test_a_bad_result_is_never_written_with_yes_alone(tmp_path: Path,
                                                      monkeypatch: pytest.MonkeyPatch,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    # A caver that only ever shoots level: the design cannot pin the calibration down, the
    # verdict is bad, the stop rule never holds, max-shots stops it, and --yes does not write.
    caver = Caver(8)
    caver.follow(lambda: type("N", (), {"direction": (len(caver.taken) // 4) % 4,
                                        "roll_slot": len(caver.taken) % 4,
                                        "reference": None, "new_group": False})())
    sim = SimulatedInstrument("x310", shots=caver, shot_interval=INTERVAL, retransmit=0.05)
    before = sim.image
    with cli_link(sim, monkeypatch, FAST) as link:
        d = run_json(capsys, ["device", "calibrate", *link, "--instrument", "mine",
                          "--add-instrument", "--calib", "flat", "--max-shots", "24", "--yes",
                          "--json", "--db", str(tmp_path / "s.db")], code=4)
    assert d["stop_reason"] == "max-shots" and d["written"] is False
    assert d["result"]["verdict"]["level"] == "bad" and d["preflight"]["errors"]
    assert sim.image == before and not sim.calibration_mode


def test_remote_shots_through_the_command(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    caver = Caver(9)
    sim = SimulatedInstrument("ble", shots=caver, shot_interval=3600.0, retransmit=0.05)
    with cli_link(sim, monkeypatch, FAST) as link:
        d = run_json(capsys, ["device", "calibrate", *link, "--instrument", "mine",
                          "--add-instrument", "--calib", "r", "--remote-shot", "--yes",
                          "--json", "--db", str(tmp_path / "s.db")])
    assert d["written"] and len(caver.taken) == d["shots"]
    # each shot laser on (0x36) then measure (0x38), as TopoDroid's calibration shot: a lone
    # 0x38 came with the laser off
    triggers = [e for e in sim.log if e.startswith("trigger")]
    assert len(triggers) >= d["shots"] and set(triggers) == {"trigger, laser on"}


@pytest.mark.parametrize("family", ["ble", "cavway"])
def test_ctrl_c_pauses_and_calib_resumes(family: str, tmp_path: Path,
                                         monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.cli import guided_cmd

    caver = Caver(10, two_sensors=family == "cavway")
    sim = SimulatedInstrument(family, shots=caver, shot_interval=INTERVAL, retransmit=0.05)
    before = sim.image
    db = tmp_path / "s.db"
    argv = ["--instrument", "mine", "--calib", "c2", "--yes", "--json", "--db", str(db)]
    show = guided_cmd.show_lines

    def ctrl_c_at_20(u, quiet):  # type: ignore[no-untyped-def]
        if u.n_shots == 20:
            raise KeyboardInterrupt
        show(u, quiet)

    monkeypatch.setattr(guided_cmd, "show_lines", ctrl_c_at_20)
    with cli_link(sim, monkeypatch, FAST) as link:
        assert main(["device", "calibrate", *link, "--add-instrument", *argv]) == 130
        out, err = capsys.readouterr()
        d = json.loads(out)
        assert d["paused"] and not d["written"] and d["result"] is None and d["shots"] == 20
        assert d["mode_off"] is True and not sim.calibration_mode and sim.image == before
        hint = err.split("resume with: ")[1].split()
        assert hint[:3] == ["distoxcal", "device", "calibrate"]
        assert hint[3:] == ["--calib", "c2", "--instrument", "mine", "--ble", f"SIM-{family}",
                            "--db", str(db)]
        monkeypatch.setattr(guided_cmd, "show_lines", show)
        # resumed as the hint says; the DistoX BLE with no link at all: the store keeps the
        # address it was added at, and the family
        again = hint[3:] if family == "cavway" else ["--calib", "c2", "--db", str(db)]
        d = run_json(capsys, ["device", *hint[2:3], *again, *FAST, "--yes", "--json"])
    _check_written(d, sim, caver, db, before)
    assert d["shots"] > 20


@pytest.mark.parametrize("family", ["a3", "x310"])
def test_a_session_killed_halfway_resumes_and_completes(family: str, tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    caver = Caver(11)
    sim = SimulatedInstrument(family, shots=caver, shot_interval=INTERVAL, retransmit=0.05)
    before = sim.image
    db = tmp_path / "s.db"
    argv = ["--family", family, "--instrument", "mine", "--calib", "k", "--yes", "--json",
            "--db", str(db), *FAST]
    with PtyServer(sim) as server:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.Popen([sys.executable, "-m", "distoxcal.cli.main", "device",
                                 "calibrate", "--port", server.path, "--add-instrument", *argv],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, env=env)
        end = time.monotonic() + 60
        while sim.acks < 2 * 20 and time.monotonic() < end:  # about 20 shots, G and M each
            time.sleep(0.02)
        proc.send_signal(signal.SIGKILL)  # a crash: nothing is cleaned up
        proc.communicate(timeout=10)
        assert sim.calibration_mode  # left on by the crash
        with Store(db) as st:
            half = len(st.shots("k").seq)
        assert 10 <= half <= 30
        d = run_json(capsys, ["device", "calibrate", "--port", server.path, *argv])
    _check_written(d, sim, caver, db, before)
    assert d["shots"] > half


def test_single_keys_at_the_terminal(tmp_path: Path) -> None:
    # The command at a terminal (a pseudo-terminal as its standard input): d deletes the last
    # shot, n 3 Enter deletes shot 3, s stops; the summary says so and the store keeps both
    # deleted shots, recoverably.
    import itertools
    import pty as ptys

    # 22 shots and no more: the stop rule (6 complete groups, 24 shots at least) cannot end
    # the session before the keys do, however slowly a busy machine takes them in.
    caver = Caver(12)
    sim = SimulatedInstrument("x310", shots=itertools.islice(caver, 22), shot_interval=0.1,
                              retransmit=0.05)
    db = tmp_path / "s.db"
    master, slave = ptys.openpty()
    with PtyServer(sim) as server:
        env = {**os.environ, "PYTHONUNBUFFERED": "1"}
        proc = subprocess.Popen([sys.executable, "-m", "distoxcal.cli.main", "device",
                                 "calibrate", "--port", server.path, "--family", "x310",
                                 "--instrument", "mine", "--add-instrument", "--calib", "keys",
                                 "--yes", "--json", "--db", str(db), *FAST],
                                stdin=slave, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                env=env)
        try:
            end = time.monotonic() + 60

            def stored() -> int:
                try:
                    with Store(db) as st:
                        return len(st.shots("keys").seq)
                except Exception:
                    return 0

            while stored() < 20 and time.monotonic() < end:
                time.sleep(0.1)
            os.write(master, b"d")
            time.sleep(0.5)
            os.write(master, b"n3\r")
            time.sleep(0.5)
            os.write(master, b"s")
            out, err = proc.communicate(timeout=60)
        finally:
            if proc.poll() is None:
                proc.kill()
            os.close(master)
            os.close(slave)
    d = json.loads(out)
    assert d["stop_reason"] == "user", err
    with Store(db) as st:
        table = st.shots("keys")
    deleted = [int(s) for s, k in zip(table.seq, table.shots.status, strict=True) if k]
    assert 3 in deleted and len(deleted) >= 2
    assert d["shots"] <= len(table.seq) - 2
    # each deletion said, d's the last shot shown when it was pressed (it said nothing)
    import re

    said = [int(k) for k in re.findall(rb"deleted shot (\d+)", err)]
    assert sorted(said) == sorted(deleted) and said[-1] == 3 and said[0] >= 20, err


def test_a_result_whose_bound_is_above_the_target_says_so(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch,
                                                           capsys: pytest.CaptureFixture[str]
                                                           ) -> None:
    # The stop rule holds under the running fit, and the final fit of the same kind (on a
    # DistoX2 of firmware 2.5, with the non-linear terms) estimates its noise afresh from the
    # shots kept, which can leave its bound above the target: the result's bound is stood in
    # for (0.351, as a non-linear result of auto's was when the stop came at 30 shots).
    from distoxcal.workflow import guided

    monkeypatch.setattr(guided, "_result_bound", lambda stored: (0.259, 0.351))
    caver = Caver(3, mistakes=[Mistake("moved", 22, 5.0)])
    sim = SimulatedInstrument("x310", shots=caver, shot_interval=INTERVAL, retransmit=0.05)
    db = tmp_path / "s.db"
    with cli_link(sim, monkeypatch, FAST) as link:
        # no --yes and no terminal: the write is not confirmed, after the result is told
        got = main(["device", "calibrate", *link, "--instrument", "mine", "--add-instrument",
                    "--calib", "c1", "--json", "--db", str(db)])
        out = capsys.readouterr()
    assert got == 0, out.err
    d = json.loads(out.out)
    r = d["result"]
    assert d["stop_reason"] == "target" and d["written"] is False
    assert r["running_bound_worst_deg"] <= 0.3 < r["bound_worst_deg"]
    assert r["algorithm"] == "ml" and r["running_bound_worst_deg"] is not None
    note = next(n for n in d["notes"] if n.startswith("the result has a bound"))
    assert f"{r['bound_worst_deg']:.3f} deg" in note and "target 0.3" in note
    # told once, before the write question
    err = out.err.splitlines()
    told = [i for i, line in enumerate(err) if line == f"note: {note}"]
    asked = [i for i, line in enumerate(err) if line.startswith("not written:")]
    assert len(told) == 1 and len(asked) == 1 and told[0] < asked[0], err


@pytest.mark.parametrize("bad", [["--target", "0"], ["--target", "nan"], ["--target", "-0.3"],
                                 ["--max-shots", "15"], ["--shot-timeout", "-1"],
                                 ["--remote-shot"]])
def test_bad_options_are_refused_before_anything_is_made(bad: list[str], tmp_path: Path,
                                                         capsys: pytest.CaptureFixture[str]
                                                         ) -> None:
    # Refused before a calibration or an instrument is made, and before the mode is switched
    # (the A3 takes no remote shot: that is known once its firmware is read, and refused then).
    from distoxcal.cli.main import EXIT_BAD_INPUT

    sim = SimulatedInstrument("a3", shots=Caver(17), shot_interval=INTERVAL, retransmit=0.05)
    db = tmp_path / "s.db"
    with PtyServer(sim) as server:
        code = main(["device", "calibrate", "--port", server.path, "--family", "a3",
                     "--instrument", "mine", "--add-instrument", "--calib", "x", "--yes",
                     "--db", str(db), *FAST, *bad])
    assert code == EXIT_BAD_INPUT
    assert bad[0] in capsys.readouterr().err
    assert not sim.calibration_mode and sim.writes == 0
    if db.exists():
        with Store(db) as st:
            assert st.instruments() == [] and st.calibrations() == []


def test_without_calib_each_session_gets_a_calibration_of_its_own(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # The default name (the instrument's and the minute) is made unique: a second session in
    # the same minute used to go on with the first one's calibration.
    sim = SimulatedInstrument("x310", shots=Caver(20), shot_interval=INTERVAL, retransmit=0.05)
    db = tmp_path / "s.db"
    with PtyServer(sim) as server:
        argv = ["device", "calibrate", "--port", server.path, "--family", "x310",
                "--instrument", "mine", "--add-instrument", "--max-shots", "16", "--yes",
                "--json", "--db", str(db), *FAST]
        first = run_json(capsys, argv)
        second = run_json(capsys, argv)
    assert first["calibration"].startswith("mine-2") and first["shots"] == 16
    assert second["calibration"] != first["calibration"] and second["shots"] == 16
    with Store(db) as st:
        assert sorted(len(st.shots(c.name).seq) for c in st.calibrations()) == [16, 16]


def test_ctrl_c_at_the_write_question_switches_the_mode_off_and_writes_nothing(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.cli import options
    from distoxcal.cli.main import EXIT_INTERRUPTED

    def ctrl_c(*_: object) -> None:
        raise KeyboardInterrupt

    monkeypatch.setattr(options, "confirm", ctrl_c)
    caver = Caver(21)
    sim = SimulatedInstrument("x310", shots=caver, shot_interval=INTERVAL, retransmit=0.05)
    before = sim.image
    db = tmp_path / "s.db"
    with PtyServer(sim) as server:
        code = main(["device", "calibrate", "--port", server.path, "--family", "x310",
                     "--instrument", "mine", "--add-instrument", "--calib", "q", "--json",
                     "--db", str(db), *FAST])
    out, err = capsys.readouterr()
    assert code == EXIT_INTERRUPTED
    d = json.loads(out)
    assert d["paused"] and d["written"] is False and d["mode_off"] is True
    assert d["result"]["verdict"]["level"] == "good"  # computed before the question, kept
    assert not sim.calibration_mode and sim.image == before
    assert f"interrupted after {d['shots']} shots, each kept, nothing written; go on with: " \
           f"distoxcal device calibrate --calib q --instrument mine --port {server.path}" in err
    with Store(db) as st:
        assert len(st.shots("q").seq) == d["shots"]
