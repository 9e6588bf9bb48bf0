"""Where the shots of a guided session fall and what to shoot next.

Consecutive shots in one direction form a group; each group takes the design direction nearest
its mean, and each shot a roll slot from the group's first kept shot. The next shot is the
last group's first free roll, or else the emptiest direction of the design.
"""

from __future__ import annotations

import math

import numpy as np

from distoxcal.guidance.design import (
    DIRECTIONS,
    ORDER,
    ROLLS,
    SLOT_DEG,
    design_units,
    nearest_directions,
    orientations,
    roll_slot,
    unit_vectors,
)
from distoxcal.guidance.values import GroupStatus, NextShot, Placement, Problem
from distoxcal.guidance.words import new_direction_words, roll_words

__all__ = ["ADVISED_DEG", "GROUP_DEG", "MAX_GROUP", "RAW_GROUP_DEG", "RAW_SAME_DEG",
           "asked_directions", "group_units", "grouping", "join_held", "next_shot", "place",
           "relative_rolls"]

GROUP_DEG = 15.0
"""Degrees a shot may lie from the mean direction of the group being taken and still belong to
it: a caver holds a group's direction within a degree or so, the design's directions are 45
degrees apart, and a shot that moved by 3 to 10 degrees is still of its group (and named)."""

RAW_GROUP_DEG = 30.0
"""The same before the running calibration, for a shot taken when the guidance asked for a new
direction (or with no guidance): the raw readings' directions wander with the roll, offsets
and gains not yet known. In 300 simulated sessions a shot lay from the rest of its group by
4.7 degrees in the median, 22 at the 99th percentile and up to 44; the nearest other
directions of the design lie 60 degrees away."""

RAW_SAME_DEG = 45.0
"""The same for a shot taken when the guidance asked for the group's next roll: the caver was
told to hold the direction, so only a shot further off than the raw readings ever wander
(1 shot in 700 beyond 30 degrees) and most of the way to the next direction (60 degrees)
starts a new group. At 30, a shot 40 degrees off by its raw reading started one, and the
roll advice then counted from it: the caver was told the same roll five times over."""

ADVISED_DEG = 67.5
"""Degrees a raw roll near the vertical may lie from the roll the caver was advised and still
be taken as that roll, before the running fit (in a simulated session a quarter turn read 136
degrees); further off, the caver did not take it as advised (a new hold, a roll skipped), and
the roll measured counts."""

MAX_GROUP = ROLLS + 2
"""Shots of one group after which the guidance moves on to another direction whatever the
group still lacks: a roll that cannot be had there is had in another group."""


def grouping(gm: np.ndarray, tolerance: float | np.ndarray = GROUP_DEG,
              slot: float = SLOT_DEG
              ) -> tuple[np.ndarray, list[int | None], dict[str, np.ndarray]]:
    """Groups of consecutive shots within ``tolerance`` degrees (one for all, or each shot's
    own) of their group's mean direction, each group's design direction, and the shots'
    orientations (headings from the first shot's)."""
    n = len(gm)
    if n == 0:
        return np.zeros(0, dtype=np.int64), [], {k: np.zeros(0) for k in
                                                 ("azimuth", "clino", "roll_g", "roll_m",
                                                  "weight_g", "weight_m")}
    o = orientations(gm)
    heading0 = float(o["azimuth"][0])
    o["heading"] = (o["azimuth"] - heading0) % 360.0
    units = unit_vectors(o["azimuth"], o["clino"])
    groups = np.zeros(n, dtype=np.int64)
    dirs: list[int | None] = []
    k = 0
    # Plain floats: a loop over the shots, where numpy's per-call cost would dominate.
    cos_tol = np.broadcast_to(np.cos(np.radians(tolerance)), (n,)).tolist()
    tx = ty = tz = 0.0
    for i, (x, y, z) in enumerate(units.tolist()):
        norm = math.sqrt(tx * tx + ty * ty + tz * tz)
        if i == 0 or (x * tx + y * ty + z * tz) < cos_tol[i] * max(norm, 1e-12):
            k += 1
            tx = ty = tz = 0.0
        tx, ty, tz = tx + x, ty + y, tz + z
        groups[i] = k
    for j in range(1, k + 1):
        mean = units[groups == j].sum(axis=0)
        near, _ = nearest_directions(np.atleast_2d(mean / np.linalg.norm(mean)), heading0,
                                     slot)
        dirs.append(int(near[0]) if near[0] >= 0 else None)
    return groups, dirs, o


