"""TopoDroid's calibration CSV export (``calibration.md`` 6.1, 6.2), one or two sensor sets.

Read as TopoDroid's import does, with its bugs fixed: a malformed version or algorithm line is a
clear error instead of a crash, and the second sensor set's line is read at fields 0-5, where
TopoDroid's exporter writes it. The stored result (the ``# error`` and coefficient comment lines)
is kept in ``meta["topodroid:result"]``; TopoDroid itself ignores it.
"""

from __future__ import annotations

import datetime as _dt
import math
from typing import Any

import numpy as np

from distoxcal.errors import OptionError, ParseError
from distoxcal.io._fields import Ints, integer, lines_of
from distoxcal.shots import Shots
from distoxcal.text import check_date, check_text

__all__ = ["read", "sniff", "write"]

LIMIT = 32768
_COEFF_KEYS = {"GB": "bG", "GA": "aG", "MB": "bM", "MA": "aM", "NL": "nL"}


def sniff(text: str) -> bool:
    """Whether the first line is TopoDroid's header."""
    return "TopoDroid" in text.split("\n", 1)[0]


def _version(head: str, path: str) -> int:
    at = head.find("TopoDroid v")
    parts = head[at + 12:].strip().split()[0].split(".") if at >= 0 and head[at + 12:].strip() \
        else []
    try:
        if len(parts) < 3:
            raise ValueError
        return int(parts[0]) * 100000 + int(parts[1]) * 1000 + int(parts[2])
    except ValueError:
        raise ParseError("expected 'created by TopoDroid v X.Y.Z'", path=path, line=1,
                         field="version", value=head) from None


def _header_int(line: str, path: str, k: int, field: str) -> int:
    return integer(line[1:], path=path, line=k, field=field, limit=None)


def _ints(vals: list[str], path: str, k: int, names: tuple[str, ...]) -> list[int]:
    return [integer(v, path=path, line=k, field=name, limit=None if name == "group" else LIMIT)
            for v, name in zip(vals, names, strict=True)]


def _floats(line: str, path: str, k: int, field: str, count: int) -> list[float]:
    vals = line.split()
    try:
        out = [float(v) for v in vals]
    except ValueError:
        raise ParseError("expected numbers", path=path, line=k, field=field, value=line) from None
    if len(out) != count:
        raise ParseError(f"expected {count} numbers", path=path, line=k, field=field, value=line)
    return out


def _result_lines(lines: list[tuple[int, str]], path: str) -> dict[str, Any]:
    """Parse the trailing ``# error ...`` and coefficient comment lines into sets of dicts."""
    sets: list[dict[str, Any]] = []
    cur: dict[str, Any] | None = None
    pending: str | None = None
    rows: list[list[float]] = []
    figures: dict[str, float] = {}
    for k, ln in lines:
        body = ln[1:].strip()
        if body.startswith("error "):
            toks = body.split()
            try:
                figures = {toks[i]: float(toks[i + 1]) for i in range(0, len(toks) - 1, 2)}
            except ValueError:
                raise ParseError("bad figures line", path=path, line=k, field="error",
                                 value=ln) from None
            continue
        key = body[:2]
        if key in _COEFF_KEYS and (len(body) == 2 or body[2] == " "):
            if key == "GB":
                cur = {}
                sets.append(cur)
            if cur is None:
                raise ParseError(f"{key} before GB", path=path, line=k, field=key, value=ln)
            if key in ("GA", "MA"):
                pending, rows = _COEFF_KEYS[key], [_floats(body[2:], path, k, key, 3)]
            else:
                cur[_COEFF_KEYS[key]] = _floats(body[2:], path, k, key, 3)
        elif pending is not None and cur is not None and body:
            rows.append(_floats(body, path, k, pending, 3))
            if len(rows) == 3:
                cur[pending], pending = rows, None
    return {"figures": figures, "sets": sets} if sets or figures else {}


