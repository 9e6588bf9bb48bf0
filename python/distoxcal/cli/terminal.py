r"""What the command line writes reaches the terminal as text, never as its commands.

A store written by an older version, or a file, may hold an ESC, a BEL or a right-to-left
override: printed raw, they clear the screen, retitle the window or turn a listing around
(issue 21 item 11). Everything written to standard output and error goes through
:class:`Shown`, which writes each such character as its JSON escape (``\u001b``): readable
in a table, and the same character again in ``--json`` output. Line ends, tabs and the
carriage return of a progress line pass.
"""

from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any, TextIO

from distoxcal.text import INVISIBLE

__all__ = ["Shown", "shown_streams"]

_KEEP = {"\n", "\t", "\r"}
_TABLE = {c: f"\\u{c:04x}" for c in (*range(0x20), *range(0x7f, 0xa0), *map(ord, INVISIBLE))
          if chr(c) not in _KEEP}


class Shown:
    """A text stream that writes control and invisible characters as escapes."""

    def __init__(self, stream: TextIO) -> None:
        self._stream = stream

    def write(self, text: str) -> int:
        """Write ``text`` with its unsafe characters escaped."""
        self._stream.write(text.translate(_TABLE))
        return len(text)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._stream, name)


@contextmanager
def shown_streams() -> Iterator[None]:
    """Standard output and error through :class:`Shown` while the block runs."""
    out, err = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = Shown(out), Shown(err)
    try:
        yield
    finally:
        sys.stdout, sys.stderr = out, err
