"""Integer fields of the text formats, read the same way by every reader.

An integer of any length in any field is answered with a :class:`ParseError` naming the file,
line and field: a reading must fit 16 bits, a group 32 bits, and a number of more than
:data:`MAX_CHARS` characters is refused before Python converts it (Python refuses to convert
integers of over 4300 digits, and a group above 64 bits does not fit the shots' arrays).
"""

from __future__ import annotations

import re
import warnings
from array import array
from collections.abc import Iterable, Iterator

import numpy as np

from distoxcal.errors import DistoxcalWarning, ParseError

__all__ = ["GROUP_LIMIT", "MAX_CHARS", "MAX_FILE", "READING_LIMIT", "Ints", "integer", "is_zip",
           "lines_of", "note", "short"]

READING_LIMIT = 32768
"""A raw reading lies within -32768..32768 (+32768 is TopoDroid's saturation marker)."""
GROUP_LIMIT = 2**31 - 1
"""A group number lies within -GROUP_LIMIT..GROUP_LIMIT (a 32-bit integer, as the tools keep)."""
MAX_FILE = 20 * 1024 * 1024
"""The largest file read, in bytes (20 MB, as the workbench's uploads): a calibration of a
hundred thousand shots is a few MB in every format; a larger file is refused before it is read,
so that memory stays bounded whatever is given."""
MAX_CHARS = 40
"""An integer field longer than this is out of range whatever it holds."""
_DIGITS = re.compile(r"[+-]?[0-9]+")


def short(value: object, width: int = 24) -> str:
    """``repr(value)``, cut to about ``width`` characters for a message.

    >>> short("7" * 5000)
    "'7777777777777...777' (5000 characters)"
    """
    s = repr(value)
    if len(s) <= width:
        return s
    n = f" ({len(value)} characters)" if isinstance(value, str) else ""
    return f"{s[:width - 10]}...{s[-4:]}{n}"


def integer(text: str, *, path: str, line: int | None, field: str,
            limit: int | None = READING_LIMIT, what: str = "the 16-bit range") -> int:
    """The integer of ``text``, within ``-limit..limit`` (``None``: :data:`GROUP_LIMIT`).

    Raises
    ------
    ParseError
        ``text`` is not an integer, or is outside the range; it names file, line and field.

    Examples
    --------
    >>> integer(" -12 ", path="f", line=3, field="gx")
    -12
    >>> integer("9" * 5000, path="f", line=3, field="group", limit=None)
    Traceback (most recent call last):
    ...
    distoxcal.errors.ParseError: f:3: field group: '9999999999999...999' (5000 characters) \
is outside -2147483647..2147483647

    """
    s = text.strip()
    lim = GROUP_LIMIT if limit is None else limit
    rng = f"-{lim}..{lim}" if limit is None else what
    if len(s) > MAX_CHARS:
        if _DIGITS.fullmatch(s):
            raise ParseError(f"{short(s)} is outside {rng}", path=path, line=line, field=field,
                             value=short(s))
        raise ParseError(f"expected an integer, got {short(s)}", path=path, line=line,
                         field=field, value=short(s))
    try:
        v = int(s)
    except ValueError:
        raise ParseError(f"expected an integer, got {s!r}", path=path, line=line, field=field,
                         value=s) from None
    if not -lim <= v <= lim:
        raise ParseError(f"{v} is outside {rng}", path=path, line=line, field=field, value=v)
    return v


def note(notes: list[str] | None, text: str) -> None:
    """Add ``text`` to ``notes``, or warn with it when there is no list to add to."""
    if notes is None:
        warnings.warn(text, DistoxcalWarning, stacklevel=4)
    else:
        notes.append(text)


def lines_of(text: str, start: int = 1) -> Iterator[tuple[int, str]]:
    r"""``(number, line)`` of every line of ``text`` split on ``\n`` only (the numbers an
    editor shows), one at a time: a file of half a million lines is never held as a list."""
    at, k = 0, start
    while True:
        end = text.find("\n", at)
        if end < 0:
            yield k, text[at:]
            return
        yield k, text[at:end]
        at, k = end + 1, k + 1


class Ints:
    """Integers gathered as a reader meets them, 8 bytes each (a list of Python ints takes
    about 36), as rows of ``width``."""

    def __init__(self, width: int = 1) -> None:
        self.width = width
        self.data = array("q")

    def add(self, values: Iterable[int]) -> None:
        """Append one row (``width`` values)."""
        self.data.extend(values)

    def __len__(self) -> int:
        return len(self.data) // self.width

    def numpy(self) -> np.ndarray:
        """The rows as an int64 array (``(n, width)``, or ``(n,)`` for a width of 1)."""
        a = np.frombuffer(self.data, dtype=np.int64) if len(self.data) else \
            np.zeros(0, dtype=np.int64)
        return a.reshape(-1, self.width) if self.width > 1 else a


def is_zip(data: bytes) -> bool:
    """Whether the bytes begin as a zip archive does (NumPy's ``.npz`` is one)."""
    return data[:4] == b"PK\x03\x04"
