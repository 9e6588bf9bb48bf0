"""The DistoX A3 (DistoX1): SPP, 8-byte packets, mode byte at 0x8000, 48 linear bytes."""

from __future__ import annotations

from distoxcal.device.errors import UnsupportedError
from distoxcal.device.family import FAMILIES
from distoxcal.device.spp import SppDevice

__all__ = ["A3Device"]

MODE_ADDRESS = 0x8000
"""The mode byte: bit 3 is calibration mode."""
CALIBRATION_BIT = 0x08
"""Calibration-mode bit of the mode byte."""


class A3Device(SppDevice):
    """A DistoX A3. Its coefficients end at 0x803F: it is only ever given the 48 linear bytes."""

    family = FAMILIES["a3"]

    def status_location(self) -> tuple[int, int]:
        """The mode byte at 0x8000, bit 0x08."""
        return MODE_ADDRESS, CALIBRATION_BIT

    def trigger(self) -> None:
        """The A3 has no remote shot."""
        raise UnsupportedError("a3", "the DistoX A3 has no remote shot command")

    def laser(self, on: bool) -> None:
        """The A3 has no remote laser command."""
        raise UnsupportedError("a3", "the DistoX A3 has no remote laser command")

    def power_off(self) -> None:
        """The A3 has no remote power-off command."""
        raise UnsupportedError("a3", "the DistoX A3 has no remote power-off command")
