"""What the store's commands share: ``--db``, ``--instrument``, shot numbers, tables."""

from __future__ import annotations

import argparse
import bisect
import re
import sys
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import TYPE_CHECKING, Any

from distoxcal.cli.options import DB_HELP
from distoxcal.errors import OptionError

if TYPE_CHECKING:
    from distoxcal.store import Store



def add_db(p: argparse.ArgumentParser) -> None:
    """``--db PATH`` after the command too (the global option comes before it)."""
    p.add_argument("--db", metavar="PATH", default=argparse.SUPPRESS, help=DB_HELP)


def add_instrument(p: argparse.ArgumentParser, help: str | None = None) -> None:
    """``--instrument NAME``: which instrument's calibration of that name."""
    p.add_argument("--instrument", metavar="NAME", default=None,
                   help=help or "the instrument, where two have a calibration of that name")


def new_store_note(st: Store) -> None:
    """Say so when a command made a new, empty store (a mistyped --db shows here)."""
    if st.created:
        sys.stderr.write(f"note: a new, empty store: {st.path}\n")


@contextmanager
def open_store(args: argparse.Namespace) -> Iterator[Store]:
    """The store of ``--db`` (or its default), closed afterwards."""
    from distoxcal.store import Store

    st = Store(getattr(args, "db", None))
    new_store_note(st)
    try:
        yield st
    finally:
        st.close()


_RANGE = re.compile(r"\s*(\d{1,18})\s*(?:-\s*(\d{1,18})\s*)?")


def parse_shots(specs: Sequence[str], option: str = "SHOT", *,
                existing: Sequence[int] | None = None) -> list[int]:
    """Shot numbers from ``7``, ``3-6`` and ``1,4,9``, in order, without repeats.

    With ``existing`` (the calibration's shot numbers), a range gives the shots in it that
    exist, however wide it is, and a single number is kept as given (the store says when it
    does not exist); without, a range of more than :data:`MAX_RANGE` numbers is refused.

    Examples
    --------
    >>> parse_shots(["3-5", "9,1"])
    [3, 4, 5, 9, 1]
    >>> parse_shots(["1-99999999999"], existing=[2, 5, 8])
    [2, 5, 8]

    """
    have = None if existing is None else sorted({int(s) for s in existing})
    out: dict[int, None] = {}
    for spec in specs:
        for part in spec.split(","):
            m = _RANGE.fullmatch(part)
            if not m:
                raise OptionError(option, part, "a shot number, or a range such as 3-6")
            a = int(m.group(1))
            if m.group(2) is None:
                out[a] = None
                continue
            b = int(m.group(2))
            if b < a:
                raise OptionError(option, part, "a range from low to high")
            if have is not None:
                out.update(dict.fromkeys(have[bisect.bisect_left(have, a):
                                              bisect.bisect_right(have, b)]))
            elif b - a >= MAX_RANGE:
                raise OptionError(option, part, f"a range of at most {MAX_RANGE} shots")
            else:
                out.update(dict.fromkeys(range(a, b + 1)))
    return list(out)


MAX_RANGE = 100_000
"""The widest range :func:`parse_shots` spells out when it does not know the shots."""


def table(rows: Sequence[Sequence[Any]], header: Sequence[str]) -> str:
    """Rows in aligned columns under a header."""
    cells = [[str(h) for h in header]] + [["" if c is None else str(c) for c in r] for r in rows]
    widths = [max(len(r[k]) for r in cells) for k in range(len(header))]
    return "\n".join("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)).rstrip()
                     for r in cells)
