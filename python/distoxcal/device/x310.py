"""The DistoX2 (X310): SPP, 8-byte packets, status word by firmware, non-linear from FW 2.3."""

from __future__ import annotations

import time

from distoxcal.device.errors import UnsupportedError
from distoxcal.device.family import FAMILIES, Version
from distoxcal.device.spp import SppDevice

__all__ = ["X310Device", "status_address"]

CALIBRATION_BIT = 0x20
"""Calibration-mode bit of the status word's first byte."""
FALLBACK_STATUS = 0xC044
"""Status address for a firmware minor outside TopoDroid's table (malc0's address)."""
FEATURES_SINCE: Version = FAMILIES["x310"].remote_shot_since or Version(0, 0)
"""Laser and remote shot come with this firmware (the registry's, 2.3)."""


def status_address(firmware: Version) -> int:
    """The status word's address for a firmware, by TopoDroid's table; 0xC044 outside it.

    Minor 0-2: 0xC006; 3: 0xC034; 4-6: 0xC044.

    >>> [hex(status_address(Version(2, m))) for m in (1, 3, 9)]
    ['0xc006', '0xc034', '0xc044']
    """
    if firmware.minor <= 2:
        return 0xC006
    if firmware.minor == 3:
        return 0xC034
    return 0xC044 if firmware.minor <= 6 else FALLBACK_STATUS


class X310Device(SppDevice):
    """A DistoX2 (X310)."""

    family = FAMILIES["x310"]

    def status_location(self) -> tuple[int, int]:
        """The status word (address by firmware minor), bit 0x20."""
        return status_address(self.firmware()), CALIBRATION_BIT

    def _require(self, what: str) -> None:
        fw = self.firmware()
        if fw < FEATURES_SINCE:
            raise UnsupportedError(
                "x310", f"{what} needs firmware {FEATURES_SINCE.short} or later, this is {fw}")

    def trigger(self) -> None:
        """Take a shot: ``settings.trigger`` (0x38 TopoDroid's, 0x35 Heeb's), FW 2.3 on.

        A lone 0x38 differs from a memory read ``38 lo hi`` only by its length, so nothing else
        is sent for a moment after it.
        """
        self._require("a remote shot")
        self.send(bytes([self.settings.trigger]))
        time.sleep(2 * self.settings.gap)

    def laser(self, on: bool) -> None:
        """Laser on (0x36) or off (0x37), FW 2.3 on."""
        self._require("the remote laser")
        super().laser(on)
