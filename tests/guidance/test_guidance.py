"""The guidance of a calibration session, against simulated cavers whose truth is known.

The caver (:mod:`distoxcal.device.sim.caver`) knows where it meant each shot, which mistakes it
made and the instrument's true calibration: the placement, the problems named and the stop
are checked against that, not against the guidance's own figures.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

import distoxcal
from distoxcal.device.sim.caver import SIZES, Caver, Mistake, guided_session, one_of_each
from distoxcal.errors import OptionError
from distoxcal.guidance import (
    DEFAULT_TARGET,
    DIRECTIONS,
    FIT_FROM,
    MIN_CONSISTENT_GROUPS,
    ORDER,
    Guide,
)
from distoxcal.guidance.design import nearest_direction, roll_slot, unit_vectors
from distoxcal.verdict import design_bound

ACCEPT = {"moved": ("moved",), "skipped-roll": ("doubled-roll",),
          "iron-field": ("iron-field", "iron-angle"), "iron-angle": ("iron-angle", "iron-field"),
          "doubled-roll": ("doubled-roll",)}


def _named_in_time(run, caver) -> dict[int, bool]:  # type: ignore[no-untyped-def]
    """For each mistake the caver made: named within two shots of it, or, if it came before the
    running fit started, within two shots of that start (the engine fits 16 shots at least, so a
    fit without a suspect shot can first be made at the 17th: before, a 16-shot fit absorbs
    much of a fault)."""
    start = next(u.shot for u in run.updates if u.fit is not None and u.event == "shot")
    out = {}
    for t in caver.made:
        deadline = max(t.number, start) + 2
        out[t.number] = any(t.number in p.shots and p.code in ACCEPT[t.mistake]
                            for u in run.updates if u.shot is not None and u.shot <= deadline
                            for p in u.problems)
    return out


# -- the design --------------------------------------------------------------------------------
def test_the_design_is_14_directions_of_the_standard() -> None:
    assert len(DIRECTIONS) == 14 and sorted(ORDER) == list(range(14))
    kinds = [d.kind for d in DIRECTIONS]
    assert kinds.count("level") == 4 and kinds.count("up") == 4 and kinds.count("down") == 4
    level = sorted(d.heading for d in DIRECTIONS if d.kind == "level")  # type: ignore[type-var]
    assert level == [0, 90, 180, 270]
    # the +-45 directions lie between the level ones
    assert sorted({d.heading for d in DIRECTIONS if d.kind in ("up", "down")}) == \
        [45, 135, 225, 315]
    assert nearest_direction(unit_vectors(np.array(100.0), np.array(40.0)), 60.0)[0] == 4
    assert nearest_direction(unit_vectors(np.array(200.0), np.array(-40.0)), 60.0)[0] == 9
    assert nearest_direction(unit_vectors(np.array(7.0), np.array(86.0)), 0.0)[0] == 12
    assert nearest_direction(unit_vectors(np.array(20.0), np.array(20.0)), 0.0)[0] is None
    assert [roll_slot(r) for r in (0, 44, 46, 170, 260, 316, 359)] == [0, 0, 1, 2, 3, 0, 0]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_every_shot_is_placed_where_the_caver_meant_it(seed: int) -> None:
    # The caver follows the design by itself, from any first heading; the guidance knows
    # nothing of it but the raw counts.
    caver = Caver(seed)
    guide = Guide()
    for _ in range(56):
        u = guide.add(caver.take()[0])
    assert u.filled == 56
    by_number = {p.number: p for p in u.placements}
    for t in caver.taken:
        p = by_number[t.number]
        assert p.direction == t.direction, t
    # rolls: four slots a quarter turn apart in every group, whatever the group's first roll
    assert all(sorted(g.rolls) == [0, 1, 2, 3] for g in u.groups)
    assert len(u.groups) == 14 and all(g.complete and g.consistent for g in u.groups)


def test_the_first_shots_are_placed_uncalibrated_and_the_fit_starts_at_16() -> None:
    caver, guide = Caver(4), Guide()
    caver.follow(lambda: guide.next)
    ups = [guide.add(caver.take()[0]) for _ in range(FIT_FROM)]
    assert all(u.fit is None for u in ups[:-1]) and ups[-1].fit is not None
    assert [p.direction for p in ups[-2].placements] == [t.direction for t in caver.taken[:-1]]
    assert ups[0].next.text.startswith("same direction")
    assert "first shot" in Guide().next.text


def test_a_shot_the_raw_reading_puts_far_off_stays_in_the_group_the_caver_was_told_to_hold(
) -> None:
    # Seed 119 of benches/guided.py: its 11th shot, the third roll of a group 45 deg down, reads
    # 40 deg off the group's first two by the raw counts (offsets and gains not yet known).
    # It is still of that group, as the caver meant: the next advice is that group's last roll.
    # Before, it started a group of its own, the roll advice counted from it, and the caver
    # was told the same quarter turn five times over (four doubled rolls named).
    caver, guide = Caver(119, mistakes=one_of_each(119)), Guide()
    caver.follow(lambda: guide.next)
    for _ in range(11):
        u = guide.add(caver.take()[0])
    assert [t.direction for t in caver.taken[8:11]] == [10, 10, 10]
    assert [p.group for p in u.placements[8:11]] == [3, 3, 3]
    assert (u.next.direction, u.next.roll_slot, u.next.new_group) == (10, 3, False)
    run = guided_session(caver, guide, max_shots=30)
    made = {t.number for t in caver.made}  # the skipped roll the caver makes at shot 21
    doubled = {p.shots for u in run.updates for p in u.problems if p.code == "doubled-roll"}
    assert doubled and all(set(d) & made for d in doubled), doubled


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_caver_who_leaves_a_group_early_starts_a_new_one(seed: int) -> None:
    # Three rolls of each direction, then the next direction while the guidance still asks for
    # the fourth roll: by the raw readings, before any fit, each direction is a group of its own.
    caver, guide = Caver(seed), Guide()
    shots = [caver.take() for _ in range(20)]
    kept = [(t, raw) for t, (raw, _) in zip(caver.taken, shots, strict=True) if t.roll_slot < 3]
    for _, raw in kept[:12]:
        u = guide.add(raw)
    assert [p.group for p in u.placements] == [1, 1, 1, 2, 2, 2, 3, 3, 3, 4, 4, 4]
    assert [p.direction for p in u.placements] == [t.direction for t, _ in kept[:12]]


def test_next_shot_in_a_cavers_words() -> None:
    caver, guide = Caver(5), Guide()
    caver.follow(lambda: guide.next)
    texts = []
    for _ in range(8):
        u = guide.add(caver.take()[0])
        texts.append(u.next.text)
    assert texts[0] == ("same direction, roll a quarter turn on (to 90 deg from this group’s "
                        "first shot)")
    assert texts[3].startswith("new direction: 45 deg up, any heading not yet taken")
    assert "free: 45, 135, 225, 315" in texts[3]
    assert texts[7].startswith("new direction: 45 deg down")
    assert "level, heading 90 deg from the first shot's" in u.missing
    # the lines at a new direction say which directions have no shot yet
    lines = u.lines()
    assert lines[-1] == ("  missing: level at 90, 180, 270; 45 deg up at 135, 225, 315; "
                         "45 deg down at 45, 135, 225, 315; straight up; straight down "
                         "(headings from the first shot's)")
    assert not any(x.startswith("  missing") for x in guide.add(caver.take()[0]).lines())


def _laser_in_the_field_frame(gm: np.ndarray) -> np.ndarray:
    """The laser (the instrument's x axis) in a frame built from each shot's G and M: the same
    for every shot, so angles between shots' lasers are those between their directions."""
    g = gm[:, :3] / np.linalg.norm(gm[:, :3], axis=1, keepdims=True)
    e = np.cross(gm[:, 3:6], g)
    e /= np.linalg.norm(e, axis=1, keepdims=True)
    n = np.cross(e, g)
    return np.stack([n[:, 0], e[:, 0], g[:, 0]], axis=1)


def test_each_complete_group_s_spread_is_told_once_under_the_running_fit() -> None:
    # Told at the running fit's start for the groups completed before it, then in the update
    # of the shot that completes a group; the figure is the RMS angle of the group's shots to
    # their mean direction under the running calibration, computed here from the raw counts.
    caver, guide = Caver(6), Guide()
    caver.follow(lambda: guide.next)
    told: dict[tuple[int, ...], int] = {}
    for _ in range(40):
        raw = caver.take()[0]
        u = guide.add(raw)
        for g in u.completed:
            assert g.shots not in told and g.complete
            told[g.shots] = u.n_shots
            cal = u.fit.coefficients.apply(np.array([caver.raws[k - 1] for k in g.shots]))
            units = _laser_in_the_field_frame(cal)
            mean = units.mean(axis=0) / np.linalg.norm(units.mean(axis=0))
            rms = math.degrees(math.sqrt(np.mean(np.arccos(np.clip(units @ mean, -1, 1)) ** 2)))
            assert g.spread_deg == pytest.approx(rms, abs=1e-9)
            line = [x for x in u.lines() if x.startswith(f"  group {g.group} complete")]
            assert line == [f"  group {g.group} complete ({DIRECTIONS[g.direction].words}): "
                            f"spread {rms:.2f} deg under the running calibration"]
        if u.fit is None:
            assert not u.completed
    assert sorted(told.values())[:4] == [FIT_FROM] * 4  # groups 1-4, at the fit's start
    assert sorted(told.values())[4:] == [20, 24, 28, 32, 36, 40]


# -- the running fit and its bound ----------------------------------------------------------
def test_the_bound_is_the_verdicts_design_bound_at_the_fits_noise() -> None:
    caver, guide = Caver(6), Guide()
    run = guided_session(caver, guide, max_shots=40)
    fit = guide.last.fit
    assert fit is not None
    shots = guide.shots()
    r = distoxcal.calibrate(shots, algorithm="ml", crossval=False)
    # the verdict's: the worse of the raw and the calibrated orientations' designs
    b = max(design_bound(shots, shots.groups, None), design_bound(shots, shots.groups, r),
            key=lambda d: d.ratio)
    assert fit.bound_worst_deg == pytest.approx(math.degrees(b.worst * fit.sigma), rel=1e-6)
    assert fit.bound_rms_deg < fit.bound_worst_deg
    assert fit.bound_rms95_deg == pytest.approx(math.degrees(b.rms_upper(0.95) * fit.sigma),
                                                rel=1e-6)
    assert fit.bound_rms95_deg > fit.bound_rms_deg
    assert guide.last.history[-1] == (guide.last.n_shots, fit.bound_worst_deg,
                                      fit.bound_rms_deg, fit.bound_rms95_deg)
    # The engine's own Cramér-Rao bound of the maximum-likelihood fit agrees (another code).
    assert r.ml is not None and r.ml.bound_rms_deg is not None
    assert fit.bound_rms_deg == pytest.approx(r.ml.bound_rms_deg, rel=0.05)
    # the curve of the bound against the shots: one point per shot from the 16th on
    n = [h[0] for h in guide.last.history]
    assert n[0] == FIT_FROM and n == sorted(n) and len(run.updates) >= len(n)


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4, 5])
def test_a_clean_session_names_nothing_and_stops_honestly(seed: int) -> None:
    caver, guide = Caver(seed), Guide()
    run = guided_session(caver, guide, max_shots=80)
    assert [p.text for u in run.updates for p in u.problems] == []
    assert run.stop_reason == "target"
    u = guide.last
    assert u.fit is not None and u.stop.ready
    assert u.fit.bound_worst_deg <= DEFAULT_TARGET
    assert u.fit.verdict.level == "good"
    assert u.stop.consistent_groups >= MIN_CONSISTENT_GROUPS
    assert run.taken <= 56
    # the true error of the calibration at the stop is within the target
    assert caver.score(u.fit.coefficients) <= DEFAULT_TARGET
    # the stop rule held only at the last update
    assert not any(x.stop.ready for x in run.updates[:-1])
    # its words say what the target bounds and what not (it read as a largest error)
    assert "RMS direction error over all directions is within 0.3 deg 19 times in 20" in \
        u.stop.text and "not the largest" in u.stop.text


