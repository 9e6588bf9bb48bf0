"""Check protocols: which shots a caver takes to check an instrument before a trip.

A check is one or more legs, each shot forward and (or) back at a few rolls. The named ones are
:data:`PROTOCOLS`: ``"fore-back"`` (the default: one leg forward at 4 rolls, then back at 4 rolls)
and ``"four-faces"`` (SexyTopo's: one leg forward, display up, right, down and left). Any other
sequence is written leg by leg, ``F`` then the number of forward shots and ``B`` the number of
back shots, legs separated by commas: ``"F4B4"``, ``"F4B4,F4B1"``, ``"F4"``.

>>> p = protocol("F4B1")
>>> p.name, len(p.steps), p.steps[4].words
('F4B1', 5, 'leg 1 back')
>>> protocol("fore-back").steps[5].words
'leg 1 back, roll a quarter turn'
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any

from distoxcal.errors import OptionError

__all__ = ["DEFAULT_PROTOCOL", "PROTOCOLS", "CheckProtocol", "CheckStep", "protocol"]

DEFAULT_PROTOCOL = "fore-back"
"""The protocol a check follows when none is named."""

_MAX_SHOTS = 12  # per leg and direction: more rolls than this add nothing a caver would take
_MAX_LEGS = 10
_FACES = ("display up", "display right", "display down", "display left")
_TURNS = {90.0: "a quarter turn", 180.0: "half a turn", 120.0: "a third of a turn",
          60.0: "a sixth of a turn", 72.0: "a fifth of a turn", 45.0: "an eighth of a turn"}


@dataclass(frozen=True)
class CheckStep:
    """One shot to take: the leg's name, whether it is shot back (from the far station), the roll
    in degrees (0 display up, 90 display right; None where any roll will do) and the caver's
    prompt."""

    leg: str
    back: bool
    roll_deg: float | None
    words: str

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"leg": self.leg, "back": self.back, "roll_deg": self.roll_deg,
                "words": self.words}


@dataclass(frozen=True)
class CheckProtocol:
    """A named sequence of check shots."""

    name: str
    steps: tuple[CheckStep, ...]

    @property
    def legs(self) -> tuple[str, ...]:
        """The legs' names, in the order they are first shot."""
        return tuple(dict.fromkeys(s.leg for s in self.steps))

    @property
    def has_back(self) -> bool:
        """Whether some leg is shot both forward and back (a fore/back part to judge)."""
        fwd = {s.leg for s in self.steps if not s.back}
        return any(s.back and s.leg in fwd for s in self.steps)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"name": self.name, "steps": [s.to_dict() for s in self.steps]}


def _turn(step: float) -> str:
    return _TURNS.get(round(step, 6), f"{step:g} deg")


def _part(leg: str, back: bool, n: int, faces: bool = False) -> list[CheckStep]:
    """``n`` shots of a leg in one direction, at rolls spread evenly over the turn."""
    way = "back" if back else "forward"
    if n == 1:
        return [CheckStep(leg, back, None, f"leg {leg} {way}")]
    step = 360.0 / n
    out = []
    for i in range(n):
        roll = round(i * step, 6)
        if faces and n == 4:
            how = _FACES[i]
        elif i == 0:
            how = "display up"
        else:
            how = f"roll {_turn(step)}"
        out.append(CheckStep(leg, back, roll, f"leg {leg} {way}, {how}"))
    return out


_LEG = re.compile(r"^(?:F(\d+))?(?:B(\d+))?$")


def _parse(spec: str) -> CheckProtocol:
    legs = [p.strip() for p in spec.upper().replace(" ", "").split(",")]
    if not legs or len(legs) > _MAX_LEGS:
        raise OptionError("protocol", spec, _EXPECTED)
    steps: list[CheckStep] = []
    for k, text in enumerate(legs, start=1):
        m = _LEG.match(text)
        if not text or m is None:
            raise OptionError("protocol", spec, _EXPECTED)
        f, b = (int(x) if x is not None else 0 for x in m.groups())
        if f + b == 0 or f > _MAX_SHOTS or b > _MAX_SHOTS:
            raise OptionError("protocol", spec, _EXPECTED)
        steps += _part(str(k), False, f) if f else []
        steps += _part(str(k), True, b) if b else []
    return CheckProtocol(",".join(legs), tuple(steps))


_EXPECTED = ("a name (" + ", ".join(("fore-back", "four-faces")) + ") or legs like F4B4, "
             f"F4B4,F4B1 or F4 (F forward shots, B back shots, 1 to {_MAX_SHOTS} each, "
             f"at most {_MAX_LEGS} legs)")

PROTOCOLS: Mapping[str, CheckProtocol] = MappingProxyType({
    "fore-back": CheckProtocol("fore-back", tuple(_part("1", False, 4) + _part("1", True, 4))),
    "four-faces": CheckProtocol("four-faces", tuple(_part("1", False, 4, faces=True))),
})
"""The named protocols: ``fore-back`` (default, 8 shots) and SexyTopo's ``four-faces`` (4)."""


def protocol(spec: str | CheckProtocol | None = None) -> CheckProtocol:
    """The protocol a spec names: a name of :data:`PROTOCOLS` or a sequence of legs (``"F4B4"``,
    ``"F4B4,F4B1"``, ``"F4"``); None gives the default. A bad spec raises
    :class:`~distoxcal.errors.OptionError` naming it."""
    if isinstance(spec, CheckProtocol):
        return spec
    if spec is None:
        return PROTOCOLS[DEFAULT_PROTOCOL]
    if not isinstance(spec, str):
        raise OptionError("protocol", spec, _EXPECTED)
    named = PROTOCOLS.get(spec.strip().lower())
    return named if named is not None else _parse(spec)
