"""The one small interface every transport offers the protocols: open, write, read, close."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

__all__ = ["Link"]


@runtime_checkable
class Link(Protocol):
    """A connection to one instrument.

    A serial link is a byte stream: :meth:`read` returns whatever bytes have arrived. A BLE
    link is message-oriented (``message_oriented`` True): :meth:`read` returns one notification.
    Every method raises :class:`~distoxcal.device.errors.DisconnectedError` when the link is down.
    """

    message_oriented: bool
    """Whether :meth:`read` returns whole messages (notifications) rather than stream chunks."""

    @property
    def name(self) -> str:
        """The port or address, for messages."""
        ...

    @property
    def is_open(self) -> bool:
        """Whether the link is up."""
        ...

    def open(self) -> None:
        """Connect (again, after :meth:`close` or a drop)."""
        ...

    def close(self) -> None:
        """Disconnect; closing a closed link does nothing."""
        ...

    def write(self, data: bytes) -> None:
        """Send bytes (one framed message on BLE)."""
        ...

    def read(self, timeout: float) -> bytes:
        """What arrived within ``timeout`` seconds, ``b""`` if nothing did."""
        ...

    def discard_input(self) -> None:
        """Drop everything received and not yet read."""
        ...