def test_a_clean_shot_is_not_named_under_a_fit_not_yet_settled() -> None:
    # Seed 27 of benches/guided.py: its 18th shot (level, true directions of its group within
    # 0.2 deg of each other) was named as 2.1 deg off its group under the 19-shot fit, whose own
    # error (bound 0.68 deg RMS) turned the group's rolls 2.8 deg apart. The moved limit is
    # each shot's expected scatter, whose pointing part is measured from the session's shots
    # and so carries the loose fit's error too.
    caver, guide = Caver(27), Guide()
    run = guided_session(caver, guide, max_shots=40)
    u19 = next(u for u in run.updates if u.n_shots == 19)
    assert u19.fit is not None and u19.fit.bound_rms_deg > 0.5
    assert caver.made == []
    assert [p.text for u in run.updates for p in u.problems] == []


@pytest.mark.parametrize(("kind", "shot", "size"), [
    ("moved", 23, 3.0), ("moved", 26, 10.0), ("moved", 6, 4.0), ("moved", 13, 3.0),
    ("skipped-roll", 22, 19.0), ("skipped-roll", 27, 0.0), ("skipped-roll", 7, 10.0),
    ("iron-field", 26, 0.02), ("iron-field", 19, 0.05), ("iron-field", 10, 0.03),
    ("iron-angle", 27, 1.5), ("iron-angle", 21, 3.0), ("iron-angle", 3, 2.0),
])
def test_every_injected_mistake_is_named_in_time(kind: str, shot: int, size: float) -> None:
    for seed in (11, 12):
        caver, guide = Caver(seed, mistakes=[Mistake(kind, shot, size)]), Guide()
        run = guided_session(caver, guide, max_shots=80)
        assert len(caver.made) == 1
        named = _named_in_time(run, caver)
        assert all(named.values()), (seed, caver.made, [
            (u.shot, p.text) for u in run.updates for p in u.problems])
        # Little else named (a clean shot's noise, pointing and the early calibration's error
        # can add up past a limit: benches/guided.py counts how often), and the session stops.
        others = {p.shots for u in run.updates for p in u.problems
                  if caver.made[0].number not in p.shots}
        assert len(others) <= 1, others
        assert run.stop_reason == "target"


