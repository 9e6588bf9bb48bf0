"""The instrument check in the workbench: the command line's check session, on a thread, over
the instrument's event stream; and a check file judged and stored.

:class:`CheckRunner` runs :class:`distoxcal.workflow.checking.CheckSession` on the connected
instrument: each update is a ``check`` event (the frozen update's ``to_dict()``), the end a
``check-done`` event (the session's summary, with the judgement and the stored check's id).
Retake-last and stop are queued to the session's thread, which alone touches the instrument and
the store while it runs; on the workbench's own simulated instrument a simulated caver shoots the
check (:class:`~distoxcal.device.sim.check_caver.CheckCaver`, of the simulator's true
calibration). :func:`judge_file` judges an uploaded raw check file under the
instrument's calibration in force and stores it, as ``check-raw --instrument`` does.
"""

from __future__ import annotations

import queue
import threading
from typing import TYPE_CHECKING, Annotated, Any

from pydantic import BaseModel, ConfigDict, Field

from distoxcal.check_protocol import DEFAULT_PROTOCOL
from distoxcal.errors import DistoxcalError, OptionError
from distoxcal.web.errors import ApiError
from distoxcal.workflow.checking import CheckSession, check_options, judge_and_store

if TYPE_CHECKING:
    from distoxcal.store import Store
    from distoxcal.web.device_session import DeviceManager

__all__ = ["CheckRunner", "CheckStart", "judge_file"]


class CheckStart(BaseModel):
    """Start an instrument check on the connected instrument."""

    model_config = ConfigDict(extra="forbid")

    protocol: Annotated[str, Field(min_length=1, max_length=60)] = DEFAULT_PROTOCOL
    """A protocol's name (``fore-back``, ``four-faces``) or legs such as ``F4B4``."""
    pointing_deg: Annotated[float, Field(gt=0, le=10)] | None = None
    """The pointing scatter to judge with, instead of the calibration's."""
    alpha: Annotated[float, Field(gt=0, lt=0.5)] = 0.01
    remote_shot: bool = False


def _refused(e: OptionError) -> ApiError:
    return ApiError(422, str(e), e.option.lstrip("-").replace("-", "_"))


