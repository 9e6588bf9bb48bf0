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
    Device,
    Settings,
    connect,
    decode_image,
    image_to_block,
    list_serial_ports,
    open_serial,
    read_coefficients,
)
from distoxcal.device.ble_link import ClientFactory
from distoxcal.device.family import FAMILIES, get_family
from distoxcal.device.identity import Identity, identify
from distoxcal.store import NotFoundError
from distoxcal.web.errors import ApiError
from distoxcal.web.models import Connect, Download
from distoxcal.workflow import (
    download_into,
    match_instrument,
    open_calibration,
    preflight,
    source_from_backup,
    source_from_store,
    write,
)
from distoxcal.workflow.linking import (
    LinkChoice,
    LinkNotFoundError,
    check_found,
    check_not_other,
    choose_link,
    keep_address,
)
from distoxcal.workflow.matching import check_family

if TYPE_CHECKING:
    from distoxcal.web.state import Workbench

__all__ = ["DeviceManager", "DeviceSession", "Event"]

_EVENTS_KEPT = 5000
_RESTORE_HINT = ("POST /api/device/restore?backup_id={id} (or distoxcal device write-coeff "
                 "--restore {id})")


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
    identity: Identity
    server: Any = None
    simulator: Any = None
    calibration_mode: bool = False
    lock: threading.Lock = field(default_factory=threading.Lock)
    download: _Download | None = None
    pending: dict[str, int] = field(default_factory=dict)
    writing: threading.Lock = field(default_factory=threading.Lock)
    """Held by a coefficient write from its backup to its read-back or restore: closing waits
    for it, so that a disconnect or the server's shutdown never cuts a write short."""

    def close(self, write_wait: float = 60.0) -> None:
        """Stop the download, wait for a write under way (at most ``write_wait`` seconds),
        close the link, stop the simulator."""
        if self.download is not None:
            self.download.stop.set()
            self.download.thread.join(10)
        if self.writing.acquire(timeout=write_wait):
            self.writing.release()
        with suppress(Exception):
            self.device.close()
        if self.server is not None:
            with suppress(Exception):
                self.server.stop()


CLIENT_FACTORY: ClientFactory | None = None
"""The GATT client behind a BLE connection (None: bleak's). Tests put the simulator's fake here,
as for the command line's ``--ble``."""