def test_four_mistakes_in_one_session_are_each_named() -> None:
    mistakes = [Mistake("moved", 6, 5.0), Mistake("iron-field", 19, 0.03),
                Mistake("skipped-roll", 26, 5.0), Mistake("iron-angle", 33, 2.0)]
    for seed in (21, 22, 23):
        caver, guide = Caver(seed, mistakes=mistakes), Guide()
        run = guided_session(caver, guide, max_shots=80)
        assert all(_named_in_time(run, caver).values()), seed
        assert run.stop_reason == "target"


def test_every_problem_named_is_kept_with_its_shot_when_it_is_gone() -> None:
    # The summary listed only the problems still open at the end; the shot named and deleted
    # (as a careful caver does) was gone from it.
    caver, guide = Caver(21, mistakes=[Mistake("moved", 6, 5.0)]), Guide()
    run = guided_session(caver, guide, max_shots=80)
    named = [(at, p.code, p.shots) for at, p in guide.named]
    assert named and named[0][1:] == ("moved", (6,)) and 16 <= named[0][0] <= 19
    assert 6 not in guide.numbers and not any(6 in p.shots for p in guide.last.problems)
    assert run.stop_reason == "target"


# -- deleting ---------------------------------------------------------------------------------
def _picture(u):  # type: ignore[no-untyped-def]
    d = u.to_dict()
    for k in ("event", "shot", "history", "elapsed_ms", "new_problems"):
        d.pop(k)
    return d


