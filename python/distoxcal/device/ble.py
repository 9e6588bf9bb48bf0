"""The DistoX BLE: framed writes, 17-byte data notifications, 0x3D/0x3E block memory access."""

from __future__ import annotations

import struct
from collections.abc import Callable
from typing import ClassVar

from distoxcal.device.base import DataMessage, Device
from distoxcal.device.errors import EchoMismatchError
from distoxcal.device.family import FAMILIES
from distoxcal.device.framing import BLOCK_READ, BLOCK_WRITE, MAX_BLOCK, frame, split_messages
from distoxcal.device.packets import (
    TYPE_G,
    TYPE_M,
    TYPE_MEASUREMENT,
    TYPE_VECTOR,
    CalibrationPacket,
    ack_byte,
    decode_packet,
)

__all__ = ["BlockDevice", "DistoxBleDevice"]

DATA_SHOT = 0x01
"""Notification id of a survey shot (measurement + vector packets)."""
DATA_CALIBRATION = 0x02
"""Notification id of a calibration shot (G + M packets)."""
NOTIFICATION_SIZE = 17
"""Bytes in a data notification."""


class BlockDevice(Device):
    """Shared part of the BLE families: framing and the 0x3D/0x3E block commands."""

    DATA_LENGTHS: ClassVar[dict[int, int]] = {}

    def _frame(self, payload: bytes) -> bytes:
        return frame(payload)

    def _split(self, burst: bytes) -> list[bytes] | None:
        msgs = split_messages(burst, self.DATA_LENGTHS)
        if msgs is None or not all(self._valid(m) for m in msgs):
            return None
        return msgs

    def _valid(self, m: bytes) -> bool:
        return True

    @staticmethod
    def _block_reply(opcode: int, address: int, n: int) -> Callable[[bytes], bytes | None]:
        def match(m: bytes) -> bytes | None:
            if len(m) >= 4 + n and m[0] == opcode and m[1] | m[2] << 8 == address and m[3] == n:
                return m[4:4 + n]
            return None

        return match

    def read_memory(self, address: int, length: int) -> bytes:
        """Read with ``3D lo hi n``, n a multiple of 4, at most 124 a request."""
        self._check_address(address, length)
        out = bytearray()
        a, end = address, address + length
        while a < end:
            n = min(MAX_BLOCK, -(-(end - a) // 4) * 4)
            out += self.request(struct.pack("<BHB", BLOCK_READ, a, n),
                                self._block_reply(BLOCK_READ, a, n),
                                timeout=self.settings.read_timeout, what=f"read 0x{a:04X}+{n}")
            a += n
        return bytes(out[:length])

    def write_memory(self, address: int, data: bytes) -> None:
        """Write with ``3E lo hi n data`` (one request for up to 124 bytes); check the echo."""
        self._check_address(address, len(data))
        if len(data) % 4:
            raise ValueError("block writes take a multiple of 4 bytes")
        for i in range(0, len(data), MAX_BLOCK):
            a, chunk = address + i, bytes(data[i:i + MAX_BLOCK])
            n = len(chunk)
            echo: bytes = self.request(struct.pack("<BHB", BLOCK_WRITE, a, n) + chunk,
                                       self._block_reply(BLOCK_WRITE, a, n),
                                       timeout=self.settings.write_timeout,
                                       what=f"write 0x{a:04X}+{n}")
            if echo != chunk:
                raise EchoMismatchError(a, chunk, echo)

    def trigger(self) -> None:
        """Take a shot (0x38; unambiguous, since every write is framed)."""
        self.send(b"\x38")


class DistoxBleDevice(BlockDevice):
    """A DistoX BLE."""

    family = FAMILIES["ble"]
    DATA_LENGTHS: ClassVar[dict[int, int]] = {DATA_SHOT: NOTIFICATION_SIZE,
                                              DATA_CALIBRATION: NOTIFICATION_SIZE}

    def _valid(self, m: bytes) -> bool:
        if m[0] == DATA_CALIBRATION:
            return m[1] & 0x3F == TYPE_G and m[9] & 0x3F == TYPE_M
        if m[0] == DATA_SHOT:
            return m[1] & 0x3F == TYPE_MEASUREMENT and m[9] & 0x3F == TYPE_VECTOR
        return True

    def _data(self, message: bytes) -> DataMessage | None:
        if message[0] not in (DATA_SHOT, DATA_CALIBRATION):
            return None
        first, second = decode_packet(message[1:9]), decode_packet(message[9:17])
        ack = bytes([ack_byte(message[1])])
        if message[0] == DATA_SHOT:
            return DataMessage("measurement", message, ack, packet=(first, second))
        if not (isinstance(first, CalibrationPacket) and isinstance(second, CalibrationPacket)):
            return None
        return DataMessage("GM", message, ack, g=first.values, m=second.values,
                           number=first.number, packet=(first, second))

    def status_location(self) -> tuple[int, int]:
        """0xC044, bit 0x20."""
        return 0xC044, 0x20
