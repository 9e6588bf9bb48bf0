"""A simulated instrument of any family.

Memory map, calibration mode, shots, retransmission until acknowledged, faults on demand, and a
change of the instrument after its calibration (:meth:`SimulatedInstrument.apply_change`: a
battery, a holster, a knock or a laser offset, :mod:`distoxcal.sim_change`).

The model knows no transport: :meth:`SimulatedInstrument.feed` takes what the host sent,
:meth:`SimulatedInstrument.poll` returns what to send now, one entry a packet or notification.
:class:`~distoxcal.device.sim.pty_server.PtyServer` serves it on a pseudo-terminal,
:class:`~distoxcal.device.sim.fake_gatt.FakeGattClient` as a GATT peripheral.
"""

from __future__ import annotations

import random
import struct
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np

from distoxcal.device.cavway_packet import CAVWAY_SHOT, encode_cavway
from distoxcal.device.coefficients import CAVWAY_RESET_INFO, block_to_image, neutral_block
from distoxcal.device.family import Family, Version, get_family
from distoxcal.device.framing import BLOCK_READ, BLOCK_WRITE, MAX_BLOCK, unframe
from distoxcal.device.packets import (
    encode_calibration,
    encode_measurement,
    encode_reply,
    encode_vector,
)
from distoxcal.device.sim.faults import Faults
from distoxcal.device.sim.shots_source import Row, ShotSource, rows
from distoxcal.device.x310 import status_address
from distoxcal.errors import OptionError
from distoxcal.sim_change import Change, RawChange, parse_change, realise

__all__ = ["DEFAULT_FIRMWARE", "SimulatedInstrument"]

DEFAULT_FIRMWARE = {"a3": Version(1, 4), "x310": Version(2, 5), "ble": Version(2, 7, 0),
                    "cavway": Version(1, 0, 0)}
"""Firmware a simulated instrument reports unless told otherwise: the A3's and the DistoX2's
last documented versions, the DistoX BLE's seen in the field (2.7.0). No document gives a Cavway
version; 1.0.0 stands for one and tells nothing."""
_HARDWARE = {"a3": Version(1, 0), "x310": Version(2, 1), "ble": Version(1, 3),
             "cavway": Version(1, 0)}
DEFAULT_SERIAL = {"a3": 2601, "x310": 10783, "ble": 3402, "cavway": 1207}
"""The serial number each simulated family reports: a different one per family, so that two
simulated instruments are never taken for one. The A3 and the DistoX2 keep it at 0x8008; the
BLE families only in their advertised name."""
_SERIAL_AT_8008 = ("a3", "x310")
_WRITABLE_BY_FAMILY = {
    # the PIC EEPROM (mode byte, serial, coefficients) and the RAM, as documented
    "a3": ((0x8000, 0x8100), (0xC000, 0xE000)),
    "x310": ((0x8000, 0x8100), (0xC000, 0xE000)),
    "ble": ((0x8000, 0x8100), (0xC000, 0xE000)),
    # the Cavway keeps its coefficients and cali-info at 0x9000 on
    "cavway": ((0x8000, 0x8100), (0x9000, 0x9100), (0xC000, 0xE000)),
}


def _xyz(raw: tuple[int, ...], i: int) -> tuple[int, int, int]:
    return raw[i], raw[i + 1], raw[i + 2]