def test_deleting_the_last_shot_gives_the_picture_without_it() -> None:
    caver = Caver(7)
    rows = [caver.take()[0] for _ in range(30)]
    a, b = Guide(), Guide()
    for r in rows[:29]:
        ua = a.add(r)
    for r in rows:
        b.add(r)
    ub = b.delete_last()
    assert _picture(ub) == _picture(ua)
    assert b.numbers == tuple(range(1, 30))
    # the next shot gets the next number, never a deleted one's
    assert b.add(rows[29]).shot == 31


def test_deleting_a_named_shot() -> None:
    caver = Caver(8)
    rows = [caver.take()[0] for _ in range(24)]
    g = Guide()
    for r in rows:
        g.add(r)
    u = g.delete(10)
    assert 10 not in g.numbers and u.n_shots == 23 and u.event == "delete"
    assert 10 not in {p.number for p in u.placements}
    with pytest.raises(OptionError):
        g.delete(10)
    with pytest.raises(OptionError):
        Guide().delete_last()


# -- the update object ------------------------------------------------------------------------
def test_each_update_is_frozen_and_json_ready() -> None:
    caver, guide = Caver(9, mistakes=[Mistake("moved", 20, 5.0)]), Guide()
    run = guided_session(caver, guide, max_shots=30)
    u = run.updates[-1]
    with pytest.raises(AttributeError):
        u.n_shots = 3  # type: ignore[misc]
    d = json.loads(json.dumps(u.to_dict()))
    assert d["n_shots"] == u.n_shots and len(d["slots"]) == 14 and len(d["slots"][0]) == 4
    assert d["fit"]["verdict"]["level"] in ("good", "doubtful", "bad")
    assert len(d["fit"]["coeff_hex"]) == 104
    assert d["stop"]["text"] and d["next"]["text"]
    assert any(p["code"] == "moved" for x in run.updates for p in x.to_dict()["problems"])
    assert u.lines()[0].startswith(f"{u.n_shots} shots")


