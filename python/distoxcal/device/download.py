"""Downloading calibration shots: each handed to a sink exactly once, in order.

Across retransmissions, repeats, noise, disconnects and reconnects; a stopped download resumes.
The instrument sends one packet at a time and repeats it until it is acknowledged. The host
acknowledges a packet only after the sink has taken it (with the state that makes the download
resumable), so a shot is either taken and acknowledged, or not taken and sent again. A repeat is
recognised by the protocol, never by equal readings: a packet with the same bytes as the last one
taken (its sequence bit included) is the instrument sending it again, acknowledged and dropped;
two real shots with equal readings differ in their sequence bits. The state (the last packet
taken and a G waiting for its M) persists across reconnections, and across runs through the
sink, which stores it with each shot.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

from distoxcal.device.base import DataMessage, Device
from distoxcal.device.errors import DisconnectedError
from distoxcal.errors import OptionError

__all__ = ["FIRST_PACKET_WAIT", "CalibrationShot", "DownloadReport", "DownloadState", "Sink",
           "download"]

FIRST_PACKET_WAIT = 6.0
"""Seconds a download waits for its first packet at least, whatever its ``idle``: an instrument
sends a packet again every 5 s until it is acknowledged, and one it sent before the download
listened (while the host read the mode back, say) was dropped unacknowledged and comes only then.
"""


@dataclass(frozen=True)
class CalibrationShot:
    """One calibration shot as downloaded.

    Attributes
    ----------
    index : int
        Its place in the download, from 0, counted across resumed runs.
    raw : tuple of 6 int
        ``gx gy gz mx my mz`` of the (first) sensor set.
    raw2 : tuple of 6 int or None
        The second sensor set (Cavway).
    number : int or None
        The DistoX2's calibration measurement number.
    received : float
        Unix time of arrival.

    """

    index: int
    raw: tuple[int, int, int, int, int, int]
    raw2: tuple[int, int, int, int, int, int] | None
    number: int | None
    received: float


@dataclass(frozen=True)
class DownloadState:
    """What a download must remember to resume.

    The shots taken, the last packet taken (repeat detection), and a G packet waiting for its M.
    Store it with every shot.
    """

    count: int = 0
    last: bytes | None = None
    pending_g: bytes | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (bytes as hex)."""
        return {"count": self.count, "last": None if self.last is None else self.last.hex(),
                "pending_g": None if self.pending_g is None else self.pending_g.hex()}

    @classmethod
    def from_dict(cls, d: Any) -> DownloadState:
        """Read :meth:`to_dict`'s form; raises :class:`OptionError` on anything else."""
        want = "a download state: {count, last, pending_g} with hex bytes or null"
        if not isinstance(d, dict):
            raise OptionError("download state", type(d).__name__, want)

        def b(v: Any) -> bytes | None:
            if v is None:
                return None
            if not isinstance(v, str) or len(v) > 256:
                raise OptionError("download state", v, want)
            try:
                return bytes.fromhex(v)
            except ValueError:
                raise OptionError("download state", v, want) from None

        count = d.get("count", 0)
        if not isinstance(count, int) or isinstance(count, bool) or count < 0:
            raise OptionError("download state", count, want)
        return cls(count, b(d.get("last")), b(d.get("pending_g")))


Sink = Callable[[CalibrationShot | None, DownloadState], None]
"""Takes each new shot (None after a G packet, which only changes the state) with the state to
store beside it, before the packet is acknowledged. If it raises, nothing is acknowledged."""


@dataclass(frozen=True)
class DownloadReport:
    """How a download ended."""

    shots: int
    """Shots taken in this run."""
    state: DownloadState
    """The state to resume from."""
    reason: str
    """``"count"`` (as many as asked), ``"idle"`` (nothing new for ``idle`` s), ``"stopped"``."""
    repeats: int = 0
    rejected: int = 0
    reconnects: int = 0
    measurements: int = 0
    orphans: int = 0
    """M packets without their G (dropped; TopoDroid stores them with a stale G)."""
    events: list[str] = field(default_factory=list)