def asked_directions(groups: np.ndarray, dirs: list[int | None], o: dict[str, np.ndarray],
                     asked: np.ndarray) -> list[int | None]:
    """Raw groups labelled with the design direction the caver was asked for at each group's
    first shot (``asked``; -1: none), where the group's raw direction lies within
    :data:`RAW_SAME_DEG` of it: before the running calibration the raw direction can lie
    nearer another of the design's directions (45 to 60 degrees apart), and a group labelled
    so was asked for the rest of its rolls under that direction, which the caver then took as
    a new place to go to, and the direction it really was came up again as still empty (a
    doubled roll named when the fit joined the two)."""
    if len(groups) == 0:
        return dirs
    design = design_units(float(o["azimuth"][0]))
    units = group_units(o)
    out = list(dirs)
    for k in range(1, len(dirs) + 1):
        idx = np.flatnonzero(groups == k)
        a = int(asked[idx[0]])
        if a < 0 or a == dirs[k - 1]:
            continue
        mean = units[idx].sum(axis=0)
        cos = float(mean @ design[a]) / max(float(np.linalg.norm(mean)), 1e-12)
        if cos >= math.cos(math.radians(RAW_SAME_DEG)):
            out[k - 1] = a
    return out


def join_held(groups: np.ndarray, dirs: list[int | None], same: np.ndarray,
              asked: np.ndarray) -> tuple[np.ndarray, list[int | None]]:
    """Raw groups joined where the caver held the direction: a group whose first shot was
    taken as the group before's next roll (``same``), asked for the design direction that
    group's first shot was (``asked``), and whose raw direction is nearest the same design
    direction as that group's, is that group. Before the running calibration the raw
    azimuth wanders with the magnetometer's offset, so two rolls held in one direction can lie
    past :data:`RAW_SAME_DEG` apart (53 degrees in a simulated session); split, the next
    roll's advice counted from the second, and the caver took a roll again."""
    if len(groups) == 0:
        return groups, dirs
    kept: list[int | None] = [dirs[0]]
    new = np.zeros(len(dirs) + 1, dtype=np.int64)
    new[1] = 1
    start = 0  # the first shot of the last group kept
    for k in range(2, len(dirs) + 1):
        first = int(np.flatnonzero(groups == k)[0])
        d = dirs[k - 1]
        if bool(same[first]) and d is not None and d == kept[-1] \
                and asked[first] == asked[start]:
            new[k] = len(kept)
        else:
            kept.append(d)
            new[k] = len(kept)
            start = first
    out: np.ndarray = new[groups]
    return out, kept


def by_gravity(o: dict[str, np.ndarray], idx: np.ndarray) -> bool:
    """Whether a group's rolls are measured by gravity (not, near the vertical, by the
    magnetic field)."""
    return float(np.mean(o["weight_g"][idx])) >= float(np.mean(o["weight_m"][idx]))


def relative_rolls(o: dict[str, np.ndarray], idx: np.ndarray, ref: int = 0) -> np.ndarray:
    """The rolls (degrees) of a group's shots from its shot ``ref``'s (a position in ``idx``),
    by gravity or, near the vertical, by the magnetic field."""
    r = o["roll_g" if by_gravity(o, idx) else "roll_m"][idx]
    return np.asarray((r - r[ref]) % 360.0)



