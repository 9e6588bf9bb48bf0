"""The changes of an instrument after its calibration (``sim_change``), against truths worked
out by hand and against the engine's own angles over an independent random set of orientations.
"""

from __future__ import annotations

import math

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
