"""The changes of an instrument after its calibration (``sim_change``), against truths worked
out by hand and against the engine's own angles over an independent random set of orientations.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from distoxcal.coefficients import Coefficients
from distoxcal.errors import OptionError
from distoxcal.sim_change import (
    CHANGE_KINDS,
    Change,
    RawChange,
    apply_change,
    change_for_size,
    parse_change,
    realise,
    sphere_error_deg,
)
from distoxcal.simulate import Truth, simulate
from distoxcal.standard import sensor_frame

DIP = 60.0
IDENTITY = Truth(np.eye(3), np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3), DIP)
"""A perfect instrument whose raw readings are the unit fields times 24000."""


def engine_rms(change: RawChange, truth: Truth, n: int = 20000, seed: int = 7) -> float:
    """The RMS direction error of ``change`` over ``n`` uniformly random orientations, with the
    engine's angles of the truth's coefficients: independent of the module's own sphere."""
    rng = np.random.default_rng(seed)
    az, cl, roll = rng.uniform(0, 2 * np.pi, n), np.arcsin(rng.uniform(-1, 1, n)), rng.uniform(
        0, 2 * np.pi, n)
    raw = truth.raw(*sensor_frame(az, cl, roll, math.radians(truth.dip)))
    c = Coefficients(aG=truth.aG, bG=truth.bG, aM=truth.aM, bM=truth.bM, nL=truth.nL)

    def unit(a: np.ndarray) -> np.ndarray:
        b, k = np.radians(a[:, 0]), np.radians(a[:, 1])
        return np.stack([np.cos(k) * np.cos(b), np.cos(k) * np.sin(b), np.sin(k)], axis=1)

    cos = np.clip(np.sum(unit(c.angles(raw)) * unit(c.angles(change.apply(raw))), axis=1), -1, 1)
    return float(np.degrees(np.sqrt(np.mean(np.arccos(cos) ** 2))))


@pytest.mark.parametrize(("axis", "share"), [((0.0, 1.0, 0.0), 1 / 5), ((0.0, 0.0, 1.0), 1 / 5),
                                             ((1.0, 0.0, 0.0), 4 / 15)])
def test_hard_iron_by_hand(axis: tuple[float, float, float], share: float) -> None:
    # An offset e (a fraction of the field) turns the heading by e_east / cos(dip), the shot's
    # direction by that times cos(clino); over uniform directions and rolls the mean of
    # e_east^2 cos^2(clino) is e^2/5 across the laser and 4 e^2/15 along it.
    size = 0.5
    c = change_for_size("hard-iron", size, IDENTITY, axis=axis)
    by_hand = math.radians(size) * math.cos(math.radians(DIP)) / math.sqrt(share) * 24000
    assert c.amount == pytest.approx(by_hand, rel=0.01)
    assert np.allclose(c.m_offset, np.array(axis) * c.amount)


def test_laser_by_hand() -> None:
    # Both sensors turned together by t about an axis across the laser: every shot's direction
    # is off by exactly t, so the size is the angle turned.
    c = change_for_size("laser", 0.7, IDENTITY, axis=(0.0, 0.6, 0.8))
    assert c.amount == pytest.approx(0.7, rel=1e-4)
    assert np.allclose(c.g_matrix, c.m_matrix)


@pytest.mark.parametrize("kind", CHANGE_KINDS)
def test_size_is_met_on_an_independent_sphere(kind: str) -> None:
    truth = simulate(11, nl=0.02).truth
    for size in (0.25, 2.0):
        c = change_for_size(kind, size, truth, rng=5)
        assert c.kind == kind and c.size_deg == pytest.approx(size, rel=1e-6)
        assert engine_rms(c, truth) == pytest.approx(size, rel=0.01)


def test_size_under_a_fitted_calibration_takes_its_dip() -> None:
    from distoxcal import calibrate

    sim = simulate(3)
    r = calibrate(sim.shots, algorithm="linear")
    c = change_for_size("hard-iron", 1.0, r, axis=(0.0, 1.0, 0.0))
    assert sphere_error_deg(c, r) == pytest.approx(1.0, rel=1e-6)
    # sized under the fitted calibration, the change does nearly the same under the truth
    assert engine_rms(c, sim.truth) == pytest.approx(1.0, rel=0.02)
    with pytest.raises(OptionError, match="dip"):
        change_for_size("hard-iron", 1.0, r.coefficients, axis=(0.0, 1.0, 0.0))
    assert change_for_size("hard-iron", 1.0, r.coefficients.vector[:24], axis=(0, 1, 0),
                           dip_deg=r.figures.dip_deg).amount == pytest.approx(c.amount)


@pytest.mark.parametrize("kind", CHANGE_KINDS)
def test_zero_change_is_no_change(kind: str) -> None:
    truth = simulate(2).truth
    c = change_for_size(kind, 0.0, truth, rng=1)
    raw = simulate(2).shots.raw.astype(float)
    assert c.amount == 0.0 and np.array_equal(c.apply(raw), raw)
    assert sphere_error_deg(RawChange.of(kind, (0.3, 0.4, 0.5), 0.0), truth) == 0.0


