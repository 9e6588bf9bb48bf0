"""The instrument check on real calibrations: groups held out of the fit and judged as a check
pass, and fail once a battery's worth of hard iron is added to their raw M.

Each check is two groups of four shots held out of the calibration (group 0: out of the fit),
each group a leg shot forward at its four rolls (a roll-spread check). The pairs are every two
complete groups in file order (1-2, 3-4, ...: not chosen by their outcome); the change is a
hard-iron shift along the instrument's Y axis (raw M) worth 1 degree of RMS direction error over
the sphere under the calibration (:func:`distoxcal.sim_change.change_for_size`)."""

from pathlib import Path

import numpy as np
import pytest

import distoxcal
from distoxcal.check_basis import check_basis
from distoxcal.instrument_check import judge_check
from distoxcal.io.survey import RawChecks
from distoxcal.shots import Shots
from distoxcal.sim_change import change_for_size

DATA = Path(__file__).parent / "data"
SETS = {"distox2-a": DATA / "real/distox2-a.csv", "distox2-b": DATA / "real/distox2-b.csv",
        "tl2012-a": DATA / "external/topolinux-log-2012/tl2012-a.csv",
        "tl2012-b": DATA / "external/topolinux-log-2012/tl2012-b.csv",
        "LWB-RR1-gyflip": DATA / "external/ponycal-lwb-rr1/LWB-RR1-gyflip.csv"}


def _pairs(shots):
    g = np.asarray(shots.groups)
    ks, counts = np.unique(g[(g > 0) & (np.asarray(shots.status) == 0)], return_counts=True)
    complete = [int(k) for k, c in zip(ks, counts, strict=True) if c == 4]
    return [complete[i:i + 2] for i in range(0, len(complete) - 1, 2)]


def _judged(shots, held):
    """The check of the held-out groups under the calibration of the others, unchanged and
    with the battery."""
    g = np.asarray(shots.groups)
    out = np.isin(g, held)
    rest = shots.replace(groups=np.where(out, 0, g))
    r = distoxcal.calibrate(rest, algorithm="linear", crossval=False)
    basis = check_basis(r, rest)
    idx = np.flatnonzero(out)
    legs = tuple(str(held.index(int(g[i])) + 1) for i in idx)
    back = (False,) * len(idx)
    raw = shots.raw[idx]
    battery = change_for_size("hard-iron", 1.0, r, axis=(0.0, 1.0, 0.0))
    changed = np.rint(battery.apply(raw)).astype(np.int64)
    return (judge_check(RawChecks(Shots.from_arrays(raw), legs, back), basis),
            judge_check(RawChecks(Shots.from_arrays(changed), legs, back), basis), battery)


@pytest.fixture(scope="module")
def judged():
    out = {}
    for name, path in SETS.items():
        shots = distoxcal.load(path)
        out[name] = [(held, *_judged(shots, held)) for held in _pairs(shots)]
    return out


@pytest.mark.parametrize("name", list(SETS))
def test_a_battery_along_y_fails_the_first_two_complete_groups(judged, name):
    _, _, changed, battery = judged[name][0]
    assert battery.size_deg == pytest.approx(1.0)
    assert changed.level == "fail", changed.text()
    assert "roll-spread" in changed.codes and changed.sensor == "magnetometer"


def test_a_battery_along_y_fails_every_held_out_pair(judged):
    levels = [changed.level for pairs in judged.values() for _, _, changed, _ in pairs]
    assert len(levels) == 30 and levels.count("fail") == 30


def test_held_out_groups_pass_as_an_unchanged_instrument_should(judged):
    # At 1% false alarms, 30 checks of unchanged instruments fail 0.3 times on average; one
    # fails here (distox2-a's groups 1 and 2, the two level groups whose shots scatter most:
    # 0.73 and 0.88 deg RMS out of the fit).
    unchanged = {(name, tuple(held)): u.level for name, pairs in judged.items()
                 for held, u, _, _ in pairs}
    failed = [k for k, lv in unchanged.items() if lv == "fail"]
    assert len(failed) <= 1, failed
    first = {name: pairs[0][1].level for name, pairs in judged.items() if name != "distox2-a"}
    assert set(first.values()) == {"pass"}, first