def place(o: dict[str, np.ndarray], groups: np.ndarray, dirs: list[int | None],
           numbers: list[int], held: set[int], problems: list[Problem], fitted: bool,
           advised: list[tuple[int, int | None] | None] | None = None
           ) -> tuple[tuple[Placement, ...], tuple[GroupStatus, ...],
                      tuple[tuple[tuple[int, ...], ...], ...]]:
    """Each shot's placement, each group's status and the design's slots (the shots in
    each direction's roll slots), the shots ``held`` out left out of the slots.

    Before the running fit, a group near the vertical (its roll read from the magnetic field,
    which wanders with the magnetometer's offset) puts each shot taken as advised in the roll
    slot it was ``advised`` (the slot and the shot it counted from; None: measured), while
    that shot is still the group's first kept and the raw roll within :data:`ADVISED_DEG` of
    it: the raw roll of a quarter turn there can read 136 degrees, and the advice would ask
    for it again."""
    placements = []
    status = []
    slots: list[list[list[int]]] = [[[] for _ in range(ROLLS)] for _ in DIRECTIONS]
    # A roll taken twice leaves a group's four rolls as sound as they were.
    named = {s for p in problems if p.code != "doubled-roll" for s in p.shots}
    units = group_units(o)
    for k, d in enumerate(dirs, start=1):
        idx = np.flatnonzero(groups == k)
        keep = [i for i in idx if i not in held]
        ref = next((j for j, i in enumerate(idx) if i not in held), 0)
        rolls = relative_rolls(o, idx, ref)
        told = advised if advised is not None and not fitted and not by_gravity(o, idx) \
            else None
        filled: set[int] = set()
        for i, r in zip(idx, rolls, strict=True):
            sl = roll_slot(float(r))
            a = None if told is None else told[i]
            if a is not None and a[1] == numbers[idx[ref]] and abs(
                    (float(r) - 90.0 * a[0] + 180.0) % 360.0 - 180.0) <= ADVISED_DEG:
                sl = a[0]
            placements.append(Placement(numbers[i], k, d, sl, float(o["heading"][i]),
                                        float(o["clino"][i]), float(r), i in held))
            if i not in held:
                filled.add(sl)
                if d is not None:
                    slots[d][sl].append(numbers[i])
        spread = None
        if fitted and len(keep) >= 2:
            mean = units[keep].mean(axis=0)
            mean /= np.linalg.norm(mean)
            spread = float(np.degrees(np.sqrt(np.mean(np.arccos(
                np.clip(units[keep] @ mean, -1, 1)) ** 2))))
        nums = tuple(numbers[i] for i in idx)
        status.append(GroupStatus(k, d, nums, tuple(sorted(filled)),
                                  len(filled) == ROLLS and d is not None,
                                  not any(s in named for s in nums), spread,
                                  numbers[idx[ref]] if keep else None))
    return (tuple(placements), tuple(status),
            tuple(tuple(tuple(s) for s in row) for row in slots))


def group_units(o: dict[str, np.ndarray]) -> np.ndarray:
    """The shots' laser directions as unit vectors (north, east, up)."""
    return unit_vectors(o["azimuth"], o["clino"]) if len(o["azimuth"]) else np.zeros((0, 3))


def next_shot(groups: tuple[GroupStatus, ...], slots: tuple[tuple[tuple[int, ...], ...], ...],
          problems: list[Problem], numbers: list[int], *, resume: bool = True
          ) -> tuple[NextShot, tuple[str, ...]]:
    """What to shoot next, and the directions still missing, in words. Without ``resume``
    (the caver has left the last group: the shot that began another was deleted) the last
    group is not asked for more rolls."""
    missing = tuple(DIRECTIONS[d].words for d in ORDER if not any(slots[d]))
    if groups and resume:
        last = groups[-1]
        if last.direction is not None and not last.complete and len(last.shots) < MAX_GROUP:
            free = [s for s in range(ROLLS) if s not in last.rolls]
            slot = free[0]
            repeat = [p for p in problems if p.code in ("moved", "iron-field", "iron-angle")
                      and p.shots[0] in last.shots]
            text = f"same direction, roll {roll_words(slot)}" if slot else (
                "same direction, the group's first roll again")
            if repeat:
                text = (f"repeat shot {repeat[0].shots[0]}: " + text)
            return NextShot(last.direction, slot, False, text, last.reference), missing
    done = {d: sum(1 for g in groups if g.complete and g.consistent and g.direction == d)
            for d in ORDER}
    # The emptiest direction first, in the design's order; never the last group's own (two
    # groups in one direction one after the other are one group).
    last_dir = groups[-1].direction if groups else None
    todo = sorted((d for d in ORDER if d != last_dir),
                  key=lambda d: (done[d], bool(any(slots[d])), ORDER.index(d)))
    d = todo[0]
    words = DIRECTIONS[d]
    free = [x for x in ORDER if DIRECTIONS[x].clino == words.clino
            and DIRECTIONS[x].heading is not None and not any(slots[x])]
    text = new_direction_words(words, [DIRECTIONS[x].heading or 0.0 for x in free],
                               first=not groups, again=bool(any(slots[d])))
    return NextShot(d, 0, True, text), missing
