"""SexyTopo's saved calibration: a JSON array of objects with integer ``gx gy gz mx my mz``.

The file has no groups: SexyTopo takes its shots as 14 directions at 4 rolls, in order, so the
shots read with group 0 and :func:`distoxcal.calibrate` groups them in fours by default. It
cannot mark a shot deleted: writing leaves deleted shots out, with a warning. Other keys of an
object are ignored.
"""

from __future__ import annotations

import json
import warnings
from typing import Any

import numpy as np

from distoxcal.errors import DistoxcalWarning, OptionError, ParseError
from distoxcal.shots import Shots

__all__ = ["read", "sniff", "write"]

NAMES = ("gx", "gy", "gz", "mx", "my", "mz")
LIMIT = 32768


def sniff(text: str) -> bool:
    """Whether the text is a JSON array whose first element is an object."""
    head = text.lstrip()
    return head.startswith("[") and (head[1:].lstrip()[:1] in ("{", "]"))


def _line(text: str, pos: int) -> int:
    return text.count("\n", 0, pos) + 1


def _skip_ws(text: str, pos: int) -> int:
    while pos < len(text) and text[pos] in " \t\r\n":
        pos += 1
    return pos


def _elements(path: str, text: str) -> list[tuple[int, Any]]:
    """The array's elements with the line each starts on (``json`` alone gives no lines)."""
    dec = json.JSONDecoder()
    pos = _skip_ws(text, 0)
    if pos >= len(text) or text[pos] != "[":
        raise ParseError("expected a JSON array", path=path, line=_line(text, pos))
    pos = _skip_ws(text, pos + 1)
    out: list[tuple[int, Any]] = []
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
                raise ParseError("JSON nested too deeply", path=path,
                                 line=_line(text, pos)) from None
            out.append((_line(text, pos), value))
            pos = _skip_ws(text, end)
            if pos < len(text) and text[pos] == ",":
                pos = _skip_ws(text, pos + 1)
                continue
            if pos < len(text) and text[pos] == "]":
                pos += 1
                break
            raise ParseError("expected ',' or ']' in the array", path=path,
                             line=_line(text, pos), value=text[pos:pos + 20])
    if _skip_ws(text, pos) != len(text):
        raise ParseError("text after the array", path=path, line=_line(text, pos))
    return out


def read(path: str, text: str) -> Shots:
    """Parse SexyTopo's calibration JSON; ``path`` is for messages only."""
    raw: list[list[int]] = []
    for line, obj in _elements(path, text):
        if not isinstance(obj, dict):
            raise ParseError(f"expected an object, got {type(obj).__name__}", path=path,
                             line=line)
        vals = []
        for name in NAMES:
            if name not in obj:
                raise ParseError(f"missing key {name!r}", path=path, line=line, field=name)
            v = obj[name]
            if not isinstance(v, int) or isinstance(v, bool):
                raise ParseError(f"expected an integer, got {v!r}", path=path, line=line,
                                 field=name, value=v)
            if not -LIMIT <= v <= LIMIT:
                raise ParseError(f"{v} is outside the 16-bit range", path=path, line=line,
                                 field=name, value=v)
            vals.append(v)
        raw.append(vals)
    if not raw:
        raise ParseError("no shots", path=path, line=1)
    return Shots.from_arrays(np.array(raw, dtype=np.int64), meta={}, source=path)


def write(shots: Shots) -> str:
    """SexyTopo's JSON for the shots not deleted (first sensor set)."""
    keep = np.flatnonzero(shots.status == 0)
    if not len(keep):
        raise OptionError("shots", f"{len(shots)} shots, all deleted", "shots not deleted")
    if len(keep) < len(shots):
        warnings.warn(f"{len(shots) - len(keep)} deleted shots left out: SexyTopo's format "
                      "cannot mark them", DistoxcalWarning, stacklevel=3)
    rows = [{n: int(v) for n, v in zip(NAMES, shots.raw[i], strict=True)} for i in keep]
    return json.dumps(rows, indent=4) + "\n"
