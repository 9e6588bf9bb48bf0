"""A whole guided session on the instrument service, against the simulated instrument played by
a simulated caver: shots stored once each, coefficients written and verified, mode off at the
end, and a session stopped halfway that resumes and completes."""

from __future__ import annotations

from contextlib import AbstractContextManager
from pathlib import Path

import pytest

from distoxcal.device import Device, Settings, read_coefficients
from distoxcal.device.identity import identify
from distoxcal.device.sim import SimulatedInstrument
from distoxcal.device.sim.caver import Caver, Mistake
from distoxcal.errors import OptionError
from distoxcal.store import Store
from distoxcal.workflow import open_calibration
from distoxcal.workflow.guided import GuidedSession, remote_shot_allowed

from ..device.conftest import served as served_with

FAST = Settings(read_timeout=0.15, write_timeout=0.3, gap=0.005, retries=4, mode_settle=0.0,
                reconnect_delay=0.02, reconnect_attempts=20)


def served(sim: SimulatedInstrument) -> AbstractContextManager[Device]:
    """An open device on ``sim``, with these tests' settings."""
    return served_with(sim, settings=FAST)


def _session(st: Store, dev: Device, **kw: object) -> GuidedSession:
    ident = identify(dev)
    cal, inst, _, _ = open_calibration(st, ident, "guided", instrument="caves-own",
                                       add_instrument=True)
    return GuidedSession(st, dev, cal, inst, firmware=ident.firmware.short, **kw)  # type: ignore[arg-type]


@pytest.mark.parametrize("family", ["a3", "x310", "ble", "cavway"])
def test_a_whole_guided_session_and_a_resumed_one(family: str, tmp_path: Path) -> None:
    caver = Caver(4, two_sensors=family == "cavway", mistakes=[Mistake("moved", 22, 5.0)])
    # The caver reads the advice of each shot before taking the next (``shot_ready``): it
    # follows the session in process, and a shot taken on stale advice is a doubled roll or a
    # shot held for a group already closed. Paced by a clock instead, a loaded machine let such
    # sessions run to --max-shots (at 0.15 s a shot in a fresh clone's make test at 8b79033).
    seen = [0]  # the shots whose update the caver has read

    def ready() -> bool:
        return seen[0] >= len(caver.taken)

    def read(up):  # type: ignore[no-untyped-def]
        seen[0] += 1

    sim = SimulatedInstrument(family, shots=caver, shot_interval=0.05, shot_ready=ready,
                              retransmit=0.05)
    before = sim.image
    with Store(tmp_path / "s.db") as st:
        # Halfway: stopped after 20 shots as if the link went.
        with served(sim) as dev:
            gs = _session(st, dev, max_shots=20)
            gs.start()
            assert sim.calibration_mode
            assert gs.take(on_update=read) == "max-shots"
            gs.finish()
        assert not sim.calibration_mode
        taken_first = len(caver.taken)
        # Resumed: the stored shots come back into the guidance, the caver goes on.
        with served(sim) as dev:
            gs = _session(st, dev, max_shots=80)
            u = gs.start()
            seen[0] = gs.guide.taken
            assert u.n_shots == len(st.shots("guided", deleted=False).seq) >= 20
            caver.follow(lambda: gs.guide.next)

            def on_update(up):  # type: ignore[no-untyped-def]
                for p in up.new_problems:
                    if p.code != "doubled-roll" and p.shots[0] in gs.guide.numbers:
                        gs.delete(p.shots[0])
                read(up)

            reason = gs.take(on_update=on_update)
            assert reason == "target"
            stored = gs.compute()
            pf = gs.preflight(stored)
            assert pf.allowed
            out = gs.write(pf)
            assert out.ok and out.written
            mode_off = gs.finish()
            summary = gs.summary(stored=stored, pf=pf, outcome=out, mode_off=mode_off)
            assert read_coefficients(dev) == sim.image
        assert mode_off is True and not sim.calibration_mode
        assert sim.image != before
        assert summary.result is not None
        assert summary.result["coeff_hex"] == stored.coeff_hex
        assert summary.written and summary.stop_reason == "target"
        assert summary.backup is not None
        assert st.backups(calibration="guided")[0].block.hex() == summary.backup
        # Every shot the caver took is stored once, in order; the named one deleted.
        table = st.shots("guided")
        # (the caver may take the 21st shot before the session's end turns calibration mode
        # off: it waits in the instrument and comes in after the resume)
        assert 20 <= taken_first <= 21 and 22 < len(table.seq) <= len(caver.taken)
        assert [tuple(r) for r in table.shots.raw.tolist()] == caver.raws[:len(table.seq)]
        assert 22 in {int(s) for s, k in zip(table.seq, table.shots.status, strict=True) if k}


def test_remote_shot_follows_the_registry() -> None:
    assert remote_shot_allowed("x310", "2.2")[0] is False
    assert remote_shot_allowed("x310", "2.5")[0] is True
    assert remote_shot_allowed("ble", "2.7.0")[0] is True


def test_remote_shots_on_a_distox_ble(tmp_path: Path) -> None:
    caver = Caver(5)
    sim = SimulatedInstrument("ble", shots=caver, shot_interval=3600.0, retransmit=0.05)
    with Store(tmp_path / "s.db") as st, served(sim) as dev:
        gs = _session(st, dev, max_shots=18, remote_shot=True, shot_timeout=2.0)
        gs.start()
        assert gs.take() == "max-shots"
        assert len(caver.taken) == 18 and gs.guide.last.fit is not None
        gs.finish()


def test_remote_shot_refused_on_an_old_distox2(tmp_path: Path) -> None:
    from distoxcal.device import Version

    sim = SimulatedInstrument("x310", shots=Caver(6), shot_interval=3600.0,
                              firmware=Version(2, 2), retransmit=0.05)
    with Store(tmp_path / "s.db") as st, served(sim) as dev, pytest.raises(OptionError):
        _session(st, dev, remote_shot=True)


def test_max_shots_counts_the_deleted_shots_too(tmp_path: Path) -> None:
    # A caver who deletes every shot as it comes (as one whose every shot is named would) still
    # comes to an end: --max-shots counts the shots taken, where it used to count those kept
    # and such a session never stopped.
    caver = Caver(5)
    sim = SimulatedInstrument("x310", shots=caver, shot_interval=0.02, retransmit=0.05)
    with Store(tmp_path / "s.db") as st, served(sim) as dev:
        gs = _session(st, dev, max_shots=18)
        gs.start()

        def on_update(up):  # type: ignore[no-untyped-def]
            gs.delete(up.shot)

        assert gs.take(on_update=on_update) == "max-shots"
        gs.finish()
        assert gs.guide.taken == 18 and gs.guide.numbers == ()
        table = st.shots("guided")
        assert len(table.seq) == 18 and all(table.shots.status)


def test_a_new_session_s_calibration_gets_an_unused_name(tmp_path: Path) -> None:
    from distoxcal.workflow import unused_calibration_name

    with Store(tmp_path / "s.db") as st:
        st.add_instrument("a", family="x310")
        st.add_instrument("b", family="ble")
        st.new_calibration("club", instrument="a")
        assert unused_calibration_name(st, "club") == "club-2"
        assert unused_calibration_name(st, "CLUB") == "CLUB-2"  # names ignore case
        st.new_calibration("club-2", instrument="b")
        assert unused_calibration_name(st, "club") == "club-3"
        assert unused_calibration_name(st, "fresh") == "fresh"
