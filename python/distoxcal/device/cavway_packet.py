"""The Cavway X1's 64-byte packets, as TopoDroid reads them.

Byte 0 is 0x01 (shot) or 0x02 (calibration); byte 1 holds flags, with the sequence bit 0x80;
bytes 17-20 the time in seconds; bytes 21-44 twelve raw 16-bit words, G1 M1 G2 M2 (x y z each);
bytes 45-53 error bytes. The acknowledgement is ``(byte1 | 0x55) & 0xFF``.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from distoxcal.device.packets import decode_words

__all__ = ["CAVWAY_CALIBRATION", "CAVWAY_PACKET_SIZE", "CAVWAY_SHOT", "CavwayPacket",
           "cavway_ack", "decode_cavway", "encode_cavway"]

CAVWAY_PACKET_SIZE = 64
"""Bytes in a Cavway data packet."""
CAVWAY_SHOT = 0x01
"""Byte 0 of a survey shot."""
CAVWAY_CALIBRATION = 0x02
"""Byte 0 of a calibration packet."""


@dataclass(frozen=True)
class CavwayPacket:
    """A Cavway packet: kind, flags, time, and the raw counts of both sensor sets."""

    kind: int
    flags: int
    time: int
    raw1: tuple[int, int, int, int, int, int]
    raw2: tuple[int, int, int, int, int, int]
    errors: bytes
    raw: bytes


def cavway_ack(flags: int) -> int:
    """The acknowledgement of a packet with flags ``flags`` (byte 1).

    >>> hex(cavway_ack(0x80)), hex(cavway_ack(0x00))
    ('0xd5', '0x55')
    """
    return (flags | 0x55) & 0xFF


def decode_cavway(p: bytes) -> CavwayPacket | None:
    """Decode a 64-byte packet; None if it is not one."""
    if len(p) != CAVWAY_PACKET_SIZE or p[0] not in (CAVWAY_SHOT, CAVWAY_CALIBRATION):
        return None
    w = decode_words(bytes(p[21:45]))
    (t,) = struct.unpack_from("<I", p, 17)
    return CavwayPacket(p[0], p[1], t, (w[0], w[1], w[2], w[3], w[4], w[5]),
                        (w[6], w[7], w[8], w[9], w[10], w[11]), bytes(p[45:54]), bytes(p))


def encode_cavway(raw1: tuple[int, ...] | list[int], raw2: tuple[int, ...] | list[int], *,
                  seq: int, time: int = 0, kind: int = CAVWAY_CALIBRATION) -> bytes:
    """A packet as the instrument sends it (sequence bit ``seq`` in byte 1)."""
    words = [int(v) & 0xFFFF for v in (*raw1, *raw2)]
    if len(words) != 12:
        raise ValueError("a Cavway packet carries 6 + 6 raw counts")
    body = bytearray(CAVWAY_PACKET_SIZE)
    body[0] = kind
    body[1] = seq & 0x80
    struct.pack_into("<I12H", body, 17, time & 0xFFFFFFFF, *words)
    return bytes(body)