def test_options_are_checked() -> None:
    with pytest.raises(OptionError):
        Guide(target=0)
    with pytest.raises(OptionError):
        Guide(sensor_set=3)
    with pytest.raises(OptionError):
        Guide(nonlinear="yes")  # type: ignore[arg-type]
    with pytest.raises(OptionError):
        Guide().add([1, 2, 3])
    with pytest.raises(OptionError):
        Mistake("moved", 5, 20.0)
    with pytest.raises(OptionError):
        Mistake.parse("wobble@3")
    assert Mistake.parse("iron-field@12:0.03") == Mistake("iron-field", 12, 0.03)
    # a size out of its stated range is told as such (|M| off by a fraction, not percent)
    with pytest.raises(OptionError, match=r"iron-field size=4\.0: expected from 0\.02 to 0\.05"):
        Mistake.parse("iron-field@10:4")
    assert set(SIZES) == set(ACCEPT)


def test_a_second_sensor_set_is_fitted_when_asked() -> None:
    caver = Caver(10, two_sensors=True)
    g1, g2 = Guide(), Guide(sensor_set=2)
    for _ in range(24):
        raw, raw2 = caver.take()
        u1, u2 = g1.add(raw, raw2), g2.add(raw, raw2)
    assert u1.fit is not None and u2.fit is not None
    assert u1.fit.coefficients != u2.fit.coefficients
    assert g2.shots().raw2 is not None


