"""SexyTopo's saved calibration: a JSON array of objects with integer ``gx gy gz mx my mz``.

The file has no groups: SexyTopo takes its shots as 14 directions at 4 rolls, in order, so the
shots read with group 0 and :func:`distoxcal.calibrate` groups them in fours by default. It
cannot mark a shot deleted: writing leaves deleted shots out, with a warning. Other keys of an
object are ignored.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from typing import Any

import numpy as np

from distoxcal.errors import OptionError, ParseError
from distoxcal.io._fields import MAX_CHARS, Ints, short
from distoxcal.io._fields import note as _note
from distoxcal.shots import Shots

__all__ = ["read", "sniff", "write"]

NAMES = ("gx", "gy", "gz", "mx", "my", "mz")
LIMIT = 32768


def sniff(text: str) -> bool:
    """Whether the text is a JSON array whose first element is an object."""
    head = text.lstrip()
    return head.startswith("[") and (head[1:].lstrip()[:1] in ("{", "]"))


class _Lines:
    """Line numbers of positions met in increasing order, counting each character once.

    ``scanned`` is how many characters were counted: at most the text's length, so that the
    reader is linear in its input however many elements the file has.
    """

    def __init__(self, text: str) -> None:
        self.text = text
        self.pos = 0
        self.line = 1
        self.scanned = 0

    def at(self, pos: int) -> int:
        """The 1-based line of ``pos`` (at or after the last position asked)."""
        if pos < self.pos:  # not met in reading order: count afresh (only on errors)
            return self.text.count("\n", 0, pos) + 1
        self.line += self.text.count("\n", self.pos, pos)
        self.scanned += pos - self.pos
        self.pos = pos
        return self.line


class _Big:
    """An integer too long to convert (Python refuses over 4300 digits): kept as its text."""

    def __init__(self, text: str) -> None:
        self.text = text

    def __repr__(self) -> str:
        return short(self.text)


def _parse_int(text: str) -> int | _Big:
    return _Big(text) if len(text) > MAX_CHARS else int(text)


def _skip_ws(text: str, pos: int) -> int:
    while pos < len(text) and text[pos] in " \t\r\n":
        pos += 1
    return pos


def _elements(path: str, text: str, lines: _Lines | None = None) -> list[tuple[int, Any]]:
    """The array's elements with the line each starts on (``json`` alone gives no lines)."""
    return list(_each_element(path, text, lines))


def _each_element(path: str, text: str,
                  lines: _Lines | None = None) -> Iterator[tuple[int, Any]]:
    """:func:`_elements` one at a time: the reader never holds every shot's object at once."""
    dec = json.JSONDecoder(parse_int=_parse_int)
    at = (lines or _Lines(text)).at
    pos = _skip_ws(text, 0)
    if pos >= len(text) or text[pos] != "[":
        raise ParseError("expected a JSON array", path=path, line=at(pos))
    pos = _skip_ws(text, pos + 1)
    if pos < len(text) and text[pos] == "]":
        pos += 1
    else:
        while True:
            try:
                value, end = dec.raw_decode(text, pos)
            except json.JSONDecodeError as e:
                raise ParseError(f"bad JSON: {e.msg}", path=path, line=e.lineno,
                                 value=text[e.pos:e.pos + 20]) from None
            except RecursionError:
                raise ParseError("JSON nested too deeply", path=path, line=at(pos)) from None
            yield at(pos), value
            pos = _skip_ws(text, end)
            if pos < len(text) and text[pos] == ",":
                pos = _skip_ws(text, pos + 1)
                continue
            if pos < len(text) and text[pos] == "]":
                pos += 1
                break
            raise ParseError("expected ',' or ']' in the array", path=path, line=at(pos),
                             value=text[pos:pos + 20])
    if _skip_ws(text, pos) != len(text):
        raise ParseError("text after the array", path=path, line=at(pos))


def read(path: str, text: str) -> Shots:
    """Parse SexyTopo's calibration JSON; ``path`` is for messages only."""
    raw = Ints(6)
    for line, obj in _each_element(path, text):
        if not isinstance(obj, dict):
            raise ParseError(f"expected an object, got {type(obj).__name__}", path=path,
                             line=line)
        vals = []
        for name in NAMES:
            if name not in obj:
                raise ParseError(f"missing key {name!r}", path=path, line=line, field=name)
            v = obj[name]
            if isinstance(v, _Big):
                raise ParseError(f"{v!r} is outside the 16-bit range", path=path, line=line,
                                 field=name, value=repr(v))
            if not isinstance(v, int) or isinstance(v, bool):
                raise ParseError(f"expected an integer, got {short(v)}", path=path, line=line,
                                 field=name, value=short(v))
            if not -LIMIT <= v <= LIMIT:
                raise ParseError(f"{v} is outside the 16-bit range", path=path, line=line,
                                 field=name, value=v)
            vals.append(v)
        raw.add(vals)
    if not len(raw):
        raise ParseError("no shots", path=path, line=1)
    return Shots.from_arrays(raw.numpy(), meta={}, source=path)


def write(shots: Shots, *, notes: list[str] | None = None) -> str:
    """SexyTopo's JSON for the shots not deleted (first sensor set).

    What is left out is said in ``notes`` when given, else as a warning.
    """
    keep = np.flatnonzero(shots.status == 0)
    if not len(keep):
        raise OptionError("shots", f"{len(shots)} shots, all deleted", "shots not deleted")
    if len(keep) < len(shots):
        _note(notes, f"{len(shots) - len(keep)} deleted shots left out: SexyTopo's format "
              "cannot mark them")
    rows = [{n: int(v) for n, v in zip(NAMES, shots.raw[i], strict=True)} for i in keep]
    return json.dumps(rows, indent=4) + "\n"