def read(path: str, text: str) -> Shots:
    """Parse a TopoDroid calibration CSV; ``path`` is for messages only."""
    lines = text.split("\n", 9)  # the header's lines (the shots are read one at a time)
    if not lines or not sniff(text):
        raise ParseError("the first line must name TopoDroid", path=path, line=1)
    version = _version(lines[0], path)
    if len(lines) < 6:
        raise ParseError("the header is cut short", path=path, line=len(lines))

    def field(i: int) -> str:
        s = lines[i].rstrip("\r")
        return s[2:] if len(s) >= 3 else ""

    meta: dict[str, Any] = {"name": field(2), "date": field(3), "device": field(4),
                            "comment": field(5), "topodroid:version": version}
    for i, key, check in ((3, "date", check_date), (5, "comment", check_text)):
        try:
            check(meta[key], key)
        except OptionError as e:
            raise ParseError(f"the {key} is refused: expected {e.expected}", path=path,
                             line=i + 1, field=key, value=meta[key]) from None
    k = 6
    algo = 0
    if k < len(lines) and lines[k].startswith("#"):
        algo = _header_int(lines[k], path, k + 1, "algo")
        k += 1
    sensors = 1
    if version > 602078 and k < len(lines) and lines[k].startswith("#"):
        sensors = _header_int(lines[k], path, k + 1, "sensors")
        if sensors not in (1, 2):
            raise ParseError("sensors must be 1 or 2", path=path, line=k + 1, field="sensors",
                             value=sensors)
        k += 1
    if version > 603073 and k < len(lines) and lines[k].startswith("#"):
        k += 1
    meta["topodroid:algo"] = algo
    meta["topodroid:sensors"] = sensors
    raw, raw2, groups, status = Ints(6), Ints(6), Ints(), Ints()
    last = len(lines)
    comments: list[tuple[int, str]] = []
    need_second = False
    names1 = ("gx", "gy", "gz", "mx", "my", "mz", "group")
    names2 = ("gx2", "gy2", "gz2", "mx2", "my2", "mz2")
    for num, whole in lines_of(text):
        last = num
        if num <= k:
            continue
        i, ln = num - 1, whole.rstrip("\r")
        if ln.startswith("#"):
            comments.append((i + 1, ln))
            continue
        if not ln.strip():
            continue
        vals = ln.replace(" ", "").split(",")
        if need_second:
            if len(vals) != 6:
                raise ParseError(f"expected the second sensor set's 6 fields, got {len(vals)}",
                                 path=path, line=i + 1)
            raw2.add(_ints(vals, path, i + 1, names2))
            need_second = False
            continue
        if len(vals) < 8:
            raise ParseError(f"expected at least 8 fields, got {len(vals)}", path=path,
                             line=i + 1)
        v = _ints(vals[1:8], path, i + 1, names1)
        raw.add(v[:6])
        groups.add((v[6],))
        st = 0
        if len(vals) > 12:
            st = 1 if integer(vals[12], path=path, line=i + 1, field="status",
                              limit=None) == 1 else 0
        status.add((st,))
        need_second = sensors == 2
    if need_second:
        raise ParseError("the last shot lacks its second sensor set", path=path, line=last)
    if not len(raw):
        raise ParseError("no data", path=path, line=last)
    result = _result_lines(comments, path)
    if result:
        meta["topodroid:result"] = result
    return Shots.from_arrays(
        raw.numpy(), groups=groups.numpy(), status=status.numpy(),
        raw2=raw2.numpy() if sensors == 2 else None, meta=meta, source=path,
    )


def _coeff_lines(c: Any) -> list[str]:
    def row(v: Any) -> str:
        return " ".join(f"{float(x):.4f}" for x in v)

    return [
        f"# GB {row(c.bG)}",
        f"# GA {row(c.aG[0])}", f"#    {row(c.aG[1])}", f"#    {row(c.aG[2])}",
        f"# MB {row(c.bM)}",
        f"# MA {row(c.aM[0])}", f"#    {row(c.aM[1])}", f"#    {row(c.aM[2])}",
        f"# NL {row(c.nL)}",
    ]


def write(shots: Shots, *, result: Any = None, second: Any = None,
          today: _dt.date | None = None, notes: list[str] | None = None) -> str:
    """TopoDroid's export text of ``shots``.

    The coefficient lines of ``result``, and of ``second`` (the second sensor set's result), are
    written when given: a :class:`~distoxcal.CalibrationResult`, or anything with its
    ``coefficients``, ``figures`` and ``iterations``. It leaves nothing out, so it adds nothing
    to ``notes``.
    """
    from distoxcal._version import __version__

    day = (today or _dt.date.today()).strftime("%Y.%m.%d")
    meta = shots.meta
    algo = meta.get("topodroid:algo", 0)
    if result is not None:
        algo = 2 if result.coefficients.nonlinear else 1
    out = [
        f"# {day} created by distoxcal {__version__} for TopoDroid v 6.5.0",
        "",
        f"# {meta.get('name', 'calibration')}",
        f"# {meta.get('date', day)}",
        f"# {meta.get('device', '00:00:00:00:00:00')}",
        f"# {meta.get('comment', '')}",
        f"# {algo}",
        f"# {shots.sensor_sets}",
        "# index G1x G1y G1z M1x M1y M1z group azimuth clino roll error status"
        " - G2x G2y G2z M2x M2y M2z",
    ]
    ang = shots.uncalibrated()
    errs = np.zeros(len(shots)) if result is None else np.radians(result.figures.shot_errors_deg)
    for i in range(len(shots)):
        g = ", ".join(str(int(x)) for x in shots.raw[i])
        e = 0.0 if math.isnan(errs[i]) else float(errs[i])
        out.append(f"{i + 1}, {g}, {int(shots.groups[i])}, {ang[i, 0]:.2f}, {ang[i, 1]:.2f}, "
                   f"{ang[i, 2]:.2f}, {e:.4f}, {int(shots.status[i])}")
        if shots.raw2 is not None:
            out.append(", ".join(str(int(x)) for x in shots.raw2[i]))
    if result is not None:
        f = result.figures
        d = f.delta_deg if f.delta_deg is not None else 0.0
        s = f.delta_stddev_deg if f.delta_stddev_deg is not None else 0.0
        out.append(f"# error {d:.2f} stddev {s:.2f} max {f.max_error_deg:.2f} "
                   f"delta {f.delta_bh:.2f} iter {result.iterations}")
        out += _coeff_lines(result.coefficients)
        if second is not None:
            out += _coeff_lines(second.coefficients)
    return "\n".join(out) + "\n"
