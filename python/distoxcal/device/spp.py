"""The Bluetooth SPP protocol of the DistoX A3 and X310: 8-byte packets, 4-byte memory access.

Read ``38 lo hi``, reply ``38 lo hi d0 d1 d2 d3 x``; write ``39 lo hi d0 d1 d2 d3``, echoed as a
read reply whose address *and* data are checked (TopoDroid checks the address only). A stream
carries no framing: a burst (bytes up to a silence) must be one packet, or one packet repeated;
anything else is noise or a truncated packet and is dropped unacknowledged, so the instrument
sends it again.
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from distoxcal.device.base import DataMessage, Device
from distoxcal.device.errors import EchoMismatchError
from distoxcal.device.packets import (
    PACKET_SIZE,
    CalibrationPacket,
    MeasurementPacket,
    MemoryReply,
    VectorPacket,
    ack_byte,
    decode_packet,
    is_plausible,
)

__all__ = ["SppDevice"]

READ = 0x38
"""Memory read opcode (``38 lo hi``)."""
WRITE = 0x39
"""Memory write opcode (``39 lo hi d0 d1 d2 d3``)."""


class SppDevice(Device):
    """Shared part of the DistoX A3 and X310."""

    def _split(self, burst: bytes) -> list[bytes] | None:
        """One packet, or the same packet several times (an instrument that repeats itself)."""
        if not burst or len(burst) % PACKET_SIZE:
            return None
        first = burst[:PACKET_SIZE]
        chunks = [burst[i:i + PACKET_SIZE] for i in range(0, len(burst), PACKET_SIZE)]
        if any(c != first for c in chunks) or not is_plausible(first):
            return None
        return chunks

    def _data(self, message: bytes) -> DataMessage | None:
        p = decode_packet(message)
        ack = bytes([ack_byte(message[0])])
        if isinstance(p, CalibrationPacket):
            if p.kind == "G":
                return DataMessage("G", p.raw, ack, g=p.values, number=p.number, packet=p)
            return DataMessage("M", p.raw, ack, m=p.values, number=p.number, packet=p)
        if isinstance(p, MeasurementPacket):
            return DataMessage("measurement", p.raw, ack, packet=p)
        if isinstance(p, VectorPacket):
            return DataMessage("vector", p.raw, ack, packet=p)
        return None

    def _reply_to(self, address: int) -> Callable[[bytes], bytes | None]:
        def match(m: bytes) -> bytes | None:
            p = decode_packet(m[:PACKET_SIZE])
            return p.data if isinstance(p, MemoryReply) and p.address == address else None

        return match

    def read_memory(self, address: int, length: int) -> bytes:
        """Read 4 bytes at a time with ``38 lo hi``."""
        self._check_address(address, length)
        out = bytearray()
        for a in range(address, address + length, 4):
            out += self.request(struct.pack("<BH", READ, a), self._reply_to(a),
                                timeout=self.settings.read_timeout, what=f"read 0x{a:04X}")
        return bytes(out[:length])

    def write_memory(self, address: int, data: bytes) -> None:
        """Write 4 bytes at a time with ``39 lo hi d0..d3`` and check each echo."""
        self._check_address(address, len(data))
        if len(data) % 4:
            raise ValueError("SPP writes whole 4-byte words")
        for i in range(0, len(data), 4):
            a, chunk = address + i, bytes(data[i:i + 4])
            echo: bytes = self.request(struct.pack("<BH4s", WRITE, a, chunk),
                                       self._reply_to(a),
                                       timeout=self.settings.write_timeout,
                                       what=f"write 0x{a:04X}")
            if echo != chunk:
                raise EchoMismatchError(a, chunk, echo)
