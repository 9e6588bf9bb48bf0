"""Axis maps: parsing, validation, and their effect on a calibration."""

from __future__ import annotations

import numpy as np
import pytest

import distoxcal
from distoxcal.axes import IDENTITY, Axes, apply_axes
from distoxcal.errors import OptionError
from distoxcal.workflow import compute

from ..conftest import DATA

PONY = DATA / "external" / "ponycal-lwb-rr1"


def test_parse_and_text_round_trip() -> None:
    for text in ("gx,-gy,gz,mx,my,mz", "gy,gx,gz,-mx,my,mz", "-gz,gy,gx,mz,my,mx"):
        assert str(Axes.parse(text)) == text
    assert Axes.parse(" +gx , -GY,gz,mx,my,mz ") == Axes.parse("gx,-gy,gz,mx,my,mz")
    assert IDENTITY.is_identity and not Axes.parse("gx,gy,gz,mx,my,-mz").is_identity


@pytest.mark.parametrize(("text", "g", "m"), [
    ("gx,gy,gz,mx,my,mz", 1, 1), ("gx,-gy,gz,mx,my,mz", -1, 1), ("gy,gx,gz,mx,my,mz", -1, 1),
    ("gy,-gx,gz,mx,my,mz", 1, 1), ("gx,gy,gz,-mx,-my,-mz", 1, -1), ("-gx,-gy,gz,my,mz,mx", 1, 1),
])
def test_handedness(text: str, g: int, m: int) -> None:
    a = Axes.parse(text)
    assert (a.g_handedness, a.m_handedness) == (g, m)


def test_apply_negates_and_permutes() -> None:
    raw = np.array([[1, 2, 3, 4, 5, 6], [-7, 8, -9, 10, -11, 12]])
    out = Axes.parse("gy,-gx,gz,mz,my,-mx").apply(raw)
    assert out.tolist() == [[2, -1, 3, 6, 5, -4], [8, 7, -9, 12, -11, -10]]
    assert raw.tolist()[0] == [1, 2, 3, 4, 5, 6]


@pytest.mark.parametrize(("text", "why"), [
    ("gx,gy,gz,mx,my", "six axes"),
    ("gx,gy,gz,mx,my,mz,gx", "six axes"),
    ("gx,gx,gz,mx,my,mz", "gx is given twice"),
    ("gx,gy,mz,mx,my,gz", "stands where a G axis goes"),
    ("gx,gy,gz,mx,my,mq", "'mq' is not an axis"),
    ("gx,--gy,gz,mx,my,mz", "is not an axis"),
    ("", "six axes"),
])
def test_bad_maps_are_refused_with_the_value(text: str, why: str) -> None:
    with pytest.raises(OptionError) as e:
        Axes.parse(text)
    assert e.value.option == "axes" and e.value.value == text
    assert why in str(e.value)


def test_calibrate_with_axes_equals_the_corrected_file() -> None:
    published = distoxcal.load(PONY / "LWB-RR1.csv")
    fixed = distoxcal.load(PONY / "LWB-RR1-gyflip.csv")
    before = published.raw.copy()
    for algorithm in ("linear", "nonlinear"):
        a = distoxcal.calibrate(published, algorithm=algorithm, axes="gx,-gy,gz,mx,my,mz")
        b = distoxcal.calibrate(fixed, algorithm=algorithm)
        assert a.coefficients.block == b.coefficients.block and a.iterations == b.iterations
        assert a.settings["axes"] == "gx,-gy,gz,mx,my,mz" and "axes" not in b.settings
    assert np.array_equal(published.raw, before)  # the shots given stay as read
    plain = distoxcal.calibrate(published, algorithm="linear", axes="gx,gy,gz,mx,my,mz")
    assert "axes" not in plain.settings
    unmapped = distoxcal.calibrate(published, algorithm="linear")
    assert plain.coefficients.block == unmapped.coefficients.block


def test_calibrate_validates_the_map_up_front() -> None:
    with pytest.raises(OptionError, match="axes='gx,gy'"):
        distoxcal.calibrate(PONY / "no-such-file.csv", axes="gx,gy")
    with pytest.raises(OptionError) as e:
        distoxcal.calibrate(PONY / "LWB-RR1.csv", axes2="gx,gy,gz,mx,my,mz")
    assert e.value.option == "axes2"


def test_second_sensor_set_gets_its_own_map() -> None:
    sim = distoxcal.simulate(5, two_sensors=True)
    s = sim.shots
    mapped = apply_axes(s, None, "gx,gy,gz,mx,-my,mz")
    assert np.array_equal(mapped.raw, s.raw)
    assert np.array_equal(mapped.raw2[:, 4], -s.raw2[:, 4])
    assert mapped.meta["axes2"] == "gx,gy,gz,mx,-my,mz"


@pytest.mark.parametrize("axis", ["gx", "gy", "mz"])
def test_undoing_a_miswired_axis_gives_true_directions(axis: str) -> None:
    sim = distoxcal.simulate(11, flip=(axis,))
    fix = ",".join(("-" if a == axis else "") + a for a in ("gx", "gy", "gz", "mx", "my", "mz"))
    r = distoxcal.calibrate(sim.shots, algorithm="linear", axes=fix)
    test = Axes.parse(fix).apply(sim.test_raw)
    assert sim.score(r.angles(test)) < 0.5


def test_an_instruments_second_map_applies_to_its_second_set() -> None:
    from distoxcal.store import Store

    sim = distoxcal.simulate(9, two_sensors=True)
    good = sim.shots.grouped("four") if not sim.shots.has_groups else sim.shots
    wired = good.replace(raw2=good.raw2 * np.array([1, 1, 1, 1, -1, 1]))  # M_y of set 2 reversed
    with Store(":memory:") as st:
        st.add_instrument("cw", family="cavway", axes2="gx,gy,gz,mx,-my,mz")
        assert st.instrument("cw").axes2 == "gx,gy,gz,mx,-my,mz"
        st.import_shots(wired, name="c", instrument="cw")
        stored = compute(st, "c", algorithm="linear", sensor_set=2)
        expect = distoxcal.calibrate(good, algorithm="linear", sensor_set=2)
        assert stored.results[0].coefficients.block == expect.coefficients.block
        assert stored.results[0].settings["axes2"] == "gx,gy,gz,mx,-my,mz"
        assert np.array_equal(st.shots("c").shots.raw2, wired.raw2)  # stored as read
