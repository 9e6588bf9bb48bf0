"""Survey shots for checks: the checks CSV, Survex ``.svx`` data lines, and raw check shots.

- The checks CSV: a header ``from,to,length,azimuth,clino,roll`` (metres and degrees; roll may be
  empty), one shot a line; repeated shots of a leg repeat its stations.
- Survex: ``*data normal`` lines in any order of ``from to tape|length compass|bearing
  clino|gradient`` (the default order is that one), ``*begin``/``*end`` (names are kept as
  written), ``;`` comments, clino ``up``/``down``; other commands are ignored except ``*units``,
  which must be metres and degrees.
- Raw check shots: the simple CSV ``gx,gy,gz,mx,my,mz`` with two more columns ``leg`` (a name) and
  ``back`` (0 forward, 1 backward), taken in calibration mode.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from distoxcal.errors import ParseError
from distoxcal.io._fields import integer
from distoxcal.shots import Shots

if TYPE_CHECKING:
    from distoxcal.io import Source

__all__ = ["RawChecks", "Survey", "read_raw_checks", "read_survey"]


@dataclass(frozen=True)
class Survey:
    """Survey shots: stations, length (m), azimuth and clino (degrees), roll (NaN if none)."""

    from_: tuple[str, ...]
    to: tuple[str, ...]
    length: np.ndarray
    azimuth: np.ndarray
    clino: np.ndarray
    roll: np.ndarray
    source: str


def _num(s: str, path: str, line: int, field: str) -> float:
    try:
        v = float(s)
    except ValueError:
        raise ParseError(f"expected a number, got {s!r}", path=path, line=line, field=field,
                         value=s) from None
    if not np.isfinite(v):
        raise ParseError("not a finite number", path=path, line=line, field=field, value=s)
    return v


def _checks_csv(path: str, text: str) -> Survey:
    lines = text.splitlines()
    head = [c.strip().lower() for c in lines[0].split(",")]
    want = ["from", "to", "length", "azimuth", "clino", "roll"]
    if head[:5] != want[:5] or (len(head) > 5 and head[5] != "roll") or len(head) > 6:
        raise ParseError("the header must be from,to,length,azimuth,clino,roll", path=path,
                         line=1, value=lines[0])
    fr, to, ln, az, cl, ro = [], [], [], [], [], []
    for k, raw in enumerate(lines[1:], start=2):
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        v = [x.strip() for x in raw.split(",")]
        if len(v) not in (5, 6):
            raise ParseError(f"expected 5 or 6 fields, got {len(v)}", path=path, line=k)
        if not v[0] or not v[1]:
            raise ParseError("a station name is empty", path=path, line=k,
                             field="from" if not v[0] else "to")
        fr.append(v[0])
        to.append(v[1])
        length = _num(v[2], path, k, "length")
        if length < 0:
            raise ParseError("a length cannot be negative", path=path, line=k, field="length",
                             value=v[2])
        a = _num(v[3], path, k, "azimuth")
        c = _num(v[4], path, k, "clino")
        if not -90 <= c <= 90:
            raise ParseError("clino must be within -90..90", path=path, line=k, field="clino",
                             value=v[4])
        ln.append(length)
        az.append(a % 360)
        cl.append(c)
        ro.append(_num(v[5], path, k, "roll") if len(v) == 6 and v[5] else np.nan)
    if not fr:
        raise ParseError("no shots", path=path, line=len(lines))
    return Survey(tuple(fr), tuple(to), np.array(ln), np.array(az), np.array(cl), np.array(ro),
                  path)


_ALIASES = {"tape": "length", "length": "length", "compass": "compass", "bearing": "compass",
            "clino": "clino", "gradient": "clino", "from": "from", "to": "to"}


def _survex(path: str, text: str) -> Survey:
    order = ["from", "to", "length", "compass", "clino"]
    prefix: list[str] = []
    fr, to, ln, az, cl = [], [], [], [], []
    for k, raw in enumerate(text.splitlines(), start=1):
        line = raw.split(";", 1)[0].strip()
        if not line:
            continue
        if line.startswith("*"):
            words = line[1:].split()
            cmd = words[0].lower() if words else ""
            if cmd == "data":
                if len(words) < 2 or words[1].lower() != "normal":
                    raise ParseError("only '*data normal' is supported", path=path, line=k,
                                     field="*data", value=line)
                names = [w.lower() for w in words[2:]]
                unknown = [w for w in names if w not in _ALIASES and w != "ignoreall"]
                if unknown:
                    raise ParseError(f"unsupported reading {unknown[0]!r}", path=path, line=k,
                                     field="*data", value=unknown[0])
                order = [_ALIASES.get(w, w) for w in names if w != "ignoreall"]
                if sorted(order) != sorted(["from", "to", "length", "compass", "clino"]):
                    raise ParseError("*data normal needs from, to, tape, compass and clino",
                                     path=path, line=k, field="*data", value=line)
            elif cmd == "begin":
                prefix.append(words[1] if len(words) > 1 else "")
            elif cmd == "end":
                if prefix:
                    prefix.pop()
            elif cmd == "units":
                rest = " ".join(words[1:]).lower()
                if not any(u in rest for u in ("metres", "meters", "metric", "degrees")):
                    raise ParseError("only metres and degrees are supported", path=path,
                                     line=k, field="*units", value=line)
            continue
        v = line.split()
        if len(v) < len(order):
            raise ParseError(f"expected {len(order)} readings, got {len(v)}", path=path, line=k)
        rec = dict(zip(order, v, strict=False))
        pre = ".".join(p for p in prefix if p)
        fr.append(f"{pre}.{rec['from']}" if pre else rec["from"])
        to.append(f"{pre}.{rec['to']}" if pre else rec["to"])
        ln.append(_num(rec["length"], path, k, "tape"))
        c = rec["clino"].lower()
        if c in ("up", "u", "+v"):
            cl.append(90.0)
            az.append(0.0)
            continue
        if c in ("down", "d", "-v"):
            cl.append(-90.0)
            az.append(0.0)
            continue
        clino = _num(rec["clino"], path, k, "clino")
        if not -90 <= clino <= 90:
            raise ParseError("clino must be within -90..90", path=path, line=k, field="clino",
                             value=rec["clino"])
        cl.append(clino)
        az.append(_num(rec["compass"], path, k, "compass") % 360)
    if not fr:
        raise ParseError("no survey legs", path=path, line=1)
    n = len(fr)
    return Survey(tuple(fr), tuple(to), np.array(ln), np.array(az), np.array(cl),
                  np.full(n, np.nan), path)


def _source(source: Source, name: str | None) -> tuple[str, str]:
    """The name for messages and the text of a path, bytes or open file (as :func:`load`)."""
    from distoxcal.io import _bytes, _text

    data, label, _ = _bytes(source, name)
    return label, _text(data, label).replace("\r\n", "\n")


def read_survey(path: Source, *, name: str | None = None) -> Survey:
    """Read survey shots from the checks CSV or a Survex ``.svx`` file (by suffix and content).

    ``path`` may also be bytes or an open file, as for :func:`distoxcal.io.load`, with ``name``
    for messages and the suffix.
    """
    p, text = _source(path, name)
    first = text.lstrip().split("\n", 1)[0].strip().lower()
    if p.lower().endswith(".svx") or (not first.startswith("from,") and "," not in first):
        return _survex(p, text)
    return _checks_csv(p, text)


@dataclass(frozen=True)
class RawChecks:
    """Raw check shots: the shots, and for each its leg name and whether it is a back shot."""

    shots: Shots
    legs: tuple[str, ...]
    back: tuple[bool, ...]


def read_raw_checks(path: Source, *, name: str | None = None) -> RawChecks:
    """Read raw check shots: the simple CSV with columns ``leg`` and ``back``.

    ``path`` may also be bytes or an open file, with ``name`` for messages.
    """
    p, text = _source(path, name)
    lines = text.splitlines()
    if not lines:
        raise ParseError("empty file", path=p, line=1)
    head = [c.strip().lower() for c in lines[0].split(",")]
    need = ["gx", "gy", "gz", "mx", "my", "mz", "leg", "back"]
    missing = [c for c in need if c not in head]
    if missing:
        raise ParseError(f"no column {missing[0]}", path=p, line=1, field=missing[0])
    idx = {c: head.index(c) for c in need}
    raw, legs, back = [], [], []
    for k, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        v = [x.strip() for x in line.split(",")]
        if len(v) != len(head):
            raise ParseError(f"expected {len(head)} fields, got {len(v)}", path=p, line=k)
        row = []
        for c in need[:6]:
            row.append(integer(v[idx[c]], path=p, line=k, field=c))
        if not v[idx["leg"]]:
            raise ParseError("empty leg name", path=p, line=k, field="leg")
        if v[idx["back"]] not in ("0", "1"):
            raise ParseError("back must be 0 or 1", path=p, line=k, field="back",
                             value=v[idx["back"]])
        raw.append(row)
        legs.append(v[idx["leg"]])
        back.append(v[idx["back"]] == "1")
    if not raw:
        raise ParseError("no shots", path=p, line=len(lines))
    return RawChecks(Shots.from_arrays(np.array(raw, dtype=np.int64), source=p), tuple(legs),
                     tuple(back))
