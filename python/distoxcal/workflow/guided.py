"""A guided calibration on a connected instrument: from mode on to coefficients written.

:class:`GuidedSession` is the one flow both front ends run: it reads the instrument's block and
keeps it as a backup, switches calibration mode on and reads the mode back, takes shots as they
come (each stored once, as it arrives, with the download's resume state), places and checks each
with :class:`distoxcal.guidance.Guide`, stops when the stop rule holds, at ``max_shots`` or when
asked, computes (the running fit's kind: robust maximum likelihood, with the non-linear terms
where the instrument accepts them), writes through the one pre-flight
and write (backup, write, read-back, restore), and switches calibration mode off. Stopped at any
point, the session resumes from the store: the shots kept, deleted ones left out, the guidance
rebuilt from them.
"""

from __future__ import annotations

import datetime as _dt
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from distoxcal.device import (
    Device,
    DeviceError,
    UnsupportedError,
    image_to_block,
    read_coefficients,
)
from distoxcal.errors import OptionError
from distoxcal.guidance import DEFAULT_TARGET, Guide, Update
from distoxcal.guidance.fitting import model_options
from distoxcal.guidance.session import check_target
from distoxcal.instruments import Version, nonlinear_allowed
from distoxcal.store import Store
from distoxcal.workflow.downloading import download_into, unused_calibration_name
from distoxcal.workflow.live import (
    check_remote_shot,
    mode_off,
    mode_on,
    remote_shot,
    remote_shot_allowed,
)
from distoxcal.workflow.writing import (
    Preflight,
    WriteOutcome,
    preflight,
    source_from_store,
    write,
)

__all__ = ["STOP_REASONS", "GuidedSession", "SessionSummary", "check_options", "default_name",
           "remote_shot_allowed"]

STOP_REASONS = ("target", "max-shots", "user", "link-lost")
"""Why a session stopped taking shots."""


def check_options(*, target: float = DEFAULT_TARGET, max_shots: int = 80,
                  shot_timeout: float = 30.0, remote_shot: bool = False,
                  family_name: str | None = None, firmware: str | Version | None = None
                  ) -> None:
    """Refuse a session's options before anything is made (a calibration, the mode switched):
    the target, the shot limit and the remote shot's time-out; and, given the family and the
    firmware connected, a remote shot the instrument does not take.

    Raises
    ------
    OptionError
        The first bad option, with its value.

    """
    check_target(target, "--target")
    if isinstance(max_shots, bool) or not isinstance(max_shots, int) or max_shots < 16:
        raise OptionError("--max-shots", max_shots, "an integer from 16 (the running "
                          "calibration needs 16 shots)")
    if isinstance(shot_timeout, bool) or not isinstance(shot_timeout, (int, float)) \
            or not math.isfinite(shot_timeout) or shot_timeout <= 0:
        raise OptionError("--shot-timeout", shot_timeout, "a positive number of seconds")
    check_remote_shot(remote_shot, family_name, firmware)


def default_name(st: Store, identity: Any, instrument: str | None = None) -> str:
    """The name of a new session's calibration when none is given: the instrument's (or the
    serial's ``DistoX-nnnn``, or the family's) and the minute, made unique (``-2``, ...)."""
    who = instrument or identity.default_name or identity.family.key
    return unused_calibration_name(st, f"{who}-{_dt.datetime.now().strftime('%Y%m%d-%H%M')}")


@dataclass
class SessionSummary:
    """How a guided session ended: the ``--json`` summary and the workbench's last event."""

    calibration: str
    instrument: str
    shots: int
    stop_reason: str
    paused: bool = False
    result: dict[str, Any] | None = None
    written: bool = False
    write: dict[str, Any] | None = None
    backup: str | None = None
    backup_id: int | None = None
    mode_off: bool | None = None
    preflight: dict[str, Any] | None = None
    notes: list[str] = field(default_factory=list)
    last: dict[str, Any] | None = None
    named: list[dict[str, Any]] = field(default_factory=list)
    """Every problem named during the session (``to_dict`` with ``named_at``, the shot it was
    named at), those since cleared or deleted too."""

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"calibration": self.calibration, "instrument": self.instrument,
                "shots": self.shots, "stop_reason": self.stop_reason, "paused": self.paused,
                "result": self.result, "written": self.written, "write": self.write,
                "backup": self.backup, "backup_id": self.backup_id, "mode_off": self.mode_off,
                "preflight": self.preflight, "notes": self.notes, "named": self.named,
                "guidance": None if self.last is None else {
                    k: self.last[k] for k in ("n_shots", "filled", "fit", "stop", "next",
                                              "missing", "problems", "history")}}