def test_what_each_kind_touches() -> None:
    g, m = np.array([[100.0, 2000.0, -300.0]]), np.array([[5000.0, -700.0, 9000.0]])
    hard = RawChange.of("hard-iron", (0, 1, 0), 250.0)
    assert np.array_equal(apply_change(g, m, hard)[0], g)
    assert np.allclose(apply_change(g, m, hard)[1], m + np.array([0, 250, 0]))
    soft = RawChange.of("soft-iron", (0, 0, 1), 0.1)
    assert np.allclose(apply_change(g, m, soft)[1], [[5000, -700, 9900]])
    knock = RawChange.of("knock", (0, 0, 1), 90.0)
    g2, m2 = apply_change(g, m, knock)
    assert np.allclose(g2, [[-2000, 100, -300]]) and np.array_equal(m2, m)
    laser = RawChange.of("laser", (0, 0, 1), 90.0)
    g3, m3 = apply_change(g, m, laser)
    assert np.allclose(g3, g2) and np.allclose(m3, [[700, 5000, 9000]])
    # lengths are kept by the turns: only the direction of the readings changes
    assert np.allclose(np.linalg.norm(g3), np.linalg.norm(g))


def test_random_axis_per_seed_and_reproducible() -> None:
    truth = simulate(4).truth
    a = change_for_size("knock", 1.0, truth, rng=1)
    b = change_for_size("knock", 1.0, truth, rng=np.random.default_rng(1))
    c = change_for_size("knock", 1.0, truth, rng=2)
    assert a.axis == b.axis and a.axis != c.axis
    assert abs(change_for_size("laser", 1.0, truth, rng=9).axis[0]) == 0.0  # across the laser
    with pytest.raises(OptionError, match="axis"):
        change_for_size("knock", 1.0, truth)
    with pytest.raises(OptionError, match="across the laser"):
        change_for_size("laser", 1.0, truth, axis=(1.0, 0.0, 0.0))
    with pytest.raises(OptionError, match="can reach"):  # 10 degrees is beyond a soft-iron X
        change_for_size("soft-iron", 10.0, IDENTITY, axis=(1.0, 0.0, 0.0))


def test_parse_and_round_trip() -> None:
    assert parse_change("hard-iron:1") == Change("hard-iron", 1.0)
    assert parse_change(" Laser:0.5:0,0,2 ") == Change("laser", 0.5, (0.0, 0.0, 1.0))
    assert parse_change(Change("soft-iron", 2, (0, 3, 4)).text()) == Change(
        "soft-iron", 2.0, (0.0, 0.6, 0.8))
    for bad in ("battery:1", "hard-iron", "hard-iron:x", "knock:-1", "knock:11", "knock:1:0,0",
                "knock:1:0,0,0", "knock:nan"):
        with pytest.raises(OptionError) as e:
            parse_change(bad)
        assert e.value.option == "--change" and e.value.value == bad
    truth = simulate(5).truth
    c = realise(Change("soft-iron", 1.0), truth, rng=3)
    back = RawChange.from_dict(c.to_dict())
    assert back.to_dict() == c.to_dict() and c.to_dict()["unit"] == "fraction"


# -- check shots taken after the change: simulate, its command, the simulated instrument ------


def test_simulate_takes_check_shots_after_the_change(tmp_path: Path) -> None:
    from distoxcal.io.survey import read_raw_checks

    sim = simulate(6, point=0.3, change="hard-iron:1:0,1,0", sigma_g=0.0, sigma_m=0.0)
    plain = simulate(6, point=0.3, sigma_g=0.0, sigma_m=0.0)
    # the calibration and the test set are those of the seed alone
    assert np.array_equal(sim.shots.raw, plain.shots.raw)
    assert np.array_equal(sim.test_raw, plain.test_raw)
    assert sim.change is not None and sim.change.axis == (0.0, 1.0, 0.0)
    files = sim.save(tmp_path)
    assert [f.name for f in files] == ["calib.csv", "truth.json", "test.csv", "check.csv"]
    got = read_raw_checks(tmp_path / "check.csv")
    assert got.legs == ("1",) * 8 and got.back == (False,) * 4 + (True,) * 4
    truth = json.loads((tmp_path / "truth.json").read_text())
    assert truth["change"]["asked"] == {"kind": "hard-iron", "size_deg": 1.0,
                                        "axis": [0.0, 1.0, 0.0]}
    # the readings are the true ones of the recorded orientations, plus the offset: rebuilt
    # here from truth.json alone, they match to the rounding of a count
    t = Truth(**{k: np.array(truth[k]) for k in ("aG", "bG", "aM", "bM", "nL")},
              dip=truth["dip"])
    shots = truth["check"]["shots"]
    ang = np.radians([[s["azimuth"], s["clino"], s["roll"]] for s in shots])
    raw = t.raw(*sensor_frame(ang[:, 0], ang[:, 1], ang[:, 2], math.radians(t.dip)))
    raw[:, 3:] += np.array(truth["change"]["m_offset"])
    assert np.abs(got.shots.raw - raw).max() <= 0.5
    assert truth["change"]["m_offset"][1] == pytest.approx(truth["change"]["amount"])
    # forward along the leg, back along its reverse, each at its quarter turn within 15 deg
    leg = truth["check"]["legs"]["1"]
    for s, roll in zip(shots, [0, 90, 180, 270] * 2, strict=True):
        back = s["back"]
        az = (leg["azimuth"] + (180 if back else 0)) % 360
        assert abs((s["azimuth"] - az + 180) % 360 - 180) < 2.0
        assert s["clino"] == pytest.approx(-leg["clino"] if back else leg["clino"], abs=2.0)
        assert abs((s["roll"] - roll + 180) % 360 - 180) <= 15.0


