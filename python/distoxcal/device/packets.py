"""The 8-byte packets of the DistoX A3 and X310 (also inside DistoX BLE notifications).

Byte 0 holds the sequence bit (0x80) and the type (``byte0 & 0x3F``: 1 measurement, 2 G, 3 M,
4 vector); a memory reply starts with 0x38. Raw 16-bit words decode with TopoDroid's rule
(:func:`distoxcal.shots.decode_words`). The facts are Heeb's and TopoDroid's, where they agree.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from distoxcal.shots import decode_words

__all__ = [
    "ACK",
    "PACKET_SIZE",
    "REPLY",
    "TYPE_G",
    "TYPE_M",
    "TYPE_MEASUREMENT",
    "TYPE_VECTOR",
    "CalibrationPacket",
    "MeasurementPacket",
    "MemoryReply",
    "VectorPacket",
    "ack_byte",
    "decode_packet",
    "decode_words",
    "encode_calibration",
    "encode_measurement",
    "encode_reply",
    "encode_vector",
    "is_plausible",
]

PACKET_SIZE = 8
"""Bytes in a DistoX data packet or memory reply."""
TYPE_MEASUREMENT = 0x01
"""Type of a measurement packet (distance, azimuth, clino)."""
TYPE_G = 0x02
"""Type of a G (accelerometer) calibration packet."""
TYPE_M = 0x03
"""Type of an M (magnetometer) calibration packet."""
TYPE_VECTOR = 0x04
"""Type of a vector packet (|G|, |M|, dip, roll low byte; DistoX2 and BLE)."""
REPLY = 0x38
"""First byte of a memory reply (and of a memory-write echo)."""
ACK = 0x55
"""The acknowledgement, or'ed with the acknowledged packet's sequence bit."""
SEQUENCE_BIT = 0x80
"""The sequence bit of byte 0."""


def ack_byte(first: int) -> int:
    """The acknowledgement of a packet whose first byte is ``first``: ``(first & 0x80) | 0x55``.

    >>> hex(ack_byte(0x82)), hex(ack_byte(0x03))
    ('0xd5', '0x55')
    """
    return (first & SEQUENCE_BIT) | ACK


@dataclass(frozen=True)
class CalibrationPacket:
    """A G or M calibration packet: three raw counts, and DistoX2's measurement number."""

    kind: str
    """``"G"`` or ``"M"``."""
    values: tuple[int, int, int]
    number: int
    """Byte 7: the calibration measurement number on a DistoX2, 0 on a DistoX A3."""
    raw: bytes


@dataclass(frozen=True)
class MeasurementPacket:
    """A survey shot: distance in metres, azimuth and clino in degrees, roll high byte."""

    distance_m: float
    azimuth_deg: float
    clino_deg: float
    roll_high: int
    raw: bytes


@dataclass(frozen=True)
class VectorPacket:
    """DistoX2's vector packet: |G| and |M| (comparable only with each other), dip, roll."""

    g_magnitude: int
    m_magnitude: int
    dip_deg: float
    roll_low: int
    backsight: bool
    raw: bytes


@dataclass(frozen=True)
class MemoryReply:
    """A memory reply ``38 lo hi d0 d1 d2 d3 x``: the address and the 4 data bytes."""

    address: int
    data: bytes


Packet = CalibrationPacket | MeasurementPacket | VectorPacket | MemoryReply
"""Any decoded 8-byte packet."""


def is_plausible(p: bytes) -> bool:
    """Whether 8 bytes can be a packet: a known type, or a memory reply."""
    return len(p) == PACKET_SIZE and (p[0] == REPLY or p[0] & 0x3F in (1, 2, 3, 4))


def _signed(w: int) -> int:
    return w - 65536 if w > 32767 else w


def decode_packet(p: bytes) -> Packet | None:
    """Decode one 8-byte packet; None if it is not one.

    Calibration words use TopoDroid's sign rule; a type is ``byte0 & 0x3F``, so a calibration
    packet with bit 6 set is still G or M.

    >>> decode_packet(bytes.fromhex("820a00f6ff0080 07".replace(" ", "")))
    CalibrationPacket(kind='G', values=(10, -10, 32768), number=7, raw=b'...')
    """
    if not is_plausible(p):
        return None
    p = bytes(p)
    if p[0] == REPLY:
        return MemoryReply(p[1] | p[2] << 8, p[3:7])
    kind = p[0] & 0x3F
    w = struct.unpack_from("<3H", p, 1)
    if kind in (TYPE_G, TYPE_M):
        x, y, z = decode_words(p[1:7])
        return CalibrationPacket("G" if kind == TYPE_G else "M", (x, y, z), p[7], p)
    if kind == TYPE_MEASUREMENT:
        d = (65536 if p[0] & 0x40 else 0) + w[0]
        if d > 100000:  # DistoX2: cm resolution above 100 m
            d = (d - 90000) * 10
        return MeasurementPacket(d / 1000.0, w[1] * 360.0 / 65536.0,
                                 _signed(w[2]) * 90.0 / 16384.0, p[7], p)
    return VectorPacket(w[0], w[1], _signed(w[2]) * 90.0 / 16384.0, p[7], bool(p[0] & 0x40), p)


def _word(v: int) -> int:
    if not -32768 <= v <= 65535:
        raise ValueError(f"{v} does not fit a 16-bit word")
    return v & 0xFFFF


def encode_calibration(kind: str, values: tuple[int, int, int] | list[int], *, seq: int,
                       number: int = 0) -> bytes:
    """A G (``kind="G"``) or M packet with sequence bit ``seq`` (0 or 0x80).

    >>> encode_calibration("M", (1, -1, 2), seq=0x80, number=3).hex()
    '830100ffff020003'
    """
    t = TYPE_G if kind == "G" else TYPE_M
    x, y, z = (_word(int(v)) for v in values)
    return struct.pack("<B3HB", (seq & SEQUENCE_BIT) | t, x, y, z, number & 0xFF)


def encode_measurement(distance_m: float, azimuth_deg: float, clino_deg: float, *, seq: int,
                       roll_high: int = 0) -> bytes:
    """A measurement packet (millimetre resolution up to 131 m)."""
    d = round(distance_m * 1000)
    hi = 0x40 if d >= 65536 else 0
    az = round(azimuth_deg % 360.0 * 65536 / 360.0) & 0xFFFF
    cl = round(clino_deg * 16384 / 90.0) & 0xFFFF
    return struct.pack("<B3HB", (seq & SEQUENCE_BIT) | hi | TYPE_MEASUREMENT, d & 0xFFFF, az, cl,
                       roll_high & 0xFF)


def encode_vector(g_magnitude: int, m_magnitude: int, dip_deg: float, *, seq: int,
                  roll_low: int = 0, backsight: bool = False) -> bytes:
    """A vector packet."""
    dip = round(dip_deg * 16384 / 90.0) & 0xFFFF
    return struct.pack("<B3HB", (seq & SEQUENCE_BIT) | (0x40 if backsight else 0) | TYPE_VECTOR,
                       g_magnitude & 0xFFFF, m_magnitude & 0xFFFF, dip, roll_low & 0xFF)


def encode_reply(address: int, data: bytes) -> bytes:
    """A memory reply ``38 lo hi d0 d1 d2 d3 00``."""
    return struct.pack("<BH4sB", REPLY, address, bytes(data[:4]).ljust(4, b"\0"), 0)