# -- the limits: what a clean shot's noise can do ------------------------------------------------
@pytest.mark.parametrize(("clino", "dip"), [(0.0, 70.0), (45.0, 60.0), (-45.0, 50.0), (88.0, 65.0)])
def test_the_expected_direction_scatter_is_that_of_the_sensors_noise(clino: float,
                                                                     dip: float) -> None:
    # The moved limit rests on each shot's expected scatter, carried from the sensors' noise to
    # its direction: against 4000 readings of one orientation with 40 counts of noise on every
    # axis, calibrated with the known truth (the simulator's, not the guidance's).
    from distoxcal.guidance.statistics import direction_noise as _direction_noise
    from distoxcal.guidance.statistics import laser_units as _laser_units
    from distoxcal.simulate import FV, _rot, _truth

    rng = np.random.default_rng(int(abs(clino) * 10 + dip))
    truth = _truth(rng, 0.0)
    g, m = _rot(np.radians([30.0]), np.radians([clino]), np.radians([110.0]), math.radians(dip))
    clean = truth.raw(g, m)
    raw = clean + rng.normal(0, 40.0, (4000, 6))

    def calibrate(r: np.ndarray) -> np.ndarray:
        return np.hstack([r[:, :3] / FV @ truth.aG.T + truth.bG, r[:, 3:] / FV @ truth.aM.T
                          + truth.bM])

    hat = _laser_units(calibrate(clean))[0]
    across = np.cross([0.0, 0.0, 1.0], hat)
    across = across / np.linalg.norm(across) if np.linalg.norm(across) > 1e-9 else \
        np.array([0.0, 1.0, 0.0])
    up = np.cross(hat, across)
    dev = _laser_units(calibrate(raw)) - hat
    seen = np.cov(np.degrees(np.stack([dev @ across, dev @ up])))
    gain_g = abs(np.linalg.det(truth.aG)) ** (1 / 3)
    gain_m = abs(np.linalg.det(truth.aM)) ** (1 / 3)
    a, b, c = _direction_noise(calibrate(clean), across[None], up[None], 40 * gain_g / FV,
                               40 * gain_m / FV)[0]
    assert math.sqrt(a) == pytest.approx(math.sqrt(seen[0, 0]), rel=0.08)
    assert math.sqrt(c) == pytest.approx(math.sqrt(seen[1, 1]), rel=0.08)
    assert b == pytest.approx(seen[0, 1], abs=0.08 * math.sqrt(seen[0, 0] * seen[1, 1]))
    if abs(clino) < 10 and dip >= 70:  # a level shot at a steep dip: the azimuth scatters most
        assert math.sqrt(a) > 2 * math.sqrt(c)


@pytest.mark.parametrize("seed", [31, 49, 51, 83, 84, 90, 92])
def test_a_clean_shot_is_not_named_by_a_test_repeated_all_session(seed: int) -> None:
    # Careful sessions of benches/guided.py (0.3 target) that named a clean shot when every
    # update judged every shot again: old shots just over a limit late in the session (seeds
    # 90 and 92: shots 4 and 1 at the 44th and 49th shot; 49: three shots after its own), and
    # G-M angles just over the floor under the fit's first, loose calibration (31, 51, 83).
    # Seed 84's level shot 47 lay 2.35 deg from its group against a moved limit of 4.5 times
    # its expected scatter, 2.28 deg (the limit is now 4.8 times).
    caver, guide = Caver(seed), Guide()
    run = guided_session(caver, guide, max_shots=80)
    assert caver.made == []
    assert [p.text for u in run.updates for p in u.problems] == []
    assert run.stop_reason == "target"


def test_a_moved_shot_is_named_and_not_its_neighbours() -> None:
    # The mistakes of seed 48 in benches/guided.py: a G-M angle 3 deg off at shot 3 and a shot
    # moved 8.6 deg at shot 10, both before the running fit. The moved shot's neighbours lie
    # off by its echo; there, with shots judged only while fresh, naming a neighbour instead
    # left both faults in the fit, and every new shot then looked near iron.
    mistakes = [Mistake("iron-angle", 3, 2.98), Mistake("moved", 10, 8.59),
                Mistake("iron-field", 17, 0.02), Mistake("skipped-roll", 24, 12.6)]
    for seed in (48, 49, 50):
        caver, guide = Caver(seed, mistakes=mistakes), Guide()
        run = guided_session(caver, guide, max_shots=80)
        named = _named_in_time(run, caver)
        assert named[10], (seed, [(u.shot, p.text) for u in run.updates for p in u.problems])
        assert sum(named.values()) >= 3, seed
        clean = {p.shots for u in run.updates for p in u.problems
                 if not set(p.shots) & {t.number for t in caver.made}}
        assert len(clean) <= 1, (seed, clean)
        assert run.stop_reason == "target" and run.taken <= 60, seed


