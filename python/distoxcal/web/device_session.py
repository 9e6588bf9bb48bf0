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
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from distoxcal.store import NotFoundError
from distoxcal.web.errors import ApiError
from distoxcal.web.models import Connect, Download
from distoxcal.workflow import (
    FAMILIES,
    ClientFactory,
    Device,
    Identity,
    LinkNotFoundError,
    Settings,
    Simulator,
    check_family,
    download_into,
    get_family,
    list_serial_ports,
    match_instrument,
    open_calibration,
    open_instrument,
    preflight,
    read_backup,
    restore_source,
    set_port_holder,
    source_from_store,
    write,
)
from distoxcal.workflow.journaled import claim_for, device_key, settle, unfinished_message

if TYPE_CHECKING:
    from distoxcal.web.state import Workbench

__all__ = ["DeviceManager", "DeviceSession", "Event"]

_EVENTS_KEPT = 5000
_WRITER = "the workbench"
"""How the workbench names itself to a second writer (the write lock, the port)."""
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
    ended: bool = False

    @property
    def running(self) -> bool:
        """Whether it still downloads (its thread may live a moment longer)."""
        return self.thread.is_alive() and not self.ended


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
        self.checking: Any = None
        """The instrument check's runner, once made (:class:`~distoxcal.web.check_session.
        CheckRunner`): a disconnect abandons it first."""
        self._lock = threading.RLock()
        self._events: list[Event] = []
        self._next_event = 1
        self._changed = threading.Condition()
        set_port_holder(_WRITER)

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
        """What the instrument page shows: connected or not, family, link, mode, download.

        ``last_event`` is read first: the status shows all that its events up to that id told
        (a download's end too), so that a page can tell an older status from a newer one.
        """
        last = self.last_event
        s = self.session
        if s is None:
            return {"connected": False, "last_event": last}
        fam = get_family(s.family)
        dl = s.download
        return {
            "connected": True, "family": s.family, "title": fam.title, "transport": s.transport,
            "link": s.link, "firmware": s.firmware, "calibration_mode": s.calibration_mode,
            "nonlinear_supported": fam.supports_nonlinear(s.device.firmware()),
            "sensor_sets": fam.sensor_sets, "instrument_id": s.instrument_id,
            "identity": s.identity.to_dict(),
            "unfinished_writes": self._open_writes(s),
            "download": None if dl is None else {
                "calibration_id": dl.calibration_id, "name": dl.name,
                "running": dl.running, "taken": dl.taken, "reason": dl.reason,
                "error": dl.error, "hint": _download_hint(dl, s.calibration_mode)},
            "last_event": last,
        }

    def _open_writes(self, s: DeviceSession) -> list[dict[str, Any]]:
        """The connected instrument's journaled writes not ended (under way, or unfinished)."""
        with self.workbench.store() as st:
            return [{**e.to_dict(), "message": unfinished_message(e, None)}
                    for e in st.open_writes(key=device_key(s.device, s.identity))]

    def _refuse_unfinished(self, s: DeviceSession) -> list[str]:
        """Why nothing may be written or backed up while an unfinished write is open."""
        with self.workbench.store() as st:
            return [unfinished_message(e, None) + ": restore the old block or finish the write "
                    "first (POST /api/device/unfinished)"
                    for e in st.open_writes(key=device_key(s.device, s.identity))
                    if e.sent_anything]

    def settle_unfinished(self, action: str) -> dict[str, Any]:
        """Settle the unfinished writes of the connected instrument: ``restore`` writes the old
        block back, ``finish`` the new one (where it holds one whole block, either closes it)."""
        done = []
        with self._exclusive() as s, self.workbench.store() as st, \
                claim_for(st, s.device, s.identity, writer=_WRITER) as c, s.writing:
            for e in list(c.unfinished):
                done.append(settle(s.device, c, e, action).to_dict())
        for d in done:
            self.emit("unfinished", **d)
        return {**self.status(), "settled": done}

    @staticmethod
    def ports() -> dict[str, Any]:
        """The serial ports that may be instruments."""
        return {"serial": list_serial_ports(), "families": list(FAMILIES)}

    def connect(self, req: Connect) -> dict[str, Any]:
        """Open a connection (closing the one before) and read firmware and mode, by the one
        door the command line opens it by too (:func:`distoxcal.workflow.open_instrument`)."""
        with self._lock:
            self.disconnect()
            simulated = req.transport == "simulated"
            with self.workbench.store() as st:
                try:
                    conn = open_instrument(
                        st, family=req.family, port=req.port if req.transport == "serial"
                        else None, ble=req.address if req.transport == "ble" else None,
                        transport=req.transport, instrument=req.instrument_id,
                        simulator=Simulator(req.seed, req.shot_interval, req.change)
                        if simulated else None,
                        settings=self.settings, client_factory=CLIENT_FACTORY)
                except LinkNotFoundError as e:
                    field, what = (("port", "serial port (the list offers those found)")
                                   if req.transport == "serial" else ("address", "BLE address"))
                    raise ApiError(422, f"{e.reason}: fill in the {what}", field) from None
            try:
                mode = conn.device.calibration_mode()
            except BaseException:
                conn.close()
                raise
            dev, ident = conn.device, conn.identity
            fam_key = dev.family.key
            self.session = DeviceSession(
                family=fam_key, transport=req.transport, device=dev, link=dev.link.name,
                firmware=str(ident.firmware), instrument_id=req.instrument_id, identity=ident,
                server=conn.server, simulator=conn.simulator, calibration_mode=mode)
            self.emit("connected", family=fam_key, link=dev.link.name,
                      firmware=str(ident.firmware), calibration_mode=mode,
                      identity=ident.to_dict())
            return self.status()

    def disconnect(self) -> dict[str, Any]:
        """Close the connection, if any: a guided session running on it is paused first (its
        shots kept, calibration mode switched off), a write under way finished."""
        if self.guided is not None:
            self.guided.pause()
        if self.checking is not None:
            self.checking.pause()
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
        if s.download is not None and s.download.running:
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
        read for that calibration (:func:`distoxcal.workflow.read_backup`, as ``device
        read-coeff --store`` keeps it)."""
        with self._exclusive() as s:
            if store_in is None:
                return read_backup(s.device, s.identity).to_dict()
            refused = self._refuse_unfinished(s)
            if refused:  # no backup is taken of what an unfinished write left
                raise ApiError(409, "; ".join(refused))
            with self.workbench.store() as st:
                return read_backup(s.device, s.identity, st, calibration=store_in).to_dict()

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
                end: tuple[str, dict[str, Any]] = ("done", {
                    "calibration_id": cal.id, "taken": dl.taken, "reason": out.reason,
                    "events": out.events, "notes": out.notes, "rejected": out.rejected})
            except Exception as e:
                dl.reason, dl.error = "error", str(e)
                end = ("error", {"calibration_id": cal.id, "taken": dl.taken, "message": str(e)})
        # told once the instrument is free: a page that reads the status on this event sees the
        # download ended (it saw it running, and Stop refused, while the thread was finishing)
        dl.ended = True
        self.emit(end[0], **end[1])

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
        errors = list(pf.errors) + self._refuse_unfinished(s)
        code = None
        if not errors:
            code = secrets.token_hex(8)
            s.pending = {code: res.id}
        return {"result_id": res.id, "calibration": cal.name, "coeff_hex": res.block.hex(),
                "errors": errors, "warnings": notes, "confirm": code,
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
                          restore_hint=_RESTORE_HINT, identity=s.identity, writer=_WRITER)
        self.emit("upload", result_id=res.id, ok=w.ok, holds=w.holds, message=w.message)
        return {**w.to_dict(), "ok": w.ok}

    def restore(self, backup_id: int) -> dict[str, Any]:
        """Write a backup of the connected instrument back (after a backup of what it holds)."""
        s = self._session()
        with self.workbench.store() as st:
            source, inst = restore_source(st, backup_id, s.identity, s.link)
            pf = preflight(source, s.family, s.identity.firmware)
            with self._exclusive(), s.writing:
                w = write(s.device, pf, store=st, instrument=inst.id,
                          restore_hint=_RESTORE_HINT, identity=s.identity, writer=_WRITER)
        self.emit("upload", backup_id=backup_id, ok=w.ok, holds=w.holds, message=w.message)
        return {**w.to_dict(), "ok": w.ok}


def _download_hint(dl: _Download, calibration_mode: bool) -> str | None:
    """Why a running download gets no shots, when the reason is known: calibration mode off."""
    if dl.running and not calibration_mode and dl.taken == 0:
        return ("calibration mode is off, so the instrument sends no calibration shots: stop "
                "the download and start it again with 'switch calibration mode on first' "
                "ticked, or switch the mode on at the instrument")
    return None
