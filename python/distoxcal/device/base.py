"""What every instrument family shares.

Bursts and messages, requests with retries, versions, calibration mode, the coefficient image,
and reconnection. The family modules (:mod:`~distoxcal.device.a3`, :mod:`~distoxcal.device.x310`,
:mod:`~distoxcal.device.ble`, :mod:`~distoxcal.device.cavway`) fill in the packets and the
memory commands.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar, TypeVar

from distoxcal.device.errors import DeviceError, DeviceTimeoutError, DisconnectedError
from distoxcal.device.family import Family, Version
from distoxcal.device.link import Link
from distoxcal.device.settings import Settings

__all__ = ["DataMessage", "Device"]

T = TypeVar("T")

_MAX_BURST = 4096  # bytes: a stream that never pauses is noise


@dataclass(frozen=True)
class DataMessage:
    """A data message from the instrument, as the download sees it.

    Attributes
    ----------
    kind : str
        ``"G"`` or ``"M"`` (one half of a calibration shot, DistoX A3 and X310), ``"GM"`` (a
        whole calibration shot: DistoX BLE, Cavway), ``"measurement"``, ``"vector"``.
    raw : bytes
        The bytes as received; a message equal to the last one accepted is a repeat.
    ack : bytes
        The acknowledgement to send.
    g, m : tuple of int, optional
        Raw counts of the (first) sensor set.
    g2, m2 : tuple of int, optional
        Raw counts of the second sensor set (Cavway).
    number : int, optional
        The DistoX2's calibration measurement number.
    packet : object
        The decoded packet(s), for measurements and vectors.

    """

    kind: str
    raw: bytes
    ack: bytes
    g: tuple[int, int, int] | None = None
    m: tuple[int, int, int] | None = None
    g2: tuple[int, int, int] | None = None
    m2: tuple[int, int, int] | None = None
    number: int | None = None
    packet: Any = None


@dataclass
class LinkStats:
    """Counters of what the host saw on the link."""

    bursts: int = 0
    rejected: int = 0
    retries: int = 0
    reconnects: int = 0
    sent: int = 0
    details: dict[str, int] = field(default_factory=dict)


class Device:
    """An open conversation with one instrument over a :class:`~distoxcal.device.link.Link`.

    Use a family's subclass (or :func:`distoxcal.device.connect`). Every request is retried
    ``settings.retries`` times when no valid reply comes; a valid reply with wrong contents
    (a write echo) is not retried. Data packets are never acknowledged except by the download.
    """

    family: ClassVar[Family]

    def __init__(self, link: Link, settings: Settings | None = None) -> None:
        self.link = link
        self.settings = settings or Settings()
        self.stats = LinkStats()
        self._backlog: deque[DataMessage] = deque()
        self._firmware: Version | None = None

    # -- connection -----------------------------------------------------------------------------
    def open(self) -> Device:
        """Open the link; returns self."""
        self.link.open()
        return self

    def close(self) -> None:
        """Close the link."""
        self.link.close()

    def __enter__(self) -> Device:
        return self.open()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def reconnect(self) -> None:
        """Close and reopen the link, ``settings.reconnect_attempts`` times at most."""
        self.link.close()
        self._backlog.clear()
        last: Exception | None = None
        for _ in range(max(1, self.settings.reconnect_attempts)):
            time.sleep(self.settings.reconnect_delay)
            try:
                self.link.open()
            except DeviceError as e:
                last = e
                continue
            self.stats.reconnects += 1
            return
        raise DisconnectedError(f"{self.link.name}: could not reconnect: {last}")

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.family.name} on {self.link.name}>"

    # -- bytes, bursts, messages ----------------------------------------------------------------
    def _frame(self, payload: bytes) -> bytes:
        """The bytes that carry ``payload`` (the BLE families frame it)."""
        return payload

    def send(self, payload: bytes) -> None:
        """Send one command or acknowledgement."""
        self.link.write(self._frame(payload))
        self.stats.sent += 1

    def _burst(self, timeout: float) -> bytes | None:
        """The next burst: one notification, or stream bytes up to a silence of ``gap``."""
        first = self.link.read(max(0.0, timeout))
        if not first:
            return None
        self.stats.bursts += 1
        if self.link.message_oriented:
            return first
        buf = bytearray(first)
        while len(buf) < _MAX_BURST:
            more = self.link.read(self.settings.gap)
            if not more:
                break
            buf += more
        return bytes(buf)

    def _split(self, burst: bytes) -> list[bytes] | None:
        """Split a burst into messages; None if it is not whole, valid messages."""
        raise NotImplementedError

    def _data(self, message: bytes) -> DataMessage | None:
        """The data message in ``message``, or None if it is a memory reply."""
        raise NotImplementedError

    def decode(self, message: bytes) -> DataMessage | None:
        """The data message in the bytes of one message, or None if it is not one."""
        return self._data(message)

    def _messages(self, timeout: float) -> list[bytes] | None:
        burst = self._burst(timeout)
        if burst is None:
            return None
        msgs = self._split(burst)
        if msgs is None:
            self.stats.rejected += 1
            return []
        return msgs

    def receive(self, timeout: float) -> DataMessage | None:
        """The next data message within ``timeout`` seconds (not acknowledged), or None."""
        deadline = time.monotonic() + timeout
        while not self._backlog:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            msgs = self._messages(remaining)
            if msgs is None:
                return None
            for m in msgs:
                d = self._data(m)
                if d is not None:
                    self._backlog.append(d)
        return self._backlog.popleft()

    def acknowledge(self, message: DataMessage) -> None:
        """Acknowledge a data message: the instrument then sends its next one."""
        self.send(message.ack)

    def request(self, payload: bytes, match: Callable[[bytes], T | None], *, timeout: float,
                what: str) -> T:
        """Send ``payload`` and return the first ``match(message)`` that is not None.

        ``match`` looks at the start of the bytes it is given only, and must check enough of
        them (opcode, address, length) not to match by chance.

        Unmatched messages (data packets, stale replies) are dropped unacknowledged, so the
        instrument keeps them. Without a match within ``timeout`` the request is sent again,
        ``settings.retries`` times in all; then :class:`DeviceTimeoutError`.
        """
        for attempt in range(self.settings.retries):
            if attempt:
                self.stats.retries += 1
            self.link.discard_input()
            self._backlog.clear()
            self.send(payload)
            deadline = time.monotonic() + timeout
            while (remaining := deadline - time.monotonic()) > 0:
                burst = self._burst(remaining)
                if burst is None:
                    break
                msgs = self._split(burst)
                if msgs is None:
                    # Not whole messages: a data packet glued to the reply, or noise. The reply
                    # is still there if its header (address and length) is found at any offset;
                    # the data packets in it are left unacknowledged, so they come again.
                    self.stats.rejected += 1
                    msgs = [burst[i:] for i in range(len(burst))]
                for m in msgs:
                    r = match(m)
                    if r is not None:
                        return r
        raise DeviceTimeoutError(what, timeout)

    # -- memory ---------------------------------------------------------------------------------
    def read_memory(self, address: int, length: int) -> bytes:
        """``length`` bytes of the instrument's memory from ``address``."""
        raise NotImplementedError

    def write_memory(self, address: int, data: bytes) -> None:
        """Write ``data`` at ``address``, checking the echo of every write.

        Raises :class:`~distoxcal.device.errors.EchoMismatchError` on a wrong echo.
        """
        raise NotImplementedError

    @staticmethod
    def _check_address(address: int, length: int) -> None:
        if not (address >= 0 and address + length <= 0x10000 and length > 0):
            raise DeviceError(f"bad memory range 0x{address:X}+{length}")

    # -- versions -------------------------------------------------------------------------------
    def firmware(self) -> Version:
        """The firmware version (0xE000), read once per connection object."""
        if self._firmware is None:
            self._firmware = Version.from_bytes(self.read_memory(0xE000, 4))
        return self._firmware

    def hardware(self) -> Version:
        """The hardware version (0xE004)."""
        return Version.from_bytes(self.read_memory(0xE004, 4))

    # -- calibration mode -----------------------------------------------------------------------
    def status_location(self) -> tuple[int, int]:
        """Address and bit mask of the calibration-mode flag."""
        raise NotImplementedError

    def calibration_mode(self) -> bool:
        """Whether the instrument is in calibration mode, read from its memory."""
        address, mask = self.status_location()
        return bool(self.read_memory(address, 4)[0] & mask)

    def _mode_opcode(self, on: bool) -> int:
        return 0x31 if on else 0x30

    def set_calibration_mode(self, on: bool) -> bool:
        """Switch calibration mode on or off, read it back, and return it.

        Nothing is sent when the instrument is already in the wanted mode. Raises
        :class:`DeviceError` when the state read back is not the one asked for.
        """
        if self.calibration_mode() == on:
            return on
        self.send(bytes([self._mode_opcode(on)]))
        time.sleep(self.settings.mode_settle)
        state = self.calibration_mode()
        if state != on:
            raise DeviceError(
                f"asked for calibration mode {'on' if on else 'off'}, the instrument reports "
                f"{'on' if state else 'off'}")
        return state

    # -- coefficients ---------------------------------------------------------------------------
    def read_image(self) -> bytes:
        """The coefficient image: every coefficient region of the family, concatenated."""
        return b"".join(self.read_memory(a, n) for a, n in self.family.coefficient_regions)

    def write_image(self, image: bytes) -> None:
        """Write a coefficient image region by region, unchecked.

        No backup, no read-back: :func:`distoxcal.device.write_coefficients` is the safe way.
        """
        if len(image) != self.family.image_length:
            raise DeviceError(f"{self.family.name}: a coefficient image has "
                              f"{self.family.image_length} bytes, not {len(image)}")
        i = 0
        for address, n in self.family.coefficient_regions:
            self.write_memory(address, image[i:i + n])
            i += n

    # -- commands -------------------------------------------------------------------------------
    def trigger(self) -> None:
        """Take a shot remotely."""
        raise NotImplementedError

    def laser(self, on: bool) -> None:
        """Switch the laser on or off."""
        self.send(bytes([0x36 if on else 0x37]))

    def silent(self, on: bool) -> None:
        """Silent mode on or off (opcodes from the settings; not needed for calibration)."""
        self.send(bytes([self.settings.silent_on if on else self.settings.silent_off]))

    def power_off(self) -> None:
        """Switch the instrument off."""
        self.send(b"\x34")
