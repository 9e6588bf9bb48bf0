"""``shot group``'s policies and the far-from-group flag (``calibration.md`` 2.2-2.5)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

import distoxcal
from distoxcal import grouping
from distoxcal.errors import OptionError
from distoxcal.shots import Shots

from .conftest import DATA


def _rot(axis: int, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i, j = [(1, 2), (2, 0), (0, 1)][axis]
    r = np.eye(3)
    r[i, i] = r[j, j] = c
    r[i, j], r[j, i] = -s, s
    return r


def raw_of(az: float, clino: float, roll: float, dip: float = 60.0) -> np.ndarray:
    """Raw counts of a perfect instrument pointing at (az, clino) with that roll."""
    r = _rot(2, az) @ _rot(1, clino) @ _rot(0, roll)
    d = np.radians(dip)
    g = r.T @ np.array([0.0, 0.0, 1.0])
    m = r.T @ np.array([np.cos(d), 0.0, np.sin(d)])
    return np.round(np.r_[g, m] * 20000)


def shots_of(dirs: list[tuple[float, float, float]], **kw: object) -> Shots:
    return Shots.from_arrays(np.array([raw_of(*d) for d in dirs]), **kw)  # type: ignore[arg-type]


def test_helper_points_where_asked() -> None:
    s = shots_of([(30, 20, 70), (200, -45, 300)])
    np.testing.assert_allclose(s.uncalibrated(), [[30, 20, 70], [200, -45, 300]], atol=0.01)


def test_angle_groups_ignore_the_roll() -> None:
    dirs = [(a, c, r) for a, c in ((10, 0), (100, 30), (250, -60), (0, 89))
            for r in (0, 90, 180, 270)]
    assert grouping.angle_groups(shots_of(dirs)).tolist() == [1] * 4 + [2] * 4 + [3] * 4 + \
        [4] * 4


def test_angle_groups_use_the_running_mean() -> None:
    # each step is 25 degrees from the last shot, but the third is 37.5 from the mean of the
    # first two (within 40), the fourth 52.5 from the mean of three: a new group
    s = shots_of([(0, 0, 0), (25, 0, 90), (50, 0, 180), (75, 0, 270), (100, 0, 0)])
    assert grouping.angle_groups(s).tolist() == [1, 1, 1, 2, 2]
    assert grouping.angle_groups(s, tolerance=20).tolist() == [1, 2, 3, 4, 5]
    assert grouping.angle_groups(s, tolerance=180).tolist() == [1] * 5


def test_angle_groups_reproduce_a_real_set() -> None:
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    np.testing.assert_array_equal(grouping.angle_groups(s.with_groups(np.zeros(56, int))),
                                  s.groups)


def test_angle_skips_deleted_and_g_zero() -> None:
    dirs = [(0, 0, 0), (0, 0, 90), (90, 0, 0), (90, 0, 90)]
    raw = np.array([raw_of(*d) for d in dirs])
    raw = np.insert(raw, 2, [0, 0, 0, 100, 100, 100], axis=0)  # a G-zero shot
    s = Shots.from_arrays(raw, groups=[0, 0, 0, 0, 5], status=[0, 1, 0, 0, 0])
    assert grouping.angle_groups(s).tolist() == [1, 0, 0, 2, 2]


def test_angle_from_a_shot_continues_its_group() -> None:
    dirs = [(0, 0, 0), (0, 0, 90), (0, 0, 180), (90, 0, 0), (90, 0, 90)]
    s = shots_of(dirs, groups=[3, 3, 0, 0, -4])
    assert grouping.regroup(s, "angle", start=1).tolist() == [3, 3, 3, 4, -4]


@pytest.mark.parametrize("bad", [-1, 181, float("nan"), "40", True])
def test_tolerance_checked(bad: object) -> None:
    s = shots_of([(0, 0, 0)] * 4)
    with pytest.raises(OptionError) as ei:
        grouping.regroup(s, "angle", tolerance=bad)  # type: ignore[arg-type]
    assert ei.value.option == "tolerance"


def test_four_and_first16_match_the_engine() -> None:
    s = distoxcal.load(DATA / "real/distox2-a.csv")
    for policy in ("four", "first16"):
        np.testing.assert_array_equal(grouping.regroup(s, policy), s.grouped(policy).groups)


def test_far_from_group() -> None:
    dirs = [(0, 0, 0), (0, 0, 90), (0, 0, 180), (0, 0, 270), (100, 0, 0), (90, 40, 0),
            (90, 40, 90)]
    s = shots_of(dirs, groups=[1, 1, 1, 1, 1, 2, 2])
    assert grouping.far_from_group(s).tolist() == [False] * 4 + [True, False, False]
    assert not grouping.far_from_group(s, tolerance=120).any()
    # a deleted member takes no part, and a group of one is never far
    s2 = s.replace(status=[0, 0, 0, 0, 1, 0, 0], groups=[1, 1, 1, 1, 1, 2, 0])
    assert not grouping.far_from_group(s2).any()


@given(st.lists(st.tuples(st.floats(0, 359), st.floats(-85, 85), st.floats(0, 359)),
                min_size=1, max_size=30), st.floats(0, 180))
def test_angle_groups_property(dirs: list[tuple[float, float, float]], tol: float) -> None:
    s = shots_of(dirs)
    g = grouping.angle_groups(s, tolerance=tol)
    assert g[0] == 1 and (np.diff(g) >= 0).all() and (np.diff(g) <= 1).all()
    d = grouping.directions(s)
    for grp in np.unique(g):
        members = d[g == grp]
        # every member was within the tolerance of the running mean when it joined
        for k in range(1, len(members)):
            mean = members[:k].sum(axis=0)
            cos = mean @ members[k] / np.linalg.norm(mean)
            assert np.degrees(np.arccos(np.clip(cos, -1, 1))) <= tol + 1e-6
