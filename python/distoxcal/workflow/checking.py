"""An instrument check on a connected instrument, before a trip: is it still calibrated.

:class:`CheckSession` is the one flow both front ends run, as the guided calibration's
(:mod:`~distoxcal.workflow.guided`) is: it finds the calibration in force of the instrument
(:func:`~distoxcal.workflow.in_force.calibration_in_force`: the result last written, else the
latest) before anything is switched, switches calibration mode on and reads it back, prompts
each shot of the check protocol in a caver's words (:mod:`distoxcal.check_protocol`: by default
one leg forward at four rolls and back at four rolls), takes each as raw readings (every family
distoxcal talks to has a calibration mode, so the same shots can later be judged under any
calibration), from the host where the family and firmware allow (``remote_shot``), judges them
(:func:`distoxcal.judge_check`) against what that calibration predicts
(:func:`distoxcal.check_basis.check_basis`), stores the check with its raw shots
(:func:`~distoxcal.workflow.in_force.store_check`) and switches calibration mode off, at the end,
on Ctrl-C and on an error alike.

Its updates (:class:`CheckUpdate`) and its summary (:class:`CheckSummary`) follow the guided
session's conventions: ``to_dict()`` is what ``--json-lines`` streams and the workbench's event
stream carries, the summary is the ``--json`` output and the last line.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from distoxcal.check_protocol import DEFAULT_PROTOCOL, CheckProtocol, CheckStep, protocol
from distoxcal.device import (
    CalibrationShot,
    Device,
    DeviceError,
    DownloadState,
    UnsupportedError,
    download,
)
from distoxcal.errors import OptionError
from distoxcal.instruments import Version
from distoxcal.io.survey import RawChecks
from distoxcal.shots import Shots
from distoxcal.store import Store
from distoxcal.workflow.live import check_remote_shot, mode_off, mode_on, remote_shot

__all__ = ["CHECK_STOP_REASONS", "CheckSession", "CheckSummary", "CheckUpdate", "JudgedCheck",
           "NoCalibrationError", "check_options", "judge_and_store"]

CHECK_STOP_REASONS = ("done", "user", "link-lost")
"""Why a check stopped taking shots: every step shot, the caver's stop, the link lost."""


class NoCalibrationError(OptionError):
    """The instrument has no calibration in the store to check against."""

    def __init__(self, instrument: str) -> None:
        super().__init__("--instrument", instrument,
                         "an instrument with a calibration computed or written in the store "
                         "(calibrate it first: `distoxcal device calibrate`, or import and "
                         "compute its calibration)")


def check_options(*, protocol_spec: str = DEFAULT_PROTOCOL, pointing_deg: float | None = None,
                  alpha: float = 0.01, shot_timeout: float = 30.0, remote_shot: bool = False,
                  family_name: str | None = None, firmware: str | Version | None = None
                  ) -> CheckProtocol:
    """Refuse a check's options before anything is switched; the protocol they name.

    Raises
    ------
    OptionError
        The first bad option, with its value: the protocol, the pointing scatter, the
        false-alarm rate, the remote shot's time-out, or a remote shot the instrument (given
        its family and firmware) does not take.

    """
    proto = protocol(protocol_spec)
    if pointing_deg is not None and (isinstance(pointing_deg, bool) or not isinstance(
            pointing_deg, (int, float)) or not math.isfinite(pointing_deg)
            or not 0 < pointing_deg <= 10):
        raise OptionError("--pointing", pointing_deg, "degrees, more than 0 and at most 10")
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)) \
            or not math.isfinite(alpha) or not 0 < alpha < 0.5:
        raise OptionError("--alpha", alpha, "a false-alarm rate between 0 and 0.5 (0.01: 1%)")
    if isinstance(shot_timeout, bool) or not isinstance(shot_timeout, (int, float)) \
            or not math.isfinite(shot_timeout) or shot_timeout <= 0:
        raise OptionError("--shot-timeout", shot_timeout, "a positive number of seconds")
    check_remote_shot(remote_shot, family_name, firmware)
    return proto


def _step(k: int, s: CheckStep, total: int) -> dict[str, Any]:
    return {"index": k, "number": k + 1, "of": total, "leg": s.leg, "back": s.back,
            "roll_deg": s.roll_deg, "words": s.words}


