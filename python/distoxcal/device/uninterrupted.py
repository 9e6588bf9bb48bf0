"""Ctrl-C held off while an instrument's coefficients are written.

A coefficient write is many memory writes, then a read-back, then (on a mismatch) the restore
of the backup. Interrupted in between, the instrument would hold part of one block and part of
another. So from the first memory write to the end of the read-back or the restore, SIGINT
is held: the first Ctrl-C is told (a :class:`~distoxcal.errors.DistoxcalWarning`, which the
command line prints) and the write goes on to its end. Nothing else is held, and the handler
before is put back after.

Only the main thread receives SIGINT in Python, and only there can a handler be set: in any
other thread (the workbench's) the section runs as it is.
"""

from __future__ import annotations

import signal
import threading
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from types import FrameType

from distoxcal.errors import DistoxcalWarning

__all__ = ["HELD_NOTE", "interrupts_held"]

HELD_NOTE = ("Ctrl-C while the coefficients are being written: the write goes on to its "
             "read-back (and restore), so that the instrument never holds part of a block")
"""What the first Ctrl-C held off is told."""


@contextmanager
def interrupts_held() -> Iterator[None]:
    """Hold SIGINT off for the ``with`` block (told once, with :data:`HELD_NOTE`)."""
    held: list[int] = []
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.getsignal(signal.SIGINT)

    def hold(signum: int, _frame: FrameType | None) -> None:
        if not held:
            warnings.warn(HELD_NOTE, DistoxcalWarning, stacklevel=2)
        held.append(signum)

    signal.signal(signal.SIGINT, hold)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)
