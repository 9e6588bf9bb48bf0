"""The instrument findings of issues 10 and 13, each as it was seen, through the command line.

Issue 10 finding 1 and issue 13 defect 1: the backup of the instrument's block became the latest
result, and a second write wrote it back. Finding 2: the device verbs ignored the calibration's
instrument, made instruments unasked, and every simulated family had one serial. Defects 9 to 13
of issue 13: a resumed download dropped a real shot; nothing checked what was connected; deeply
nested JSON crashed; a lossy link ended in silence; a corrupt resume state broke downloads.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import distoxcal
from distoxcal.cli.main import EXIT_BAD_INPUT, EXIT_FAILED, main
from distoxcal.device import image_to_block
from distoxcal.device.sim import DEFAULT_SERIAL, Faults, SimulatedInstrument, rows
from distoxcal.store import Store
from distoxcal.workflow import compute

from .conftest import DATA, ONE_SET, RETRANSMIT
from .test_cli_device import FAST, cli_link, run_json

DUPLICATES = DATA / "repro/dup-consecutive-shots.csv"


def _x310() -> SimulatedInstrument:
    """The simulated X310 (serial 10783) in calibration mode, holding the 56 shots of ONE_SET."""
    return SimulatedInstrument("x310", shots=ONE_SET, calibration_mode=True,
                               retransmit=RETRANSMIT)


def _store_knowing_the_x310(tmp_path: Path) -> str:
    """A store file that knows the simulated X310 as DistoX-10783, with no calibration yet."""
    db = str(tmp_path / "s.sqlite")
    with Store(db) as st:
        st.add_instrument("DistoX-10783", family="x310")
    return db


def _store_with_result(db: str, family: str = "x310", firmware: str = "2.5") -> int:
    with Store(db) as st:
        st.add_instrument("SIMX", family=family, firmware=firmware)
        st.import_shots(distoxcal.load(ONE_SET), name="jan", instrument="SIMX")
        return int(compute(st, "jan", algorithm="linear").id)


def test_a_second_write_writes_the_computed_block_again(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # latest-is-backup.sh: the second write-coeff wrote the instrument's old block back
    db = str(tmp_path / "s.sqlite")
    rid = _store_with_result(db)
    sim = SimulatedInstrument("x310", shots=[])
    old = image_to_block("x310", sim.image)
    with cli_link(sim, monkeypatch) as link:
        nofam = [a for a in link if a not in ("--family", "x310")]
        # the calibration's instrument gives the family: no --family needed
        first = run_json(capsys, ["device", "write-coeff", "jan", "--yes", "--db", db, *nofam,
                                  "--json"])
        second = run_json(capsys, ["device", "write-coeff", "jan", "--yes", "--db", db, *nofam,
                                   "--json"])
    with Store(db) as st:
        computed = st.result(rid).block
        assert [r.id for r in st.results("jan")] == [rid]
        assert st.latest_result("jan").id == rid
        assert [b.block for b in st.backups(calibration="jan")] == [old, computed]
    assert first["holds"] == second["holds"] == "new"
    assert image_to_block("x310", sim.image) == computed
    assert second["written"] is False  # it already held it


def test_reads_and_downloads_make_no_instrument_unasked(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    db = str(tmp_path / "s.sqlite")
    _store_with_result(db)
    sim = _x310()
    with cli_link(sim, monkeypatch) as link:
        assert main(["device", "read-coeff", "--store", "--db", db, *link]) == EXIT_BAD_INPUT
        assert "--add-instrument" in capsys.readouterr().err
        assert main(["device", "download", "--calib", "feb", "--count", "2", "--db", db,
                     *link]) == EXIT_BAD_INPUT
        capsys.readouterr()
        with Store(db) as st:
            assert [i.name for i in st.instruments()] == ["SIMX"]
            assert [c.name for c in st.calibrations()] == ["jan"]
        # asked: the instrument is added under its serial's name, and named
        d = run_json(capsys, ["device", "download", "--calib", "feb", "--count", "2", "--db",
                              db, "--add-instrument", *link, "--json"])
    assert d["instrument"] == "DistoX-10783" and d["instrument_added"] is True
    assert d["identity"]["serial"] == 10783 and d["identity"]["family"] == "x310"


def test_a_download_names_the_instrument_it_matched(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    db = _store_knowing_the_x310(tmp_path)
    sim = _x310()
    with cli_link(sim, monkeypatch) as link:
        assert main(["device", "download", "--calib", "c", "--count", "1", "--db", db,
                     *link]) == 0
    err = capsys.readouterr().err
    assert "instrument DistoX-10783 matched: DistoX2 (X310), serial 10783" in err


def test_simulated_families_report_their_own_serials(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    seen = {}
    for family in ("a3", "x310", "ble"):
        with cli_link(SimulatedInstrument(family), monkeypatch) as link:
            seen[family] = run_json(capsys, ["device", "info", *link, "--json"])["serial"]
    assert seen == {f: DEFAULT_SERIAL[f] for f in seen}
    assert len(set(seen.values())) == 3


def test_an_a3_download_does_not_land_on_the_x310(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    db = _store_knowing_the_x310(tmp_path)
    sim = SimulatedInstrument("a3", shots=ONE_SET, calibration_mode=True, retransmit=RETRANSMIT)
    with cli_link(sim, monkeypatch) as link:
        assert main(["device", "download", "--calib", "a", "--count", "1", "--db", db,
                     *link]) == EXIT_BAD_INPUT
    assert "DistoX-2601" in capsys.readouterr().err
    with Store(db) as st:
        assert st.calibrations() == []


@pytest.mark.parametrize("family", ["a3", "x310"])
def test_a_resumed_download_keeps_a_shot_equal_to_the_last(
        family: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # resume-drops-shot.sh: shots 11 and 12 have equal readings; 11 downloaded, then resumed
    db = str(tmp_path / "s.sqlite")
    sim = SimulatedInstrument(family, shots=DUPLICATES, calibration_mode=True,
                              retransmit=RETRANSMIT)
    with cli_link(sim, monkeypatch) as link:
        d = run_json(capsys, ["device", "download", "--calib", "d", "--count", "11", "--db",
                              db, "--add-instrument", *link, "--json"])
        assert d["downloaded"] == 11
        d = run_json(capsys, ["device", "download", "--calib", "d", "--idle", "0.5", "--db", db,
                              *link, "--json"])
    assert (d["downloaded"], d["shots"]) == (47, 58)
    with Store(db) as st:
        got = [tuple(int(v) for v in r) for r in st.shots("d").shots.raw]
    assert got == [r for r, _ in rows(DUPLICATES)]


def _next(dev: Any, after: Any = None) -> Any:
    while True:
        m = dev.receive(1.0)
        if m is not None and (after is None or m.raw != after.raw):
            return m


def test_a_repeat_after_a_crash_is_still_dropped(tmp_path: Path) -> None:
    # the shot is stored with its state, then the process dies before the acknowledgement:
    # the instrument sends the same packet again, which the stored state recognises
    from distoxcal.device.download import DownloadState
    from distoxcal.workflow import download_into

    from .conftest import served

    db = str(tmp_path / "s.sqlite")
    sim = SimulatedInstrument("x310", shots=DUPLICATES, calibration_mode=True,
                              retransmit=RETRANSMIT)
    with Store(db) as st, served(sim) as dev:
        st.add_instrument("I", family="x310")
        cal = st.new_calibration("d", instrument="I")
        g = _next(dev)
        dev.acknowledge(g)  # the instrument sends the M only after its G
        m = _next(dev, after=g)
        # stored with its state; the process dies before acknowledging the M
        first = distoxcal.Shots.from_arrays([(g.g or ()) + (m.m or ())])
        st.add_downloaded_shots(cal, first, [0.0], DownloadState(1, m.raw).to_dict())
        out = download_into(st, dev, cal, idle=0.5)
        got = [tuple(int(v) for v in r) for r in st.shots("d").shots.raw]
    assert out.downloaded == 57 and got == [r for r, _ in rows(DUPLICATES)]


def test_a_corrupt_resume_state_does_not_stop_downloads(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # issue 13 defect 12: a corrupt downloads file broke every later download
    db = _store_knowing_the_x310(tmp_path)
    with Store(db) as st:
        cal = st.new_calibration("c", instrument="DistoX-10783")
        st.add_downloaded_shots(cal, distoxcal.Shots.from_arrays([[1] * 6]), [0.0],
                                {"count": "many", "last": "zz"})
    sim = _x310()
    with cli_link(sim, monkeypatch) as link:
        d = run_json(capsys, ["device", "download", "--calib", "c", "--count", "3", "--db", db,
                              *link, "--json"])
    assert d["downloaded"] == 3 and d["shots"] == 4
    assert any("resume state" in n for n in d["notes"])


def test_a_link_too_lossy_for_a_shot_says_so(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    db = _store_knowing_the_x310(tmp_path)
    sim = _x310()
    from distoxcal.device.identity import identify
    from distoxcal.workflow import connecting

    def then_lossy(dev: Any) -> Any:  # identified over a clean link; then it loses bytes
        ident = identify(dev)
        sim.faults = Faults(drop_one_in=2, seed=3)
        return ident

    monkeypatch.setattr(connecting, "identify", then_lossy)
    with cli_link(sim, monkeypatch) as link:
        code = main(["device", "download", "--calib", "c", "--idle", "1", "--db", db, *link])
    out = capsys.readouterr()
    assert code == 0 and out.out.startswith("0 shot(s) downloaded")
    assert "damaged packet(s) were rejected" in out.err and "too lossy" in out.err


def test_the_connected_family_must_be_the_one_asked_for(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    # defect 11: nothing checked what was connected
    sim = SimulatedInstrument("a3")
    before = sim.image
    res = tmp_path / "r.json"
    res.write_text(distoxcal.calibrate(ONE_SET, algorithm="linear", groups="four").to_json())
    with cli_link(sim, monkeypatch) as link:
        as_x310 = [a if a != "a3" else "x310" for a in link]
        assert main(["device", "write-coeff", "--file", str(res), "--yes", *as_x310]) \
            == EXIT_FAILED
    assert "not a DistoX2" in capsys.readouterr().err
    assert sim.image == before and sim.writes == 0


def test_a_family_against_the_store_is_refused(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    db = str(tmp_path / "s.sqlite")
    _store_with_result(db, family="ble", firmware="2.7")
    sim = SimulatedInstrument("ble")
    before = sim.image
    with cli_link(sim, monkeypatch) as link:
        as_cavway = [a if a != "ble" else "cavway" for a in link]
        assert main(["device", "write-coeff", "jan", "--yes", "--db", db, *as_cavway]) \
            == EXIT_FAILED
    assert "the store has this instrument as a DistoX BLE" in capsys.readouterr().err
    assert sim.image == before and sim.writes == 0


def test_a_distox_ble_name_is_no_cavway(monkeypatch: pytest.MonkeyPatch,
                                        capsys: pytest.CaptureFixture[str]) -> None:
    sim = SimulatedInstrument("ble")
    with cli_link(sim, monkeypatch) as link:
        as_cavway = [a if a != "ble" else "cavway" for a in link]
        assert main(["device", "reset", "--yes", "--backup", "/dev/null", *as_cavway]) \
            == EXIT_FAILED
    assert "'DistoX-3402', a DistoX BLE's name: it is not a Cavway X1" \
        in capsys.readouterr().err
    assert sim.writes == 0


def test_deeply_nested_json_is_a_clear_error(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    nested = tmp_path / "nested.json"
    nested.write_text(json.dumps({"a": 1}))
    with cli_link(SimulatedInstrument("x310"), monkeypatch) as link:
        assert main(["device", "write-coeff", "--file", str(deep), "--yes", *link]) \
            == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert "nested too deeply" in err and "deep.json" in err
        assert main(["device", "write-coeff", "--file", str(nested), "--yes", *link]) \
            == EXIT_BAD_INPUT
    assert "Traceback" not in capsys.readouterr().err


def test_a_remote_shot_that_does_not_come_says_why(
        monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]) -> None:
    # finding 7: "is the instrument in calibration mode?" when it had simply run out of shots
    sim = SimulatedInstrument("x310", shots=[], shot_interval=1000.0, calibration_mode=True,
                              retransmit=RETRANSMIT)
    with cli_link(sim, monkeypatch) as link:
        assert main(["device", "shot", "--wait", "0", "--idle", "0.5", *link]) == EXIT_FAILED
        err = capsys.readouterr().err
        assert "though the instrument is in calibration mode" in err
        assert main(["device", "mode", "off", *link]) == 0
        capsys.readouterr()
        assert main(["device", "shot", "--wait", "0", "--idle", "0.5", *link]) == EXIT_FAILED
    assert "not in calibration mode" in capsys.readouterr().err


def test_help_texts_cite_no_spec_sections(capsys: pytest.CaptureFixture[str]) -> None:
    for verb in ("info", "download", "read-coeff", "write-coeff", "reset", "shot", "simulate"):
        with pytest.raises(SystemExit):
            main(["device", verb, "--help"])
        text = capsys.readouterr().out
        assert ".md" not in text, verb


_ = FAST  # the fast link options come with cli_link


def test_the_verdict_stops_or_asks(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                   capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.verdict import Reason, Verdict

    r = distoxcal.calibrate(ONE_SET, algorithm="linear", groups="four")
    bad = tmp_path / "bad.json"
    bad.write_text(r.with_verdict(Verdict("bad", (Reason("noise", "bad", "too noisy"),)))
                   .to_json())
    doubtful = tmp_path / "doubtful.json"
    doubtful.write_text(r.with_verdict(Verdict("doubtful", (Reason("few", "doubtful",
                                                                   "few groups"),))).to_json())
    sim = SimulatedInstrument("x310")
    before = sim.image
    with cli_link(sim, monkeypatch) as link:
        assert main(["device", "write-coeff", "--file", str(bad), "--yes", *link]) == EXIT_FAILED
        assert "the verdict is bad (too noisy): --force" in capsys.readouterr().err
        assert sim.writes == 0
        # doubtful: asked (no terminal here, so refused without --yes)
        assert main(["device", "write-coeff", "--file", str(doubtful), *link]) == EXIT_BAD_INPUT
        err = capsys.readouterr().err
        assert "warning: the verdict is doubtful (few groups)" in err and sim.writes == 0
        d = run_json(capsys, ["device", "write-coeff", "--file", str(bad), "--yes", "--force",
                              *link, "--json"])
    assert d["holds"] == "new" and sim.image != before
    assert any("--force" in w for w in d["warnings"])


def test_a_new_instrument_named_on_the_command_line(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
        capsys: pytest.CaptureFixture[str]) -> None:
    db = str(tmp_path / "s.sqlite")
    sim = _x310()
    with cli_link(sim, monkeypatch) as link:
        d = run_json(capsys, ["device", "download", "--calib", "c", "--count", "1", "--db", db,
                              "--instrument", "Mine", "--add-instrument", *link, "--json"])
        assert (d["instrument"], d["instrument_added"]) == ("Mine", True)
        # known now: its family comes from the store, and a wrong one is refused
        nofam = [a for a in link if a not in ("--family", "x310")]
        d = run_json(capsys, ["device", "download", "--calib", "c", "--count", "1", "--db", db,
                              *nofam, "--json"])
        assert d["shots"] == 2
        assert main(["device", "info", "--db", db, "--instrument", "Mine", *nofam,
                     "--family", "a3"]) == EXIT_FAILED
    assert "the store has this instrument as a DistoX2" in capsys.readouterr().err