def test_the_check_is_miswired_as_the_calibration() -> None:
    plain = simulate(9, check_protocol="F2")
    flipped = simulate(9, check_protocol="F2", flip=("mx",), swap=("gy", "gz"))
    a, b = plain.check.checks.shots.raw, flipped.check.checks.shots.raw  # type: ignore[union-attr]
    assert np.array_equal(b[:, 3], -a[:, 3]) and np.array_equal(b[:, [1, 2]], a[:, [2, 1]])
    assert plain.change is None and "change" not in plain.truth_dict()


def test_simulate_command_writes_the_check(tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.cli.main import main

    out = tmp_path / "a"
    assert main(["simulate", str(out), "--seed", "3", "--change", "laser:0.5",
                 "--check-protocol", "F2B2,F1", "--check-point", "0.1", "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["check_shots"] == 5 and d["files"][-1].endswith("check.csv")
    assert d["truth"]["change"]["kind"] == "laser" and d["truth"]["check"]["point"] == 0.1
    assert (out / "check.csv").read_text().splitlines()[-1].endswith(",2,0")
    # bad values are refused before anything is written
    for bad in (["--change", "battery:1"], ["--check-protocol", "F4X"],
                ["--check-point", "-1"]):
        assert main(["simulate", str(tmp_path / "b"), "--seed", "3", *bad]) == 2
        assert "error:" in capsys.readouterr().err and not (tmp_path / "b").exists()


def test_the_simulated_instrument_changes_mid_life() -> None:
    from distoxcal.device import download
    from distoxcal.device.sim import SimulatedInstrument, simulated_shots, simulated_truth

    from .device.conftest import RETRANSMIT, served

    shots = simulated_shots(8).raw[:6]
    sim = SimulatedInstrument("x310", shots=shots, retransmit=RETRANSMIT, calibration_mode=True,
                              truth=simulated_truth(8), change="hard-iron:1:0,0,1",
                              change_after=4)
    change = sim.change
    assert change is not None and change.axis == (0.0, 0.0, 1.0) and change.size_deg > 0.999
    got: list[tuple[int, ...]] = []

    def sink(shot: Any, _: Any) -> None:
        if shot is not None:
            got.append(tuple(shot.raw))

    with served(sim) as dev:
        download(dev, sink, count=6, idle=3.0)
        sim.apply_change(None)  # the battery put back: as calibrated again
        sim.take_shot((tuple(int(v) for v in shots[0]), None))
        knock = sim.apply_change("knock:2", rng=1)
        sim.take_shot((tuple(int(v) for v in shots[1]), None))
        download(dev, sink, count=2, idle=3.0)
    # the first four as calibrated, the next two with the offset along z, to the count
    want = shots.astype(float)
    want[4:, 5] += change.amount
    assert got[:6] == [tuple(int(v) for v in np.rint(r)) for r in want]
    assert got[6] == tuple(int(v) for v in shots[0])
    assert knock is not None and knock.kind == "knock"
    g1 = knock.g_matrix @ shots[1, :3]
    assert np.abs(np.array(got[7][:3]) - g1).max() <= 0.5 and got[7][3:] == tuple(shots[1, 3:])
    with pytest.raises(OptionError, match="true calibration"):
        SimulatedInstrument("x310", shots=shots, change="knock:1")


def test_device_simulate_takes_the_change(capsys: pytest.CaptureFixture[str]) -> None:
    from distoxcal.cli.main import main

    assert main(["device", "simulate", "--family", "x310", "--seed", "2", "--change",
                 "soft-iron:0.5", "--for", "0.05"]) == 0
    err = capsys.readouterr().err
    # the seed's instrument and change, as simulate --seed 2 --change soft-iron:0.5 has them
    want = simulate(2, change="soft-iron:0.5").change
    assert want is not None
    assert (f"changed from shot 1 on: soft-iron, 0.5° RMS ({want.amount:.4g} fraction along "
            f"{', '.join(f'{v:.3f}' for v in want.axis)})") in err
    assert main(["device", "simulate", "--family", "x310", "--shots", "x.csv", "--change",
                 "knock:1", "--for", "0.05"]) == 2
    assert "--seed or --user" in capsys.readouterr().err
