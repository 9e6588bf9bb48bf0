"""The simple CSV of distoxcal's data sets.

A header ``gx,gy,gz,mx,my,mz,group`` (six more columns ``gx2..mz2`` before ``group`` for a second
sensor set, and an optional ``status`` column, 0 normal or 1 deleted), then one shot a line: raw
signed 16-bit counts and the group.
"""

from __future__ import annotations

import numpy as np

from distoxcal.errors import ParseError
from distoxcal.io._fields import Ints, integer, lines_of
from distoxcal.shots import Shots

__all__ = ["read", "sniff", "write"]

FIRST = ("gx", "gy", "gz", "mx", "my", "mz")
SECOND = ("gx2", "gy2", "gz2", "mx2", "my2", "mz2")
KNOWN = (*FIRST, *SECOND, "group", "status")
LIMIT = 32768


def sniff(text: str) -> bool:
    """Whether the first line is this format's header."""
    head = text.lstrip().split("\n", 1)[0].strip().lower().replace(" ", "")
    return head.startswith("gx,gy,gz,mx,my,mz")


def _int(s: str, path: str, line: int, field: str, limit: int | None = LIMIT) -> int:
    return integer(s, path=path, line=line, field=field, limit=limit)


def read(path: str, text: str) -> Shots:
    """Parse the simple CSV; ``path`` is for messages only."""
    first = next(((k, ln) for k, ln in lines_of(text) if ln.strip()), None)
    if first is None or not sniff(text):
        raise ParseError("the header must start with gx,gy,gz,mx,my,mz", path=path, line=1)
    start = first[0] - 1  # the header's index (its line number is start + 1)
    cols = [c.strip().lower() for c in first[1].split(",")]
    for c in cols:
        if c not in KNOWN:
            raise ParseError(f"unknown column {c!r}", path=path, line=start + 1, field=c, value=c)
    if len(set(cols)) != len(cols):
        raise ParseError("a column appears twice", path=path, line=start + 1)
    two = any(c in cols for c in SECOND)
    if two and not all(c in cols for c in SECOND):
        missing = next(c for c in SECOND if c not in cols)
        raise ParseError(f"second sensor set without column {missing}", path=path,
                         line=start + 1, field=missing)
    if "group" not in cols:
        raise ParseError("no group column", path=path, line=start + 1, field="group")
    idx = {c: i for i, c in enumerate(cols)}
    raw, raw2, groups, status = Ints(6), Ints(6), Ints(), Ints()
    last = start + 1
    for k, ln in lines_of(text):
        last = k
        if k <= start + 1 or not ln.strip() or ln.lstrip().startswith("#"):
            continue
        vals = [v.strip() for v in ln.split(",")]
        if len(vals) != len(cols):
            raise ParseError(f"expected {len(cols)} fields, got {len(vals)}", path=path, line=k)
        raw.add([_int(vals[idx[c]], path, k, c) for c in FIRST])
        if two:
            raw2.add([_int(vals[idx[c]], path, k, c) for c in SECOND])
        groups.add((_int(vals[idx["group"]], path, k, "group", limit=None),))
        if "status" in idx:
            st = _int(vals[idx["status"]], path, k, "status", limit=None)
            if st not in (0, 1):
                raise ParseError("status must be 0 or 1", path=path, line=k, field="status",
                                 value=st)
            status.add((st,))
        else:
            status.add((0,))
    if not len(raw):
        raise ParseError("no shots", path=path, line=last - (text.endswith("\n")))
    return Shots.from_arrays(
        raw.numpy(), groups=groups.numpy(), status=status.numpy(),
        raw2=raw2.numpy() if two else None, meta={}, source=path,
    )

def write(shots: Shots, *, status: bool | None = None, notes: list[str] | None = None) -> str:
    """The simple CSV text of ``shots``.

    A ``status`` column is written when any shot is deleted, or as ``status`` says.
    It leaves nothing out, so it adds nothing to ``notes``.
    """
    with_status = bool(np.any(shots.status)) if status is None else status
    cols = [*FIRST, *(SECOND if shots.raw2 is not None else ()), "group",
            *(("status",) if with_status else ())]
    out = [",".join(cols)]
    for i in range(len(shots)):
        row = [str(int(v)) for v in shots.raw[i]]
        if shots.raw2 is not None:
            row += [str(int(v)) for v in shots.raw2[i]]
        row.append(str(int(shots.groups[i])))
        if with_status:
            row.append(str(int(shots.status[i])))
        out.append(",".join(row))
    return "\n".join(out) + "\n"
