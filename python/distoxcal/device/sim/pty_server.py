"""Serving a simulated instrument on a pseudo-terminal, for the serial transport.

The path handed out is a symbolic link to the current pseudo-terminal: a dropped link (a fault)
closes that terminal and points the link at a new one, as ``/dev/rfcomm0`` is bound again after
a Bluetooth reconnection. The server sees a host connect and leave by the terminal's hang-up
state (no host has the terminal open).
"""

from __future__ import annotations

import contextlib
import os
import select
import shutil
import tempfile
import threading
import time
import tty

from distoxcal.device.sim.instrument import SimulatedInstrument

__all__ = ["PtyServer"]


class PtyServer:
    """Serve ``instrument`` on a pseudo-terminal until :meth:`stop`.

    Parameters
    ----------
    instrument : SimulatedInstrument
        The instrument.
    path : str, optional
        Where to put the symbolic link (a new temporary directory by default).
    tick : float
        Seconds between looks at the instrument.

    Examples
    --------
    >>> from distoxcal.device.sim import SimulatedInstrument
    >>> with PtyServer(SimulatedInstrument("x310")) as server:
    ...     os.path.islink(server.path)
    True

    """

    def __init__(self, instrument: SimulatedInstrument, *, path: str | None = None,
                 tick: float = 0.002) -> None:
        self.instrument = instrument
        self._tmp = None if path else tempfile.mkdtemp(prefix="distoxcal-sim-")
        self.path = path or os.path.join(self._tmp or "", f"distox-{instrument.family.name}")
        self.tick = tick
        self.hangups = 0
        self._master: int | None = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    def _new_terminal(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        name = os.ttyname(slave)
        os.close(slave)
        os.set_blocking(master, False)
        tmp = f"{self.path}.{os.getpid()}.tmp"
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        os.symlink(name, tmp)
        os.replace(tmp, self.path)
        old, self._master = self._master, master
        if old is not None:
            os.close(old)

    @property
    def terminal(self) -> str:
        """The pseudo-terminal the path points at now."""
        return os.readlink(self.path)

    def start(self) -> PtyServer:
        """Start serving in a background thread; returns self."""
        self._new_terminal()
        self._thread = threading.Thread(target=self._run, name="distoxcal-sim", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            self._loop()
        except BaseException as e:  # reported by stop(), not lost in a thread
            self.error = e

    def _loop(self) -> None:
        inst = self.instrument
        connected = False
        while not self._stop.is_set():
            master = self._master
            assert master is not None
            p = select.poll()
            p.register(master, select.POLLIN)
            events = p.poll(self.tick * 1000)
            now = time.monotonic()
            flags = events[0][1] if events else 0
            if flags & select.POLLIN:
                try:
                    data = os.read(master, 4096)
                except OSError:
                    data = b""
                if data:
                    if not connected:
                        inst.connect(now)
                        connected = True
                    inst.feed(data, now)
            if flags & select.POLLHUP and not flags & select.POLLIN:
                if connected:
                    inst.disconnect()
                    connected = False
                inst.poll(now)  # no host: the instrument still takes shots, and keeps them
                time.sleep(self.tick)
                continue
            if not connected:
                inst.connect(now)
                connected = True
            out = inst.poll(now)
            if out:
                with contextlib.suppress(OSError):
                    os.write(master, b"".join(out))
            if inst.take_hangup():
                self.hangups += 1
                inst.disconnect()
                connected = False
                self._new_terminal()

    def stop(self) -> None:
        """Stop serving and remove the terminal and its link."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
        if self._master is not None:
            os.close(self._master)
            self._master = None
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self.path)
        if self._tmp:
            shutil.rmtree(self._tmp, ignore_errors=True)

    def __enter__(self) -> PtyServer:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