class GuidedSession:
    """One guided calibration of ``cal`` on the connected ``device`` (its ``instrument``).

    Parameters
    ----------
    store, device, calibration, instrument
        The store, the open instrument, and the calibration and instrument of the store.
    target : float
        Degrees: the stop rule's target (:data:`distoxcal.guidance.DEFAULT_TARGET`).
    max_shots : int
        Shots taken (deleted ones count) after which the session stops whatever the guidance
        says: a caver who deletes every shot the checks name still comes to an end.
    remote_shot : bool
        Take each shot from here (where the family and firmware allow it).
    firmware : str, optional
        The instrument's firmware, as it reported it.

    """

    def __init__(self, store: Store, device: Device, calibration: Any, instrument: Any, *,
                 target: float = DEFAULT_TARGET, max_shots: int = 80,
                 remote_shot: bool = False, firmware: str | None = None,
                 shot_timeout: float = 30.0) -> None:
        check_options(target=target, max_shots=max_shots, shot_timeout=shot_timeout,
                      remote_shot=remote_shot, family_name=device.family.key,
                      firmware=firmware)
        self.st, self.device, self.cal, self.inst = store, device, calibration, instrument
        self.max_shots = max_shots
        self.firmware = firmware
        self.remote_shot = remote_shot
        self.shot_timeout = shot_timeout
        # The session's model, running and final: non-linear terms where the instrument
        # accepts them (distoxcal.guidance.fitting.model_options).
        self.guide = Guide(target=target, sensor_set=1,
                           nonlinear=nonlinear_allowed(device.family.key, firmware)[0])
        self.notes: list[str] = []
        self.backup: bytes | None = None
        self.backup_id: int | None = None
        self.stop_reason: str | None = None
        self.paused = False
        self._stop_asked = False
        self.write_outcome: WriteOutcome | None = None
        """The write's outcome, once written."""
        self.computed: Any = None
        """The stored result of :meth:`compute`, once computed."""

    # -- start ------------------------------------------------------------------------------
    def start(self) -> Update:
        """Keep the instrument's block as a backup, switch calibration mode on (read back),
        and rebuild the guidance from the shots already stored (a resumed session)."""
        fam = self.device.family
        kept = self.st.backups(calibration=self.cal.id)
        image = read_coefficients(self.device)
        block = image_to_block(fam, image)
        if kept:
            self.backup, self.backup_id = bytes(kept[0].block), int(kept[0].id)
            if bytes(kept[0].block) != block:
                self.notes.append("the instrument's block differs from the one kept when this "
                                  "session started: the first one stays the backup")
        else:
            b = self.st.add_backup(self.inst.id, block, calibration=self.cal.id,
                                   origin=f"read from {self.device.link.name} at the start of "
                                          "a guided calibration", read_at=time.time())
            self.backup, self.backup_id = block, int(b.id)
        mode_on(self.device)
        table = self.st.shots(self.cal.id, deleted=False)
        raw2 = table.shots.raw2
        for i, seq in enumerate(table.seq):
            self.guide.add(table.shots.raw[i].tolist(),
                           None if raw2 is None else raw2[i].tolist(), number=int(seq))
        return self.guide.last

    # -- shots --------------------------------------------------------------------------------
    def stop(self) -> None:
        """Ask the session to stop taking shots (the caver's stop)."""
        self._stop_asked = True

    def take(self, *, on_update: Callable[[Update], None] | None = None,
             should_pause: Callable[[], bool] | None = None) -> str | None:
        """Take shots until the stop rule holds (``target``), ``max_shots`` are taken
        (``max-shots``), :meth:`stop` is called (``user``) or the link is lost
        (``link-lost``); returns the reason, or None when ``should_pause`` asked for a pause
        (to delete a shot, say) and shots may go on after it. Ctrl-C pauses too (None, with
        ``paused`` set)."""
        self.paused = False
        got: list[Update] = []

        def shot(s: Any, seq: int) -> None:
            got.append(self.guide.add(s.raw, s.raw2, number=int(seq)))
            if on_update is not None:
                on_update(got[-1])

        def halt() -> bool:
            return self._stop_asked or (should_pause is not None and should_pause())

        while True:
            if self.guide.last.stop.ready:
                return self._stopped("target")
            if self.guide.taken >= self.max_shots:
                return self._stopped("max-shots")
            if self._stop_asked:
                return self._stopped("user")
            if should_pause is not None and should_pause():
                return None
            try:
                if self.remote_shot:
                    remote_shot(self.device)
                got.clear()
                out = download_into(self.st, self.device, self.cal, count=1,
                                    idle=self.shot_timeout if self.remote_shot else 0.0,
                                    should_stop=halt, on_shot=shot)
            except UnsupportedError as e:
                raise OptionError("--remote-shot", True, str(e)) from None
            except DeviceError as e:
                self.notes.append(f"the link was lost: {e}")
                return self._stopped("link-lost")
            self.notes += [n for n in out.notes if n not in self.notes]
            if out.reason == "interrupted":
                self.paused = True
                return None
            if out.reason == "idle" and not got:
                self.notes.append(f"no shot came for {self.shot_timeout:g} s after a remote "
                                  "shot")
                return self._stopped("link-lost")

    def _stopped(self, reason: str) -> str:
        self.stop_reason = reason
        return reason

    def delete_last(self) -> Update:
        """Delete the last shot (in the store too, recoverably)."""
        if not self.guide.numbers:
            raise OptionError("delete", "the last shot", "a session with a shot")
        return self.delete(self.guide.numbers[-1])

    def delete(self, number: int) -> Update:
        """Delete the shot of this number (in the store too, recoverably)."""
        u = self.guide.delete(number)
        self.st.delete_shots(self.cal.id, [number])
        return u

    # -- the result ---------------------------------------------------------------------------
    def compute(self) -> Any:
        """Compute the calibration from the kept shots in the guidance's groups, of the running
        fit's kind (:func:`~distoxcal.guidance.fitting.model_options`: robust maximum
        likelihood, non-linear terms where the instrument accepts them); the stored result."""
        groups = {p.number: p.group for p in self.guide.last.placements}
        self.st.set_groups(self.cal.id, groups)
        held = [p.number for p in self.guide.last.placements if p.held_out]
        if held:
            # A shot a problem names and the caver kept is left out, as the running fit did.
            self.st.delete_shots(self.cal.id, held)
            self.notes.append("left out as named: shots " + ", ".join(map(str, held)))
        from distoxcal.workflow.computing import compute

        stored = compute(self.st, self.cal.id, groups="file",
                         **model_options(self.guide.nonlinear))
        self.computed = stored
        _, worst = _result_bound(stored)
        fit = self.guide.last.fit
        if fit is not None and worst is not None and \
                fit.bound_worst_deg <= self.guide.target < worst:
            # The stop was judged by the running fit, of the same kind; the final fit estimates
            # its noise afresh from the shots kept.
            self.notes.append(
                f"the result has a bound of {worst:.3f} deg in its worst direction, above the "
                f"target {self.guide.target:g} that the running fit met at the stop "
                f"({fit.bound_worst_deg:.3f}): the final fit sees more noise in the shots kept")
        return stored

    def preflight(self, stored: Any, *, force: bool = False) -> Preflight:
        """The one pre-flight of a write of the stored result."""
        src = source_from_store(self.st, self.cal.id, result_id=int(stored.id))
        return preflight(src, self.device.family.key, self.firmware, force=force)

    def write(self, pf: Preflight) -> WriteOutcome:
        """Write, read back, restore on a mismatch (the backup kept once more); the outcome is
        kept as :attr:`write_outcome` too."""
        self.write_outcome = write(self.device, pf, store=self.st, instrument=self.inst.id)
        return self.write_outcome

    def finish(self) -> bool | None:
        """Switch calibration mode off; whether it reads back off (None: the link is gone)."""
        return mode_off(self.device, self.notes)

    def summary(self, *, stored: Any = None, pf: Preflight | None = None,
                outcome: WriteOutcome | None = None, mode_off: bool | None = None
                ) -> SessionSummary:
        """The session's summary."""
        result = None
        if stored is not None:
            first = stored.results[0] if stored.results else None
            verdict = getattr(first, "verdict", None)
            fit = self.guide.last.fit
            rms, worst = _result_bound(stored)
            result = {"id": int(stored.id), "algorithm": stored.algorithm,
                      "coeff_hex": stored.coeff_hex,
                      "verdict": None if verdict is None else verdict.to_dict(),
                      "figures": dict(stored.figures),
                      "running_bound_rms_deg": None if fit is None else fit.bound_rms_deg,
                      "running_bound_worst_deg": None if fit is None else fit.bound_worst_deg,
                      "bound_rms_deg": rms, "bound_worst_deg": worst}
        return SessionSummary(
            self.cal.name, self.inst.name, len(self.guide.numbers),
            self.stop_reason or "user", paused=self.paused, result=result,
            written=bool(outcome is not None and outcome.ok),
            write=None if outcome is None else outcome.to_dict(),
            backup=None if self.backup is None else self.backup.hex(),
            backup_id=self.backup_id, mode_off=mode_off,
            preflight=None if pf is None else pf.to_dict(), notes=list(self.notes),
            last=self.guide.last.to_dict(),
            named=[{**p.to_dict(), "named_at": at} for at, p in self.guide.named])


def _result_bound(stored: Any) -> tuple[float | None, float | None]:
    """The bound (RMS, worst direction over the sphere, degrees) of a stored result's first
    sensor set; None where it was not computed."""
    first = stored.results[0] if stored.results else None
    if first is None or first.ml is None:
        return None, None
    return first.ml.bound_rms_deg, first.ml.bound_max_deg
