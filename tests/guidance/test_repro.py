"""The guided session's defects found from outside (issue 24), each replayed from its input.

Each input (``tests/data/repro``, see its README) holds a simulated caver's shots in the order
taken, with a ``.truth.json`` that says which shots hold a mistake: the truth, not the guide,
says what should be named.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from distoxcal.guidance import Guide, Update
from distoxcal.guidance.design import DIRECTIONS, ROLLS
from distoxcal.guidance.planning import next_shot
from distoxcal.guidance.values import GroupStatus

DATA = Path(__file__).parent.parent / "data" / "repro"


def replay(name: str) -> tuple[list[Update], dict]:
    rows = np.loadtxt(DATA / f"{name}.csv", delimiter=",", skiprows=2, dtype=np.int64)
    truth = json.loads((DATA / f"{name}.truth.json").read_text())
    guide = Guide()
    return [guide.add(r.tolist()) for r in rows], truth


def test_a_clean_shot_is_not_named_iron_near_by_a_fit_not_yet_determined() -> None:
    # Shot 19 was named "iron near" (its dip 1.0 deg off, limit 0.83) by a running fit of 19
    # shots in 5 directions, doubtful; under the true calibration its dip is 0.4 deg off.
    # The fit without it took up half its deviation again: it judged the fit, not the shot.
    updates, truth = replay("guided-false-iron-seed19")
    assert all(s["mistake"] is None for s in truth["shots"])
    named = [(u.n_shots, p.code, p.shots) for u in updates for p in u.problems]
    assert named == []


def test_a_fourth_roll_taken_twice_is_named() -> None:
    updates, truth = replay("guided-fourth-roll-twice")
    twice = tuple(s["shot"] for s in truth["shots"] if s["mistake"] in ("repeat", "repeat-copy"))
    assert twice == (4, 5)
    at5 = updates[4]
    assert [(p.code, p.shots) for p in at5.new_problems] == [("doubled-roll", twice)]
    assert "taken twice" in at5.new_problems[0].text
    # the group keeps its four rolls: it counts as complete and consistent for the stop
    g1 = at5.groups[0]
    assert g1.complete and g1.consistent and g1.shots == (1, 2, 3, 4, 5)
    # and no other shot of the session is named
    assert {p.shots for u in updates for p in u.problems} == {twice}


def test_a_full_design_still_says_where_to_go_next() -> None:
    # With every slot full, the advice read "any heading not yet taken (... free: )".
    groups = tuple(GroupStatus(k + 1, d.index, tuple(range(4 * k + 1, 4 * k + 5)),
                               tuple(range(ROLLS)), True, True, 0.2, 4 * k + 1)
                   for k, d in enumerate(DIRECTIONS))
    slots = tuple(tuple((4 * k + r + 1,) for r in range(ROLLS)) for k in range(len(DIRECTIONS)))
    nxt, missing = next_shot(groups, slots, [], list(range(1, 57)))
    assert missing == () and nxt.new_group
    assert "free: )" not in nxt.text and "not yet taken" not in nxt.text
    assert DIRECTIONS[nxt.direction].words in nxt.text and "second group" in nxt.text


def test_the_simulated_caver_s_doubled_roll_is_named_at_each_of_the_four_rolls() -> None:
    from distoxcal.device.sim.caver import Caver, Mistake

    rolls = set()
    for shot in (2, 7, 8, 5, 13):
        caver, guide = Caver(3, mistakes=[Mistake("doubled-roll", shot, 3.0)]), Guide()
        caver.follow(lambda g=guide: g.next)  # type: ignore[misc]
        for _ in range(shot + 1):
            guide.add(caver.take()[0])
        before, made = caver.taken[shot - 2], caver.made
        assert [t.number for t in made] == [shot] and made[0].roll_slot == before.roll_slot
        rolls.add(before.roll_slot)
        named = {p.shots for p in guide.last.problems if p.code == "doubled-roll"}
        assert named == {(shot - 1, shot)}, (shot, [p.text for p in guide.last.problems])
    assert rolls == {0, 1, 2, 3}


def test_a_non_linear_instrument_s_session_stops_within_its_target() -> None:
    # A simulated DistoX2 with non-linear terms of sd 0.01 per axis (benches/guided.py's nl01,
    # tuning seed 34). The linear running fit stopped at 54 shots, its model test blind to the
    # terms (F ratio 0.4, largest term 0.011), and the calibration there was 0.45 deg RMS off
    # the truth with a target of 0.3. The session's model has the terms where the instrument
    # accepts them: the stop is then honest.
    import warnings

    from distoxcal import Shots, calibrate
    from distoxcal.device.sim.caver import Caver
    from distoxcal.guidance.fitting import model_options
    from distoxcal.simulate import Truth

    name = "guided-nl01-seed34"
    rows = np.loadtxt(DATA / f"{name}.csv", delimiter=",", skiprows=2, dtype=np.int64)
    t = json.loads((DATA / f"{name}.truth.json").read_text())
    truth = Truth(*(np.array(t[k]) for k in ("aG", "bG", "aM", "bM", "nL")), t["dip"])
    score = Caver(0, truth=truth).score
    guide = Guide(nonlinear=True)
    stop = next(k for k, r in enumerate(rows, 1) if guide.add(r.tolist()).stop.ready)
    assert guide.last.fit is not None and guide.last.fit.algorithm == "ml-nonlinear"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        at_stop = calibrate(guide.shots(), **model_options(True))
        # the linear model of the first 54 shots, as the old session computed them
        first = rows[:t["linear_stop"]]
        linear = calibrate(Shots.from_arrays(first, groups=guide.shots().groups[:len(first)]),
                           **model_options(False))
    assert score(linear.coefficients) > 0.4
    assert score(at_stop.coefficients) <= guide.target, stop



def test_a_non_linear_instrument_s_clean_shot_is_not_named_iron_near() -> None:
    # nl01 again (tuning seed 32): the linear fit leaves the sensor's non-linearity in the
    # shots' dip, and a clean shot 0.38 deg off in truth was judged 0.95 deg off against a
    # limit of 0.92 and named "iron near". The session's model has the terms: judged under it,
    # the shot is within its limit. (Of the clean shots the linear guide named first in 5 of
    # nl01's sessions on seeds 0 to 59, replayed, this model names 1: seed 33's.)
    name = "guided-nl01-false-angle-seed32"
    rows = np.loadtxt(DATA / f"{name}.csv", delimiter=",", skiprows=2, dtype=np.int64)
    truth = json.loads((DATA / f"{name}.truth.json").read_text())
    assert all(s["mistake"] is None for s in truth["shots"])
    linear, guide = Guide(), Guide(nonlinear=True)
    before = [(u.n_shots, p.code, p.shots) for r in rows for u in [linear.add(r.tolist())]
              for p in u.new_problems]
    assert before == [(45, "iron-angle", (45,))]
    named = [(u.n_shots, p.code, p.shots) for r in rows for u in [guide.add(r.tolist())]
             for p in u.problems]
    assert named == []


def test_rolls_held_in_one_direction_are_counted_by_the_advice_before_the_fit() -> None:
    # A careful caver (benches/guided.py, tuning seed 79) took every roll as asked. Before the
    # running fit the raw directions wander with the magnetometer's offset: shots 9 and 10,
    # held 45 deg down, lie 53 deg apart raw, so shot 10 began a group of its own and the caver
    # was asked for roll 1 again (named a doubled roll once the fit joined them); and in the
    # straight-up group, whose roll comes from the magnetic field, the quarter turn (shot 14)
    # read 136 deg raw, was placed at the half turn, and the quarter turn was asked again.
    name = "guided-held-roll-seed79"
    rows = np.loadtxt(DATA / f"{name}.csv", delimiter=",", skiprows=2, dtype=np.int64)
    truth = json.loads((DATA / f"{name}.truth.json").read_text())
    assert all(s["mistake"] is None for s in truth["shots"])
    guide = Guide(nonlinear=True)
    updates = [guide.add(r.tolist()) for r in rows]
    at10 = updates[9]
    p9, p10 = (p for p in at10.placements if p.number in (9, 10))
    assert p10.group == p9.group and (p9.roll_slot, p10.roll_slot) == (0, 1)
    assert (at10.next.roll_slot, at10.next.new_group) == (2, False)
    # each shot where the caver took it (the truth), and the next direction after the 16th
    for u, s in zip(updates, truth["shots"], strict=True):
        p = next(p for p in u.placements if p.number == s["shot"])
        assert (p.direction, p.roll_slot) == (s["direction"], s["roll_slot"]), s
    assert updates[-1].next.new_group
    assert [(u.n_shots, p.code, p.shots) for u in updates for p in u.problems] == []


def test_the_simulated_caver_holds_its_group_when_the_advice_relabels_its_direction() -> None:
    # benches/guided.py, tuning seed 20104 (careful): shot 5 was held 45 deg up, and its raw
    # reading lay nearer another of the design's directions, so the advice for shot 6 said
    # "same direction, roll a quarter turn" under that direction's index. The simulated caver
    # read the index, took a new hold 85 deg away, and was named a doubled roll four times.
    # A caver reads the words and the shot the roll counts from, not the index.
    from types import SimpleNamespace

    from distoxcal.device.sim.caver import Caver

    caver = Caver(3)
    advice = [SimpleNamespace(direction=4, roll_slot=0, reference=None, new_group=True),
              SimpleNamespace(direction=7, roll_slot=1, reference=1, new_group=False),
              SimpleNamespace(direction=7, roll_slot=2, reference=1, new_group=False),
              SimpleNamespace(direction=10, roll_slot=0, reference=None, new_group=True)]
    step = iter(advice)
    current: list[SimpleNamespace] = []
    caver.follow(lambda: current[-1])
    for _ in advice:
        current.append(next(step))
        caver.take()
    t = caver.taken
    assert [x.direction for x in t] == [4, 4, 4, 10]
    assert abs((t[1].azimuth - t[0].azimuth + 180) % 360 - 180) < 2.0
    assert abs((t[1].roll - t[0].roll) % 360 - 90) <= 15.0 + 1e-9
    assert abs((t[3].azimuth - t[0].azimuth + 180) % 360 - 180) > 30.0


def test_after_deleting_the_shot_that_began_a_group_the_group_behind_is_not_resumed() -> None:
    # benches/guided.py, tuning seed 20333 (with mistakes): shot 21 began a new direction and
    # was named iron near and deleted; the group before it then lacked a roll, and the advice
    # sent the caver back to it ("same direction, roll three quarters"). Re-aimed from where
    # they stood, each retake lay 3.4 to 4.6 deg off that group's shots and was named moved,
    # 59 times, to the session's 80th shot. The caver stands where shot 21 pointed.
    from types import SimpleNamespace

    from distoxcal.device.sim.caver import Caver

    def session(last: SimpleNamespace) -> Guide:
        caver, guide = Caver(5), Guide()
        plan = [SimpleNamespace(direction=0, roll_slot=k, reference=None if k == 0 else 1,
                                new_group=k == 0) for k in range(3)] + [last]
        current: list[SimpleNamespace] = []
        caver.follow(lambda: current[-1])
        for a in plan:
            current.append(a)
            guide.add(caver.take()[0])
        return guide

    guide = session(SimpleNamespace(direction=4, roll_slot=0, reference=None, new_group=True))
    assert guide.last.groups[0].rolls == (0, 1, 2) and len(guide.last.groups) == 2
    u = guide.delete(4)
    assert u.next.new_group and u.next.direction != 0
    # a shot deleted within its group leaves the caver there: that roll is asked again
    guide = session(SimpleNamespace(direction=0, roll_slot=3, reference=1, new_group=False))
    assert guide.last.groups[0].rolls == (0, 1, 2, 3)
    u = guide.delete(4)
    assert (u.next.direction, u.next.roll_slot, u.next.new_group) == (0, 3, False)


def test_a_group_keeps_the_direction_the_caver_was_asked_for_before_the_fit() -> None:
    # benches/guided.py, tuning seed 112 (non-linear terms of sd 0.01): asked for the design's
    # direction 10 (45 deg down), the caver took shot 9 there; its raw reading lay nearer
    # direction 9, and the next advice, "same direction, roll a quarter turn", came under that
    # label. Once the group was complete, direction 10 looked empty and was asked next: the
    # caver went back to where it stood, and the shots of the two groups were named doubled
    # rolls. The truth: every group is where the caver was asked to take it.
    from distoxcal.device.sim.caver import Caver
    from distoxcal.sim_truth import _truth

    caver = Caver(112, truth=_truth(np.random.default_rng(30_112), 0.01))
    guide = Guide(nonlinear=True)
    caver.follow(lambda: guide.next)
    updates = [guide.add(caver.take()[0]) for _ in range(20)]
    assert [t.direction for t in caver.taken[8:12]] == [10] * 4
    for u in updates:
        for p in u.placements:
            assert p.direction == caver.taken[p.number - 1].direction, (u.n_shots, p)
    assert [p for u in updates for p in u.problems] == []
    assert len({t.direction for t in caver.taken}) == 5


def test_a_shot_moved_before_the_running_fit_is_named_moved_not_iron_near() -> None:
    # benches/guided.py, tuning seed 20045 (with mistakes): shot 11 moved 9.2 deg within its
    # group, 45 deg down, before the running fit. The fit of the first 16 shots, the moved
    # shot in, bent its dip 2.1 deg, and the shot was named "iron near", its dip off; the
    # caver was told to move away from metal. A dip or field fault leaves the direction where
    # it was: a shot beyond its moved limit moved.
    from distoxcal.device.sim.caver import Caver, doubled_roll, one_of_each

    mistakes = one_of_each(20045)
    mistakes.append(doubled_roll(20045, mistakes))
    caver, guide = Caver(20045, mistakes=mistakes), Guide(nonlinear=True)
    caver.follow(lambda: guide.next)
    codes: dict[int, set[str]] = {}
    for _ in range(18):
        u = guide.add(caver.take()[0])
        for p in u.new_problems:
            codes.setdefault(p.shots[0], set()).add(p.code)
            if p.code != "doubled-roll" and p.shots[0] in guide.numbers:
                guide.delete(p.shots[0])
    moved = [t for t in caver.made if t.mistake == "moved"]
    assert [(t.number, round(t.size or 0, 1)) for t in moved] == [(11, 9.2)]
    assert codes.get(11) == {"moved"}, codes
