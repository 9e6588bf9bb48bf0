"""Calibration shots: raw readings, groups and status, as one immutable object."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

import numpy as np
import numpy.typing as npt

from distoxcal import _core
from distoxcal.errors import OptionError

__all__ = ["DELETED", "NORMAL", "Shots", "decode_words"]

NORMAL = 0
"""Status of a normal shot."""
DELETED = 1
"""Status of a (recoverably) deleted shot."""


def decode_words(data: bytes) -> tuple[int, ...]:
    """Little-endian 16-bit words, signed by TopoDroid's rule (only u > 32768 turns negative).

    >>> decode_words(bytes([0xFF, 0x7F, 0x00, 0x80, 0x01, 0x80]))
    (32767, 32768, -32767)
    """
    u = np.frombuffer(data, dtype="<u2").astype(np.uint16)
    return tuple(int(v) for v in _core.decode_words(u))


def _frozen(a: npt.ArrayLike, dtype: Any, name: str, ndim: int) -> np.ndarray:
    arr = np.array(a, dtype=dtype, copy=True)
    if arr.ndim != ndim:
        raise OptionError(name, arr.shape, f"an array with {ndim} dimension(s)")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Shots:
    """A set of calibration shots.

    Attributes
    ----------
    raw : ndarray, shape (n, 6)
        Raw counts ``gx gy gz mx my mz`` of the first (or only) sensor set.
    groups : ndarray of int64, shape (n,)
        Group of each shot: > 0 fitted, 0 not used, < 0 excluded.
    status : ndarray of int8, shape (n,)
        0 normal, 1 deleted.
    raw2 : ndarray, shape (n, 6), optional
        Raw counts of a second sensor set (Cavway X1).
    meta : mapping
        What the file said besides the shots (name, date, device, comment, ...); format-only
        fields are namespaced, as ``topodroid:algo``.
    source : str, optional
        The file the shots came from.
    warnings : tuple of str
        What the reader noticed in the file and read anyway, as data (no ``warnings.warn``, so
        that readers are safe in threads).

    Examples
    --------
    >>> s = Shots.from_arrays([[1, 2, 3, 4, 5, 6]] * 4, groups=[1, 1, 2, 2])
    >>> len(s), s.groups.tolist(), s.has_groups
    (4, [1, 1, 2, 2], True)

    """

    raw: np.ndarray
    groups: np.ndarray
    status: np.ndarray
    raw2: np.ndarray | None = None
    meta: Mapping[str, Any] = field(default_factory=dict)
    source: str | None = None
    warnings: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.raw)
        for name, arr in (("groups", self.groups), ("status", self.status)):
            if len(arr) != n:
                raise OptionError(name, len(arr), f"{n} entries, one per shot")
        if self.raw.shape != (n, 6):
            raise OptionError("raw", self.raw.shape, "shape (n, 6)")
        if self.raw2 is not None and self.raw2.shape != (n, 6):
            raise OptionError("raw2", self.raw2.shape, f"shape ({n}, 6)")
        object.__setattr__(self, "meta", MappingProxyType(dict(self.meta)))
        object.__setattr__(self, "warnings", tuple(str(w) for w in self.warnings))
        # The engine takes float64; keep one contiguous copy so that calibrating converts nothing.
        object.__setattr__(self, "_raw_f64", np.ascontiguousarray(self.raw, dtype=np.float64))
        object.__setattr__(
            self,
            "_raw2_f64",
            None if self.raw2 is None else np.ascontiguousarray(self.raw2, dtype=np.float64),
        )

    @classmethod
    def from_arrays(
        cls,
        raw: npt.ArrayLike,
        *,
        groups: npt.ArrayLike | None = None,
        status: npt.ArrayLike | None = None,
        raw2: npt.ArrayLike | None = None,
        meta: Mapping[str, Any] | None = None,
        source: str | None = None,
        warnings: tuple[str, ...] | list[str] = (),
    ) -> Shots:
        """Build shots from array-likes; groups default to 0 and status to normal."""
        r = np.asarray(raw)
        dtype = np.int64 if np.issubdtype(r.dtype, np.integer) else np.float64
        r = _frozen(r, dtype, "raw", 2)
        n = len(r)
        g = _frozen(np.zeros(n) if groups is None else groups, np.int64, "groups", 1)
        s = _frozen(np.zeros(n) if status is None else status, np.int8, "status", 1)
        r2 = None
        if raw2 is not None:
            a2 = np.asarray(raw2)
            r2 = _frozen(a2, np.int64 if np.issubdtype(a2.dtype, np.integer) else np.float64,
                         "raw2", 2)
        return cls(raw=r, groups=g, status=s, raw2=r2, meta=meta or {}, source=source,
                   warnings=tuple(warnings))

    def __len__(self) -> int:
        return len(self.raw)

    def __repr__(self) -> str:
        deleted = int(np.count_nonzero(self.status))
        sets = 1 if self.raw2 is None else 2
        src = f", source={self.source!r}" if self.source else ""
        return f"<Shots n={len(self)} deleted={deleted} sensor_sets={sets}{src}>"

    @property
    def sensor_sets(self) -> int:
        """Number of sensor sets: 1, or 2 for instruments such as the Cavway X1."""
        return 1 if self.raw2 is None else 2

    @property
    def has_groups(self) -> bool:
        """Whether any shot has a positive group."""
        return bool(np.any(self.groups > 0))

    @property
    def raw_f64(self) -> np.ndarray:
        """The first set's raw counts as a contiguous float64 array (read-only)."""
        out: np.ndarray = self._raw_f64  # type: ignore[attr-defined]
        return out

    @property
    def raw2_f64(self) -> np.ndarray | None:
        """The second set's raw counts as float64, or None."""
        out: np.ndarray | None = self._raw2_f64  # type: ignore[attr-defined]
        return out

    def replace(self, **changes: Any) -> Shots:
        """A copy with some of ``raw groups status raw2 meta source warnings`` replaced."""
        kw: dict[str, Any] = {
            "raw": self.raw, "groups": self.groups, "status": self.status, "raw2": self.raw2,
            "meta": self.meta, "source": self.source, "warnings": self.warnings,
        }
        unknown = set(changes) - set(kw)
        if unknown:
            raise OptionError("replace", sorted(unknown), list(kw))
        kw.update(changes)
        return Shots.from_arrays(kw.pop("raw"), **kw)

    def with_groups(self, groups: npt.ArrayLike) -> Shots:
        """A copy with other groups."""
        return self.replace(groups=groups)

    def grouped(self, policy: str, *, start: int | None = None) -> Shots:
        """A copy grouped by ``policy`` ("four" or "first16"), from shot ``start`` (0-based) on.

        Examples
        --------
        >>> s = Shots.from_arrays([[1, 2, 3, 4, 5, 6]] * 6).grouped("four")
        >>> s.groups.tolist()
        [1, 1, 1, 1, 2, 2]

        """
        if policy not in ("four", "first16"):
            raise OptionError("policy", policy, ["four", "first16"])
        g = _core.assign_groups(self.raw_f64, self.groups, self.status, policy, start=start)
        return self.with_groups(g)

    def flags(self) -> dict[str, np.ndarray]:
        """Per-shot flags: ``saturated`` (16-bit limit), ``g_zero`` and ``deleted``."""
        sat, gz = _core.shot_flags(self.raw_f64, self.raw2_f64)
        return {"saturated": sat, "g_zero": gz, "deleted": self.status != NORMAL}

    def uncalibrated(self) -> np.ndarray:
        """Uncalibrated azimuth, clino and roll of each shot in degrees, shape (n, 3)."""
        out: np.ndarray = _core.angles(self.raw_f64)
        return out
