"""One value for a calibration's coefficients, the one shape that crosses the engine's bindings.

A calibration maps raw readings to calibrated G and M::

    G = aG·(g + D(g)·nL) + bG        M = aM·m + bM        (g, m scaled by 1/24000)

:class:`Coefficients` holds ``aG bG aM bM nL`` as read-only arrays. Across the bindings they are
one vector of 27 (:attr:`Coefficients.vector`): aG row by row, bG, aM row by row, bM, nL. On the
instrument they are a 52-byte block (:attr:`Coefficients.block`).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from distoxcal import _core
from distoxcal.errors import BlockLengthError, OptionError

__all__ = ["NAMES", "Coefficients"]

NAMES = ("aG", "bG", "aM", "bM", "nL")
"""The coefficients' names, in the order of the vector."""
_SHAPES = {"aG": (3, 3), "bG": (3,), "aM": (3, 3), "bM": (3,), "nL": (3,)}
_PARTS = {"aG": (0, 9), "bG": (9, 12), "aM": (12, 21), "bM": (21, 24), "nL": (24, 27)}


def _ro(a: npt.ArrayLike, shape: tuple[int, ...], name: str) -> np.ndarray:
    arr = np.array(a, dtype=np.float64, copy=True)
    if arr.shape != shape:
        raise OptionError(name, f"an array of shape {arr.shape}", f"shape {shape}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class Coefficients:
    """A calibration's coefficients: ``aG bG aM bM nL``, frozen, read-only arrays.

    Examples
    --------
    >>> c = Coefficients.identity()
    >>> len(c.block), c.vector.shape, c.nonlinear
    (52, (27,), False)
    >>> Coefficients.from_block(c.block) == c
    True

    """

    aG: np.ndarray  # noqa: N815 - the spec's names
    bG: np.ndarray  # noqa: N815
    aM: np.ndarray  # noqa: N815
    bM: np.ndarray  # noqa: N815
    nL: np.ndarray  # noqa: N815
    _vector: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        for name in NAMES:
            object.__setattr__(self, name, _ro(getattr(self, name), _SHAPES[name], name))
        v = np.concatenate([self.aG.ravel(), self.bG, self.aM.ravel(), self.bM, self.nL])
        v.setflags(write=False)
        object.__setattr__(self, "_vector", v)

    # -- making one -------------------------------------------------------------------------
    @classmethod
    def from_vector(cls, v: npt.ArrayLike) -> Coefficients:
        """From the vector of 27 (aG row by row, bG, aM row by row, bM, nL)."""
        a = np.array(v, dtype=np.float64)
        if a.shape != (27,):
            raise OptionError("coefficients", f"an array of shape {a.shape}", "27 values")
        a.setflags(write=False)
        # The five arrays are read-only views of the one vector (the fields as __init__ sets them).
        obj = object.__new__(cls)
        parts = (a[:9].reshape(3, 3), a[9:12], a[12:21].reshape(3, 3), a[21:24], a[24:27])
        for name, part in zip(NAMES, parts, strict=True):
            object.__setattr__(obj, name, part)
        object.__setattr__(obj, "_vector", a)
        return obj

    @classmethod
    def _of_engine(cls, a: np.ndarray) -> Coefficients:
        """From the engine's fresh, read-only vector of 27 float64, taken as it is: the five
        arrays are made from it when first read (a calibration's hot path reads none)."""
        obj = object.__new__(cls)
        obj.__dict__["_vector"] = a
        return obj

    if not TYPE_CHECKING:

        def __getattr__(self, name: str) -> np.ndarray:
            # Only for the fields _of_engine leaves to be made: read-only views of the vector.
            part = _PARTS.get(name)
            v = self.__dict__.get("_vector")
            if part is None or v is None:
                raise AttributeError(name)
            out = v[part[0]:part[1]]
            if name in ("aG", "aM"):
                out = out.reshape(3, 3)
            self.__dict__[name] = out
            return out

    @classmethod
    def from_block(cls, block: bytes) -> Coefficients:
        """From one sensor set's 52-byte block, as the instrument holds it."""
        if len(block) != 52:
            raise BlockLengthError(f"a coefficient block of one sensor set has 52 bytes, got "
                                   f"{len(block)}")
        return cls.from_vector(_core.decode_block(bytes(block))[0])

    @classmethod
    def from_blocks(cls, block: bytes) -> tuple[Coefficients, ...]:
        """Every sensor set's coefficients from a block of 52 bytes per set."""
        return tuple(cls.from_vector(v) for v in _core.decode_block(bytes(block)))

    @classmethod
    def identity(cls) -> Coefficients:
        """Identity matrices, zero offsets, no non-linear term (the factory-reset block)."""
        z = np.zeros(3)
        return cls(aG=np.eye(3), bG=z, aM=np.eye(3), bM=z, nL=z)

    # -- forms ------------------------------------------------------------------------------
    @property
    def vector(self) -> np.ndarray:
        """The vector of 27 that crosses the bindings (read-only)."""
        return self._vector

    @property
    def block(self) -> bytes:
        """The 52-byte block written to the instrument."""
        out: bytes = _core.encode_block(self._vector)
        return out

    @property
    def nonlinear(self) -> bool:
        """Whether a non-linear G term is set."""
        return bool(np.any(self.nL != 0))

    def to_dict(self) -> dict[str, Any]:
        """``aG bG aM bM nL`` as nested lists."""
        return {k: getattr(self, k).tolist() for k in NAMES}

    # -- use --------------------------------------------------------------------------------
    def apply(self, raw: npt.ArrayLike) -> np.ndarray:
        """Calibrated G and M (scaled units, shape (n, 6)) of raw readings, shape (n, 6)."""
        r = np.ascontiguousarray(np.atleast_2d(np.asarray(raw, dtype=np.float64)))
        out: np.ndarray = _core.apply(r, self._vector)
        return out

    def angles(self, raw: npt.ArrayLike) -> np.ndarray:
        """Calibrated azimuth, clino and roll in degrees, shape (n, 3), of raw readings."""
        out: np.ndarray = _core.angles(self.apply(raw))
        return out

    # -- the mapping form callers used while coefficients were dicts ------------------------
    def __getitem__(self, name: str) -> Any:
        """``c["aG"]`` ... ``c["nL"]`` and ``c["block"]``, as the old dicts had them."""
        if name == "block":
            return self.block
        if name not in NAMES:
            raise KeyError(name)
        return getattr(self, name)

    def keys(self) -> tuple[str, ...]:
        """The names of the mapping form."""
        return (*NAMES, "block")

    def __iter__(self) -> Iterator[str]:
        return iter(self.keys())

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Coefficients):
            return NotImplemented
        return bool(np.array_equal(self._vector, other._vector, equal_nan=True))

    __hash__ = None  # type: ignore[assignment]
