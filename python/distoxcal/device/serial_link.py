"""The serial transport, through pyserial.

Bluetooth SPP ports (``/dev/rfcomm*``, ``/dev/tty.DistoX-*``, ``COMn``) and the simulator's
pseudo-terminals.
"""

from __future__ import annotations

import re
import time
from typing import Any

from distoxcal.device.errors import DeviceError, DisconnectedError

__all__ = ["SerialLink", "list_serial_ports", "may_be_instrument"]

_POLL = 0.005  # s: how long one pyserial read blocks; bounds the timing resolution of read()


def _serial() -> Any:
    import serial  # type: ignore[import-untyped]

    return serial


def _errors() -> tuple[type[BaseException], ...]:
    """What a port that went away raises (termios.error is no OSError)."""
    errs: tuple[type[BaseException], ...] = (OSError, _serial().SerialException)
    try:
        import termios
    except ImportError:  # Windows
        return errs
    return (*errs, termios.error)


class SerialLink:
    """A serial port as a :class:`~distoxcal.device.link.Link`.

    Parameters
    ----------
    port : str
        The port: ``/dev/rfcomm0``, ``/dev/tty.DistoX-1234``, ``COM5``, or a simulator's path.
    baudrate : int
        Ignored by Bluetooth SPP; kept for USB adapters.

    """

    message_oriented = False

    def __init__(self, port: str, *, baudrate: int = 115200) -> None:
        self._port_name = port
        self._baudrate = baudrate
        self._port: Any = None

    @property
    def name(self) -> str:
        """The port's path."""
        return self._port_name

    @property
    def is_open(self) -> bool:
        """Whether the port is open."""
        return self._port is not None

    def open(self) -> None:
        """Open the port; raises :class:`DeviceError` if it cannot be opened."""
        if self._port is not None:
            return
        serial = _serial()
        try:
            self._port = serial.Serial(self._port_name, self._baudrate, timeout=_POLL,
                                       write_timeout=5.0)
        except (serial.SerialException, OSError) as e:
            raise DeviceError(f"{self._port_name}: cannot open: {e}"
                              + _rfcomm_hint(self._port_name, e)) from None
        self._port.reset_input_buffer()

    def close(self) -> None:
        """Close the port."""
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except _errors():
                pass

    def _require(self) -> Any:
        if self._port is None:
            raise DisconnectedError(f"{self._port_name}: not open")
        return self._port

    def write(self, data: bytes) -> None:
        """Send bytes."""
        port = self._require()
        try:
            port.write(data)
            port.flush()
        except _errors() as e:
            self.close()
            raise DisconnectedError(f"{self._port_name}: {e}") from None

    def read(self, timeout: float) -> bytes:
        """Bytes that arrive within ``timeout`` seconds (all that are waiting once one has)."""
        port = self._require()
        deadline = time.monotonic() + timeout
        try:
            while True:
                data: bytes = port.read(max(1, port.in_waiting))
                if data:
                    waiting = port.in_waiting
                    return data + port.read(waiting) if waiting else data
                if time.monotonic() >= deadline:
                    return b""
        except _errors() as e:
            self.close()
            raise DisconnectedError(f"{self._port_name}: {e}") from None

    def discard_input(self) -> None:
        """Drop bytes received and not read."""
        port = self._require()
        try:
            port.reset_input_buffer()
        except _errors() as e:
            self.close()
            raise DisconnectedError(f"{self._port_name}: {e}") from None

    def __repr__(self) -> str:
        return f"<SerialLink {self._port_name} {'open' if self.is_open else 'closed'}>"


def list_serial_ports() -> list[dict[str, str]]:
    """Serial ports that may be instruments: ``port``, ``description`` and ``hwid`` of each.

    Those that may be instruments (:func:`may_be_instrument`) come first.
    """
    from serial.tools import list_ports  # type: ignore[import-untyped]

    ports = [{"port": p.device, "description": p.description or "", "hwid": p.hwid or ""}
             for p in list_ports.comports(include_links=True)]
    import glob

    known = {p["port"] for p in ports}
    ports += [{"port": d, "description": "Bluetooth RFCOMM", "hwid": ""}
              for d in sorted(glob.glob("/dev/rfcomm*")) if d not in known]

    return sorted(ports, key=lambda p: (not may_be_instrument(p), p["port"]))


def _rfcomm_hint(port: str, e: BaseException) -> str:
    """How to make a missing Linux Bluetooth serial port: a paired DistoX has one only once it
    is bound to it."""
    m = re.fullmatch(r"/dev/rfcomm(\d+)", port)
    if m is None or "No such file" not in str(e):
        return ""
    return (f" (bind the paired DistoX to it first: sudo rfcomm bind {m.group(1)} ADDRESS, "
            "its Bluetooth address as bluetoothctl devices lists it)")


def may_be_instrument(port: dict[str, str]) -> bool:
    """Whether a port of :func:`list_serial_ports` may be an instrument: its name or description
    mentions DistoX, Cavway, rfcomm or Bluetooth (a PC's own serial port does not)."""
    text = (port["port"] + " " + port["description"]).lower()
    return any(w in text for w in ("distox", "cavway", "rfcomm", "bluetooth"))