def test_a_reading_that_gives_no_direction_is_named_and_the_session_goes_on() -> None:
    # A sensor reading no field, or G along M (as in ../shared/data/repro/g-equals-m.csv, whose
    # rows have M equal to G): the guidance used to stop with a ValueError at the NaN roll.
    caver, guide = Caver(3), Guide()
    caver.follow(lambda: guide.next)
    broken = {10: "zero", 25: "g-is-m", 31: "no-g"}
    named: set[int] = set()
    for _ in range(80):
        raw = list(caver.take()[0])
        n = len(caver.taken)
        if broken.get(n) == "zero":
            raw = [0] * 6
        elif broken.get(n) == "g-is-m":
            raw[3:] = raw[:3]
        elif broken.get(n) == "no-g":
            raw[:3] = [0, 0, 0]
        u = guide.add(raw)
        json.dumps(u.to_dict(), allow_nan=False)
        for p in u.new_problems:
            if p.code == "bad-reading":
                named.add(p.shots[0])
            if p.code != "doubled-roll" and p.shots[0] in guide.numbers:
                guide.delete(p.shots[0])
        if guide.last.stop.ready:
            break
    assert named == set(broken)
    assert guide.last.stop.ready and guide.last.fit is not None
    assert caver.score(guide.last.fit.coefficients) <= DEFAULT_TARGET


# Sessions of benches/guided.py (target 0.3, one mistake of each kind) whose mistakes the rules
# of 2026-12-15 missed (16, 17, 20, 43, 72), or a step of their change did (30, 80). The
# mistakes are the benchmark's (`one_of_each`: their kinds and shots from the seed, their
# sizes drawn by the caver as it makes them), so that each session is the benchmark's to the last
# count; the sizes it drew are checked too.
BENCH_MISSED = {
    # G-M angle faults of 1.05 to 1.32 deg, at or after the fit's start: the angle limit was
    # 4.5 times the session's spread and widened by 1.2 times the running bound (0.9 to 1.3 deg)
    16: {13: 1.292}, 17: {18: 1.318}, 20: {11: 1.049}, 72: {31: 1.107},
    # a 3.2 deg move before the fit's start: the fit it dragged showed the next shot of its
    # group 1.3 deg off in its G-M angle, and that shot was named (and then the one after)
    30: {9: 3.218},
    # a 3.3 deg move before the fit's start, 2.32 deg off as judged: the moved limit widened by
    # twice the loose early bound (0.53 deg) was 2.48
    80: {6: 3.288},
    # a skipped roll of 19.5 deg that measured just over the old 20 deg limit
    43: {22: 19.451},
}


@pytest.mark.parametrize("seed", sorted(BENCH_MISSED))
def test_mistakes_the_benchmark_once_missed_are_named_in_time(seed: int) -> None:
    caver, guide = Caver(seed, mistakes=one_of_each(seed)), Guide()
    run = guided_session(caver, guide, max_shots=80)
    sizes = {t.number: t.size for t in caver.made}
    for shot, size in BENCH_MISSED[seed].items():
        assert sizes[shot] == pytest.approx(size, abs=1e-3)
    named = _named_in_time(run, caver)
    assert len(named) == 4 and all(named.values()), (seed, named, [
        (u.shot, p.text) for u in run.updates for p in u.problems])
    # and no clean shot named on the way (seed 30: not the moved shot's neighbours)
    made = set(sizes)
    clean = {p.shots for u in run.updates for p in u.problems if not set(p.shots) & made}
    assert clean == set(), (seed, clean)
    assert run.stop_reason == "target"


def test_a_named_shot_before_the_16th_holds_the_running_fit_back_and_says_so() -> None:
    # Shot 10 near iron, named when the running fit starts: left out of it, 15 shots are too
    # few, and the stop line says why no fit is shown after 16 shots.
    caver, guide = Caver(8, mistakes=[Mistake("iron-field", 10, 0.04)]), Guide()
    caver.follow(lambda: guide.next)
    for _ in range(FIT_FROM):
        u = guide.add(caver.take()[0])
    assert [p.shots for p in u.problems] == [(10,)] and u.fit is None
    assert u.stop.text.startswith(f"not yet: the running calibration starts at {FIT_FROM} shots, "
                                  "a named shot left out of them")
    u = guide.add(caver.take()[0])
    assert u.fit is not None and "the running calibration" not in u.stop.text
