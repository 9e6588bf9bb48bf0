"""Notices of what a long call is waiting for, to whoever listens (the command line prints them).

A notice is not a warning: nothing is wrong, the caver is only told why nothing seems to happen
(the store waits for another process's write). The store calls :func:`tell`; a front end adds a
listener to :data:`listeners` for as long as it runs a command. This module imports nothing.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["listeners", "tell"]

listeners: list[Callable[[str], None]] = []
"""Called with each notice, in words."""


def tell(message: str) -> None:
    """Hand a notice to every listener (none: it is dropped)."""
    for listener in list(listeners):
        listener(message)
