"""The Cavway X1: the DistoX BLE's framing and block commands, with 64-byte packets.

Two sensor sets; coefficients at 0x9080 and 0x90C0, the cali-info at 0x9040.
"""

from __future__ import annotations

from typing import ClassVar

from distoxcal.device.base import DataMessage
from distoxcal.device.ble import BlockDevice
from distoxcal.device.cavway_packet import (
    CAVWAY_CALIBRATION,
    CAVWAY_PACKET_SIZE,
    CAVWAY_SHOT,
    cavway_ack,
    decode_cavway,
)
from distoxcal.device.family import FAMILIES

__all__ = ["CavwayDevice"]

_MODE_OPCODES = {"sexytopo": (0x31, 0x30), "cavwayassistant": (0x30, 0x31)}


class CavwayDevice(BlockDevice):
    """A Cavway X1.

    How to switch its calibration mode is disputed (``Settings.cavway_mode``): the state is
    read back after every switch, never assumed.
    """

    family = FAMILIES["cavway"]
    DATA_LENGTHS: ClassVar[dict[int, int]] = {CAVWAY_SHOT: CAVWAY_PACKET_SIZE,
                                              CAVWAY_CALIBRATION: CAVWAY_PACKET_SIZE}

    def _data(self, message: bytes) -> DataMessage | None:
        p = decode_cavway(message)
        if p is None:
            return None
        ack = bytes([cavway_ack(p.flags)])
        if p.kind == CAVWAY_SHOT:
            return DataMessage("measurement", p.raw, ack, packet=p)
        return DataMessage("GM", p.raw, ack, g=p.raw1[:3], m=p.raw1[3:], g2=p.raw2[:3],
                           m2=p.raw2[3:], packet=p)

    def status_location(self) -> tuple[int, int]:
        """``settings.cavway_status`` (undocumented; the DistoX BLE's 0xC044 bit 0x20 assumed)."""
        return self.settings.cavway_status

    def _mode_opcode(self, on: bool) -> int:
        if self.settings.cavway_mode == "toggle":
            return 0x32  # TopoDroid's "convert": the instrument flips its own state
        enter, leave = _MODE_OPCODES[self.settings.cavway_mode]
        return enter if on else leave
