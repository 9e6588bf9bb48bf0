"""The guided session's words: directions, rolls and what is still missing, as a caver says them."""

from __future__ import annotations

from distoxcal.guidance.design import DIRECTIONS, Direction

__all__ = ["coverage_words", "direction_words", "doubled_roll_words", "enough_words",
           "missing_words", "new_direction_words", "roll_words"]


def direction_words(d: int | None) -> str:
    """A design direction in words (None: off the design)."""
    return "off the design" if d is None else DIRECTIONS[d].words


def missing_words(slots: tuple[tuple[tuple[int, ...], ...], ...]) -> str:
    """The design's directions with no shot yet, in a caver's words: by clino, with their
    headings from the first shot's ("level at 90, 180; 45 deg up at 135; straight down")."""
    parts = []
    for clino, kind in ((0.0, "level"), (45.0, "45 deg up"), (-45.0, "45 deg down")):
        heads = [f"{d.heading:.0f}" for d in DIRECTIONS if d.clino == clino
                 and d.heading is not None and not any(slots[d.index])]
        if heads:
            parts.append(f"{kind} at {', '.join(heads)}")
    parts += [d.words for d in DIRECTIONS if d.heading is None and not any(slots[d.index])]
    return "; ".join(parts) + " (headings from the first shot's)" if parts else "none"



def roll_words(slot: int) -> str:
    """A roll slot in words, from the group's first shot."""
    return {0: "any roll", 1: "a quarter turn on (to 90 deg from this group’s first shot)",
            2: "half a turn (to 180 deg from this group’s first shot)",
            3: "three quarters of a turn (to 270 deg from this group’s first shot)"}[slot]


def doubled_roll_words(a: int, b: int, diff: float, complete: bool) -> str:
    """Two shots of a group at one roll: a roll skipped (the group still lacks one) or taken
    twice (the group has its four)."""
    if complete:
        return (f"shots {a} and {b} are at the same roll ({diff:.0f} deg apart): that roll was "
                "taken twice; the group has its four rolls, so the repeat adds nothing "
                f"(delete shot {b})")
    return (f"shots {a} and {b} are at the same roll ({diff:.0f} deg apart): a roll was "
            "skipped; take the group's missing roll")


def new_direction_words(d: Direction, free: list[float], *, first: bool = False,
                        again: bool = False) -> str:
    """The advice to start a group in direction ``d``: the session's first shot, a direction
    with no shot yet (``free``: the headings at its clino still without one), or one that has
    its group already (``again``: every direction has one, a second group goes where the
    fewest are)."""
    if first:
        return ("first shot: level, any heading (the design's headings count from this one), "
                "any roll")
    if again:
        return (f"new direction: {d.words}, a second group there (every direction has shots), "
                "any roll")
    if d.heading is None:
        return f"new direction: {d.words}, any roll"
    kind = "level" if d.clino == 0 else f"{abs(d.clino):.0f} deg {'up' if d.clino > 0 else 'down'}"
    heads = ", ".join(f"{h:.0f}" for h in sorted(free))
    return (f"new direction: {kind}, any heading not yet taken (best {d.heading:.0f} deg from "
            f"the first shot's; free: {heads}), any roll")


def enough_words(target: float, good: int, coverage: float) -> str:
    """The stop's words: what the target bounds (an RMS error over all directions, 19
    calibrations in 20) and what it does not (the largest error in any one direction)."""
    return (f"enough: the RMS direction error over all directions is within {target:g} deg "
            "19 times in 20, and the error expected in the worst-determined direction is "
            f"within it too; {good} groups are complete and consistent, the verdict is good, "
            f"and the angle coverage is {coverage:.1f}%. The target bounds an RMS error, not "
            "the largest: a single direction can err more")


def coverage_words(coverage: float) -> str:
    """What the stop still needs of the angle coverage."""
    return (f"the angle coverage is {coverage:.1f}%, below the 95% a write asks for (the "
            "missing directions below)")
