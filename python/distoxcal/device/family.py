"""The families the device layer talks to: those of :mod:`distoxcal.instruments` with a link.

No fact about a family is defined here; :mod:`distoxcal.instruments` holds them all.
"""

from __future__ import annotations

from distoxcal.errors import OptionError
from distoxcal.instruments import FAMILIES as _ALL
from distoxcal.instruments import Family, Version, family

__all__ = ["FAMILIES", "Family", "Version", "get_family"]

FAMILIES: dict[str, Family] = {k: f for k, f in _ALL.items() if f.talks}
"""The families distoxcal can talk to, by canonical key."""


def get_family(name: str | Family) -> Family:
    """The talking family called ``name`` (key or alias); raises :class:`OptionError`."""
    f = family(name)
    if f.key not in FAMILIES:
        raise OptionError("family", name, list(FAMILIES))
    return f
