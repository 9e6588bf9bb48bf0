"""Issue 26's findings on the store's instruments and the device verbs' words (items 6, 7, 9
and 10), each as a caver met it, through the command line."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

from distoxcal.cli.main import EXIT_BAD_INPUT, main
from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.store import Store

from .conftest import FAST_CLI, ONE_SET, RETRANSMIT, cli_link, run_json


def _store(tmp_path: Path, *names: str) -> str:
    db = str(tmp_path / "s.sqlite")
    with Store(db) as st:
        for n in names:
            st.add_instrument(n, family="x310")
    return db


def test_an_instrument_the_store_knows_by_its_serial_is_not_added_again(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # item 6: --instrument cave-club --add-instrument added cave-club beside DistoX-10783
    db = _store(tmp_path, "DistoX-10783")
    sim = SimulatedInstrument("x310", shots=[])  # serial 10783
    with cli_link(sim, monkeypatch) as link:
        code = main(["device", "read-coeff", "--store", "--instrument", "cave-club",
                     "--add-instrument", "--db", db, *link])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT, err
    assert "this instrument is DistoX-10783 in the store" in err
    assert "distoxcal instrument rename DistoX-10783 cave-club" in err
    with Store(db) as st:
        assert [i.name for i in st.instruments()] == ["DistoX-10783"] and not st.backups()


def test_a_typo_in_the_instrument_makes_no_instrument(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # item 7: calib import --instrument my-x3 made my-x3 (family other) beside my-x310
    db = _store(tmp_path, "my-x310")
    code = main(["calib", "import", str(ONE_SET), "--name", "t", "--instrument", "my-x3",
                 "--db", db])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and "did you mean 'my-x310'?" in err, err
    assert "--add-instrument" in err
    with Store(db) as st:
        assert [i.name for i in st.instruments()] == ["my-x310"] and not st.calibrations()
    # asked for, it is made
    d = run_json(capsys, ["calib", "import", str(ONE_SET), "--name", "t", "--instrument",
                          "my-x3", "--add-instrument", "--db", db, "--json"])
    assert d["instrument"] == "my-x3"
    # and a calibration's name has its "did you mean" too
    assert main(["calib", "show", "T2", "--db", db]) == EXIT_BAD_INPUT
    assert "did you mean 't'?" in capsys.readouterr().err


def test_a_typo_in_a_device_verb_s_instrument_is_told_before_connecting(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    db = _store(tmp_path, "my-x310")
    code = main(["device", "info", "--instrument", "my-x3", "--port",
                 str(tmp_path / "no-such-port"), "--family", "x310", "--db", db])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and "did you mean 'my-x310'?" in err and "port" not in err, err


def test_an_instrument_not_in_the_store_is_told_how_to_add_it(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # Tried as a caver: "device calibrate --instrument mine" on a new store said only "no
    # instrument 'mine'", without the option that adds it.
    db = _store(tmp_path)
    code = main(["device", "calibrate", "--instrument", "mine", "--port",
                 str(tmp_path / "no-such-port"), "--family", "x310", "--db", db])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and "no instrument 'mine'" in err, err
    assert "--add-instrument" in err and "port" not in err, err


def test_a_ble_instrument_is_added_unnamed(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # item 9: "no instrument '' in the store ... add it with --add-instrument", with that
    # option given (a BLE instrument tells no serial, and a terminal link has no address)
    db = _store(tmp_path)
    sim = SimulatedInstrument("ble", shots=[], retransmit=RETRANSMIT)
    with PtyServer(sim) as server:
        code = main(["device", "read-coeff", "--store", "--add-instrument", "--port",
                     server.path, "--family", "ble", *FAST_CLI, "--db", db])
    out = capsys.readouterr()
    assert code == 0 and "instrument DistoX BLE added" in out.err, out.err
    assert "kept as backup 1" in out.out
    with Store(db) as st:
        assert [(i.name, i.family) for i in st.instruments()] == [("DistoX BLE", "ble")]


def test_a_distox2_asked_as_a_ble_instrument_is_told_so(
        capsys: pytest.CaptureFixture[str]) -> None:
    # item 10: --family ble on a DistoX2 said only "no valid answer to read 0xE000+4 within 2 s"
    sim = SimulatedInstrument("x310", shots=[])
    with PtyServer(sim) as server:
        code = main(["device", "info", "--port", server.path, "--family", "ble", *FAST_CLI])
    err = capsys.readouterr().err
    assert code == 1 and "nothing at " + server.path + " answers as a DistoX BLE" in err, err
    assert "leave the family out" in err


def test_writing_a_calibration_that_does_not_exist_connects_to_nothing(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    # item 10: write-coeff NAME connected to the instrument (or talked about the port) first
    db = _store(tmp_path, "x")
    code = main(["device", "write-coeff", "nope", "--port", str(tmp_path / "no-such-port"),
                 "--family", "x310", "--yes", "--db", db])
    err = capsys.readouterr().err
    assert code == EXIT_BAD_INPUT and "no calibration 'nope'" in err and "port" not in err, err


def test_a_download_that_loses_the_link_says_what_it_stored(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # item 10: "could not reconnect", and not that 3 shots were stored
    from distoxcal.device import CalibrationShot, DisconnectedError
    from distoxcal.device.identity import identify
    from distoxcal.workflow import downloading, open_calibration

    def lost(device: Any, sink: Any, **_: Any) -> Any:
        state = downloading.DownloadState()
        for k in range(3):
            sink(CalibrationShot(k, (k, 1, 2, 3, 4, 5), None, None, 0.0), state)
        raise DisconnectedError("/dev/rfcomm0: could not reconnect: gone")

    monkeypatch.setattr(downloading, "download", lost)
    sim = SimulatedInstrument("x310", shots=[])
    with PtyServer(sim) as server, Store(_store(tmp_path)) as st:
        from distoxcal.device import connect

        with connect("x310", port=server.path) as dev:
            cal, *_ = open_calibration(st, identify(dev), "c", add_instrument=True)
            with pytest.raises(DisconnectedError) as e:
                downloading.download_into(st, dev, cal)
        assert "could not reconnect" in str(e.value)
        assert "3 shot(s) of this download were stored in c (3 in all)" in str(e.value)
        assert np.array_equal(st.shots("c").shots.raw[:, 0], [0, 1, 2])


def test_a_restore_says_it_wrote_the_backup_back(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # item 10: write-coeff --restore said "holds the new block" of the old calibration
    db = _store(tmp_path, "DistoX-10783")
    sim = SimulatedInstrument("x310", shots=[])
    with cli_link(sim, monkeypatch) as link:
        b = run_json(capsys, ["device", "read-coeff", "--store", "--db", db, *link, "--json"])
        assert main(["device", "write-coeff", "--restore", str(b["backup_id"]), "--yes",
                     "--db", db, *link]) == 0
    out = capsys.readouterr().out
    assert "holds the block written back (backup" in out and "new block" not in out, out
