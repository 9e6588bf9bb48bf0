"""The verdict's values: a verdict (good, doubtful, bad) and the reasons it gives.

:func:`distoxcal.verdict.judge` makes them; results carry them, the store keeps them as
:meth:`Verdict.to_dict` gives them, and both front ends show :meth:`Verdict.text` or the dict.

>>> v = Verdict.of([Reason("few-groups", "doubtful", "Only 6 groups.", 6.0, 8.0)])
>>> v.level, v.codes
('doubtful', ('few-groups',))
"""

from __future__ import annotations

import math
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    from distoxcal.verdict_design import DesignBound

__all__ = ["LEVELS", "Reason", "Verdict"]

LEVELS = ("good", "doubtful", "bad")
"""Verdict levels, from best to worst."""

_RANK = {lv: i for i, lv in enumerate(LEVELS)}


@dataclass(frozen=True)
class Reason:
    """One thing wrong with a calibration: a code, its level, what to tell the caver, the measured
    value and the limit it crossed (None where there is no number)."""

    code: str
    level: str
    text: str
    value: float | None = None
    limit: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"code": self.code, "level": self.level, "text": self.text,
                "value": _num(self.value), "limit": _num(self.limit)}


def _median(x: np.ndarray) -> float:
    """The median, NaN if any value is (``np.median`` would import ``numpy.ma``: some 40 ms of
    every command's start)."""
    v = np.sort(np.asarray(x, dtype=np.float64).ravel())
    if not len(v) or np.isnan(v[-1]):
        return math.nan
    k = len(v) // 2
    return float(v[k] if len(v) % 2 else (v[k - 1] + v[k]) / 2)


def _num(x: float | None) -> float | None:
    if x is None:
        return None
    f = float(x)
    return f if math.isfinite(f) else None


@dataclass(frozen=True)
class Verdict:
    """Whether a calibration may be trusted: ``level`` (good, doubtful or bad) and the reasons.

    ``design_ratio`` is the Cramér-Rao bound of the shots' design over that of the standard
    14 x 4 design at the same noise (:func:`design_bound`): every result carries it, whatever its
    algorithm. None where it was not computed.
    """

    level: str
    reasons: tuple[Reason, ...] = ()
    design_ratio: float | None = None
    design: DesignBound | None = field(default=None, compare=False, repr=False)
    """The design bound the ratio came from (not serialised): the guided session's running
    fit reads its bound here instead of computing it again."""

    @property
    def codes(self) -> tuple[str, ...]:
        """The reasons' codes."""
        return tuple(r.code for r in self.reasons)

    def to_dict(self) -> dict[str, Any]:
        """``{"level", "reasons": [{"code", "level", "text", "value", "limit"}],
        "design_ratio"}``."""
        return {"level": self.level, "reasons": [r.to_dict() for r in self.reasons],
                "design_ratio": _num(self.design_ratio)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> Verdict:
        """Read :meth:`to_dict`'s form."""
        return cls(level=str(d["level"]), reasons=tuple(
            Reason(code=str(r["code"]), level=str(r.get("level", d["level"])),
                   text=str(r["text"]), value=r.get("value"), limit=r.get("limit"))
            for r in d.get("reasons", ())), design_ratio=d.get("design_ratio"))

    @classmethod
    def of(cls, reasons: Sequence[Reason], design_ratio: float | None = None,
           design: DesignBound | None = None) -> Verdict:
        """The verdict of these reasons: the worst of their levels, worst reasons first."""
        rs = tuple(sorted(reasons, key=lambda r: -_RANK[r.level]))
        return cls(level=rs[0].level if rs else "good", reasons=rs,
                   design_ratio=_num(design_ratio), design=design)

    def text(self) -> str:
        """The verdict as lines for a terminal."""
        head = {"good": "Verdict: good", "doubtful": "Verdict: DOUBTFUL",
                "bad": "Verdict: BAD - do not write this calibration to the instrument"}
        lines = [head[self.level]]
        if self.design_ratio is not None:
            lines.append(f"  the directions shot leave the calibration {self.design_ratio:.2f} "
                         "times as uncertain as the standard 56 shots (14 directions at 4 "
                         "rolls) would")
        for r in self.reasons:
            lines += textwrap.wrap(f"{r.code} ({r.level}): {r.text}", width=98,
                                   initial_indent="  ", subsequent_indent="    ",
                                   break_on_hyphens=False, break_long_words=False)
        return "\n".join(lines)
