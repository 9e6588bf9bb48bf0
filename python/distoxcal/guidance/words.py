"""The guided session's words: directions, rolls and what is still missing, as a caver says them."""

from __future__ import annotations

from distoxcal.guidance.design import DIRECTIONS

__all__ = ["direction_words", "missing_words", "roll_words"]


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