def _shot(state: DownloadState, g: tuple[int, ...], m: tuple[int, ...],
          g2: tuple[int, ...] | None, m2: tuple[int, ...] | None,
          number: int | None) -> CalibrationShot:
    raw = (g[0], g[1], g[2], m[0], m[1], m[2])
    raw2 = None if g2 is None or m2 is None else (g2[0], g2[1], g2[2], m2[0], m2[1], m2[2])
    return CalibrationShot(state.count, raw, raw2, number, time.time())


def download(
    device: Device,
    sink: Sink,
    *,
    state: DownloadState | None = None,
    count: int | None = None,
    idle: float = 10.0,
    on_measurement: Callable[[DataMessage], None] | None = None,
    should_stop: Callable[[], bool] | None = None,
) -> DownloadReport:
    """Download calibration shots into ``sink``.

    Until ``count`` are taken, or none comes for ``idle`` seconds.

    Parameters
    ----------
    device : Device
        An open instrument (in calibration mode, for new shots).
    sink : Sink
        Takes each shot with the state to store with it.
    state : DownloadState, optional
        Where a stopped download left off.
    count : int, optional
        Stop after this many shots in this run.
    idle : float
        Stop after this many seconds without a new packet (before the first one, after
        :data:`FIRST_PACKET_WAIT` at least); 0 waits until ``should_stop``.
    on_measurement : callable, optional
        Gets survey shots met on the way; they are acknowledged (else the instrument would
        send nothing else) but not stored.
    should_stop : callable, optional
        Polled between packets; a True ends the download.

    Returns
    -------
    DownloadReport

    """
    if count is not None and (not isinstance(count, int) or count < 1):
        raise OptionError("count", count, "a positive integer")
    if not isinstance(idle, (int, float)) or idle < 0:
        raise OptionError("idle", idle, "a non-negative number of seconds")
    st = state or DownloadState()
    taken = repeats = measurements = orphans = reconnects = 0
    rejected0 = device.stats.rejected
    events: list[str] = []
    last_new = time.monotonic()
    heard = False
    reason = "stopped"
    while True:
        if count is not None and taken >= count:
            reason = "count"
            break
        if should_stop is not None and should_stop():
            break
        # Before the first packet, an idle wait shorter than the instrument's resend would end
        # the download before a packet it sent earlier comes again.
        limit = idle if (idle == 0 or heard) else max(idle, FIRST_PACKET_WAIT)
        if limit and time.monotonic() - last_new >= limit:
            reason = "idle"
            break
        wait = 0.2 if not limit else max(0.01, min(0.2, limit - (time.monotonic() - last_new)))
        try:
            msg = device.receive(wait)
            if msg is None:
                continue
            heard = True
            if msg.raw == st.last:
                repeats += 1
                device.acknowledge(msg)
                continue
            last_new = time.monotonic()
            if msg.kind == "G":
                st = replace(st, last=msg.raw, pending_g=msg.raw)
                sink(None, st)
            elif msg.kind in ("M", "GM"):
                g, number = msg.g, msg.number
                if msg.kind == "M":
                    pg = device.decode(st.pending_g) if st.pending_g else None
                    g = pg.g if pg else None
                    if pg and pg.number is not None and pg.number != msg.number:
                        events.append(f"G number {pg.number} and M number {msg.number} differ")
                if g is None or msg.m is None:
                    orphans += 1
                    events.append(f"M packet {msg.raw.hex()} without its G: dropped")
                    st = replace(st, last=msg.raw, pending_g=None)
                    sink(None, st)
                else:
                    shot = _shot(st, g, msg.m, msg.g2, msg.m2, number)
                    st = replace(st, count=st.count + 1, last=msg.raw, pending_g=None)
                    sink(shot, st)
                    taken += 1
            else:
                measurements += 1
                st = replace(st, last=msg.raw)
                if on_measurement is not None:
                    on_measurement(msg)
                sink(None, st)
            device.acknowledge(msg)
        except DisconnectedError as e:
            events.append(f"disconnected ({e}); reconnecting")
            device.reconnect()
            reconnects += 1
            last_new = time.monotonic()
    return DownloadReport(taken, st, reason, repeats, device.stats.rejected - rejected0,
                          reconnects, measurements, orphans, events)
