"""Exceptions and warnings of distoxcal.

Every exception derives from :class:`DistoxcalError`. Those that come from the engine carry the
failing values as attributes (``found``, ``needed``, ``index``, ``value``, ...); a
:class:`ParseError` names the file, line and field.

Every class carries ``exit_code`` (what the command line exits with) and ``http_status`` (what
the web answers), so a failure is the same failure in both front ends; the front ends read these
two attributes and nothing else. The defaults, from :class:`DistoxcalError`: exit 1 and HTTP 422
(input the engine refuses). Bad options and unreadable files exit 2; a subclass sets its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from distoxcal._core import (
    ArgumentError,
    BlockLengthError,
    DegenerateInputError,
    DistoxcalError,
    EngineError,
    LengthMismatchError,
    NonFiniteReadingError,
    SingularMatrixError,
    TooFewGroupedError,
    TooFewShotsError,
    TooFewToGroupError,
)

__all__ = [
    "ArgumentError",
    "BlockLengthError",
    "DegenerateInputError",
    "DistoxcalError",
    "DistoxcalWarning",
    "EngineError",
    "LengthMismatchError",
    "NonFiniteReadingError",
    "OptionError",
    "ParseError",
    "SingularMatrixError",
    "TooFewGroupedError",
    "TooFewShotsError",
    "TooFewToGroupError",
    "UnknownFormatError",
]


class DistoxcalWarning(UserWarning):
    """A setting was adjusted, or a result deserves a second look."""


class ParseError(DistoxcalError, ValueError):
    """A file could not be read: ``path``, ``line`` (1-based), ``field`` and ``value`` say where."""

    exit_code = 2
    http_status = 422

    def __init__(
        self,
        message: str,
        *,
        path: str | None = None,
        line: int | None = None,
        field: str | None = None,
        value: Any = None,
    ) -> None:
        self.message = message
        self.path = path
        self.line = line
        self.field = field
        self.value = value
        super().__init__(str(self))

    def __str__(self) -> str:
        where = self.path or "<input>"
        if self.line is not None:
            where += f":{self.line}"
        if self.field is not None:
            where += f": field {self.field}"
        return f"{where}: {self.message}"


class OptionError(DistoxcalError, ValueError):
    """A keyword option has a bad value: ``option``, ``value`` and ``choices`` say which, and
    ``expected`` what a good one looks like."""

    exit_code = 2
    http_status = 422

    def __init__(self, option: str, value: Any, expected: str | Sequence[str]) -> None:
        self.option = option
        self.value = value
        self.choices = None if isinstance(expected, str) else tuple(expected)
        want = expected if isinstance(expected, str) else "one of " + ", ".join(map(repr, expected))
        self.expected = want  # what a good value looks like, in words
        super().__init__(f"{option}={value!r}: expected {want}")


class UnknownFormatError(DistoxcalError, ValueError):
    """No reader recognised a file; ``tried`` lists the formats tried."""

    exit_code = 2
    http_status = 422

    def __init__(self, path: str, tried: Sequence[str], reason: str = "") -> None:
        self.path = path
        self.tried = tuple(tried)
        msg = f"{path}: not a known calibration file (tried {', '.join(self.tried)})"
        super().__init__(msg + (f": {reason}" if reason else ""))
