"""The instrument check session on the instrument service, against the simulated instrument
played by a simulated caver who shoots the check protocol with the instrument whose 56 shots
calibrated it: each step prompted, each shot taken in calibration mode once, the mode off at the
end and on Ctrl-C, judged under the calibration in force and stored with its raw shots."""

from __future__ import annotations

from contextlib import AbstractContextManager
from pathlib import Path

import numpy as np
import pytest

from distoxcal.check_protocol import protocol
from distoxcal.device import Device, Settings
from distoxcal.device.sim.caver import Caver
from distoxcal.errors import OptionError
from distoxcal.store import Store
from distoxcal.workflow.checking import CheckSession, NoCalibrationError, check_options

from ..device.conftest import served as served_with
from .check_helpers import calibrated, checking_instrument

FAST = Settings(read_timeout=0.15, write_timeout=0.3, gap=0.005, retries=4, mode_settle=0.0,
                reconnect_delay=0.02, reconnect_attempts=20)


def served(sim: object) -> AbstractContextManager[Device]:
    return served_with(sim, settings=FAST)  # type: ignore[arg-type]


def _angle(a1: float, c1: float, a2: float, c2: float) -> float:
    def u(a: float, c: float) -> np.ndarray:
        a, c = np.radians(a), np.radians(c)
        return np.array([np.cos(c) * np.cos(a), np.cos(c) * np.sin(a), np.sin(c)])
    return float(np.degrees(np.arccos(np.clip(u(a1, c1) @ u(a2, c2), -1, 1))))


@pytest.mark.parametrize("family", ["x310", "cavway"])
def test_a_whole_check_prompted_taken_judged_and_stored(family: str, tmp_path: Path) -> None:
    caver = Caver(21, two_sensors=family == "cavway")
    steps = protocol("fore-back").steps
    with Store(tmp_path / "s.db") as st:
        stored = calibrated(st, family, caver)
        sim, cc = checking_instrument(family, caver)
        with served(sim) as dev:
            cs = CheckSession(st, dev, st.instrument("mine"))
            first = cs.start()
            assert sim.calibration_mode
            assert first.event == "start" and first.next is not None
            assert first.next["words"] == steps[0].words == "leg 1 forward, display up"
            got = []
            assert cs.take(on_update=got.append) == "done"
            check = cs.judge()
            assert cs.finish() is True and not sim.calibration_mode
        # every step prompted in turn, each shot once as the caver took it
        assert [u.next["words"] for u in got[:-1]] == [s.words for s in steps[1:]]
        assert got[-1].next is None and [u.shot["number"] for u in got] == list(range(1, 9))
        assert [(u.shot["leg"], u.shot["back"]) for u in got] == [(s.leg, s.back)
                                                                 for s in steps]
        assert [tuple(u.shot["raw"]) for u in got] == cc.raws[:8]
        # the angles under the calibration in force are the caver's true ones, within the
        # calibration's error (0.3 deg RMS over the sphere here) and the sensor noise (an
        # independent truth: the simulated caver's); the raw readings alone are tens off
        for u, t in zip(got, cc.taken[:8], strict=True):
            assert _angle(u.shot["azimuth"], u.shot["clino"], t.azimuth, t.clino) < 1.5
        # an unchanged instrument passes, judged against the result in force, and is kept
        assert check.level == "pass", check.text()
        summary = cs.summary(mode_off=True).to_dict()
        assert summary["result_id"] == stored.id and summary["check"]["level"] == "pass"
        assert summary["readings"] == "raw" and summary["shots"] == 8
        kept = st.checks(instrument="mine")
        assert [c.id for c in kept] == [summary["check_id"]]
        assert kept[0].result_id == stored.id
        assert [tuple(r) for r in kept[0].shots.shots.raw.tolist()] == cc.raws[:8]
        if family == "cavway":
            assert any("first sensor set" in n for n in summary["notes"])


def test_ctrl_c_switches_calibration_mode_off_and_keeps_nothing(tmp_path: Path) -> None:
    caver = Caver(22)
    with Store(tmp_path / "s.db") as st:
        calibrated(st, "x310", caver)
        sim, _ = checking_instrument("x310", caver)
        with served(sim) as dev:
            cs = CheckSession(st, dev, st.instrument("mine"))
            cs.start()

            def ctrl_c_at_3(u: object) -> None:
                if len(cs.shots) == 3:
                    raise KeyboardInterrupt

            assert cs.take(on_update=ctrl_c_at_3) is None and cs.paused
            assert cs.finish() is True and not sim.calibration_mode
        assert len(cs.shots) == 3 and cs.check is None and st.checks(instrument="mine") == []


def test_retake_drops_the_last_shot_and_prompts_its_step_again(tmp_path: Path) -> None:
    caver = Caver(23)
    steps = protocol("four-faces").steps
    with Store(tmp_path / "s.db") as st:
        calibrated(st, "ble", caver)
        sim, cc = checking_instrument("ble", caver, "four-faces")
        with served(sim) as dev:
            cs = CheckSession(st, dev, st.instrument("mine"), protocol_spec="four-faces")
            cs.start()
            asked = {"done": False}

            def pause_after_2() -> bool:
                return len(cs.shots) == 2 and not asked["done"]

            assert cs.take(should_pause=pause_after_2) is None
            u = cs.retake_last()
            asked["done"] = True
            assert u.event == "retake" and u.n_shots == 1 and u.next["words"] == steps[1].words
            assert cs.take() == "done"
            cs.judge()
            cs.finish()
        # the caver took 5 shots; the second was dropped: the stored ones are 1, 3, 4, 5
        raws = [list(r) for r in cs.raw_checks().shots.raw.tolist()]
        assert len(cc.taken) >= 5 and len(raws) == 4
        assert raws == [list(cc.raws[k]) for k in (0, 2, 3, 4)]
        assert st.checks(instrument="mine")[0].data["shots"] == 4


def test_no_calibration_in_force_is_refused_before_the_mode_is_switched(tmp_path: Path) -> None:
    caver = Caver(24)
    with Store(tmp_path / "s.db") as st:
        st.add_instrument("bare", family="x310")
        sim, _ = checking_instrument("x310", caver)
        with served(sim) as dev:
            cs = CheckSession(st, dev, st.instrument("bare"))
            with pytest.raises(NoCalibrationError, match="calibrate it first"):
                cs.start()
            assert not sim.calibration_mode


def test_remote_shots_on_a_distox_ble(tmp_path: Path) -> None:
    caver = Caver(25)
    with Store(tmp_path / "s.db") as st:
        calibrated(st, "ble", caver)
        sim, cc = checking_instrument("ble", caver, "F2B1", interval=None)
        with served(sim) as dev:
            cs = CheckSession(st, dev, st.instrument("mine"), protocol_spec="F2B1",
                              remote_shot=True, firmware="2.7")
            cs.start()
            assert cs.take() == "done"
            cs.finish()
    assert len(cc.taken) == 3
    assert [e for e in sim.log if e.startswith("trigger")] == ["trigger, laser on"] * 3


@pytest.mark.parametrize(("opts", "option"), [
    ({"protocol_spec": "F0"}, "protocol"),
    ({"pointing_deg": -0.2}, "--pointing"),
    ({"alpha": 0.7}, "--alpha"),
    ({"shot_timeout": 0}, "--shot-timeout"),
    ({"remote_shot": True, "family_name": "a3"}, "--remote-shot"),
])
def test_options_refused_up_front(opts: dict, option: str) -> None:
    with pytest.raises(OptionError) as e:
        check_options(**opts)
    assert e.value.option == option
