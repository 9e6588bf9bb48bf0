"""The serial transport, through pyserial.

Bluetooth SPP ports (``/dev/rfcomm*``, ``/dev/tty.DistoX-*``, ``COMn``) and the simulator's
pseudo-terminals.

A port is opened exclusively: on POSIX with pyserial's ``exclusive`` (an ``flock`` on the
terminal), on Windows as every port is. Two programs talking to one instrument at once could
interleave their memory writes; the second is refused, and told who holds the port when it is
a distoxcal process (each notes itself, while it holds a port, in a file of the temporary
folder: :func:`port_holder`).
"""

from __future__ import annotations

import contextlib
import hashlib
import os
import re
import sys
import tempfile
import time
from typing import Any

from distoxcal.device.errors import DeviceError, DisconnectedError

__all__ = ["PortBusyError", "SerialLink", "list_serial_ports", "may_be_instrument",
           "port_holder", "set_port_holder"]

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


class PortBusyError(DeviceError):
    """Another program holds the port (``holder`` names it, when it is a distoxcal process);
    nothing was sent (exit 1, HTTP 409)."""

    http_status = 409

    def __init__(self, port: str, holder: str | None) -> None:
        self.port = port
        self.holder = holder
        who = holder or "another program (a workbench, another distoxcal command, a terminal)"
        super().__init__(f"{port}: in use by {who}: nothing was sent; close it there, or wait "
                         "for it to end")


def _note_path(port: str) -> str:
    real = os.path.realpath(port)
    name = hashlib.sha1(real.encode("utf-8", "surrogateescape")).hexdigest()[:16]
    uid = os.getuid() if hasattr(os, "getuid") else 0
    return os.path.join(tempfile.gettempdir(), f"distoxcal-ports-{uid}", name)


_holder: list[str] = []


def set_port_holder(name: str) -> None:
    """How this process names itself to another that finds a port it holds busy (``the
    workbench``, ``distoxcal device write-coeff``)."""
    _holder[:] = [name]


def _who() -> str:
    prog = _holder[0] if _holder else " ".join(
        os.path.basename(a) for a in sys.argv[:2] if a and not a.startswith("-")) or "python"
    return f"{prog} (process {os.getpid()}, since {time.strftime('%H:%M:%S')})"


def port_holder(port: str) -> str | None:
    """The distoxcal process that noted it holds ``port``, in words; None if none lives."""
    try:
        with open(_note_path(port), encoding="utf-8") as fh:
            pid_text, _, who = fh.read().partition("\n")
        pid = int(pid_text)
    except (OSError, ValueError):
        return None
    if pid == os.getpid():
        return who.strip() or None
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return None
    except OSError:
        pass
    return who.strip() or None


def _note_held(port: str) -> None:
    path = _note_path(port)
    with contextlib.suppress(OSError):
        os.makedirs(os.path.dirname(path), mode=0o700, exist_ok=True)
        tmp = f"{path}.{os.getpid()}"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(f"{os.getpid()}\n{_who()}")
        os.replace(tmp, path)


def _note_released(port: str) -> None:
    path = _note_path(port)
    with contextlib.suppress(OSError, ValueError):
        with open(path, encoding="utf-8") as fh:
            if int(fh.read().partition("\n")[0]) != os.getpid():
                return
        os.unlink(path)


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
        extra = {"exclusive": True} if os.name == "posix" else {}
        try:
            self._port = serial.Serial(self._port_name, self._baudrate, timeout=_POLL,
                                       write_timeout=5.0, **extra)
        except (serial.SerialException, OSError) as e:
            busy = "exclusively lock" in str(e) or (os.name == "nt" and "denied" in str(e))
            if busy:
                raise PortBusyError(self._port_name, port_holder(self._port_name)) from None
            raise DeviceError(f"{self._port_name}: cannot open: {e}"
                              + _rfcomm_hint(self._port_name, e)) from None
        _note_held(self._port_name)
        self._port.reset_input_buffer()

    def close(self) -> None:
        """Close the port."""
        port, self._port = self._port, None
        if port is not None:
            _note_released(self._port_name)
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
