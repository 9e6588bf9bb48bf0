"""An instrument's life as one timeline: :func:`instrument_history`.

The events, in time order (UTC): its calibrations and every result computed or imported (with
the verdict and the bound), the writes of the journal (which result went in, matched by its
block, and how the write ended), the coefficient backups read from it, the checks it was put to
(their level, reasons and likely sensor) and the firmware it reported. Between two successive
calibrations (each by its latest result; of two sensor sets, the first's), the drift: how far
a survey shot moves from one to the next, RMS and worst over the sphere, and the validation
figure over their shots
(:func:`distoxcal.drift.drift`; a few milliseconds a pair, so computed once per pair on each
call rather than cached).

``changed`` is what the recent checks say of the calibration in force
(:func:`~distoxcal.workflow.calibration_in_force`), by the rule :data:`CHANGED_RULE`: of the
checks judged under it (or, judged under none, taken while it was in force), the last one
failed, or two of the last three did. A single fail is at the test's false-alarm rate (1% by
default) on an unchanged instrument; it is said at once, as a caver about to go underground
would want, and a pass after it clears it unless two of the three failed. The likely sensor is
the one the failed checks name; the advice is to recalibrate. The same rule marks, in ``calib
list`` and the workbench, a calibration that was written and then failed by its checks
(:func:`calibration_marks`).
"""

from __future__ import annotations

import datetime as _dt
import itertools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from distoxcal.drift import Drift, drift
from distoxcal.errors import OptionError
from distoxcal.store import FORMAT_VERSION, Instrument, Store, StoredCheck, StoredResult, finite
from distoxcal.workflow.in_force import (
    HOLDS_NEW,
    block_key,
    calibration_in_force,
    instrument_results,
    written_result,
)

__all__ = ["CHANGED_RULE", "EVENT_KINDS", "Changed", "DriftStep", "Event", "History",
           "calibration_marks", "instrument_history", "marked_calibrations"]

EVENT_KINDS = ("firmware", "calibration", "result", "backup", "write", "check")
"""The kinds of event, in the order of events at the same second."""

CHANGED_RULE = "the last check failed, or two of the last three did"
"""When the recent checks say the instrument changed since its calibration in force."""

SENSOR_WORDS = {
    "magnetometer": "the magnetometer: iron nearby, a new battery or a new holster",
    "accelerometer": "the accelerometer moved against the magnetometer: a knock",
    "laser": "the laser or a sensor offset",
}
"""What the likely sensor of a failed check usually means, in a caver's words."""

InstrumentRef = str | int | Instrument


def _when(text: str | None) -> _dt.datetime:
    """A stored time as an aware datetime (UTC when it says no zone); the epoch if unreadable."""
    try:
        t = _dt.datetime.fromisoformat(str(text))
    except (TypeError, ValueError):
        return _dt.datetime.fromtimestamp(0, _dt.UTC)
    return t if t.tzinfo is not None else t.replace(tzinfo=_dt.UTC)


def _short(text: str) -> str:
    return _when(text).astimezone(_dt.UTC).strftime("%Y-%m-%d %H:%M")


def _deg(x: Any) -> str:
    return "-" if x is None else f"{float(x):.2f}°"


