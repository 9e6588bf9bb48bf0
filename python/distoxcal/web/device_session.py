"""The instrument the workbench talks to: one connection at a time, a download in a thread.

A connection is to a serial port (Bluetooth SPP, ``/dev/rfcomm0``), a BLE address, or a
simulated instrument of :mod:`distoxcal.device.sim` (served on a pseudo-terminal through the
real serial transport for the SPP families, through a fake GATT client for the BLE ones). A
download stores each shot in the calibration as it arrives and appends an event that the page
reads as server-sent events; while it runs, the instrument is the download's, and the other
requests wait for it to stop. Writing coefficients needs a confirmation: :meth:`check_upload`
says what speaks against the write and hands out a one-time code that :meth:`upload` takes.
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from distoxcal.device import (
    CalibrationShot,
    Device,
    DeviceError,
    DownloadState,
    Settings,
    connect,
    download,
    image_to_block,
    list_serial_ports,
    read_coefficients,
    write_coefficients,
)
from distoxcal.device.coefficients import cavway_info, decode_image, is_nonlinear
from distoxcal.device.family import get_family
from distoxcal.shots import Shots
from distoxcal.store import calibrations, instruments, results
from distoxcal.store import shots as stored_shots
from distoxcal.store.errors import NotFoundError
from distoxcal.web import quality
from distoxcal.web.errors import ApiError
from distoxcal.web.models import Connect, Download

if TYPE_CHECKING:
    from distoxcal.web.state import Workbench

__all__ = ["MEAN_ERROR_WARNING_DEG", "DeviceManager", "DeviceSession", "Event"]

MEAN_ERROR_WARNING_DEG = 0.5
"""TopoDroid asks before writing a calibration whose average error is larger (5.1)."""
_STORE_FAMILY = {"a3": "A3", "x310": "X310", "ble": "BLE", "cavway": "Cavway"}
_EVENTS_KEPT = 5000


@dataclass(frozen=True)
class Event:
    """One thing that happened on the instrument: ``kind`` and its JSON ``data``."""

    id: int
    kind: str
    data: dict[str, Any]


@dataclass
class _Download:
    calibration_id: int
    name: str
    thread: threading.Thread
    stop: threading.Event
    taken: int = 0
    reason: str | None = None
    error: str | None = None


@dataclass
class DeviceSession:
    """An open instrument, and what the workbench did with it."""

    family: str
    transport: str
    device: Device
    link: str
    firmware: str
    instrument_id: int | None
    server: Any = None
    simulator: Any = None
    calibration_mode: bool = False
    lock: threading.Lock = field(default_factory=threading.Lock)
    download: _Download | None = None
    states: dict[int, DownloadState] = field(default_factory=dict)
    pending: dict[str, int] = field(default_factory=dict)

    def close(self) -> None:
        """Stop the download, close the link, stop the simulator."""
        if self.download is not None:
            self.download.stop.set()
            self.download.thread.join(10)
        with suppress(Exception):
            self.device.close()
        if self.server is not None:
            with suppress(Exception):
                self.server.stop()


class DeviceManager:
    """The workbench's one instrument connection, and the events it makes."""

    def __init__(self, workbench: Workbench, settings: Settings) -> None:
        self.workbench = workbench
        self.settings = settings
        self.session: DeviceSession | None = None
        self._lock = threading.RLock()
        self._events: list[Event] = []
        self._next_event = 1
        self._changed = threading.Condition()

    # -- events ---------------------------------------------------------------------------------
    def emit(self, kind: str, **data: Any) -> Event:
        """Record an event; the event stream hands it to every page listening."""
        with self._changed:
            ev = Event(self._next_event, kind, data)
            self._next_event += 1
            self._events.append(ev)
            del self._events[:-_EVENTS_KEPT]
            self._changed.notify_all()
        return ev

    def events_after(self, after: int, wait: float = 0.0) -> list[Event]:
        """The events after id ``after``; waits up to ``wait`` seconds for one when none is."""
        with self._changed:
            if wait > 0 and not (self._events and self._events[-1].id > after):
                self._changed.wait(wait)
            return [e for e in self._events if e.id > after]

    @property
    def last_event(self) -> int:
        """The id of the latest event (0 before the first)."""
        with self._changed:
            return self._next_event - 1

    # -- connection -----------------------------------------------------------------------------
    def status(self) -> dict[str, Any]:
        """What the instrument page shows: connected or not, family, link, mode, download."""
        s = self.session
        if s is None:
            return {"connected": False, "last_event": self.last_event}
        fam = get_family(s.family)
        dl = s.download
        return {
            "connected": True, "family": s.family, "title": fam.title, "transport": s.transport,
            "link": s.link, "firmware": s.firmware, "calibration_mode": s.calibration_mode,
            "nonlinear_supported": fam.supports_nonlinear(s.device.firmware()),
            "sensor_sets": fam.sensor_sets, "instrument_id": s.instrument_id,
            "download": None if dl is None else {
                "calibration_id": dl.calibration_id, "name": dl.name,
                "running": dl.thread.is_alive(), "taken": dl.taken, "reason": dl.reason,
                "error": dl.error},
            "last_event": self.last_event,
        }

    @staticmethod
    def ports() -> dict[str, Any]:
        """The serial ports that may be instruments."""
        return {"serial": list_serial_ports(), "families": list(_STORE_FAMILY)}

    def connect(self, req: Connect) -> dict[str, Any]:
        """Open a connection (closing the one before) and read firmware and mode."""
        with self._lock:
            self.disconnect()
            if req.instrument_id is not None:
                with self.workbench.store() as st:
                    instruments.get(st.db, req.instrument_id)
            server = sim = None
            if req.transport == "serial":
                if not req.port:
                    raise ApiError(422, "the serial port to connect to", "port")
                dev = connect(req.family, port=req.port, settings=self.settings)
            elif req.transport == "ble":
                if not req.address:
                    raise ApiError(422, "the BLE address to connect to", "address")
                dev = connect(req.family, ble=req.address, settings=self.settings)
            else:
                dev, server, sim = self._simulated(req)
            try:
                fw = dev.firmware()
                mode = dev.calibration_mode()
            except BaseException:
                dev.close()
                if server is not None:
                    server.stop()
                raise
            self.session = DeviceSession(
                family=req.family, transport=req.transport, device=dev, link=dev.link.name,
                firmware=str(fw), instrument_id=req.instrument_id, server=server,
                simulator=sim, calibration_mode=mode)
            self.emit("connected", family=req.family, link=dev.link.name, firmware=str(fw),
                      calibration_mode=mode)
            return self.status()

    def _simulated(self, req: Connect) -> tuple[Device, Any, Any]:
        from distoxcal.device.sim import (
            PtyServer,
            SimulatedInstrument,
            fake_client_factory,
            simulated_shots,
        )

        fam = get_family(req.family)
        sim = SimulatedInstrument(fam, shots=simulated_shots(req.seed,
                                                             two_sensors=fam.sensor_sets == 2),
                                  shot_interval=req.shot_interval)
        if fam.link == "serial":
            server = PtyServer(sim).start()
            try:
                return connect(fam, port=server.path, settings=self.settings), server, sim
            except BaseException:
                server.stop()
                raise
        dev = connect(fam, ble=f"SIM:{fam.name}", settings=self.settings,
                      client_factory=fake_client_factory(sim))
        return dev, None, sim

    def disconnect(self) -> dict[str, Any]:
        """Close the connection, if any."""
        with self._lock:
            s, self.session = self.session, None
            if s is not None:
                s.close()
                self.emit("disconnected", link=s.link)
            return {"connected": False}

    def close(self) -> None:
        """Disconnect (server shutdown)."""
        self.disconnect()

    def _session(self) -> DeviceSession:
        s = self.session
        if s is None:
            raise ApiError(409, "no instrument is connected")
        return s

    @contextmanager
    def _exclusive(self) -> Iterator[DeviceSession]:
        s = self._session()
        if s.download is not None and s.download.thread.is_alive():
            raise ApiError(409, "a download is running: stop it first")
        if not s.lock.acquire(timeout=30):
            raise ApiError(409, "the instrument is busy")
        try:
            yield s
        finally:
            s.lock.release()

    # -- commands -------------------------------------------------------------------------------
    def set_mode(self, on: bool) -> dict[str, Any]:
        """Switch calibration mode on or off, read it back."""
        with self._exclusive() as s:
            s.calibration_mode = s.device.set_calibration_mode(on)
            self.emit("mode", calibration_mode=s.calibration_mode)
        return self.status()

    def read_coefficients(self, store_in: int | None = None) -> dict[str, Any]:
        """The instrument's coefficients; with ``store_in``, kept as a result of that
        calibration."""
        with self._exclusive() as s:
            image = read_coefficients(s.device)
        block = image_to_block(s.family, image)
        stored = None
        if store_in is not None:
            with self.workbench.store() as st:
                cal = calibrations.get(st.db, store_in)
                self._check_sensors(cal.sensors, s.family)
                stored = results.add_imported(st.db, cal, block=block,
                                              origin=f"device:{s.link}").id
        sets = decode_image(s.family, image)
        return {"image_hex": image.hex(), "coeff_hex": block.hex(), "stored_result": stored,
                "sets": [{k: v.tolist() for k, v in c.items() if k != "block"} for c in sets]}

    @staticmethod
    def _check_sensors(sensors: int, family: str) -> None:
        want = get_family(family).sensor_sets
        if sensors != want:
            raise ApiError(422, f"the calibration has {sensors} sensor set(s), the "
                                f"{get_family(family).title} {want}", "calibration_id")

    # -- download -------------------------------------------------------------------------------
    def _instrument_for(self, st: Any, s: DeviceSession) -> Any:
        if s.instrument_id is not None:
            return instruments.get(st.db, s.instrument_id)
        if s.family in ("a3", "x310"):
            # as the command line names it, so that both find the same instrument
            serial = int.from_bytes(s.device.read_memory(0x8008, 4)[:2], "little")
            name = f"DistoX-{serial:04d}"
        elif s.transport == "simulated":
            name = f"Simulated {get_family(s.family).title}"
        else:
            name = s.link
        try:
            inst = st.instrument(name)
        except NotFoundError:
            fw = s.firmware.split(".")
            inst = st.add_instrument(name, family=_STORE_FAMILY[s.family],
                                     address=s.link if s.transport == "ble" else None,
                                     firmware=".".join(fw[:2]))
        s.instrument_id = inst.id
        return inst

    def start_download(self, req: Download) -> dict[str, Any]:
        """Start downloading into a calibration (made, on the instrument, when new)."""
        with self._exclusive() as s:
            if (req.calibration_id is None) == (req.new_name is None):
                raise ApiError(422, "pick a calibration, or name a new one", "calibration_id")
            with self.workbench.store() as st, st.atomic():
                if req.calibration_id is not None:
                    cal = calibrations.get(st.db, req.calibration_id)
                    self._check_sensors(cal.sensors, s.family)
                else:
                    assert req.new_name is not None
                    inst = self._instrument_for(st, s)
                    algorithm = "linear" if s.family in ("a3", "cavway") else "auto"
                    cal = st.new_calibration(req.new_name, instrument=inst.name,
                                             algorithm=algorithm,
                                             sensors=get_family(s.family).sensor_sets)
                table = st.shots(cal)
            last: tuple[int, ...] | None = None
            if len(table):
                last = tuple(int(v) for v in table.shots.raw[-1])
                if table.shots.raw2 is not None:
                    last += tuple(int(v) for v in table.shots.raw2[-1])
            stop = threading.Event()
            dl = _Download(cal.id, cal.name, threading.Thread(), stop)
            dl.thread = threading.Thread(target=self._run_download,
                                         args=(s, dl, cal, req, last),
                                         name="distoxcal-download", daemon=True)
            s.download = dl
            self.emit("download", calibration_id=cal.id, name=cal.name, running=True)
            dl.thread.start()
        return self.status()

    def _run_download(self, s: DeviceSession, dl: _Download, cal: Any, req: Download,
                      last: tuple[int, ...] | None) -> None:
        with s.lock, self.workbench.store() as st:
            def sink(shot: CalibrationShot | None, state: DownloadState) -> None:
                s.states[cal.id] = state
                if shot is None:
                    return
                one = Shots.from_arrays([shot.raw],
                                        raw2=None if shot.raw2 is None else [shot.raw2])
                seq = stored_shots.add(st.db, calibrations.get(st.db, cal.id), one,
                                       times=[shot.received])[0]
                dl.taken += 1
                self.emit("shot", calibration_id=cal.id, seq=seq, raw=list(shot.raw),
                          raw2=None if shot.raw2 is None else list(shot.raw2),
                          number=shot.number, taken=dl.taken)

            try:
                report = download(s.device, sink, state=s.states.get(cal.id), count=req.count,
                                  idle=req.idle, should_stop=dl.stop.is_set, last_shot=last)
                dl.reason = report.reason
                self.emit("done", calibration_id=cal.id, taken=dl.taken, reason=report.reason,
                          events=report.events)
            except Exception as e:
                dl.reason, dl.error = "error", str(e)
                self.emit("error", calibration_id=cal.id, taken=dl.taken, message=str(e))

    def stop_download(self) -> dict[str, Any]:
        """Stop the download and wait for it to end."""
        s = self._session()
        dl = s.download
        if dl is None or not dl.thread.is_alive():
            raise ApiError(409, "no download is running")
        dl.stop.set()
        dl.thread.join(10)
        return self.status()

    # -- coefficients ---------------------------------------------------------------------------
    def _block_for(self, result_id: int) -> tuple[Any, Any, Any]:
        with self.workbench.store() as st:
            res = results.get(st.db, result_id)
            cal = calibrations.get(st.db, res.calibration_id)
            cov = quality.coverage_for(res, st.shots(cal))
        if res.block is None:
            raise ApiError(422, f"result {res.id} has no coefficient block", "result_id")
        return res, cal, cov

    def check_upload(self, result_id: int) -> dict[str, Any]:
        """What speaks against writing a result to the instrument, and a confirmation code.

        ``errors`` stop the write (a block the instrument cannot hold); ``warnings`` ask for
        the confirmation TopoDroid asks for (coverage under 95 %, an average error over 0.5°),
        and more: not converged, an imported block, another instrument's calibration.
        """
        s = self._session()
        res, cal, cov = self._block_for(result_id)
        fam = get_family(s.family)
        errors: list[str] = []
        notes: list[str] = []
        block = bytes(res.block)
        if len(block) != fam.block_length:
            errors.append(f"the {fam.title} takes a {fam.block_length}-byte block; this result "
                          f"has {len(block)} bytes"
                          + (" (compute both sensor sets)" if fam.sensor_sets == 2 else ""))
        elif is_nonlinear(block) and not fam.supports_nonlinear(s.device.firmware()):
            errors.append(f"the block has a non-linear term and the {fam.title} with firmware "
                          f"{s.firmware} cannot take one: compute a linear calibration")
        delta = res.figures.get("delta_deg")
        if delta is not None and delta > MEAN_ERROR_WARNING_DEG:
            notes.append(f"average error {delta:.2f}° is above {MEAN_ERROR_WARNING_DEG}°")
        if cov and cov.get("available") and cov.get("raw_percent") is not None \
                and cov["raw_percent"] < 95:
            notes.append(f"angle coverage {cov['raw_percent']:.1f} % is below 95 %")
        elif not cov or not cov.get("available"):
            notes.append("coverage not checked: this build has no coverage function yet")
        if res.converged is False:
            notes.append("the computation did not converge")
        if not res.results:
            notes.append(f"an imported block ({res.origin}), not computed here")
        if s.instrument_id is not None and cal.instrument_id != s.instrument_id:
            notes.append(f"calibration {cal.name!r} is of instrument {cal.instrument!r}, not "
                         "of the one connected")
        code = None
        if not errors:
            code = secrets.token_hex(8)
            s.pending = {code: res.id}
        return {"result_id": res.id, "calibration": cal.name, "coeff_hex": block.hex(),
                "errors": errors, "warnings": notes, "confirm": code,
                "question": f"Write result {res.id} of {cal.name} to the {fam.title} on "
                            f"{s.link}?"}

    def upload(self, result_id: int, confirm: str) -> dict[str, Any]:
        """Write a result's block, after a backup kept as a result; read back; restore on a
        mismatch. Needs the code :meth:`check_upload` gave for this result."""
        s = self._session()
        if s.pending.get(confirm) != result_id:
            raise ApiError(409, "confirm the write first (the warnings were not seen for this "
                                "result)", "confirm")
        s.pending = {}
        res, cal, _ = self._block_for(result_id)
        block = bytes(res.block)
        info = None
        if s.family == "cavway":
            f = res.figures
            info = cavway_info(time_s=int(time.time()), delta_deg=f.get("delta_deg"),
                               stddev_deg=f.get("delta_stddev_deg"),
                               max_error_deg=f.get("max_error_deg"), dip_deg=f.get("dip_deg"))
        backup_id: list[int] = []

        def keep(image: bytes) -> None:
            with self.workbench.store() as st:
                r = results.add_imported(st.db, calibrations.get(st.db, cal.id),
                                         block=image_to_block(s.family, image),
                                         origin=f"backup:{s.link} before result {res.id}")
                backup_id.append(r.id)

        with self._exclusive():
            try:
                w = write_coefficients(s.device, block, info=info, on_backup=keep)
            except DeviceError as e:
                self.emit("upload", result_id=res.id, ok=False, message=str(e))
                raise
        self.emit("upload", result_id=res.id, ok=w.ok, message=w.message)
        return {"holds": w.holds, "written": w.written, "restored": w.restored,
                "message": w.message, "error": w.error, "ok": w.ok,
                "backup_result_id": backup_id[0] if backup_id else None}