class SimulatedInstrument:
    """An instrument of ``family`` that implements the documented protocol.

    Parameters
    ----------
    family : str
        ``a3``, ``x310``, ``ble`` or ``cavway``.
    shots : ShotSource, optional
        The shots it holds or takes: a file, :class:`~distoxcal.Shots`, rows, or a function
        returning them (:func:`~distoxcal.device.sim.simulated_shots`).
    shot_interval : float, optional
        None: every shot of ``shots`` is in memory from the start, waiting to be sent. A
        number: in calibration mode a new shot is taken every ``shot_interval`` seconds, kept
        while no host is connected. A remote trigger always takes the next shot.
    shot_ready : callable, optional
        With ``shot_interval``: a timed shot also waits until this returns True (a caver who
        has read the advice of its last shot, the host done with it, deletes included: see
        ``tests/guidance/test_guided_service.py``), so that the pace follows the host, not a
        clock.
    firmware, hardware : Version, optional
        What 0xE000 and 0xE004 hold.
    image : bytes, optional
        The coefficient image it holds (the neutral block by default).
    calibration_mode : bool
        Whether it starts in calibration mode.
    retransmit : float
        Seconds between repeats of an unacknowledged packet (5 on the real instruments).
    faults : Faults, optional
        What goes wrong.
    cavway_dialect : {"sexytopo", "cavwayassistant"}
        Which of the disputed Cavway opcodes it obeys (0x32 always toggles).
    input_gap : float
        Silence after a lone 0x38 on SPP that makes it a trigger rather than a memory read.
    serial : int, optional
        Its serial number (:data:`DEFAULT_SERIAL` by family): at 0x8008 on the A3 and the
        DistoX2, in the advertised name ``DistoX-nnnn`` of a DistoX BLE.
    ble_name : str, optional
        The name it advertises over BLE: ``DistoX-nnnn`` for a DistoX BLE; none for a Cavway,
        whose name no document gives.
    truth : Truth, optional
        The true calibration of its sensors (:class:`distoxcal.simulate.Truth`), which a change
        is sized under; by default the shot source's own (a
        :class:`~distoxcal.device.sim.caver.Caver`'s).
    change : RawChange, Change or str, optional
        A change of the instrument after its calibration (``"hard-iron:1"``): every shot taken
        after the first ``change_after`` carries it (:meth:`apply_change`).
    change_after : int
        Shots it takes unchanged before the change (0: every shot carries it).
    change_seed : int
        Seed of a change's axis when the change names none (drawn as
        :func:`distoxcal.simulate.simulate` draws it for that seed).

    """

    def __init__(
        self,
        family: str | Family,
        *,
        shots: ShotSource | None = None,
        shot_interval: float | None = None,
        shot_ready: Callable[[], bool] | None = None,
        firmware: Version | None = None,
        hardware: Version | None = None,
        image: bytes | None = None,
        calibration_mode: bool = False,
        retransmit: float = 5.0,
        faults: Faults | None = None,
        cavway_dialect: str = "sexytopo",
        input_gap: float = 0.01,
        serial: int | None = None,
        ble_name: str | None = None,
        truth: Any = None,
        change: RawChange | Change | str | None = None,
        change_after: int = 0,
        change_seed: int = 0,
    ) -> None:
        self.family = get_family(family)
        if cavway_dialect not in ("sexytopo", "cavwayassistant"):
            raise OptionError("cavway_dialect", cavway_dialect, ["sexytopo", "cavwayassistant"])
        if shot_interval is not None and shot_interval <= 0:
            raise OptionError("shot_interval", shot_interval, "a positive number of seconds")
        self.firmware = firmware or DEFAULT_FIRMWARE[self.family.name]
        self.hardware = hardware or _HARDWARE[self.family.name]
        self.faults = faults or Faults()
        self.retransmit = retransmit
        self.cavway_dialect = cavway_dialect
        self.input_gap = input_gap
        self.shot_interval = shot_interval
        self.shot_ready = shot_ready
        self.lock = threading.RLock()
        self.memory = bytearray(0x10000)
        self._rng = random.Random(self.faults.seed)
        self.truth = truth if truth is not None else getattr(shots, "truth", None)
        """The true calibration of its sensors (None: unknown), for sizing a change."""
        self.change: RawChange | None = None
        """The change its readings carry from shot :attr:`change_from` on (None: unchanged)."""
        self.change_from = 0
        """How many shots it had taken unchanged when the change came."""
        if not isinstance(change_after, int) or change_after < 0:
            raise OptionError("change_after", change_after, "a number of shots >= 0")
        self._source: Iterator[Row] = rows(shots)
        self._queue: deque[bytes] = deque()
        self._replies: deque[bytes] = deque()
        self._outstanding: bytes | None = None
        self._seq = 0
        self._last_sent = -1e9
        self._next_shot: float | None = None
        self._inbuf = bytearray()
        self._last_in = 0.0
        self._silent_until = -1.0
        self._hangup = False
        self._disconnected_once = False
        self.connected = False
        self.laser_on = False
        self.silent_mode = False
        # counters, for tests and the simulate command
        self.packets_sent = 0
        self.writes = 0
        self.acks = 0
        self.retransmissions = 0
        self.shots_taken = 0
        self.bytes_in = 0
        self.log: list[str] = []
        self.on_input: Callable[[int], None] | None = None
        """Called with :attr:`bytes_in` after each chunk the host sent is taken in (tests stop
        a host at a chosen byte this way, e.g. to kill it mid-write)."""

        self.memory[0xE000:0xE004] = bytes([self.firmware.major, self.firmware.minor,
                                            self.firmware.patch, 0])
        self.memory[0xE004:0xE008] = bytes([self.hardware.major, self.hardware.minor,
                                            self.hardware.patch, 0])
        self.serial = DEFAULT_SERIAL[self.family.name] if serial is None else serial
        if self.family.name in _SERIAL_AT_8008:
            struct.pack_into("<H", self.memory, 0x8008, self.serial)
        self.ble_name = ble_name
        if ble_name is None and self.family.name == "ble":
            self.ble_name = f"DistoX-{self.serial:04d}"
        if self.family.name == "a3":
            self.memory[0x8000] = 0x06  # BT and compass on
        if image is None:
            info = CAVWAY_RESET_INFO if self.family.name == "cavway" else None
            image = block_to_image(self.family, neutral_block(self.family), info)
        self.set_image(image)
        self._set_mode(calibration_mode)
        if change is not None:
            # the stream simulate() draws a change from: the same seed, the same change
            self.apply_change(change, rng=np.random.default_rng([change_seed, 25]))
            self.change_from = change_after
        if shot_interval is None:
            for row in self._source:
                self._take(row)

    # -- state --------------------------------------------------------------------------------
    def _status(self) -> tuple[int, int]:
        name = self.family.name
        if name == "a3":
            return 0x8000, 0x08
        if name == "x310":
            return status_address(self.firmware), 0x20
        return 0xC044, 0x20

    @property
    def calibration_mode(self) -> bool:
        """Whether it is in calibration mode (as its memory shows)."""
        a, mask = self._status()
        return bool(self.memory[a] & mask)

    def _set_mode(self, on: bool) -> None:
        a, mask = self._status()
        self.memory[a] = (self.memory[a] | mask) if on else (self.memory[a] & ~mask & 0xFF)
        if on and self.shot_interval is not None and self._next_shot is None:
            self._next_shot = time.monotonic() + self.shot_interval
        if not on:
            self._next_shot = None

    @property
    def image(self) -> bytes:
        """The coefficient image it holds."""
        with self.lock:
            return b"".join(bytes(self.memory[a:a + n])
                            for a, n in self.family.coefficient_regions)

    def set_image(self, image: bytes) -> None:
        """Put a coefficient image in memory (as if written long ago)."""
        if len(image) != self.family.image_length:
            raise OptionError("image", f"{len(image)} bytes", f"{self.family.image_length} bytes")
        with self.lock:
            i = 0
            for a, n in self.family.coefficient_regions:
                self.memory[a:a + n] = image[i:i + n]
                i += n

    def serve(self, shots: ShotSource | None) -> Iterator[Row]:
        """Take the next shots from ``shots`` from now on (a caver turning to a check, say);
        returns the source it took them from until now, to serve again afterwards."""
        with self.lock:
            before, self._source = self._source, rows(shots)
            return before

    def serve_again(self, source: Iterator[Row], *, keep_unsent: bool = False) -> None:
        """Take the next shots from a source :meth:`serve` returned; the shots taken and not
        yet sent are dropped unless ``keep_unsent`` (a caver who stopped shooting when the
        check had its shots: the simulator's clock took more)."""
        with self.lock:
            self._source = source
            if not keep_unsent:
                self._queue.clear()
                self._outstanding = None

    @property
    def pending(self) -> int:
        """Data packets not yet acknowledged (the outstanding one included)."""
        with self.lock:
            return len(self._queue) + (self._outstanding is not None)

    # -- the change ---------------------------------------------------------------------------
    def apply_change(self, change: RawChange | Change | str | None, *,
                     rng: np.random.Generator | int = 0) -> RawChange | None:
        """Change the instrument now (a battery, a holster, a knock, a laser offset): every
        shot it takes from now on carries ``change`` (None: the instrument as calibrated
        again). A :class:`~distoxcal.sim_change.Change` or ``"KIND:SIZE"`` is sized under
        :attr:`truth`, its axis drawn from ``rng`` unless it names one. Returns the concrete
        change. The second sensor set (a Cavway's) carries the same change on its readings."""
        if isinstance(change, str):
            change = parse_change(change)
        if isinstance(change, Change):
            if self.truth is None:
                raise OptionError("change", change.text(), "an instrument whose true "
                                  "calibration is known (simulated shots of a seed, or a "
                                  "simulated caver), or a concrete RawChange")
            change = realise(change, self.truth, rng=rng)
        with self.lock:
            self.change = change
            self.change_from = self.shots_taken
            self.log.append("changed: " + ("none" if change is None else
                                           f"{change.kind} {change.size_deg:.3g} deg"))
        return change

    def _changed(self, raw: tuple[int, ...] | None) -> tuple[int, ...] | None:
        c = self.change
        if raw is None or c is None or self.shots_taken < self.change_from:
            return raw
        out = np.clip(np.rint(c.apply(np.asarray(raw, dtype=np.float64))), -32768, 32767)
        return tuple(int(v) for v in out)

    # -- shots --------------------------------------------------------------------------------
    def _take(self, row: Row) -> None:
        """Store a calibration shot: the packets to send (changed, if the instrument is)."""
        raw, raw2 = row
        raw, raw2 = self._changed(raw) or raw, self._changed(raw2)
        name = self.family.name
        self.shots_taken += 1
        number = self.shots_taken & 0xFF if name == "x310" else 0
        if name in ("a3", "x310"):
            self._queue.append(encode_calibration("G", _xyz(raw, 0), seq=0, number=number))
            self._queue.append(encode_calibration("M", _xyz(raw, 3), seq=0, number=number))
        elif name == "ble":
            self._queue.append(b"\x02" + encode_calibration("G", _xyz(raw, 0), seq=0, number=number)
                               + encode_calibration("M", _xyz(raw, 3), seq=0, number=number))
        else:
            self._queue.append(encode_cavway(raw, raw2 or raw, seq=0,
                                             time=int(time.time())))

    def _take_measurement(self) -> None:
        name = self.family.name
        m = encode_measurement(3.21, 123.4, -5.6, seq=0)
        v = encode_vector(12600, 19000, 60.0, seq=0)
        if name in ("a3", "x310"):
            self._queue.append(m)
            if name == "x310":
                self._queue.append(v)
        elif name == "ble":
            self._queue.append(b"\x01" + m + v)
        else:
            self._queue.append(encode_cavway((0,) * 6, (0,) * 6, seq=0, kind=CAVWAY_SHOT))

    def take_shot(self, row: Row | None = None) -> bool:
        """Take a shot now: ``row``, or the next of the source. False when the source is dry."""
        with self.lock:
            if row is None:
                row = next(self._source, None)
                if row is None:
                    return False
            self._take(row)
            return True

    def _trigger(self) -> None:
        # A measure takes the shot the laser points at: the log says whether it was on (a
        # calibration shot is laser on, then measure: calibration.md 7.1); it goes off after.
        self.log.append(f"trigger, laser {'on' if self.laser_on else 'off'}")
        self.laser_on = False
        if self.calibration_mode:
            if not self.take_shot():
                self.log.append("trigger: no more shots")
        else:
            self._take_measurement()

    def _with_seq(self, packet: bytes, seq: int) -> bytes:
        p = bytearray(packet)
        name = self.family.name
        if name in ("a3", "x310"):
            p[0] |= seq
        elif name == "ble":
            p[1] |= seq
            p[9] |= seq
        else:
            p[1] = (p[1] & 0x7F) | seq
        return bytes(p)

    def _outstanding_seq(self) -> int:
        p = self._outstanding
        assert p is not None
        return (p[0] if self.family.name in ("a3", "x310") else p[1]) & 0x80

    # -- link ---------------------------------------------------------------------------------
    def connect(self, now: float | None = None) -> None:
        """A host connected: send the waiting packet at once."""
        with self.lock:
            self.connected = True
            self._inbuf.clear()
            self._last_sent = -1e9
            self.log.append("connected")

    def disconnect(self) -> None:
        """The host went away (or the link dropped): keep every unacknowledged packet."""
        with self.lock:
            self.connected = False
            self._replies.clear()
            self._inbuf.clear()
            self.log.append("disconnected")

    def take_hangup(self) -> bool:
        """Whether a fault wants the link dropped now (asked once)."""
        with self.lock:
            h, self._hangup = self._hangup, False
            return h

    def _silent(self, now: float) -> bool:
        return now < self._silent_until

    # -- host to instrument ---------------------------------------------------------------------
    def feed(self, data: bytes, now: float | None = None) -> None:
        """Take bytes the host sent (raw on SPP, framed on BLE)."""
        now = time.monotonic() if now is None else now
        with self.lock:
            if not self.connected or self._silent(now):
                return
            self._inbuf += data
            self._last_in = now
            self._process(now)
            self.bytes_in += len(data)
            hook = self.on_input
        if hook is not None:
            hook(self.bytes_in)

    def _process(self, now: float) -> None:
        if self.family.link == "ble":
            for payload in unframe(self._inbuf):
                self._payload(payload)
            return
        buf = self._inbuf
        while buf:
            b = buf[0]
            quiet = now - self._last_in >= self.input_gap
            if b in (0x55, 0xD5):
                self._ack(b)
                del buf[0]
            elif b == 0x38:
                if len(buf) >= 3:
                    self._read(buf[1] | buf[2] << 8, 4, spp=True)
                    del buf[:3]
                elif quiet:
                    if len(buf) == 1 and self.family.name == "x310":
                        self._trigger()
                    del buf[:len(buf)]
                else:
                    break
            elif b == 0x39:
                if len(buf) >= 7:
                    self._write(buf[1] | buf[2] << 8, bytes(buf[3:7]), spp=True)
                    del buf[:7]
                elif quiet:
                    del buf[:len(buf)]  # a truncated write: ignored
                else:
                    break
            else:
                self._command(b)
                del buf[0]

    def _payload(self, p: bytes) -> None:
        if len(p) == 1:
            if p[0] in (0x55, 0xD5):
                self._ack(p[0])
            elif p[0] == 0x38:
                self._trigger()
            else:
                self._command(p[0])
        elif p[0] == BLOCK_READ and len(p) == 4:
            self._read(p[1] | p[2] << 8, p[3], spp=False)
        elif p[0] == BLOCK_WRITE and len(p) >= 4 and len(p) == 4 + p[3]:
            self._write(p[1] | p[2] << 8, p[4:], spp=False)
        else:
            self.log.append(f"ignored payload {p.hex()}")

    def _ack(self, b: int) -> None:
        if self._outstanding is not None and b & 0x80 == self._outstanding_seq():
            self._outstanding = None
            self.acks += 1

    def _command(self, b: int) -> None:
        name = self.family.name
        if name == "cavway" and b in (0x30, 0x31, 0x32):
            if b == 0x32:
                self._set_mode(not self.calibration_mode)
            else:
                enter = 0x31 if self.cavway_dialect == "sexytopo" else 0x30
                self._set_mode(b == enter)
        elif b in (0x30, 0x31):
            self._set_mode(b == 0x31)
        elif b in (0x32, 0x33):
            self.silent_mode = b == 0x33
        elif b == 0x35 and name == "x310" and self.family.accepts_remote_shot(self.firmware)[0]:
            self._trigger()
        elif b in (0x36, 0x37) and name != "a3":
            self.laser_on = b == 0x36
        elif b == 0x34 and name != "a3":
            self.log.append("power off asked (ignored by the simulator)")
        else:
            self.log.append(f"ignored byte {b:02x}")

    def _read(self, address: int, n: int, *, spp: bool) -> None:
        if spp:
            self._replies.append(encode_reply(address, bytes(self.memory[address:address + 4])))
        elif n % 4 == 0 and 0 < n <= MAX_BLOCK and address + n <= 0x10000:
            self._replies.append(struct.pack("<BHB", BLOCK_READ, address, n)
                                 + bytes(self.memory[address:address + n]))

    def _write(self, address: int, data: bytes, *, spp: bool) -> None:
        self.writes += 1
        buf = bytearray(data)
        if self.faults.wrong_echo_on_write == self.writes and buf:
            buf[len(buf) // 2] ^= 0x5A
            self.log.append(f"fault: write {self.writes} stores a wrong byte")
        end = address + len(buf)
        writable = _WRITABLE_BY_FAMILY[self.family.name]
        if end <= 0x10000 and any(lo <= address and end <= hi for lo, hi in writable):
            self.memory[address:end] = buf
        stored = bytes(self.memory[address:end])
        if spp:
            self._replies.append(encode_reply(address, stored))
        else:
            self._replies.append(struct.pack("<BHB", BLOCK_WRITE, address, len(buf)) + stored)

    # -- instrument to host ---------------------------------------------------------------------
    def poll(self, now: float | None = None) -> list[bytes]:
        """What to send now: replies, then the outstanding data packet when it is due."""
        now = time.monotonic() if now is None else now
        with self.lock:
            if (self._next_shot is not None and now >= self._next_shot
                    and (self.shot_ready is None or self.shot_ready())):
                self.take_shot()
                self._next_shot = now + (self.shot_interval or 0)
            if not self.connected or self._silent(now):
                return []
            if self._inbuf:
                self._process(now)
            out: list[bytes] = []
            while self._replies and not self._hangup:
                out += self._emit(self._replies.popleft(), now)
            if self._outstanding is None and self._queue:
                self._outstanding = self._with_seq(self._queue.popleft(), self._seq)
                self._seq ^= 0x80
                self._last_sent = -1e9
            if (self._outstanding is not None and not self._hangup and not self._silent(now)
                    and now - self._last_sent >= self.retransmit):
                if self._last_sent > -1e9:
                    self.retransmissions += 1
                self._last_sent = now
                out += self._emit(self._outstanding, now)
            return out

    def _emit(self, packet: bytes, now: float) -> list[bytes]:
        f = self.faults
        self.packets_sent += 1
        k = self.packets_sent
        out: list[bytes] = []
        if f.garbage_every and k % f.garbage_every == 0:
            n = self._rng.randint(1, f.garbage_length)
            out.append(bytes(self._rng.randrange(256) for _ in range(n)))
        for _ in range(2 if f.send_twice else 1):
            data = packet
            if f.drop_one_in:
                data = bytes(b for b in packet if self._rng.randrange(f.drop_one_in))
            out.append(data)
        if f.disconnect_after == k and not self._disconnected_once:
            self._disconnected_once = True
            self._hangup = True
            self.log.append(f"fault: link dropped after packet {k}")
        if f.silent_after == k:
            self._silent_until = now + f.silent_for
            self.log.append(f"fault: silent for {f.silent_for} s after packet {k}")
        return [d for d in out if d]
