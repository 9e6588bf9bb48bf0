"""DistoX BLE and Cavway X1 messages: the host's framing and the instrument's notifications.

Every host-to-instrument write is framed as ASCII ``data:``, a length byte, the payload and CR LF
(the DistoX-BLE protocol document; TopoDroid's description lists the payloads alone).
Notifications come unframed: a 17-byte data notification (id, then the G and
M 8-byte packets), a 64-byte Cavway packet, or a memory reply ``3D lo hi n data`` / write echo
``3E lo hi n data``.
"""

from __future__ import annotations

__all__ = [
    "BLOCK_READ",
    "BLOCK_WRITE",
    "MAX_BLOCK",
    "NOTIFY_UUID",
    "PREFIX",
    "SERVICE_UUID",
    "WRITE_UUID",
    "frame",
    "split_messages",
    "unframe",
]

SERVICE_UUID = "6e400001-b5a3-f393-e0a9-e50e24dcca9e"
"""The Nordic-UART-style service of the DistoX BLE and the Cavway X1."""
WRITE_UUID = "6e400002-b5a3-f393-e0a9-e50e24dcca9e"
"""The characteristic the host writes to."""
NOTIFY_UUID = "6e400003-b5a3-f393-e0a9-e50e24dcca9e"
"""The characteristic the instrument notifies on."""
PREFIX = b"data:"
"""The ASCII prefix of every framed write."""
BLOCK_READ = 0x3D
"""Block read ``3D lo hi n``; the reply is ``3D lo hi n`` and n bytes."""
BLOCK_WRITE = 0x3E
"""Block write ``3E lo hi n data``; the echo repeats it."""
MAX_BLOCK = 124
"""Largest block of one read or write (a multiple of 4)."""


def frame(payload: bytes) -> bytes:
    r"""Frame a payload for writing to the instrument.

    >>> frame(b"\x31")
    b'data:\x011\r\n'
    """
    if not 0 < len(payload) < 256:
        raise ValueError(f"a framed payload has 1 to 255 bytes, not {len(payload)}")
    return PREFIX + bytes([len(payload)]) + bytes(payload) + b"\r\n"


def unframe(buf: bytearray) -> list[bytes]:
    r"""Take every complete frame out of ``buf`` (the instrument's side) and return the payloads.

    Bytes before a prefix, and a frame without its CR LF, are dropped; an incomplete frame at the
    end stays in ``buf`` for the next call.

    >>> b = bytearray(b"junk" + frame(b"\x30") + b"data:\x02")
    >>> unframe(b), bytes(b)
    ([b'0'], b'data:\x02')
    """
    out: list[bytes] = []
    while True:
        i = buf.find(PREFIX)
        if i < 0:
            # keep a tail that may be the start of a prefix
            keep = next((k for k in range(min(len(PREFIX) - 1, len(buf)), 0, -1)
                         if buf.endswith(PREFIX[:k])), 0)
            del buf[:len(buf) - keep]
            return out
        del buf[:i]
        if len(buf) < len(PREFIX) + 1:
            return out
        n = buf[len(PREFIX)]
        end = len(PREFIX) + 1 + n
        if len(buf) < end + 2:
            return out
        if n and buf[end:end + 2] == b"\r\n":
            out.append(bytes(buf[len(PREFIX) + 1:end]))
            del buf[:end + 2]
        else:
            del buf[:1]  # not a frame after all: look for the next prefix


def split_messages(burst: bytes, data_lengths: dict[int, int]) -> list[bytes] | None:
    r"""Split a burst of notification bytes into messages, by their first byte.

    ``data_lengths`` maps the first byte of a data message to its length (``{1: 17, 2: 17}`` for
    the DistoX BLE, ``{1: 64, 2: 64}`` for the Cavway); memory replies (0x3D, 0x3E) carry their
    length. Returns None when the burst is not whole messages (noise, a lost byte).

    >>> split_messages(bytes([0x3D, 0x10, 0x80, 4, 1, 2, 3, 4]), {2: 17})
    [b'=\x10\x80\x04\x01\x02\x03\x04']
    >>> split_messages(b"\x02abc", {2: 17}) is None
    True
    """
    out: list[bytes] = []
    i = 0
    while i < len(burst):
        first = burst[i]
        if first in (BLOCK_READ, BLOCK_WRITE):
            if i + 4 > len(burst):
                return None
            n = 4 + burst[i + 3]
        elif first in data_lengths:
            n = data_lengths[first]
        else:
            return None
        if i + n > len(burst):
            return None
        out.append(bytes(burst[i:i + n]))
        i += n
    return out or None
