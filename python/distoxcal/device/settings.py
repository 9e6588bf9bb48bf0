"""Host-side settings: time-outs, retries and the points where the sources disagree.

Every point where the protocol documents disagree is a field here, with the documented
default; none of them has been checked against a physical instrument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any

from distoxcal.errors import OptionError

__all__ = ["CAVWAY_MODES", "TRIGGERS", "Settings"]

CAVWAY_MODES = ("toggle", "sexytopo", "cavwayassistant")
"""How to switch a Cavway's calibration mode: TopoDroid's 0x32 toggle (the default), SexyTopo's
0x31 enter / 0x30 quit, or CavwayAssistant's names, 0x30 enter / 0x31 quit."""

TRIGGERS = (0x38, 0x35)
"""Remote-shot opcodes: 0x38 (TopoDroid, SexyTopo, the DistoX-BLE notes) or 0x35 (Heeb's DistoX2
notes, firmware 2.3 on)."""

_SECONDS = ("read_timeout", "write_timeout", "gap", "mode_settle", "reconnect_delay",
            "restore_window")
_COUNTS = {"retries": 1, "reconnect_attempts": 0}


@dataclass(frozen=True)
class Settings:
    """How the host talks to an instrument.

    Attributes
    ----------
    read_timeout : float
        Seconds to wait for the reply to a memory read (TopoDroid: 2).
    write_timeout : float
        Seconds to wait for the echo of a memory write (TopoDroid: 5).
    retries : int
        Tries of a request that got no valid reply before giving up.
    gap : float
        Silence (s) that ends a burst of bytes on a serial link. A burst that is not one whole
        packet (or one packet repeated) is noise or a truncated packet: it is dropped, not
        acknowledged, and the instrument sends the packet again.
    trigger : int
        Remote-shot opcode, 0x38 or 0x35 (see :data:`TRIGGERS`).
    silent_on, silent_off : int
        Silent-mode opcodes; Heeb's 0x33 / 0x32 by default (TopoDroid swaps them).
    cavway_mode : str
        One of :data:`CAVWAY_MODES`; the state is read back after every switch in any case.
    cavway_status : tuple of (address, mask)
        Where a Cavway shows its calibration mode. No source documents it: the DistoX BLE's
        0xC044 bit 0x20 is assumed.
    mode_settle : float
        Seconds to wait after a mode command before reading the state back (TopoDroid waits
        about 0.7 s on BLE).
    reconnect_attempts : int
        Reconnections tried after the link drops, before giving up.
    reconnect_delay : float
        Seconds between reconnection attempts.
    restore_window : float
        After a coefficient write went wrong, how long to keep trying (reconnect, read back,
        write the backup back) until the instrument holds one whole block, old or new.

    """

    read_timeout: float = 2.0
    write_timeout: float = 5.0
    retries: int = 3
    gap: float = 0.05
    trigger: int = 0x38
    silent_on: int = 0x33
    silent_off: int = 0x32
    cavway_mode: str = "toggle"
    cavway_status: tuple[int, int] = (0xC044, 0x20)
    mode_settle: float = 0.7
    reconnect_attempts: int = 5
    reconnect_delay: float = 1.0
    restore_window: float = 30.0

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            number = isinstance(v, (int, float)) and not isinstance(v, bool)
            if f.name in _SECONDS and not (number and math.isfinite(v) and v >= 0):
                raise OptionError(f.name, v, "a non-negative number of seconds")
            if f.name in _COUNTS and not (isinstance(v, int) and number
                                          and v >= _COUNTS[f.name]):
                raise OptionError(f.name, v, "a positive integer" if _COUNTS[f.name]
                                  else "a non-negative integer")
        if self.trigger not in TRIGGERS:
            raise OptionError("trigger", self.trigger, [hex(t) for t in TRIGGERS])
        if self.cavway_mode not in CAVWAY_MODES:
            raise OptionError("cavway_mode", self.cavway_mode, CAVWAY_MODES)
        for name in ("silent_on", "silent_off"):
            if getattr(self, name) not in (0x32, 0x33):
                raise OptionError(name, getattr(self, name), ["0x32", "0x33"])

    def with_(self, **changes: Any) -> Settings:
        """A copy with some fields changed (checked like the constructor)."""
        return replace(self, **changes)
