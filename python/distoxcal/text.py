"""The text the store keeps beside names: comments, firmware, addresses and dates, checked as
they come in (issue 21 item 11).

No control character (ESC, BEL, a newline: what makes a terminal clear its screen, retitle its
window or a listing print a false line) and no invisible or direction-turning format character
(U+202E, U+200B, ...) is stored; zero-width joiners (U+200C, U+200D), which scripts and emoji
need, are kept. A date is a real day, ``YYYY-MM-DD`` (TopoDroid's ``YYYY.MM.DD`` and
``YYYY/MM/DD`` are taken and stored as ISO), or empty for unknown.
"""

from __future__ import annotations

import datetime as _dt
import re
import unicodedata

from distoxcal.errors import OptionError

__all__ = ["INVISIBLE", "check_date", "check_text", "shown", "unsafe"]

INVISIBLE = frozenset("\u061c\u200b\u200e\u200f\u202a\u202b\u202c\u202d\u202e\u2060\u2066"
                      "\u2067\u2068\u2069\ufeff")
"""Format characters refused in names and text: bidirectional controls, zero-width spaces."""
_DATE = re.compile(r"(\d{4})([-./])(\d{1,2})\2(\d{1,2})")


def unsafe(text: str) -> str | None:
    """The first character of ``text`` the store refuses (a control, a lone surrogate, an
    invisible or direction-turning format character), or None."""
    for ch in text:
        if unicodedata.category(ch) in ("Cc", "Cs") or ch in INVISIBLE:
            return ch
    return None


def shown(text: str) -> str:
    r"""``text`` as a terminal may print it: each character :func:`unsafe` finds written as
    its escape (an old store, or a file, may hold one).

    >>> shown("a\x1b[2Jb\u202ec")
    'a\\x1b[2Jb\\u202ec'

    """
    if unsafe(text) is None:
        return text
    return "".join(ch.encode("unicode_escape").decode("ascii") if unsafe(ch) else ch
                   for ch in text)


def check_text(value: str | None, what: str) -> str | None:
    """``value`` (None: none given) if it holds no character :func:`unsafe` finds.

    >>> check_text("Grotta Gigante, 2nd visit", "comment")
    'Grotta Gigante, 2nd visit'

    """
    if value is None:
        return None
    if not isinstance(value, str):
        raise OptionError(what, value, "text")
    ch = unsafe(value)
    if ch is not None:
        raise OptionError(what, value, f"text without control or invisible characters (it "
                                       f"holds U+{ord(ch):04X}: ESC, BEL, tab, newline and "
                                       "U+202E, U+200B are refused)")
    return value


def check_date(value: str | None, what: str = "date") -> str | None:
    """The day of ``value`` as ``YYYY-MM-DD`` ("" stays "": unknown; None: none given).

    >>> check_date("2026.11.21"), check_date(" 2026-1-2 ")
    ('2026-11-21', '2026-01-02')

    """
    if value is None or (isinstance(value, str) and not value.strip()):
        return None if value is None else ""
    m = _DATE.fullmatch(value.strip()) if isinstance(value, str) else None
    try:
        if m is not None:
            return _dt.date(int(m.group(1)), int(m.group(3)), int(m.group(4))).isoformat()
    except ValueError:
        pass
    raise OptionError(what, value, "a day such as 2026-01-02 (a real one), or empty for unknown")
