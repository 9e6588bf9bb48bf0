"""Exceptions of the device layer; all derive from :class:`distoxcal.DistoxcalError`."""

from __future__ import annotations

from distoxcal.errors import DistoxcalError

__all__ = [
    "CoefficientStateError",
    "DeviceError",
    "DeviceTimeoutError",
    "DisconnectedError",
    "EchoMismatchError",
    "UnsupportedError",
]


class DeviceError(DistoxcalError):
    """Talking to an instrument failed (exit 1; HTTP 424: the instrument the request depends on
    failed; a client error, never retried as a server error might be)."""

    exit_code = 1
    http_status = 424


class DisconnectedError(DeviceError):
    """The link to the instrument is down (it was closed, or the instrument went away)."""


class DeviceTimeoutError(DeviceError):
    """The instrument gave no valid answer in time; ``what`` names the request."""

    def __init__(self, what: str, timeout: float) -> None:
        self.what = what
        self.timeout = timeout
        super().__init__(f"no valid answer to {what} within {timeout:g} s")


class EchoMismatchError(DeviceError):
    """A memory write was echoed with other bytes than were sent."""

    def __init__(self, address: int, sent: bytes, echoed: bytes) -> None:
        self.address = address
        self.sent = bytes(sent)
        self.echoed = bytes(echoed)
        super().__init__(f"write at 0x{address:04X}: sent {self.sent.hex()}, "
                         f"instrument echoed {self.echoed.hex()}")


class UnsupportedError(DeviceError):
    """The family or its firmware cannot do what was asked (``family``, ``what``)."""

    http_status = 422

    def __init__(self, family: str, what: str) -> None:
        self.family = family
        self.what = what
        super().__init__(f"{family}: {what}")


class CoefficientStateError(DeviceError):
    """After a failed coefficient write the instrument holds neither the old nor the new block.

    ``backup`` is the block read before writing; ``found`` what the instrument held at the last
    successful read (None if it could not be read). Write ``backup`` back before using it.
    """

    def __init__(self, message: str, *, backup: bytes, found: bytes | None) -> None:
        self.backup = bytes(backup)
        self.found = None if found is None else bytes(found)
        super().__init__(message)