@dataclass(frozen=True)
class Event:
    """One event of the timeline: its ``kind`` (:data:`EVENT_KINDS`), when (``at``, UTC ISO
    8601), a line of ``text`` and its figures (``data``, flat in :meth:`to_dict`)."""

    kind: str
    at: str
    text: str
    data: Mapping[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: ``kind``, ``at``, ``text`` and the kind's own keys."""
        out: dict[str, Any] = finite({"kind": self.kind, "at": self.at, "text": self.text,
                                      **self.data})
        return out


@dataclass(frozen=True)
class DriftStep:
    """The drift from one calibration to the next (by their latest results); ``drift`` is None
    where it cannot be computed, and ``why`` says why."""

    from_calibration: str
    to_calibration: str
    from_result_id: int
    to_result_id: int
    at: str
    drift: Drift | None
    why: str | None = None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        out: dict[str, Any] = finite({
            "from_calibration": self.from_calibration, "to_calibration": self.to_calibration,
            "from_result_id": self.from_result_id, "to_result_id": self.to_result_id,
            "at": self.at, **(self.drift.to_dict() if self.drift is not None else
                               {"rms_deg": None, "max_deg": None}), "why": self.why})
        return out

    def text(self) -> str:
        """The drift in a line."""
        if self.drift is None:
            return f"from {self.from_calibration}: drift not known ({self.why})"
        d = self.drift
        shots = ("" if d.shots_mean_deg is None else
                 f"; over their shots {_deg(d.shots_mean_deg)} mean, {_deg(d.shots_max_deg)} "
                 "worst")
        return (f"from {self.from_calibration} to {self.to_calibration}: a survey shot moves "
                f"{_deg(d.rms_deg)} RMS, {_deg(d.max_deg)} at worst over the sphere{shots}")


@dataclass(frozen=True)
class Changed:
    """The recent checks disagree with the calibration in force (:data:`CHANGED_RULE`)."""

    result_id: int
    calibration: str
    since: str
    checks: tuple[int, ...]
    failed: int
    sensor: str | None
    reasons: tuple[str, ...]
    cause: str
    """What the likely sensor usually means, in a caver's words."""
    advice: str
    """What to do: recalibrate, and why."""

    def text(self) -> str:
        """The whole of it in a sentence or two."""
        sensor = f", likely the {self.sensor}" if self.sensor else ""
        return (f"Changed since calibration {self.calibration}: {self.failed} of the last "
                f"{len(self.checks)} checks failed{sensor}. {self.advice}")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (``text``: :meth:`text`)."""
        return {"result_id": self.result_id, "calibration": self.calibration,
                "since": self.since, "checks": list(self.checks), "failed": self.failed,
                "of": len(self.checks), "sensor": self.sensor, "reasons": list(self.reasons),
                "rule": CHANGED_RULE, "cause": self.cause, "advice": self.advice,
                "text": self.text()}


def _failing(checks: Sequence[StoredCheck]) -> bool:
    """Whether the checks, in the order taken, meet :data:`CHANGED_RULE`."""
    last = list(checks)[-3:]
    return bool(last) and (last[-1].level == "fail"
                           or sum(c.level == "fail" for c in last) >= 2)


def _reason_codes(c: StoredCheck) -> list[str]:
    out = []
    for r in c.data.get("reasons") or ():
        code = r.get("code") if isinstance(r, Mapping) else r
        if code:
            out.append(str(code))
    return out


def _changed(checks: Sequence[StoredCheck], result: StoredResult, calibration: str,
             since: str, instrument: str) -> Changed | None:
    if not _failing(checks):
        return None
    last = list(checks)[-3:]
    failed = [c for c in last if c.level == "fail"]
    sensor = next((str(c.data["sensor"]) for c in reversed(failed) if c.data.get("sensor")),
                  None)
    reasons = tuple(dict.fromkeys(code for c in failed for code in _reason_codes(c)))
    cause = SENSOR_WORDS.get(sensor or "", "a cause the checks cannot name")
    advice = (f"Recalibrate {instrument} before surveying, and write the new calibration "
              f"(the likely cause: {cause}).")
    return Changed(result.id, calibration, since, tuple(c.id for c in last), len(failed),
                   sensor, reasons, cause, advice)


@dataclass(frozen=True)
class _Tenure:
    """A result in the instrument from ``since`` until ``until`` (None: still)."""

    result: StoredResult
    since: str
    until: str | None


def _tenures(store: Store, inst: Instrument, results: list[StoredResult]) -> list[_Tenure]:
    """The results the journal's writes left in the instrument, each while it was there."""
    out: list[_Tenure] = []
    for e in store.writes(instrument=inst.id):
        if e.outcome not in HOLDS_NEW:
            continue
        at = e.ended or e.started
        if out and out[-1].until is None:
            out[-1] = _Tenure(out[-1].result, out[-1].since, at)
        r = written_result(e, results)
        if r is not None:
            out.append(_Tenure(r, at, None))
    return out


def _checks_of(checks: Sequence[StoredCheck], t: _Tenure) -> list[StoredCheck]:
    """The checks judged under ``t``'s result, or judged under none while it was in."""
    lo, hi = _when(t.since), None if t.until is None else _when(t.until)
    return [c for c in checks if c.result_id == t.result.id or (
        c.result_id is None and _when(c.taken_at) >= lo and (hi is None
                                                             or _when(c.taken_at) < hi))]


def calibration_marks(store: Store, *, instrument: InstrumentRef | None = None
                      ) -> dict[int, dict[str, bool]]:
    """For each calibration (of ``instrument``, else every one) by id: ``written`` (one of its
    results was written to the instrument) and ``failed_by_checks`` (the checks of it since
    met :data:`CHANGED_RULE`): what ``calib list`` and the workbench's list mark."""
    insts = [store.instrument(instrument)] if instrument is not None else store.instruments()
    marks: dict[int, dict[str, bool]] = {}
    for inst in insts:
        results = [r for r in instrument_results(store, inst) if r.block is not None]
        checks = store.checks(instrument=inst.id)
        for c in store.calibrations(instrument=inst.id):
            marks[c.id] = {"written": False, "failed_by_checks": False}
        for t in _tenures(store, inst, results):
            m = marks.setdefault(t.result.calibration_id,
                                 {"written": False, "failed_by_checks": False})
            m["written"] = True
            if _failing(_checks_of(checks, t)):
                m["failed_by_checks"] = True
    return marks


@dataclass(frozen=True)
class History:
    """An instrument's life: ``events`` in time order, the ``drift`` between successive
    calibrations, the result ``in_force`` and ``changed`` (None: the recent checks agree, or
    there are none)."""

    instrument: Instrument
    events: tuple[Event, ...]
    drift: tuple[DriftStep, ...]
    in_force: Mapping[str, Any] | None
    changed: Changed | None

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict: what ``instrument history --json`` prints and
        ``GET /api/instruments/{name}/history`` returns."""
        out: dict[str, Any] = finite({
            "format_version": FORMAT_VERSION, "instrument": self.instrument.to_dict(),
            "events": [e.to_dict() for e in self.events],
            "drift": [d.to_dict() for d in self.drift],
            "in_force": None if self.in_force is None else dict(self.in_force),
            "changed": None if self.changed is None else self.changed.to_dict(),
            "changed_rule": CHANGED_RULE})
        return out

    def text(self) -> str:
        """The timeline as a caver reads it: one line an event, the drift after the result it
        leads to, then what is in force and whether the instrument changed since."""
        inst = self.instrument
        lines = [f"{inst.name} ({inst.family_title}"
                 + (f", firmware {inst.firmware}" if inst.firmware else "") + ")"]
        if not self.events:
            lines.append("  nothing yet: no calibration, write, backup or check")
        drift_at = {d.to_result_id: d for d in self.drift}
        for e in self.events:
            lines.append(f"  {_short(e.at)}  {e.kind:<11} {e.text}")
            step = drift_at.get(int(e.data.get("result_id") or 0)) if e.kind == "result" else None
            if step is not None:
                lines.append(f"  {'':16}  {'drift':<11} {step.text()}")
        if self.in_force is not None:
            f = self.in_force
            how = (f"written {_short(str(f['since']))}" if f["written"] else
                   "the latest result: none was written through distoxcal")
            lines.append(f"in force: result {f['result_id']} of {f['calibration']} ({how})")
        if self.changed is not None:
            lines.append("CHANGED" + self.changed.text()[len("Changed"):])
        elif self.in_force is not None:
            lines.append("no check says it changed since (it changed when " + CHANGED_RULE + ")")
        return "\n".join(lines)


def _result_event(r: StoredResult, cal: str) -> Event:
    first = r.results[0] if r.results else None
    verdict = None if first is None else first.verdict
    ml = None if first is None else first.ml
    bound = None if ml is None else ml.bound_rms_deg
    determined = None if ml is None else ml.bound_determined
    delta = r.figures.get("delta_deg")
    what = "imported" if r.imported else f"computed ({r.algorithm})"
    words = [f"result {r.id} of {cal}, {what}: error {_deg(delta)}"]
    if verdict is not None:
        words.append(f"verdict {verdict.level}"
                     + (f" ({', '.join(x.code for x in verdict.reasons)})"
                        if verdict.reasons else ""))
    if determined is False:
        words.append("bound not determined")
    elif bound is not None:
        words.append(f"bound {_deg(bound)} RMS")
    return Event("result", r.created, "; ".join(words), {
        "result_id": r.id, "calibration_id": r.calibration_id, "calibration": cal,
        "origin": r.origin, "imported": r.imported, "algorithm": r.algorithm,
        "delta_deg": delta, "verdict": None if verdict is None else verdict.level,
        "verdict_reasons": [] if verdict is None else [x.code for x in verdict.reasons],
        "bound_rms_deg": bound, "bound_determined": determined})


def _check_event(c: StoredCheck, names: Mapping[int, str]) -> Event:
    fig = c.data.get("figures") or {}
    codes = _reason_codes(c)
    under = (f"under result {c.result_id}"
             + (f" of {names[c.result_id]}" if c.result_id in names else "")
             if c.result_id is not None else "under no stored result")
    sensor = c.data.get("sensor")
    text = (f"{c.level}" + (f" ({', '.join(codes)})" if codes else "")
            + (f", likely the {sensor}" if sensor else "")
            + f": {c.protocol or 'check'}, {c.data.get('shots', '?')} shots, score "
            f"{_deg(fig.get('score_deg'))} (predicted {_deg(fig.get('predicted_deg'))}, limit "
            f"{_deg(fig.get('limit_deg'))}) {under}")
    return Event("check", c.taken_at, text, {
        "check_id": c.id, "level": c.level, "reasons": codes, "sensor": sensor,
        "protocol": c.protocol, "origin": c.origin, "result_id": c.result_id,
        "shots": c.data.get("shots"), "raw_shots": 0 if c.shots is None else len(c.shots.legs),
        **{k: fig.get(k) for k in ("score_deg", "predicted_deg", "limit_deg",
                                   "roll_spread_rms_deg", "fore_back_deg", "m_norm_ratio",
                                   "dip_change_deg")}})


def _drift_steps(store: Store, inst: Instrument, results: list[StoredResult],
                 names: Mapping[int, str]) -> list[DriftStep]:
    """Between successive calibrations (in the order made), by each one's latest result."""
    latest: dict[int, StoredResult] = {}
    for r in results:
        latest[r.calibration_id] = r
    cals = [c for c in store.calibrations(instrument=inst.id) if c.id in latest]
    cals.sort(key=lambda c: (_when(c.created), c.id))
    out = []
    for a, b in itertools.pairwise(cals):
        ra, rb = latest[a.id], latest[b.id]
        at = max(ra.created, rb.created, key=_when)
        try:
            d = drift(*(_calib(store, r) for r in (ra, rb)), dip_deg=_dip(ra, rb),
                      **_shots(store, ra, rb))
            out.append(DriftStep(a.name, b.name, ra.id, rb.id, at, d))
        except OptionError as e:
            out.append(DriftStep(a.name, b.name, ra.id, rb.id, at, None, str(e)))
    return out


def _calib(store: Store, r: StoredResult) -> Any:
    return r.results[0] if r.results else r.coefficients()[0]


def _dip(*rs: StoredResult) -> float | None:
    for r in rs:
        d = r.results[0].figures.dip_deg if r.results else r.figures.get("dip_deg")
        if d is not None and d == d:
            return float(d)
    return None


def _shots(store: Store, ra: StoredResult, rb: StoredResult) -> dict[str, Any]:
    if not (ra.results and rb.results):
        return {}
    return {"shots_a": ra.computed_shots(store.shots(ra.calibration_id))[1],
            "shots_b": rb.computed_shots(store.shots(rb.calibration_id))[1]}


def instrument_history(store: Store, name: InstrumentRef) -> History:
    """The history of instrument ``name`` (see the module's text)."""
    inst = store.instrument(name)
    cals = store.calibrations(instrument=inst.id)
    cal_names = {c.id: c.name for c in cals}
    results = instrument_results(store, inst)
    names = {r.id: cal_names.get(r.calibration_id, "?") for r in results}
    events: list[Event] = []
    for c in cals:
        events.append(Event("calibration", c.created, (
            f"{c.name}: {c.n_shots} shots" + (f" of {c.date}" if c.date else "")
            + (f", {c.n_deleted} deleted" if c.n_deleted else "")
            + (f", from {c.origin}" if c.origin else "")),
            {"calibration_id": c.id, "calibration": c.name, "date": c.date,
             "shots": c.n_shots, "origin": c.origin}))
    events += [_result_event(r, names[r.id]) for r in results]
    with_block = [r for r in results if r.block is not None]
    for e in store.writes(instrument=inst.id):
        r = written_result(e, with_block) if e.outcome in HOLDS_NEW else None
        holds = ("holds it" if e.outcome in HOLDS_NEW else "kept its old block"
                 if e.outcome in ("old", "found old", "restored") else
                 "unfinished: the next command on it settles it" if e.ended is None else
                 f"{e.outcome}")
        what = (f"result {r.id} of {names[r.id]}" if r is not None else e.what)
        events.append(Event("write", e.ended or e.started,
                            f"{what} written on {e.link} by {e.writer}: the instrument {holds}",
                            {"write_id": e.id, "result_id": None if r is None else r.id,
                             "calibration": None if r is None else names[r.id],
                             "what": e.what, "link": e.link, "writer": e.writer,
                             "started": e.started, "ended": e.ended, "outcome": e.outcome}))
    for b in store.backups(instrument=inst.id):
        held = [r for r in with_block
                if block_key(inst.family, bytes(r.block or b"")) == block_key(inst.family,
                                                                              b.block)]
        same = held[-1] if held else None
        events.append(Event("backup", b.read_at, (
            f"backup {b.id}: {b.origin or 'read'}"
            + (f"; it held result {same.id} of {names[same.id]}" if same is not None else "")),
            {"backup_id": b.id, "origin": b.origin,
             "result_id": None if same is None else same.id}))
    checks = store.checks(instrument=inst.id)
    events += [_check_event(c, names) for c in checks]
    for f in store.firmware_seen(inst.id):
        events.append(Event("firmware", f.first_seen, (
            f"firmware {f.firmware}" + (f" (hardware {f.hardware})" if f.hardware else "")
            + (f", last seen {_short(f.last_seen)}" if f.last_seen != f.first_seen else "")
            + (f", {f.origin}" if f.origin else "")),
            {"firmware": f.firmware, "hardware": f.hardware, "first_seen": f.first_seen,
             "last_seen": f.last_seen, "origin": f.origin}))
    order = {k: i for i, k in enumerate(EVENT_KINDS)}
    events.sort(key=lambda e: (_when(e.at), order[e.kind]))
    in_force, changed = _in_force(store, inst, with_block, checks, names)
    return History(inst, tuple(events), tuple(_drift_steps(store, inst, with_block, names)),
                   in_force, changed)


def _in_force(store: Store, inst: Instrument, results: list[StoredResult],
              checks: list[StoredCheck], names: Mapping[int, str]
              ) -> tuple[dict[str, Any] | None, Changed | None]:
    found = calibration_in_force(store, inst)
    if found is None:
        return None, None
    r = found[0]
    tenure = next((t for t in reversed(_tenures(store, inst, results)) if t.result.id == r.id),
                  None)
    t = tenure or _Tenure(r, r.created, None)
    mine = _checks_of(checks, t)
    info = {"result_id": r.id, "calibration_id": r.calibration_id, "calibration": names[r.id],
            "written": tenure is not None, "since": t.since, "checks": len(mine),
            "last_check": None if not mine else mine[-1].level}
    return info, _changed(mine, r, names[r.id], t.since, inst.name)


def marked_calibrations(store: Store, *, instrument: InstrumentRef | None = None
                        ) -> list[dict[str, Any]]:
    """Every calibration (of ``instrument``) as :meth:`~distoxcal.store.Store.calibration_dict`
    gives it, with ``written`` and ``failed_by_checks`` (:func:`calibration_marks`): the list
    ``calib list --json`` prints and the workbench's calibration list returns."""
    marks = calibration_marks(store, instrument=instrument)
    inst = None if instrument is None else store.instrument(instrument).id
    none = {"written": False, "failed_by_checks": False}
    return [{**store.calibration_dict(c), **marks.get(c.id, none)}
            for c in store.calibrations(instrument=inst)]
