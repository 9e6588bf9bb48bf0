"""What the store's commands share: ``--db``, ``--instrument``, shot numbers, JSON views."""

from __future__ import annotations

import argparse
import re
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

from distoxcal.errors import OptionError
from distoxcal.store import Calibration, Instrument, Store

DB_HELP = ("the store's database file (default: $DISTOXCAL_DB, else calibrations.sqlite in "
           "the user's data folder)")


def add_db(p: argparse.ArgumentParser) -> None:
    """``--db PATH`` after the command too (the global option comes before it)."""
    p.add_argument("--db", metavar="PATH", default=argparse.SUPPRESS, help=DB_HELP)


def add_instrument(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """``--instrument NAME``: which instrument's calibration of that name."""
    p.add_argument("--instrument", metavar="NAME", default=None,
                   help=help or "the instrument, where two have a calibration of that name")


@contextmanager
def open_store(args: argparse.Namespace) -> Iterator[Store]:
    """The store of ``--db`` (or its default), closed afterwards."""
    st = Store(getattr(args, "db", None))
    try:
        yield st
    finally:
        st.close()


_RANGE = re.compile(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?")


def parse_shots(specs: Sequence[str], option: str = "SHOT") -> list[int]:
    """Shot numbers from ``7``, ``3-6`` and ``1,4,9``, in order, without repeats.

    Examples
    --------
    >>> parse_shots(["3-5", "9,1"])
    [3, 4, 5, 9, 1]

    """
    out: list[int] = []
    for spec in specs:
        for part in spec.split(","):
            m = _RANGE.fullmatch(part)
            if not m:
                raise OptionError(option, part, "a shot number, or a range such as 3-6")
            a = int(m.group(1))
            b = int(m.group(2)) if m.group(2) else a
            if b < a:
                raise OptionError(option, part, "a range from low to high")
            out += [s for s in range(a, b + 1) if s not in out]
    return out


def instrument_dict(inst: Instrument, calibrations: int | None = None) -> dict[str, Any]:
    """An instrument as JSON."""
    d: dict[str, Any] = {"name": inst.name, "family": inst.family, "address": inst.address,
                         "firmware": inst.firmware, "comment": inst.comment,
                         "created": inst.created}
    if calibrations is not None:
        d["calibrations"] = calibrations
    return d


def calibration_dict(cal: Calibration) -> dict[str, Any]:
    """A calibration as JSON."""
    return {"name": cal.name, "instrument": cal.instrument, "date": cal.date,
            "comment": cal.comment, "algorithm": cal.algorithm, "sensors": cal.sensors,
            "settings": dict(cal.settings), "origin": cal.origin, "created": cal.created,
            "shots": cal.n_shots, "deleted": cal.n_deleted}


def table(rows: Sequence[Sequence[Any]], header: Sequence[str]) -> str:
    """Rows in aligned columns under a header."""
    cells = [[str(h) for h in header]] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                     for r in cells)
