"""The guided session's values: where a shot fell, the problems named, the groups, the next
shot, the running fit, the stop rule and the whole picture after a shot (:class:`Update`), each
frozen with a JSON-ready ``to_dict``."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from distoxcal.coefficients import Coefficients
from distoxcal.guidance.design import DIRECTIONS
from distoxcal.guidance.words import direction_words, missing_words

__all__ = ["FitStatus", "GroupStatus", "NextShot", "Placement", "Problem", "StopStatus",
           "Update"]


@dataclass(frozen=True)
class Placement:
    """Where a shot fell: its number, group, design direction (None: off the design) and roll
    slot (0 to 3), its azimuth and clino (degrees; headings from the first shot's) and its roll
    from the group's first shot, and whether it is left out of the fit (a problem names it). A
    reading that gives no direction is in group 0, its angles NaN."""

    number: int
    group: int
    direction: int | None
    roll_slot: int
    heading: float
    clino: float
    roll: float
    held_out: bool

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        def num(x: float) -> float | None:  # None: a reading that gives no direction
            return round(x, 3) if math.isfinite(x) else None
        return {"number": self.number, "group": self.group, "direction": self.direction,
                "roll_slot": self.roll_slot, "heading": num(self.heading),
                "clino": num(self.clino), "roll": num(self.roll), "held_out": self.held_out}


@dataclass(frozen=True)
class Problem:
    """Something wrong with the shots, named: ``code`` (``moved``, ``doubled-roll``,
    ``iron-field``, ``iron-angle``, ``bad-reading``), the shots it concerns, what to tell the
    caver, the measured value and the limit it crossed."""

    code: str
    shots: tuple[int, ...]
    text: str
    value: float
    limit: float

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"code": self.code, "shots": list(self.shots), "text": self.text,
                "value": round(self.value, 4), "limit": self.limit}


@dataclass(frozen=True)
class GroupStatus:
    """One group of shots in one direction: its direction, shots, filled roll slots, whether it
    is complete (all 4 rolls) and consistent (no shot of it named, but for a roll taken twice),
    and its spread under the running calibration (the RMS of each shot's angle to the rest of
    the group's mean, degrees; None before the running fit)."""

    group: int
    direction: int | None
    shots: tuple[int, ...]
    rolls: tuple[int, ...]
    complete: bool
    consistent: bool
    spread_deg: float | None
    reference: int | None = None
    """The shot the group's rolls count from (its first shot not held out)."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"group": self.group, "direction": self.direction, "shots": list(self.shots),
                "reference": self.reference,
                "rolls": list(self.rolls), "complete": self.complete,
                "consistent": self.consistent,
                "spread_deg": None if self.spread_deg is None else round(self.spread_deg, 4)}


@dataclass(frozen=True)
class NextShot:
    """What to shoot next: the design direction and roll slot, and the words for it."""

    direction: int
    roll_slot: int
    new_group: bool
    text: str
    reference: int | None = None
    """The shot whose roll the roll slot counts from (the group's first kept shot)."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"direction": self.direction, "roll_slot": self.roll_slot,
                "new_group": self.new_group, "text": self.text, "reference": self.reference}


@dataclass(frozen=True)
class FitStatus:
    """The running calibration: its algorithm, mean error, noise estimate, Cramér-Rao bound
    (RMS and worst direction over the sphere, degrees), verdict and coefficients, and the RMS
    error that a calibration of these shots stays within 19 times in 20 (``bound_rms95_deg``:
    the bound is an average over calibrations, one of them errs more or less)."""

    algorithm: str
    delta_deg: float | None
    sigma: float
    bound_rms_deg: float
    bound_worst_deg: float
    design_ratio: float
    verdict: Any
    coefficients: Coefficients
    bound_rms95_deg: float = math.inf

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        def num(x: float | None) -> float | None:
            return None if x is None or not math.isfinite(x) else round(float(x), 5)
        return {"algorithm": self.algorithm, "delta_deg": num(self.delta_deg),
                "sigma": num(self.sigma), "bound_rms_deg": num(self.bound_rms_deg),
                "bound_worst_deg": num(self.bound_worst_deg),
                "bound_rms95_deg": num(self.bound_rms95_deg),
                "design_ratio": num(self.design_ratio), "verdict": self.verdict.to_dict(),
                "coeff_hex": self.coefficients.block.hex()}


@dataclass(frozen=True)
class StopStatus:
    """The stop rule (:mod:`distoxcal.guidance.stop`): whether it holds, and each of its four
    conditions (the bound, the groups, the verdict, the angle coverage) with what is missing."""

    ready: bool
    bound_ok: bool
    groups_ok: bool
    verdict_ok: bool
    consistent_groups: int
    text: str
    coverage_ok: bool = False
    coverage: float | None = None
    """TopoDroid's angle coverage of the kept shots, percent (None before the running fit)."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"ready": self.ready, "bound_ok": self.bound_ok, "groups_ok": self.groups_ok,
                "verdict_ok": self.verdict_ok, "consistent_groups": self.consistent_groups,
                "coverage_ok": self.coverage_ok,
                "coverage": None if self.coverage is None else round(self.coverage, 2),
                "text": self.text}


@dataclass(frozen=True)
class Update:
    """The session after one shot (or one deletion): frozen, and :meth:`to_dict` for the
    command line's ``--json`` and the workbench's event stream."""

    event: str
    shot: int | None
    n_shots: int
    target: float
    placements: tuple[Placement, ...]
    slots: tuple[tuple[tuple[int, ...], ...], ...]
    groups: tuple[GroupStatus, ...]
    problems: tuple[Problem, ...]
    new_problems: tuple[Problem, ...]
    next: NextShot
    missing: tuple[str, ...]
    fit: FitStatus | None
    history: tuple[tuple[int, float, float, float], ...]
    """The bound's curve from the 16th shot on: (shots, worst direction, RMS, the RMS error's
    95% limit), degrees."""
    stop: StopStatus
    elapsed_ms: float = field(compare=False, default=0.0)
    completed: tuple[GroupStatus, ...] = ()
    """Complete groups whose spread under the running calibration this update tells for the
    first time: the group its shot completed, or at the running fit's start every group
    completed before it."""

    @property
    def filled(self) -> int:
        """Slots of the 56 with a shot in them."""
        return sum(1 for row in self.slots for s in row if s)

    def lines(self) -> list[str]:
        """The update as lines for a terminal."""
        out = []
        head = f"{self.n_shots} shots, {self.filled} of 56 slots"
        if self.fit is not None:
            head += (f"; bound {self.fit.bound_rms_deg:.3f} deg RMS, "
                     f"{self.fit.bound_worst_deg:.3f} worst (target {self.target:g}); "
                     f"verdict {self.fit.verdict.level}")
        out.append(head)
        out += [f"  group {g.group} complete ({direction_words(g.direction)}): spread "
                f"{g.spread_deg:.2f} deg under the running calibration"
                for g in self.completed if g.spread_deg is not None]
        out += [f"  ! {p.text}" for p in self.new_problems]
        out.append(("  STOP: " if self.stop.ready else "  ") + self.stop.text)
        if not self.stop.ready:
            out.append(f"  next: {self.next.text}")
            if self.next.new_group and self.n_shots:
                out.append(f"  missing: {missing_words(self.slots)}")
        return out

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"event": self.event, "shot": self.shot, "n_shots": self.n_shots,
                "target": self.target, "filled": self.filled,
                "placements": [p.to_dict() for p in self.placements],
                "slots": [[list(s) for s in row] for row in self.slots],
                "directions": [{"index": d.index, "words": d.words, "kind": d.kind,
                                "heading": d.heading, "clino": d.clino} for d in DIRECTIONS],
                "groups": [g.to_dict() for g in self.groups],
                "problems": [p.to_dict() for p in self.problems],
                "new_problems": [p.to_dict() for p in self.new_problems],
                "next": self.next.to_dict(), "missing": list(self.missing),
                "missing_text": missing_words(self.slots),
                "fit": None if self.fit is None else self.fit.to_dict(),
                "history": [[x if math.isfinite(x) else None for x in h] for h in self.history],
                "stop": self.stop.to_dict(),
                "completed": [g.group for g in self.completed],
                "elapsed_ms": round(self.elapsed_ms, 2)}
