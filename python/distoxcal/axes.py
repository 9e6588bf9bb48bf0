"""Axis maps: negate or permute an instrument's raw sensor axes before anything else.

Some instruments, or their files, give the raw axes in another order or with another sign than
the DistoX frame distoxcal works in (X along the laser, the G and M frames alike). An
:class:`Axes` map says, for each of the six columns ``gx gy gz mx my mz`` that the calibration
sees, which raw column it takes and with which sign: ``gx,-gy,gz,mx,my,mz`` negates the raw G
y axis and keeps the rest. G columns come from G axes and M columns from M axes, each raw axis
once.

>>> a = Axes.parse("gx,-gy,gz,mx,my,mz")
>>> str(a), a.is_identity, a.g_handedness, a.m_handedness
('gx,-gy,gz,mx,my,mz', False, -1, 1)
>>> a.apply([[1, 2, 3, 4, 5, 6]]).tolist()
[[1, -2, 3, 4, 5, 6]]
>>> str(Axes.parse("gy,gx,gz,mx,my,-mz"))
'gy,gx,gz,mx,my,-mz'
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from distoxcal.errors import OptionError
from distoxcal.shots import Shots

__all__ = ["AXIS_NAMES", "IDENTITY", "Axes", "apply_axes", "parse_optional"]

AXIS_NAMES = ("gx", "gy", "gz", "mx", "my", "mz")
"""The six raw axes, in the order of a shot's raw counts."""

_EXPECTED = ("six axes separated by commas, G first then M, each of gx gy gz mx my mz once, "
             "a leading '-' to negate (e.g. gx,-gy,gz,mx,my,mz)")


@dataclass(frozen=True)
class Axes:
    """A map of raw axes: output column ``k`` is ``sign[k] * raw[:, source[k]]``.

    Build it with :meth:`parse`; ``str()`` gives the text back in the same form.
    """

    source: tuple[int, ...]
    sign: tuple[int, ...]

    @classmethod
    def parse(cls, text: str | Axes, *, option: str = "axes") -> Axes:
        """Read a map such as ``"gx,-gy,gz,mx,my,mz"`` (spaces and ``+`` allowed).

        Raises
        ------
        OptionError
            Not six axes, an unknown axis name, an axis used twice, or an M axis among the
            first three (or a G axis among the last three); ``option`` names the option.

        """
        if isinstance(text, Axes):
            return text
        if not isinstance(text, str):
            raise OptionError(option, text, _EXPECTED)
        items = [t.strip().lower() for t in text.split(",")]
        if len(items) != 6:
            raise OptionError(option, text, _EXPECTED)
        source: list[int] = []
        sign: list[int] = []
        for k, item in enumerate(items):
            s = -1 if item.startswith("-") else 1
            name = item.lstrip("+-").strip()
            if name not in AXIS_NAMES or item.count("-") + item.count("+") > 1:
                raise OptionError(option, text, f"{_EXPECTED}; {item!r} is not an axis")
            idx = AXIS_NAMES.index(name)
            if (idx < 3) != (k < 3):
                part = "G" if k < 3 else "M"
                raise OptionError(option, text,
                                  f"{_EXPECTED}; {item!r} stands where a {part} axis goes")
            if idx in source:
                raise OptionError(option, text, f"{_EXPECTED}; {name} is given twice")
            source.append(idx)
            sign.append(s)
        return cls(source=tuple(source), sign=tuple(sign))

    def __str__(self) -> str:
        return ",".join(("-" if s < 0 else "") + AXIS_NAMES[i]
                        for i, s in zip(self.source, self.sign, strict=True))

    @property
    def is_identity(self) -> bool:
        """Whether the map changes nothing."""
        return self.source == (0, 1, 2, 3, 4, 5) and all(s > 0 for s in self.sign)

    def _handedness(self, part: slice) -> int:
        m = np.zeros((3, 3))
        base = 0 if part.start == 0 else 3
        for row, (i, s) in enumerate(zip(self.source[part], self.sign[part], strict=True)):
            m[row, i - base] = s
        return 1 if np.linalg.det(m) > 0 else -1

    @property
    def g_handedness(self) -> int:
        """+1 when the map turns the G frame without mirroring it, -1 when it mirrors it."""
        return self._handedness(slice(0, 3))

    @property
    def m_handedness(self) -> int:
        """+1 when the map turns the M frame without mirroring it, -1 when it mirrors it."""
        return self._handedness(slice(3, 6))

    def apply(self, raw: npt.ArrayLike) -> np.ndarray:
        """The raw counts, shape (n, 6), mapped; the dtype is kept (a new array)."""
        r = np.asarray(raw)
        if r.ndim != 2 or r.shape[1] != 6:
            raise OptionError("raw", r.shape, "shape (n, 6)")
        out: np.ndarray = r[:, list(self.source)] * np.asarray(self.sign, dtype=r.dtype)
        return out


IDENTITY = Axes.parse("gx,gy,gz,mx,my,mz")
"""The map that changes nothing."""


def parse_optional(text: str | Axes | None, option: str = "axes") -> Axes | None:
    """:meth:`Axes.parse`, passing None (and an empty string) through as None."""
    if text is None or (isinstance(text, str) and not text.strip()):
        return None
    return Axes.parse(text, option=option)


def apply_axes(shots: Shots, axes: str | Axes | None = None,
               axes2: str | Axes | None = None) -> Shots:
    """The shots with ``axes`` applied to the first sensor set and ``axes2`` to the second.

    None (or an identity map) leaves a set as it is; the shots given are not changed. The
    copy's ``meta`` records the maps applied as ``axes`` and ``axes2``.

    Raises
    ------
    OptionError
        A map is malformed, or ``axes2`` is given for shots with one sensor set.

    """
    a = parse_optional(axes, "axes")
    a2 = parse_optional(axes2, "axes2")
    if a2 is not None and shots.raw2 is None:
        raise OptionError("axes2", str(a2), "no second map: these shots have one sensor set")
    if (a is None or a.is_identity) and (a2 is None or a2.is_identity):
        return shots
    meta = dict(shots.meta)
    changes: dict[str, object] = {}
    if a is not None and not a.is_identity:
        changes["raw"] = a.apply(shots.raw)
        meta["axes"] = str(a)
    if a2 is not None and not a2.is_identity and shots.raw2 is not None:
        changes["raw2"] = a2.apply(shots.raw2)
        meta["axes2"] = str(a2)
    return shots.replace(meta=meta, **changes)