class DeviceManager:
    """The workbench's one instrument connection, and the events it makes."""

    def __init__(self, workbench: Workbench, settings: Settings) -> None:
        self.workbench = workbench
        self.settings = settings
        self.session: DeviceSession | None = None
        self.guided: Any = None
        """The guided session's runner, once made (:class:`~distoxcal.web.guided_session.
        GuidedRunner` registers itself): a disconnect pauses it first."""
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
            "identity": s.identity.to_dict(),
            "download": None if dl is None else {
                "calibration_id": dl.calibration_id, "name": dl.name,
                "running": dl.thread.is_alive(), "taken": dl.taken, "reason": dl.reason,
                "error": dl.error, "hint": _download_hint(dl, s.calibration_mode)},
            "last_event": self.last_event,
        }

    @staticmethod
    def ports() -> dict[str, Any]:
        """The serial ports that may be instruments."""
        return {"serial": list_serial_ports(), "families": list(FAMILIES)}

    def connect(self, req: Connect) -> dict[str, Any]:
        """Open a connection (closing the one before) and read firmware and mode."""
        with self._lock:
            self.disconnect()
            inst = None
            if req.instrument_id is not None:
                with self.workbench.store() as st:
                    inst = st.instrument(req.instrument_id)
            server = sim = None
            chosen = None
            # The family asked for, else the instrument's, else asked of the instrument on a
            # serial port (the command line's rule, device.open_serial).
            known = req.family or (inst.family if inst is not None and inst.family in FAMILIES
                                   else None)
            if known is None and req.transport != "serial":
                raise ApiError(422, "the family of a BLE or a simulated instrument: nothing "
                                    "over the link tells a DistoX BLE from a Cavway X1",
                               "family")
            if req.transport in ("serial", "ble"):
                chosen = self._link(req, inst, known)
                if known is None:
                    assert chosen.port is not None
                    dev = open_serial(chosen.port, self.settings)
                else:
                    dev = connect(known, port=chosen.port, ble=chosen.ble,
                                  settings=self.settings, client_factory=CLIENT_FACTORY)
            else:
                assert known is not None
                dev, server, sim = self._simulated(req, known)
            fam_key = dev.family.key
            try:
                ident = identify(dev)
                if inst is not None:
                    check_family(inst, ident.family)
                    with self.workbench.store() as st:
                        if chosen is not None:
                            check_found(st, chosen, ident, instrument=inst.name)
                        if req.transport == "ble":
                            keep_address(st, inst, dev.link.name)
                fw = ident.firmware
                mode = dev.calibration_mode()
            except BaseException:
                dev.close()
                if server is not None:
                    server.stop()
                raise
            self.session = DeviceSession(
                family=fam_key, transport=req.transport, device=dev, link=dev.link.name,
                firmware=str(fw), instrument_id=req.instrument_id, identity=ident,
                server=server, simulator=sim, calibration_mode=mode)
            self.emit("connected", family=fam_key, link=dev.link.name, firmware=str(fw),
                      calibration_mode=mode, identity=ident.to_dict())
            return self.status()

    def _link(self, req: Connect, inst: Any, family: str | None) -> LinkChoice:
        """The port or address asked for; left empty, the instrument's stored address, or the
        one port or BLE instrument a scan finds (the command line's rule)."""
        serial = req.transport == "serial"
        given = req.port if serial else req.address
        if given:
            return LinkChoice(given if serial else None, None if serial else given, "given")
        field, what = (("port", "serial port (the list offers those found)") if serial
                       else ("address", "BLE address"))
        # a family still to be asked of the instrument is an A3 or a DistoX2: a serial port
        fam = get_family(family or "x310")
        if fam.link != req.transport:
            raise ApiError(422, f"a {fam.title} is reached by "
                                f"{'BLE' if fam.link == 'ble' else 'a serial port'}", field)
        try:
            with self.workbench.store() as st:
                return choose_link(st, fam, instrument=None if inst is None else inst.name)
        except LinkNotFoundError as e:
            raise ApiError(422, f"{e.reason}: fill in the {what}", field) from None

    def _simulated(self, req: Connect, family: str) -> tuple[Device, Any, Any]:
        from distoxcal.device.sim import (
            PtyServer,
            SimulatedInstrument,
            fake_client_factory,
            simulated_shots,
        )

        fam = get_family(family)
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
        """Close the connection, if any: a guided session running on it is paused first (its
        shots kept, calibration mode switched off), a write under way finished."""
        if self.guided is not None:
            self.guided.pause()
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
        """The instrument's coefficients; with ``store_in``, kept as a backup of the instrument,
        read for that calibration."""
        with self._exclusive() as s:
            image = read_coefficients(s.device)
        block = image_to_block(s.family, image)
        stored = None
        if store_in is not None:
            with self.workbench.store() as st:
                cal = st.calibration(store_in)
                inst, _ = match_instrument(st, s.identity, calibration=cal)
                stored = st.add_backup(inst.id, block, calibration=cal.id,
                                       origin=f"read from {s.link}", read_at=time.time()).id
        sets = decode_image(s.family, image)
        return {"image_hex": image.hex(), "coeff_hex": block.hex(), "backup_id": stored,
                "sets": [{k: v.tolist() for k, v in c.items() if k != "block"} for c in sets]}

    # -- download -------------------------------------------------------------------------------
    def start_download(self, req: Download) -> dict[str, Any]:
        """Start downloading into a calibration (made, on the instrument, when new)."""
        with self._exclusive() as s:
            if (req.calibration_id is None) == (req.new_name is None):
                raise ApiError(422, "pick a calibration, or name a new one", "calibration_id")
            with self.workbench.store() as st, st.atomic():
                if req.calibration_id is not None:
                    cal = st.calibration(req.calibration_id)
                    check_family(st.instrument(cal.instrument_id), s.identity.family)
                    made = False
                else:
                    assert req.new_name is not None
                    # a new calibration in the workbench is on the connected instrument, which
                    # is added (and named in the event) only when asked (the workflow's rule)
                    try:
                        cal, inst, _, made = open_calibration(
                            st, s.identity, req.new_name,
                            instrument=None if s.instrument_id is None else str(
                                st.instrument(s.instrument_id).name),
                            address=s.link if s.transport == "ble" else None,
                            add_instrument=req.add_instrument,
                            fallback_name=f"Simulated {s.identity.family.title}"
                            if s.transport == "simulated" else s.link, new=True)
                    except NotFoundError:
                        if req.add_instrument or s.instrument_id is not None:
                            raise
                        raise ApiError(409, "The store does not know the instrument connected "
                                       f"(a {s.identity.describe()}): choose it as the "
                                       "instrument in the store when you connect, or tick "
                                       "'add the instrument to the store' to add it",
                                       "add_instrument") from None
                    s.instrument_id = inst.id
            if req.mode and not s.calibration_mode:
                s.calibration_mode = s.device.set_calibration_mode(True)
                self.emit("mode", calibration_mode=s.calibration_mode)
            stop = threading.Event()
            dl = _Download(cal.id, cal.name, threading.Thread(), stop)
            dl.thread = threading.Thread(target=self._run_download, args=(s, dl, cal, req),
                                         name="distoxcal-download", daemon=True)
            s.download = dl
            self.emit("download", calibration_id=cal.id, name=cal.name, running=True,
                      instrument=cal.instrument, instrument_added=made,
                      identity=s.identity.to_dict())
            dl.thread.start()
        return self.status()

    def _run_download(self, s: DeviceSession, dl: _Download, cal: Any, req: Download) -> None:
        with s.lock, self.workbench.store() as st:
            def shot(one: Any, seq: int) -> None:
                dl.taken += 1
                self.emit("shot", calibration_id=cal.id, seq=seq, raw=list(one.raw),
                          raw2=None if one.raw2 is None else list(one.raw2),
                          number=one.number, taken=dl.taken)

            try:
                out = download_into(st, s.device, cal, count=req.count, idle=req.idle,
                                    should_stop=dl.stop.is_set, on_shot=shot)
                dl.reason = out.reason
                self.emit("done", calibration_id=cal.id, taken=dl.taken, reason=out.reason,
                          events=out.events, notes=out.notes, rejected=out.rejected)
            except Exception as e:
                dl.reason, dl.error = "error", str(e)
                self.emit("error", calibration_id=cal.id, taken=dl.taken, message=str(e))

    def stop_download(self) -> dict[str, Any]:
        """Stop the download and wait for it to end."""
        s = self._session()
        dl = s.download
        if dl is None:
            raise ApiError(409, "no download is running")
        # one that has ended already (its count reached, idle, an error) is stopped: say how
        dl.stop.set()
        dl.thread.join(10)
        return self.status()

    # -- coefficients ---------------------------------------------------------------------------
    def _preflight(self, s: DeviceSession, result_id: int) -> tuple[Any, Any, Any]:
        with self.workbench.store() as st:
            res = st.result(result_id)
            cal = st.calibration(res.calibration_id)
            source = source_from_store(st, cal.id, result_id=res.id)
        return preflight(source, s.family, s.identity.firmware), cal, res

    def check_upload(self, result_id: int) -> dict[str, Any]:
        """What speaks against writing a result to the instrument, and a confirmation code.

        The pre-flight is the command line's (:func:`distoxcal.workflow.preflight`): ``errors``
        stop the write, ``warnings`` ask for the confirmation; one more warning here, when the
        calibration is another instrument's than the one connected.
        """
        s = self._session()
        pf, cal, res = self._preflight(s, result_id)
        notes = list(pf.warnings)
        if s.instrument_id is not None and cal.instrument_id != s.instrument_id:
            notes.append(f"calibration {cal.name!r} is of instrument {cal.instrument!r}, not "
                         "of the one connected")
        code = None
        if not pf.errors:
            code = secrets.token_hex(8)
            s.pending = {code: res.id}
        return {"result_id": res.id, "calibration": cal.name, "coeff_hex": res.block.hex(),
                "errors": list(pf.errors), "warnings": notes, "confirm": code,
                "verdict": pf.source.verdict, "question": pf.question(s.link)}

    def upload(self, result_id: int, confirm: str) -> dict[str, Any]:
        """Write a result's block, after a backup of the instrument's own; read back; restore on
        a mismatch. Needs the code :meth:`check_upload` gave for this result."""
        s = self._session()
        if s.pending.get(confirm) != result_id:
            raise ApiError(409, "confirm the write first (the warnings were not seen for this "
                                "result)", "confirm")
        s.pending = {}
        pf, cal, res = self._preflight(s, result_id)
        with self._exclusive(), self.workbench.store() as st:
            inst, _ = match_instrument(st, s.identity, calibration=cal)
            with s.writing:
                w = write(s.device, pf, store=st, instrument=inst.id,
                          restore_hint=_RESTORE_HINT)
        self.emit("upload", result_id=res.id, ok=w.ok, holds=w.holds, message=w.message)
        return {**w.to_dict(), "ok": w.ok}

    def restore(self, backup_id: int) -> dict[str, Any]:
        """Write a backup of the connected instrument back (after a backup of what it holds)."""
        s = self._session()
        with self.workbench.store() as st:
            b = st.backup(backup_id)
            inst = st.instrument(b.instrument_id)
            check_family(inst, s.identity.family)
            check_not_other(st, inst, s.identity, s.link)
            pf = preflight(source_from_backup(st, backup_id), s.family, s.identity.firmware)
            with self._exclusive(), s.writing:
                w = write(s.device, pf, store=st, instrument=inst.id,
                          restore_hint=_RESTORE_HINT)
        self.emit("upload", backup_id=backup_id, ok=w.ok, holds=w.holds, message=w.message)
        return {**w.to_dict(), "ok": w.ok}


def _download_hint(dl: _Download, calibration_mode: bool) -> str | None:
    """Why a running download gets no shots, when the reason is known: calibration mode off."""
    if dl.thread.is_alive() and not calibration_mode and dl.taken == 0:
        return ("calibration mode is off, so the instrument sends no calibration shots: stop "
                "the download and start it again with 'switch calibration mode on first' "
                "ticked, or switch the mode on at the instrument")
    return None
