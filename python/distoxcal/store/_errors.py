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

    def __init__(self, kind: str, name: object, where: str = "") -> None:
        self.kind = kind
        self.name = name
        super().__init__(f"no {kind} {name!r}" + (f" {where}" if where else ""))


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
