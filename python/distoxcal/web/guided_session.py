"""The guided calibration in the workbench: the command line's session, on a thread, over the
instrument's event stream.

:class:`GuidedRunner` runs :class:`distoxcal.workflow.guided.GuidedSession` on the connected
instrument: each update of the guidance is a ``guided`` event (the frozen update's
``to_dict()``), the end a ``guided-done`` event (the session's summary, with the computed
result's id for the write, which goes through the instrument's one upload check and
confirmation). Delete-last, delete a named shot and stop are queued to the session's thread,
which alone touches the instrument and the store while it runs.
"""

from __future__ import annotations

import queue
import threading
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from distoxcal.errors import DistoxcalError, OptionError
from distoxcal.guidance import DEFAULT_TARGET
from distoxcal.web.errors import ApiError
from distoxcal.workflow import open_calibration
from distoxcal.workflow.guided import GuidedSession, check_options, default_name

if TYPE_CHECKING:
    from distoxcal.web.device_session import DeviceManager

__all__ = ["GuidedRunner", "GuidedStart"]


class GuidedStart(BaseModel):
    """Start a guided calibration on the connected instrument."""

    model_config = ConfigDict(extra="forbid")

    calibration_id: Annotated[int, Field(ge=1)] | None = None
    """An existing calibration: the session resumes with its shots."""
    new_name: Annotated[str, Field(min_length=1, max_length=200)] | None = None
    """A new calibration's name (taken: refused); neither: the instrument's name and the
    minute, as the command line's default."""
    add_instrument: bool = False
    target: Annotated[float, Field(gt=0, le=10)] = DEFAULT_TARGET
    max_shots: Annotated[int, Field(ge=16, le=1000)] = 80
    remote_shot: bool = False