class CheckRunner:
    """The workbench's instrument check (one at a time)."""

    def __init__(self, dm: DeviceManager) -> None:
        self.dm = dm
        dm.checking = self
        self.thread: threading.Thread | None = None
        self.actions: queue.Queue[str] = queue.Queue()
        self.last: dict[str, Any] | None = None
        self.summary: dict[str, Any] | None = None
        self.error: str | None = None
        self._served = 0
        """Checks a simulated caver shot on the workbench's simulated instrument."""

    @property
    def running(self) -> bool:
        """Whether the check's thread runs."""
        return self.thread is not None and self.thread.is_alive()

    def status(self) -> dict[str, Any]:
        """The last update and, once ended, the summary."""
        return {"running": self.running, "update": self.last, "summary": self.summary,
                "error": self.error}

    def start(self, req: CheckStart) -> dict[str, Any]:
        """Check the options and the instrument's calibration in force, and start the check's
        thread."""
        if self.running:
            raise ApiError(409, "an instrument check is running: stop it first")
        guided = self.dm.guided
        if guided is not None and guided.running:
            raise ApiError(409, "a guided calibration is running: stop it first")
        s = self.dm.session
        if s is None:
            raise ApiError(409, "no instrument is connected")
        if s.download is not None and s.download.thread.is_alive():
            raise ApiError(409, "a download is running: stop it first")
        try:
            proto = check_options(protocol_spec=req.protocol, pointing_deg=req.pointing_deg,
                                  alpha=req.alpha, remote_shot=req.remote_shot,
                                  family_name=s.identity.family.key,
                                  firmware=s.identity.firmware.short)
        except OptionError as e:
            raise _refused(e) from None
        from distoxcal.store import NotFoundError
        from distoxcal.workflow import match_instrument
        from distoxcal.workflow.in_force import calibration_in_force

        with self.dm.workbench.store() as st:
            if s.instrument_id is None:  # the one the store knows by its serial or address
                try:
                    found, _ = match_instrument(st, s.identity, address=s.link
                                                if s.transport == "ble" else None)
                except NotFoundError:
                    raise ApiError(409, "the instrument connected is not in the store: it has "
                                        "no calibration to check against (choose it when "
                                        "connecting, or calibrate it first)") from None
                s.instrument_id = int(found.id)
            inst = st.instrument(s.instrument_id)
            if calibration_in_force(st, inst.name) is None:
                raise ApiError(409, f"{inst.name} has no calibration in the store to check "
                                    "against: calibrate it first")
        self.actions = queue.Queue()
        self.summary = self.error = self.last = None
        self.thread = threading.Thread(target=self._run, args=(int(inst.id), req),
                                       name="distoxcal-check", daemon=True)
        self.thread.start()
        return {"instrument": inst.name, "protocol": proto.name, "shots": len(proto.steps),
                "running": True}

    def _emit(self, u: Any) -> None:
        self.last = u.to_dict()
        self.dm.emit("check", **self.last)

    def _run(self, inst_id: int, req: CheckStart) -> None:
        s = self.dm.session
        assert s is not None
        try:
            with s.lock, self.dm.workbench.store() as st:
                cs = CheckSession(st, s.device, st.instrument(inst_id), protocol_spec=req.protocol,
                                  pointing_deg=req.pointing_deg, alpha=req.alpha,
                                  remote_shot=req.remote_shot,
                                  firmware=s.identity.firmware.short,
                                  origin=f"device:{s.link} (workbench)")
                served = self._serve_check(s, cs)
                try:
                    self._emit(cs.start())
                    s.calibration_mode = True
                    self.dm.emit("mode", calibration_mode=True)
                    reason = None
                    while reason is None and not cs.paused:
                        reason = cs.take(on_update=self._emit,
                                         should_pause=lambda: not self.actions.empty())
                        self._apply(cs)
                    if reason in ("done", "user") and cs.shots:
                        try:
                            cs.judge()
                        except DistoxcalError as e:  # told, and the mode still switched off
                            cs.notes.append(f"not judged: {e}")
                            self.error = str(e)
                finally:
                    mode_off = cs.finish()
                    if served is not None:  # the simulator's own shots again
                        s.simulator.serve_again(served)
                    s.calibration_mode = not mode_off if mode_off is not None else True
                    self.dm.emit("mode", calibration_mode=s.calibration_mode)
                self.summary = cs.summary(mode_off=mode_off).to_dict()
                self.dm.emit("check-done", **self.summary)
        except Exception as e:  # told on the event stream, never lost in a thread
            self.error = str(e)
            self.dm.emit("error", message=str(e))

    def _serve_check(self, s: Any, cs: CheckSession) -> Any:
        """On the workbench's own simulated instrument (of a known truth), a simulated caver
        shoots the check, a new one each time; the shots it served until now are returned, to
        serve again afterwards (None: not simulated)."""
        sim = s.simulator if s.transport == "simulated" else None
        if sim is None or getattr(sim, "truth", None) is None:
            return None
        from distoxcal.device.sim.check_caver import CheckCaver

        self._served += 1
        # no pointing scatter, as the simulator's own calibration shots have none
        # (distoxcal.simulate's default): the caver of both is the same
        return sim.serve(CheckCaver.for_truth(sim.truth, cs.protocol, seed=self._served,
                                              two_sensors=s.identity.family.sensor_sets == 2,
                                              point=0.0))

    def _apply(self, cs: CheckSession) -> None:
        """Carry out the queued actions."""
        while not self.actions.empty():
            what = self.actions.get()
            if what == "pause":
                cs.paused = True
            elif what == "stop":
                cs.stop()
            elif what == "retake" and cs.shots:
                self._emit(cs.retake_last())

    def pause(self, timeout: float = 30.0) -> None:
        """Abandon a running check and wait for it to switch calibration mode off (nothing is
        judged or stored)."""
        if self.running:
            self.actions.put("pause")
            assert self.thread is not None
            self.thread.join(timeout)

    def act(self, what: str) -> dict[str, Any]:
        """Queue retake (the last shot) or stop (judge the shots taken) to the check."""
        if not self.running:
            raise ApiError(409, "no instrument check is running")
        self.actions.put(what)
        return {"queued": what}


def judge_file(st: Store, instrument: str, data: bytes, name: str, *,
               pointing_deg: float | None = None, alpha: float = 0.01) -> dict[str, Any]:
    """A raw check file (the simple CSV with ``leg`` and ``back``) judged under the
    instrument's calibration in force and stored: the judgement and the stored check's id."""
    from distoxcal.io.survey import read_raw_checks

    inst = st.instrument(instrument)
    try:
        check_options(pointing_deg=pointing_deg, alpha=alpha)
        checks = read_raw_checks(data, name=name)
        out = judge_and_store(st, inst.name, checks, origin=f"file:{name} (workbench)",
                              pointing_deg=pointing_deg, alpha=alpha)
    except OptionError as e:
        raise _refused(e) from None
    return {"instrument": inst.name, **out.to_dict()}
