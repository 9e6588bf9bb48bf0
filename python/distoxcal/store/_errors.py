"""Exceptions of the store.

Every one derives from :class:`StoreError` and so from :class:`distoxcal.DistoxcalError`. Those
that mean the request named something wrong (:class:`NotFoundError`, :class:`AmbiguousNameError`,
:class:`DuplicateNameError`, :class:`NotEmptyError`) also derive from :class:`StoreInputError`,
which the command line reports as bad input.
"""

from __future__ import annotations

from collections.abc import Sequence

from distoxcal.errors import DistoxcalError

__all__ = [
    "AmbiguousNameError",
    "DuplicateNameError",
    "NotEmptyError",
    "NotFoundError",
    "SchemaError",
    "StoreError",
    "StoreInputError",
]


class StoreError(DistoxcalError):
    """Something went wrong in the calibration store (a damaged file, a stored value that does
    not parse): exit 1, HTTP 500."""

    exit_code = 1
    http_status = 500


class SchemaError(StoreError):
    """The database was written by a newer distoxcal, or is not a distoxcal store."""


class StoreInputError(StoreError, ValueError):
    """The request names something that does not fit the store's contents: exit 2, HTTP 422."""

    exit_code = 2
    http_status = 422


class NotFoundError(StoreInputError, LookupError):
    """No instrument, calibration, shot or result has that name or number: ``kind``, ``name``
    (exit 2, HTTP 404)."""

    http_status = 404

    def __init__(self, kind: str, name: object, where: str = "", *,
                 known: Sequence[str] = ()) -> None:
        self.kind = kind
        self.name = name
        self.suggestions = tuple(close_names(name, known)) if isinstance(name, str) else ()
        """Names of ``known`` close to ``name``: what a typo likely meant."""
        what = f"no {kind}" if name is None else f"no {kind} {name!r}"
        mean = "" if not self.suggestions else "; did you mean " + " or ".join(
            map(repr, self.suggestions)) + "?"
        super().__init__(what + (f" {where}" if where else "") + mean)


def close_names(name: str, known: Sequence[str]) -> list[str]:
    """The names of ``known`` close to ``name`` (ignoring case), closest first, at most three.

    >>> close_names("my-x3", ["my-x310", "cave-club", "MY-X31"])
    ['MY-X31', 'my-x310']
    """
    import difflib

    by_lower = {k.lower(): k for k in known}
    return [by_lower[m] for m in difflib.get_close_matches(name.lower(), by_lower, n=3,
                                                           cutoff=0.6)]


class AmbiguousNameError(StoreInputError):
    """A calibration name exists on several instruments; ``instruments`` lists them."""

    def __init__(self, name: str, instruments: Sequence[str]) -> None:
        self.name = name
        self.instruments = tuple(instruments)
        super().__init__(
            f"calibration name {name!r} is ambiguous: it exists on instruments "
            f"{', '.join(map(repr, self.instruments))}; pick one with --instrument"
        )


class DuplicateNameError(StoreInputError):
    """The name is taken (names are compared ignoring case): ``kind``, ``name`` (HTTP 409)."""

    http_status = 409

    def __init__(self, kind: str, name: str, where: str = "") -> None:
        self.kind = kind
        self.name = name
        super().__init__(f"{kind} {name!r} already exists" + (f" {where}" if where else ""))


class NotEmptyError(StoreInputError):
    """Deleting this would delete what it holds; ask for it explicitly (``force``; HTTP 409)."""

    http_status = 409
