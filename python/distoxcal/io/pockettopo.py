"""PocketTopo's calibration text export, as TopoLinux's converter reads it.

One header line, skipped whatever it holds, then one shot a line: an optional group letter,
then the six readings ``gx gy gz mx my mz`` as decimal integers, separated by white space.
Consecutive shots with the same letter form a group (PocketTopo alternates A and B between
consecutive groups); a shot without a letter is not grouped with any other and so is fitted on
its own, with a group of its own here.

The format cannot mark a shot deleted or unused: writing leaves out deleted shots and shots with a
group at or below 0, with a warning (and refuses when that leaves none).
"""

from __future__ import annotations

import re

import numpy as np

from distoxcal.errors import OptionError, ParseError
from distoxcal.io._fields import Ints, integer, lines_of, short
from distoxcal.io._fields import note as _note
from distoxcal.shots import Shots

__all__ = ["read", "sniff", "write"]

NAMES = ("gx", "gy", "gz", "mx", "my", "mz")
LIMIT = 32768
_INT = re.compile(r"[+-]?[0-9]+")
_SHOT = re.compile(r"\s*(?:[A-Za-z]\s+)?[+-]?\d+(?:\s+[+-]?\d+){5}\s*")
HEADER = "PocketTopo calibration data, written by distoxcal"
"""The header line :func:`write` writes (readers skip it)."""


def sniff(text: str) -> bool:
    """Whether the lines after the first look like PocketTopo's shots."""
    lines = [ln for ln in text[:4096].split("\n")[1:] if ln.strip()]
    return bool(lines) and all(_SHOT.fullmatch(ln) for ln in lines[:-1] or lines)


def read(path: str, text: str) -> Shots:
    """Parse PocketTopo's calibration text; ``path`` is for messages only."""
    raw, groups = Ints(6), Ints()
    last_line = 1
    group = 0
    last: str | None = None
    for k, ln in lines_of(text):  # newlines only: line numbers as an editor counts them
        last_line = k
        if k == 1:
            continue
        toks = ln.split()
        if not toks:
            continue
        letter = None
        if len(toks) == 7:
            letter = toks[0]
            if len(letter) != 1 or not letter.isascii() or not letter.isalpha():
                raise ParseError(f"expected a group letter, got {short(letter)}", path=path,
                                 line=k, field="group", value=short(letter))
            toks = toks[1:]
        elif len(toks) != 6:
            raise ParseError(f"expected an optional group letter and 6 readings, got "
                             f"{len(toks)} fields", path=path, line=k)
        vals = []
        for t, name in zip(toks, NAMES, strict=True):
            if not _INT.fullmatch(t):
                raise ParseError(f"expected an integer, got {short(t)}", path=path, line=k,
                                 field=name, value=short(t))
            vals.append(integer(t, path=path, line=k, field=name))
        if letter is None or letter.upper() != last:
            group += 1
        last = None if letter is None else letter.upper()
        raw.add(vals)
        groups.add((group,))
    if not len(raw):
        raise ParseError("no shots after the header line", path=path, line=last_line)
    return Shots.from_arrays(raw.numpy(), groups=groups.numpy(), meta={}, source=path)


def write(shots: Shots, *, notes: list[str] | None = None) -> str:
    """PocketTopo's text for the normal shots with a group above 0 (first sensor set).

    What is left out is said in ``notes`` when given, else as a warning.
    """
    keep = np.flatnonzero((shots.status == 0) & (shots.groups > 0))
    if not len(keep):
        raise OptionError("shots", f"{len(shots)} shots, none grouped",
                          "grouped shots (PocketTopo's format would hold none)")
    dropped = len(shots) - len(keep)
    if dropped:
        _note(notes, f"{dropped} deleted or ungrouped shots left out: PocketTopo's format "
              "cannot mark them")
    g = shots.groups[keep]
    # runs of one group number; a run of one shot is written without a letter
    starts = [0] + [i for i in range(1, len(g)) if g[i] != g[i - 1]]
    ends = [*starts[1:], len(g)]
    out = [HEADER]
    letter = "B"
    for a, b in zip(starts, ends, strict=True):
        if b - a > 1:
            letter = "A" if letter == "B" else "B"
        for i in range(a, b):
            vals = "\t".join(str(int(v)) for v in shots.raw[keep[i]])
            out.append(f"{letter if b - a > 1 else ''}\t{vals}")
    return "\n".join(out) + "\n"
