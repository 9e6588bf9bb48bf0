"""``distoxcal device ...`` through the command line, against the simulator, for every family."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import distoxcal
from distoxcal.cli.main import EXIT_BAD_INPUT, EXIT_FAILED, main
from distoxcal.device import block_to_image, image_to_block, neutral_block
from distoxcal.device.sim import Faults, SimulatedInstrument
from distoxcal.workflow import compute

from .conftest import (
    FAMILIES,
    FAST_CLI,
    ONE_SET,
    OTHER_SET,
    RETRANSMIT,
    TWO_SETS,
    cli_link,
    run_json,
    shots_file,
)

FAST = FAST_CLI


def linear_result(family: str) -> tuple[bytes, str]:
    if family == "cavway":
        s1 = distoxcal.calibrate(TWO_SETS, algorithm="linear", groups="four", sensor_set=1)
        s2 = distoxcal.calibrate(TWO_SETS, algorithm="linear", groups="four", sensor_set=2)
        block = s1.coefficients.block + s2.coefficients.block
        return block, block.hex()
    r = distoxcal.calibrate(ONE_SET, algorithm="linear", groups="four")
    return r.coefficients.block, r.coefficients.block.hex()


@pytest.mark.parametrize("family", FAMILIES)
def test_info_and_mode(family: str, monkeypatch: pytest.MonkeyPatch,
                       capsys: pytest.CaptureFixture[str]) -> None:
    sim = SimulatedInstrument(family)
    with cli_link(sim, monkeypatch) as link:
        d = run_json(capsys, ["device", "info", *link, "--json"])
        assert d["family"] == family and d["calibration_mode"] is False
        assert d["coeff_hex"] == image_to_block(family, sim.image).hex()
        assert run_json(capsys, ["device", "mode", "on", *link, "--json"]) == {
            "calibration_mode": True, "changed": True}
        assert sim.calibration_mode
        assert run_json(capsys, ["device", "mode", "status", *link, "--json"])[
            "calibration_mode"] is True
        assert main(["device", "mode", "off", *link]) == 0
        assert "calibration mode off (switched)" in capsys.readouterr().out
        assert not sim.calibration_mode
        assert main(["device", "info", *link]) == 0
        assert "firmware" in capsys.readouterr().out


# a result file holds one sensor set: the Cavway's two come from the store (below)
@pytest.mark.parametrize("family", ["a3", "x310", "ble"])
def test_write_coeff_from_a_file_then_reset(family: str, tmp_path: Path,
                                            monkeypatch: pytest.MonkeyPatch,
                                            capsys: pytest.CaptureFixture[str]) -> None:
    _, coeff_hex = linear_result(family)
    old = block_to_image(family, neutral_block(family),
                         b"\x55\x01" + bytes(14) if family == "cavway" else None)
    sim = SimulatedInstrument(family, image=old)
    res = tmp_path / "r.json"
    res.write_text(distoxcal.calibrate(ONE_SET, algorithm="linear", groups="four").to_json())
    backup = tmp_path / "backup.json"
    with cli_link(sim, monkeypatch) as link:
        # no terminal to confirm on, no --yes: refused, nothing written
        assert main(["device", "write-coeff", "--file", str(res), *link]) == EXIT_BAD_INPUT
        assert "--yes" in capsys.readouterr().err and sim.writes == 0
        d = run_json(capsys, ["device", "write-coeff", "--file", str(res), "--yes", "--backup",
                              str(backup), *link, "--json"])
        assert d["holds"] == "new" and d["backup_hex"] == old.hex()
        assert image_to_block(family, sim.image).hex() == coeff_hex
        assert json.loads(backup.read_text())["image_hex"] == old.hex()
        d = run_json(capsys, ["device", "read-coeff", *link, "--json"])
        assert d["coeff_hex"] == coeff_hex
        # reset needs somewhere for the backup, and then writes the neutral block
        assert main(["device", "reset", "--yes", *link]) == EXIT_BAD_INPUT
        capsys.readouterr()
        d = run_json(capsys, ["device", "reset", "--yes", "--backup", str(backup), *link,
                              "--json"])
        assert d["holds"] == "new" and sim.image == old
        assert json.loads(backup.read_text())["coeff_hex"] == coeff_hex


@pytest.mark.parametrize("family", ["a3", "x310", "ble"])
def test_write_coeff_says_which_block_after_a_fault(family: str, tmp_path: Path,
                                                    monkeypatch: pytest.MonkeyPatch,
                                                    capsys: pytest.CaptureFixture[str]) -> None:
    old = block_to_image(family, distoxcal.calibrate(OTHER_SET, algorithm="linear",
                                                     groups="four").coefficients.block)
    sim = SimulatedInstrument(family, image=old, faults=Faults(wrong_echo_on_write=1))
    res = tmp_path / "r.json"
    r = distoxcal.calibrate(ONE_SET, algorithm="linear", groups="four")
    d = r.to_dict()
    d["delta_deg"] = 0.9  # over TopoDroid's 0.5 degrees: a warning first
    res.write_text(json.dumps(d))
    with cli_link(sim, monkeypatch) as link:
        code = main(["device", "write-coeff", "--file", str(res), "--yes", *link])
    err = capsys.readouterr().err
    assert code == EXIT_FAILED
    assert "warning: mean error 0.90° is over 0.5°" in err
    assert "holds its old block" in err
    assert sim.image == old


def test_nonlinear_refused_through_the_cli(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    res = tmp_path / "nl.json"
    res.write_text(distoxcal.calibrate(ONE_SET, algorithm="nonlinear", groups="four").to_json())
    sim = SimulatedInstrument("a3")
    before = sim.image
    with cli_link(sim, monkeypatch) as link:
        assert main(["device", "write-coeff", "--file", str(res), "--yes", *link]) == EXIT_FAILED
    assert "non-linear" in capsys.readouterr().err
    assert sim.image == before and sim.writes == 0


@pytest.mark.parametrize("family", ["x310", "ble", "cavway"])
def test_remote_shot(family: str, monkeypatch: pytest.MonkeyPatch,
                     capsys: pytest.CaptureFixture[str]) -> None:
    sim = SimulatedInstrument(family, shots=shots_file(family), shot_interval=1000.0,
                              calibration_mode=True, retransmit=RETRANSMIT)
    with cli_link(sim, monkeypatch) as link:
        d = run_json(capsys, ["device", "shot", "--wait", "0", "--idle", "2", *link, "--json"])
    assert len(d["raw"]) == 6 and sim.shots_taken == 1


def test_a3_has_no_remote_shot(monkeypatch: pytest.MonkeyPatch,
                               capsys: pytest.CaptureFixture[str]) -> None:
    with cli_link(SimulatedInstrument("a3"), monkeypatch) as link:
        assert main(["device", "shot", *link]) == EXIT_FAILED
    assert "no remote" in capsys.readouterr().err


def test_family_needed_when_unknown(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    # over BLE nothing tells a DistoX BLE from a Cavway X1: an address the store does not know
    # needs --family
    code = main(["device", "info", "--ble", "AA:BB:CC:DD:EE:FF", "--db",
                 str(tmp_path / "s.sqlite")])
    assert code == EXIT_BAD_INPUT and "--family" in capsys.readouterr().err
    # a serial port is asked (see test_a_serial_port_tells_its_family_by_the_firmware): one
    # that is no instrument's says so
    code = main(["device", "info", "--port", "/dev/null", "--db", str(tmp_path / "s.sqlite")])
    assert code == EXIT_FAILED and "/dev/null: cannot open" in capsys.readouterr().err


def test_scan_serial_only(capsys: pytest.CaptureFixture[str]) -> None:
    d = run_json(capsys, ["device", "scan", "--no-ble", "--json"])
    assert d["ble"] == [] and isinstance(d["serial"], list)


def test_every_verb_has_help(capsys: pytest.CaptureFixture[str]) -> None:
    for verb in ("scan", "info", "mode", "download", "read-coeff", "write-coeff", "reset",
                 "shot", "simulate"):
        with pytest.raises(SystemExit) as e:
            main(["device", verb, "--help"])
        assert e.value.code == 0
        assert "usage:" in capsys.readouterr().out


def test_simulate_serves_a_pty_for_another_process(tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    # the simulator in its own process, as a user would run it; this process talks to it
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "distoxcal.cli.main", "device", "simulate", "--family", "x310",
         "--retransmit", "0.05", "--for", "30", "--calibration-mode"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert os.path.islink(path)
        d = run_json(capsys, ["device", "info", "--port", path, "--family", "x310", *FAST,
                              "--json"])
        assert d["firmware"] == "2.5.0" and d["calibration_mode"] is True
    finally:
        proc.terminate()
        proc.communicate(timeout=10)


# -- through the store ------------------------------------------------------------------------
@pytest.mark.parametrize("family", FAMILIES)
def test_download_write_read_through_the_store(family: str, tmp_path: Path,
                                               monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.device.sim import rows
    from distoxcal.store import Store

    db = str(tmp_path / "store.sqlite")
    old = block_to_image(family, neutral_block(family),
                         b"\x55\x01" + bytes(14) if family == "cavway" else None)
    sim = SimulatedInstrument(family, shots=shots_file(family), retransmit=RETRANSMIT,
                              calibration_mode=True, image=old,
                              faults=Faults(disconnect_after=40))
    with cli_link(sim, monkeypatch) as link:
        d = run_json(capsys, ["device", "download", "--calib", "cave", "--idle", "1", "--db", db,
                              "--add-instrument", *link, "--json"])
        assert d["created"] and d["downloaded"] == 56 and d["shots"] == 56
        # the family of a known instrument comes from the store
        nofam = [a for a in link if a not in ("--family", family)]
        d = run_json(capsys, ["device", "info", "--db", db, "--instrument",
                              d["instrument"], *nofam, "--json"])
        assert d["family"] == family
        with Store(db) as st:
            table = st.shots("cave")
            want = list(rows(shots_file(family)))
            assert [tuple(int(v) for v in r) for r in table.shots.raw] == [w[0] for w in want]
            stored = compute(st, "cave", algorithm="linear", groups="four")
        d = run_json(capsys, ["device", "write-coeff", "cave", "--yes", "--db", db, *link,
                              "--json"])
        assert d["holds"] == "new"
        assert image_to_block(family, sim.image) == stored.block
        d = run_json(capsys, ["device", "read-coeff", "--store", "--calib", "cave", "--db", db,
                              *nofam, "--json"])
        assert d["coeff_hex"] == stored.block.hex()
        with Store(db) as st:
            # the block read before the write, then the one read on request: backups, never
            # results of the calibration
            assert [b.block for b in st.backups(calibration="cave")] == [
                image_to_block(family, old), stored.block]
            assert [r.id for r in st.results("cave")] == [stored.id]
            assert st.latest_result("cave").block == stored.block
        d = run_json(capsys, ["device", "reset", "--store", "--yes", "--db", db, *link,
                              "--json"])
        assert d["holds"] == "new" and sim.image == old
        with Store(db) as st:
            assert st.backups()[-1].block == stored.block


def test_download_resumes_where_it_stopped(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.device.sim import rows
    from distoxcal.store import Store

    db = str(tmp_path / "store.sqlite")
    sim = SimulatedInstrument("x310", shots=ONE_SET, retransmit=RETRANSMIT, calibration_mode=True)
    with cli_link(sim, monkeypatch) as link:
        d = run_json(capsys, ["device", "download", "--calib", "c", "--count", "20", "--db", db,
                              "--add-instrument", *link, "--json"])
        assert d["downloaded"] == 20
        d = run_json(capsys, ["device", "download", "--calib", "c", "--idle", "0.5", "--db", db,
                              *link, "--json"])
        assert not d["created"] and d["downloaded"] == 36 and d["shots"] == 56
    with Store(db) as st:
        got = [tuple(int(v) for v in r) for r in st.shots("c").shots.raw]
    assert got == [r for r, _ in rows(ONE_SET)]


def test_ctrl_c_in_a_download_exits_130_with_the_shots_kept(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # The README's exit codes: 130 for Ctrl-C (it exited 0).
    from distoxcal.store import Store

    db = str(tmp_path / "store.sqlite")
    sim = SimulatedInstrument("x310", shots=ONE_SET, retransmit=RETRANSMIT, calibration_mode=True)
    add, stored = Store.add_downloaded_shots, [0]

    def ctrl_c_at_the_5th(self: Store, *a: object, **k: object) -> object:
        out = add(self, *a, **k)  # type: ignore[arg-type]
        stored[0] += 1
        if stored[0] == 5:
            raise KeyboardInterrupt
        return out

    monkeypatch.setattr(Store, "add_downloaded_shots", ctrl_c_at_the_5th)
    with cli_link(sim, monkeypatch) as link:
        code = main(["device", "download", "--calib", "c", "--db", db, "--add-instrument",
                     *link])
    out = capsys.readouterr().out
    assert code == 130 and "interrupted; run again to resume" in out
    with Store(db) as st:
        assert 0 < len(st.shots("c").seq) < 56  # those before it kept, to resume from


def test_low_coverage_is_warned_of(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.store import Store

    db = str(tmp_path / "store.sqlite")
    shots = distoxcal.load(ONE_SET)
    few = shots.replace(raw=shots.raw[:24], groups=shots.groups[:24], status=shots.status[:24])
    with Store(db) as st:
        st.add_instrument("X1", family="X310")
        st.import_shots(few, name="few", instrument="X1")
        compute(st, "few", algorithm="linear", groups="four")
    sim = SimulatedInstrument("x310")
    before = sim.image
    with cli_link(sim, monkeypatch) as link:
        code = main(["device", "write-coeff", "few", "--db", db, *link])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT  # no terminal to confirm on
    assert "warning: angle coverage" in err and "below 95%" in err
    assert sim.image == before and sim.writes == 0


def test_a_serial_port_tells_its_family_by_the_firmware(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Without --family, and with an instrument the store does not know, the firmware an
    # instrument on a serial port reports tells an A3 (1.x) from a DistoX2 (2.x).
    from distoxcal.device.sim import PtyServer
    from distoxcal.store import Store

    db = str(tmp_path / "s.db")
    for fam, title in (("a3", "DistoX A3"), ("x310", "DistoX2 (X310)")):
        sim = SimulatedInstrument(fam, shots=shots_file(fam), retransmit=RETRANSMIT,
                                  calibration_mode=True)
        with PtyServer(sim) as server:
            d = run_json(capsys, ["device", "info", "--port", server.path, *FAST, "--json"])
            assert d["family"] == fam
            assert main(["device", "download", "--port", server.path, "--calib", f"c-{fam}",
                         "--instrument", f"i-{fam}", "--add-instrument", "--count", "4",
                         "--db", db, *FAST]) == 0
            assert f"family: {fam} (a {title}, by its firmware)" in capsys.readouterr().err
        with Store(db) as st:
            assert st.instrument(f"i-{fam}").family == fam
            assert len(st.shots(f"c-{fam}")) == 4
    # a BLE family's framed protocol does not answer as either: told to give --family
    with PtyServer(SimulatedInstrument("ble")) as server:
        assert main(["device", "info", "--port", server.path, *FAST]) == EXIT_FAILED
        assert "no answer as a DistoX A3 or a DistoX2" in capsys.readouterr().err