@dataclass(frozen=True)
class CheckUpdate:
    """A picture of a check after an event: ``start``, ``shot`` (one taken) or ``retake``
    (the last one dropped, to be shot again)."""

    event: str
    protocol: str
    n_shots: int
    total: int
    next: Mapping[str, Any] | None
    """The step to shoot next (``number`` of ``of``, ``leg``, ``back``, ``roll_deg``,
    ``words``), None once every step is shot."""
    shot: Mapping[str, Any] | None = None
    """The shot just taken: its ``number``, ``leg``, ``back``, ``raw`` (and ``raw2``), and
    ``azimuth``, ``clino``, ``roll`` under the calibration in force."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"event": self.event, "protocol": self.protocol, "n_shots": self.n_shots,
                "total": self.total, "next": None if self.next is None else dict(self.next),
                "shot": None if self.shot is None else dict(self.shot)}

    def lines(self) -> list[str]:
        """What a terminal shows of it."""
        out = []
        if self.shot is not None:
            s = self.shot
            out.append(f"shot {s['number']} of {self.total}: leg {s['leg']} "
                       + ("back" if s["back"] else "forward")
                       + ("" if s.get("azimuth") is None else
                          f", azimuth {s['azimuth']:.1f} clino {s['clino']:.1f} "
                          f"roll {s['roll']:.0f}"))
        elif self.event == "retake":
            out.append(f"last shot dropped: {self.n_shots} of {self.total} kept")
        if self.next is not None:
            out.append(f"Next ({self.next['number']} of {self.total}): {self.next['words']}")
        else:
            out.append(f"All {self.total} shots taken.")
        return out


@dataclass
class CheckSummary:
    """How a check ended: the ``--json`` summary and the workbench's last event."""

    instrument: str
    calibration: str | None
    result_id: int | None
    protocol: str
    shots: int
    total: int
    stop_reason: str
    paused: bool = False
    readings: str = "raw"
    """``raw``: raw readings in calibration mode (judged again under any calibration later)."""
    remote_shot: bool = False
    check: dict[str, Any] | None = None
    """The judgement (:meth:`distoxcal.CheckResult.to_dict`), once judged."""
    check_id: int | None = None
    """The check as stored, once stored."""
    mode_off: bool | None = None
    notes: list[str] = field(default_factory=list)
    shot_list: list[dict[str, Any]] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"instrument": self.instrument, "calibration": self.calibration,
                "result_id": self.result_id, "protocol": self.protocol, "shots": self.shots,
                "total": self.total, "stop_reason": self.stop_reason, "paused": self.paused,
                "readings": self.readings, "remote_shot": self.remote_shot,
                "check": self.check, "check_id": self.check_id, "mode_off": self.mode_off,
                "notes": list(self.notes), "shot_list": list(self.shot_list)}


@dataclass(frozen=True)
class JudgedCheck:
    """A check judged under the calibration in force and stored: the judgement, the stored
    check's id, the result judged against and what to tell beside it."""

    check: Any
    check_id: int
    result_id: int
    calibration: str | None
    notes: tuple[str, ...] = ()

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"check": self.check.to_dict(), "check_id": self.check_id,
                "result_id": self.result_id, "calibration": self.calibration,
                "notes": list(self.notes)}


def judge_and_store(st: Store, instrument: str, checks: RawChecks, *, origin: str,
                    pointing_deg: float | None = None, alpha: float = 0.01,
                    in_force: tuple[Any, Any] | None = None) -> JudgedCheck:
    """Judge raw check shots against the calibration in force of ``instrument`` (its first
    sensor set) and store the check with them: the one way a live check and a check file
    (the workbench's upload) are judged and kept.

    Raises
    ------
    NoCalibrationError
        The instrument has no calibration in the store.
    OptionError
        The calibration in force has no coefficients.

    """
    from distoxcal.check_basis import check_basis
    from distoxcal.instrument_check import judge_check
    from distoxcal.workflow.in_force import calibration_in_force, store_check

    found = in_force if in_force is not None else calibration_in_force(st, instrument)
    if found is None:
        raise NoCalibrationError(instrument)
    stored, shots = found
    # An imported block (TopoDroid's) is judged by its coefficients and the shots it came with.
    calibration = stored.results[0] if stored.results else next(iter(stored.coefficients()),
                                                                None)
    if calibration is None:
        raise OptionError("--instrument", instrument,
                          f"a calibration in force with coefficients (result {stored.id} has "
                          "none)")
    notes = []
    if len(stored.results) > 1:
        notes.append("judged with the first sensor set's calibration and readings (the "
                     "store keeps a check's first sensor set)")
    basis = check_basis(calibration, shots)
    check = judge_check(checks, basis, pointing_deg=pointing_deg, alpha=alpha)
    check_id = int(store_check(st, instrument, check, checks, int(stored.id), origin).id)
    try:
        calib: str | None = str(st.calibration(stored.calibration_id).name)
    except Exception:  # a name only for the reader
        calib = None
    return JudgedCheck(check, check_id, int(stored.id), calib, tuple(notes))