class GuidedRunner:
    """The workbench's guided session (one at a time)."""

    def __init__(self, dm: DeviceManager) -> None:
        self.dm = dm
        dm.guided = self
        self.thread: threading.Thread | None = None
        self.actions: queue.Queue[tuple[str, int | None]] = queue.Queue()
        self._taking = False
        """Whether the session still takes actions: once it stops taking shots, a delete would
        come too late for the result, and is refused rather than queued and lost."""
        self._act_lock = threading.Lock()
        self.last: dict[str, Any] | None = None
        self.summary: dict[str, Any] | None = None
        self.error: str | None = None

    @property
    def running(self) -> bool:
        """Whether the session's thread runs."""
        return self.thread is not None and self.thread.is_alive()

    def status(self) -> dict[str, Any]:
        """The last update and, once ended, the summary."""
        return {"running": self.running, "update": self.last, "summary": self.summary,
                "error": self.error}

    def start(self, req: GuidedStart) -> dict[str, Any]:
        """Open the calibration and start the session's thread."""
        if self.running:
            raise ApiError(409, "a guided calibration is running: stop it first")
        checking = getattr(self.dm, "checking", None)
        if checking is not None and checking.running:
            raise ApiError(409, "an instrument check is running: stop it first")
        s = self.dm.session
        if s is None:
            raise ApiError(409, "no instrument is connected")
        if s.download is not None and s.download.thread.is_alive():
            raise ApiError(409, "a download is running: stop it first")
        if req.calibration_id is not None and req.new_name is not None:
            raise ApiError(422, "pick a calibration, or name a new one: not both",
                           "calibration_id")
        try:  # a remote shot the instrument does not take: refused before a calibration is made
            check_options(target=req.target, max_shots=req.max_shots,
                          remote_shot=req.remote_shot, family_name=s.identity.family.key,
                          firmware=s.identity.firmware.short)
        except OptionError as e:
            raise ApiError(422, str(e), e.option.lstrip("-").replace("-", "_")) from None
        with self.dm.workbench.store() as st:
            if req.calibration_id is not None:
                cal = st.calibration(req.calibration_id)
                inst = st.instrument(cal.instrument_id)
            else:
                named = None if s.instrument_id is None else str(
                    st.instrument(s.instrument_id).name)
                cal, inst, _, _ = open_calibration(
                    st, s.identity, req.new_name or default_name(st, s.identity, named),
                    instrument=named, address=s.link if s.transport == "ble" else None,
                    add_instrument=req.add_instrument, fallback_name=s.link, new=True)
            s.instrument_id = inst.id
        self.actions = queue.Queue()
        self._taking = True
        self.summary = self.error = None
        self.thread = threading.Thread(target=self._run, args=(cal.id, inst.id, req),
                                       name="distoxcal-guided", daemon=True)
        self.thread.start()
        return {"calibration_id": cal.id, "calibration": cal.name, "running": True}

    def _emit(self, u: Any) -> None:
        self.last = u.to_dict()
        self.dm.emit("guided", **self.last)

    def _run(self, cal_id: int, inst_id: int, req: GuidedStart) -> None:
        s = self.dm.session
        assert s is not None
        try:
            with s.lock, self.dm.workbench.store() as st:
                gs = GuidedSession(st, s.device, st.calibration(cal_id), st.instrument(inst_id),
                                   target=req.target, max_shots=req.max_shots,
                                   remote_shot=req.remote_shot,
                                   firmware=s.identity.firmware.short)
                self._emit(gs.start())
                s.calibration_mode = True
                self.dm.emit("mode", calibration_mode=True)
                reason = None
                while reason is None:
                    reason = gs.take(on_update=self._emit,
                                     should_pause=lambda: not self.actions.empty())
                    if reason is None and gs.paused:
                        break
                    with self._act_lock:  # what came before the stop still counts
                        deleted = self._apply(gs)
                        if reason == "target" and deleted and not gs.guide.last.stop.ready:
                            reason = None  # a shot deleted at the stop: shots go on
                        if reason is not None or gs.paused:
                            self._taking = False
                    if gs.paused:  # asked to pause (a disconnect): no compute, the mode off
                        break
                stored = pf = None
                if reason is not None and reason != "link-lost":
                    try:
                        stored = gs.compute()
                        pf = gs.preflight(stored)
                    except DistoxcalError as e:  # told, and the mode still switched off
                        gs.notes.append(f"not computed: {e}")
                        self.error = str(e)
                mode_off = gs.finish()
                s.calibration_mode = not mode_off if mode_off is not None else True
                self.dm.emit("mode", calibration_mode=s.calibration_mode)
                out = gs.summary(stored=stored, pf=pf, mode_off=mode_off).to_dict()
                out["result_id"] = None if stored is None else int(stored.id)
                out["calibration_id"] = cal_id
                self.summary = out
                self.dm.emit("guided-done", **out)
        except Exception as e:  # told on the event stream, never lost in a thread
            self.error = str(e)
            self.dm.emit("error", message=str(e))

    def _apply(self, gs: GuidedSession) -> bool:
        """Carry out the queued actions; whether a shot was deleted."""
        deleted = False
        while not self.actions.empty():
            what, n = self.actions.get()
            if what == "pause":
                gs.paused = True
            elif what == "stop":
                gs.stop()
            elif what == "delete-last" and gs.guide.numbers:
                self._emit(gs.delete_last())
                deleted = True
            elif what == "delete" and n is not None and n in gs.guide.numbers:
                self._emit(gs.delete(n))
                deleted = True
        return deleted

    def pause(self, timeout: float = 30.0) -> None:
        """Pause a running session and wait for it to switch calibration mode off (its shots
        are kept; it resumes with its calibration)."""
        if self.running:
            self.actions.put(("pause", None))
            assert self.thread is not None
            self.thread.join(timeout)

    def act(self, what: str, number: int | None = None) -> dict[str, Any]:
        """Queue delete-last, delete (a shot's number) or stop to the session."""
        with self._act_lock:
            if not self.running:
                raise ApiError(409, "no guided calibration is running")
            if not self._taking:
                raise ApiError(409, "the guided calibration has stopped taking shots and is "
                                    "computing: delete the shot from the calibration's shots "
                                    "and compute it again")
            self.actions.put((what, number))
        return {"queued": what, "number": number}

    def compute(self, timeout: float = 60.0) -> dict[str, Any]:
        """Stop taking shots, wait for the session to compute; its summary."""
        if self.running:
            self.actions.put(("stop", None))
            assert self.thread is not None
            self.thread.join(timeout)
        if self.summary is None:
            raise ApiError(409, "the guided calibration has no result: "
                           + (self.error or "start one first"))
        return self.summary
