"""TopoLinux's calibration file: the readings in 16-bit hex, then group and ignore flag.

A first line ``#`` (every line starting with ``#`` is a comment), then one shot a line::

    Gx Gy Gz Mx My Mz group ignore

The six readings are 16-bit two's complement words in hex (``0x03e6``); group and ignore are
decimal. TopoLinux numbers groups from 0, where distoxcal numbers them from 1; group -1 is a shot
with no group, fitted on its own (it gets a group of its own here), -2 a shot not used (group 0);
ignore 1 leaves the shot out (status deleted).

The word 0x8000 reads as +32768, TopoDroid's saturation marker, so a reading of -32768 is
written as that same word and reads back as +32768. Groups at or below 0 all read back as 0.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

import numpy as np

from distoxcal.errors import ParseError
from distoxcal.io._fields import Ints, integer, lines_of, short
from distoxcal.shots import Shots

__all__ = ["read", "sniff", "write"]

NAMES = ("gx", "gy", "gz", "mx", "my", "mz")
_HEX = re.compile(r"(0[xX])?[0-9a-fA-F]{1,4}")
_INT = re.compile(r"[+-]?[0-9]+")


def _data_lines(text: str) -> Iterator[tuple[int, str]]:
    # split on newlines only, so that line numbers are an editor's (not str.splitlines)
    return ((k, ln.strip()) for k, ln in lines_of(text)
            if ln.strip() and not ln.lstrip().startswith("#"))


def sniff(text: str) -> bool:
    """Whether the first data line is six hex words and two integers."""
    first = next(_data_lines(text[:4096]), None)
    if first is None:
        return False
    toks = first[1].split()
    return (len(toks) in (7, 8) and all(t[:2].lower() == "0x" and _HEX.fullmatch(t)
                                        for t in toks[:6])
            and all(_INT.fullmatch(t) for t in toks[6:]))


def _word(tok: str, path: str, line: int, field: str) -> int:
    if not _HEX.fullmatch(tok):
        raise ParseError(f"expected a 16-bit hex word, got {short(tok)}", path=path,
                         line=line, field=field, value=short(tok))
    u = int(tok, 16)
    return u - 65536 if u > 32768 else u


def _int(tok: str, path: str, line: int, field: str) -> int:
    if not _INT.fullmatch(tok):
        raise ParseError(f"expected an integer, got {short(tok)}", path=path, line=line,
                         field=field, value=short(tok))
    return integer(tok, path=path, line=line, field=field, limit=None)


def read(path: str, text: str) -> Shots:
    """Parse a TopoLinux calibration file; ``path`` is for messages only."""
    raw, tl_groups, status = Ints(6), Ints(), Ints()
    for k, ln in _data_lines(text):
        toks = ln.split()
        if len(toks) not in (7, 8):
            raise ParseError(f"expected 8 fields (six hex words, group, ignore), got {len(toks)}",
                             path=path, line=k)
        raw.add([_word(t, path, k, n) for t, n in zip(toks[:6], NAMES, strict=True)])
        g = _int(toks[6], path, k, "group")
        if g < -2:
            raise ParseError("group must be -2 (not used), -1 (no group) or 0 and up",
                             path=path, line=k, field="group", value=g)
        tl_groups.add((g,))
        ign = _int(toks[7], path, k, "ignore") if len(toks) == 8 else 0
        if ign not in (0, 1):
            raise ParseError("ignore must be 0 or 1", path=path, line=k, field="ignore",
                             value=ign)
        status.add((ign,))
    if not len(raw):
        raise ParseError("no shots", path=path, line=text.count("\n") + 1)
    # -1 shots each get a group of their own, numbered past every group of the file.
    tl = tl_groups.numpy()
    fresh = int(tl.max()) + 1  # past every group of the file
    groups = np.where(tl >= 0, tl + 1, 0)
    alone = np.flatnonzero(tl == -1)
    groups[alone] = fresh + 1 + np.arange(len(alone))
    return Shots.from_arrays(raw.numpy(), groups=groups, status=status.numpy(), meta={},
                             source=path)

def write(shots: Shots, *, notes: list[str] | None = None) -> str:
    """TopoLinux's text for ``shots`` (the first sensor set).

    It leaves nothing out, so it adds nothing to ``notes``.
    """
    out = ["#"]
    for i in range(len(shots)):
        words = " ".join(f"0x{int(v) & 0xFFFF:04x}" for v in shots.raw[i])
        g = int(shots.groups[i])
        out.append(f"{words} {g - 1 if g > 0 else -2} {int(shots.status[i])}")
    return "\n".join(out) + "\n"