class CheckSession:
    """One instrument check of ``instrument`` on the connected ``device``.

    Parameters
    ----------
    store, device, instrument
        The store, the open instrument, and its instrument in the store.
    protocol_spec : str
        A protocol's name or a sequence of legs (:func:`distoxcal.check_protocol.protocol`).
    pointing_deg : float, optional
        The pointing scatter to judge with (degrees), instead of the calibration's.
    alpha : float
        The false-alarm rate of ``fail``, all reasons together (1% by default).
    remote_shot : bool
        Take each shot from here (where the family and firmware allow it).
    firmware : str, optional
        The instrument's firmware, as it reported it.
    shot_timeout : float
        With ``remote_shot``: the link counts as lost when no shot comes for this long.
    origin : str, optional
        Where the check was taken, as stored (default: the link's name).

    """

    def __init__(self, store: Store, device: Device, instrument: Any, *,
                 protocol_spec: str = DEFAULT_PROTOCOL, pointing_deg: float | None = None,
                 alpha: float = 0.01, remote_shot: bool = False, firmware: str | None = None,
                 shot_timeout: float = 30.0, origin: str | None = None) -> None:
        self.protocol = check_options(
            protocol_spec=protocol_spec, pointing_deg=pointing_deg, alpha=alpha,
            shot_timeout=shot_timeout, remote_shot=remote_shot,
            family_name=device.family.key, firmware=firmware)
        self.st, self.device, self.inst = store, device, instrument
        self.pointing_deg, self.alpha = pointing_deg, alpha
        self.remote_shot, self.shot_timeout = remote_shot, shot_timeout
        self.origin = origin or f"device:{device.link.name}"
        self.steps = tuple(self.protocol.steps)
        self.notes: list[str] = []
        self.shots: list[CalibrationShot] = []
        self.shown: list[dict[str, Any]] = []
        self.stop_reason: str | None = None
        self.paused = False
        self._stop_asked = False
        self._retake_asked = 0
        self._state: DownloadState | None = None
        self.stored: Any = None
        """The stored result in force, once started."""
        self.basis_shots: Any = None
        self.check: Any = None
        """The judgement (a :class:`distoxcal.CheckResult`), once judged."""
        self.check_id: int | None = None

    # -- start ------------------------------------------------------------------------------
    def in_force(self) -> tuple[Any, Any]:
        """The calibration in force and its shots (found once; refused when there is none)."""
        if self.stored is None:
            from distoxcal.workflow.in_force import calibration_in_force

            found = calibration_in_force(self.st, self.inst.name)
            if found is None:
                raise NoCalibrationError(str(self.inst.name))
            self.stored, self.basis_shots = found
        return self.stored, self.basis_shots

    def start(self) -> CheckUpdate:
        """Find the calibration in force (before anything is switched), then switch
        calibration mode on (read back)."""
        self.in_force()
        mode_on(self.device)
        return self._update("start")

    def _update(self, event: str, shot: dict[str, Any] | None = None) -> CheckUpdate:
        n = len(self.shots)
        nxt = _step(n, self.steps[n], len(self.steps)) if n < len(self.steps) else None
        return CheckUpdate(event, self.protocol.name, n, len(self.steps), nxt, shot)

    # -- shots ------------------------------------------------------------------------------
    def stop(self) -> None:
        """Ask the check to stop taking shots (judged on those taken)."""
        self._stop_asked = True

    def retake_last(self) -> CheckUpdate:
        """Drop the last shot: its step is prompted again."""
        if not self.shots:
            raise OptionError("retake", "the last shot", "a check with a shot")
        self.shots.pop()
        self.shown.pop()
        return self._update("retake")

    def _shown(self, shot: CalibrationShot, k: int) -> dict[str, Any]:
        step = self.steps[k]
        out: dict[str, Any] = {"number": k + 1, "leg": step.leg, "back": step.back,
                               "raw": list(shot.raw),
                               "raw2": None if shot.raw2 is None else list(shot.raw2),
                               "azimuth": None, "clino": None, "roll": None}
        first = self.stored.results[0] if self.stored is not None and self.stored.results \
            else None
        if first is not None:
            a = np.asarray(first.coefficients.angles(np.asarray([shot.raw], dtype=float)))[0]
            out.update(azimuth=float(a[0]), clino=float(a[1]), roll=float(a[2]))
        return out

    def take(self, *, on_update: Callable[[CheckUpdate], None] | None = None,
             should_pause: Callable[[], bool] | None = None) -> str | None:
        """Take shots until every step is shot (``done``), :meth:`stop` is called (``user``)
        or the link is lost (``link-lost``); returns the reason, or None when
        ``should_pause`` asked for a pause (to drop a shot, say) or Ctrl-C came (``paused``
        set): shots may go on after it."""
        self.paused = False

        def sink(shot: CalibrationShot | None, state: DownloadState) -> None:
            self._state = state
            if shot is None or len(self.shots) >= len(self.steps):
                return
            k = len(self.shots)
            self.shots.append(shot)
            self.shown.append(self._shown(shot, k))
            if on_update is not None:
                on_update(self._update("shot", self.shown[-1]))

        def halt() -> bool:
            return self._stop_asked or (should_pause is not None and should_pause())

        try:
            while True:
                if len(self.shots) >= len(self.steps):
                    return self._stopped("done")
                if self._stop_asked:
                    return self._stopped("user")
                if should_pause is not None and should_pause():
                    return None
                before = len(self.shots)
                try:
                    if self.remote_shot:
                        remote_shot(self.device)
                    report = download(self.device, sink, state=self._state, count=1,
                                      idle=self.shot_timeout if self.remote_shot else 0.0,
                                      should_stop=halt)
                except UnsupportedError as e:
                    raise OptionError("--remote-shot", True, str(e)) from None
                except DeviceError as e:
                    self.notes.append(f"the link was lost: {e}")
                    return self._stopped("link-lost")
                if report.reason == "idle" and len(self.shots) == before:
                    self.notes.append(f"no shot came for {self.shot_timeout:g} s after a "
                                      "remote shot")
                    return self._stopped("link-lost")
        except KeyboardInterrupt:
            self.paused = True
            return None

    def _stopped(self, reason: str) -> str:
        self.stop_reason = reason
        return reason

    # -- the judgement ----------------------------------------------------------------------
    def raw_checks(self) -> RawChecks:
        """The shots taken, in the raw check format (leg and back flag each)."""
        raw = np.asarray([s.raw for s in self.shots], dtype=np.int64).reshape(-1, 6)
        two = bool(self.shots) and self.shots[0].raw2 is not None
        raw2 = np.asarray([s.raw2 for s in self.shots], dtype=np.int64).reshape(-1, 6) \
            if two else None
        k = len(self.shots)
        return RawChecks(Shots.from_arrays(raw, raw2=raw2),
                         tuple(s.leg for s in self.steps[:k]),
                         tuple(bool(s.back) for s in self.steps[:k]))

    def judge(self) -> Any:
        """Judge the shots taken against the calibration in force and store the check with its
        raw shots (:func:`judge_and_store`); the judgement."""
        stored, shots = self.in_force()
        out = judge_and_store(self.st, self.inst.name, self.raw_checks(), origin=self.origin,
                              pointing_deg=self.pointing_deg, alpha=self.alpha,
                              in_force=(stored, shots))
        self.notes += [n for n in out.notes if n not in self.notes]
        self.check, self.check_id = out.check, out.check_id
        return self.check

    def finish(self) -> bool | None:
        """Switch calibration mode off; whether it reads back off (None: the link is gone)."""
        return mode_off(self.device, self.notes)

    def summary(self, *, mode_off: bool | None = None) -> CheckSummary:
        """The check's summary."""
        calib = None
        if self.stored is not None:
            try:
                calib = str(self.st.calibration(self.stored.calibration_id).name)
            except Exception:  # a name only for the reader: never fails the summary
                calib = None
        return CheckSummary(
            str(self.inst.name), calib, None if self.stored is None else int(self.stored.id),
            self.protocol.name, len(self.shots), len(self.steps), self.stop_reason or "user",
            paused=self.paused, remote_shot=self.remote_shot,
            check=None if self.check is None else self.check.to_dict(),
            check_id=self.check_id, mode_off=mode_off, notes=list(self.notes),
            shot_list=list(self.shown))
