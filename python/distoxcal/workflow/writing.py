"""The one coefficient write: where the block comes from, the pre-flight, the backup, the write.

:func:`preflight` makes the same checks everywhere. Errors stop the write: a block of the wrong
size for the family, a non-linear term the instrument does not take, a figure that is not a
number, a verdict of ``bad`` (unless forced). Warnings ask for a confirmation, as TopoDroid asks:
an angle coverage under 95%, a mean error over 0.5 degrees, a verdict of ``doubtful``, a result
that did not converge. :func:`write` then reads the instrument's block and keeps it as a backup
(a block read from the instrument, with its time: never a result of the calibration), writes,
reads back, and restores the backup on any mismatch.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from distoxcal.device import (
    CoefficientStateError,
    Device,
    decode_image,
    image_to_block,
    is_nonlinear,
    write_coefficients,
)
from distoxcal.device.coefficients import block_to_image, cavway_info, image_info
from distoxcal.device.identity import Identity
from distoxcal.errors import DistoxcalError, OptionError, ParseError
from distoxcal.instruments import Family, Version, family
from distoxcal.result import CalibrationResult
from distoxcal.store import Store, UnfinishedWriteError, WriteClaim

__all__ = ["MEAN_ERROR_WARNING_DEG", "Preflight", "WriteOutcome", "WriteRefusedError",
           "WriteSource", "preflight",
           "source_from_backup", "source_from_file", "source_from_store", "write"]

MEAN_ERROR_WARNING_DEG = 0.5
"""TopoDroid asks before writing a calibration whose mean error is larger."""
COVERAGE_WARNING_PERCENT = 95.0
"""TopoDroid asks before writing a calibration whose angle coverage is smaller."""


class WriteRefusedError(DistoxcalError):
    """The pre-flight found what stops the write; nothing was sent. ``errors`` lists it."""

    exit_code = 1
    http_status = 422

    def __init__(self, errors: tuple[str, ...]) -> None:
        self.errors = errors
        super().__init__("not written: " + "; ".join(errors))


@dataclass(frozen=True)
class WriteSource:
    """A block to write and what is known of it.

    ``what`` names it for messages; ``figures`` are its result's (empty for a backup);
    ``shots`` those it was computed from (for the coverage check), when known; ``verdict`` its
    verdict level, when judged; ``calibration`` and ``result_id`` where it is stored.
    """

    block: bytes
    what: str
    figures: Mapping[str, Any] = field(default_factory=dict)
    shots: Any = None
    verdict: str | None = None
    verdict_reasons: tuple[str, ...] = ()
    converged: bool | None = None
    calibration: Any = None
    result_id: int | None = None
    is_backup: bool = False


def _verdict(result: CalibrationResult | None) -> tuple[str | None, tuple[str, ...]]:
    v = None if result is None else result.verdict  # None: not judged
    if v is None:
        return None, ()
    return str(v.level), tuple(r.text for r in v.reasons if r.level != "good")


def source_from_store(st: Store, name: str | int, *, instrument: str | None = None,
                      result_id: int | None = None) -> WriteSource:
    """The latest computed result of calibration ``name`` (or result ``result_id`` of it)."""
    cal = st.calibration(name, instrument=instrument)
    res = st.result(result_id) if result_id is not None else st.latest_result(cal)
    if res is None or res.calibration_id != cal.id:
        raise OptionError("NAME", name, "a calibration with a computed result "
                                        "(distoxcal calib compute NAME)")
    if res.block is None:
        raise OptionError("--result", res.id, "a result with a coefficient block")
    first = res.results[0] if res.results else None
    level, reasons = _verdict(first)
    # the shots as computed: their groups are the result's (downloaded shots have none stored)
    shots = res.computed_shots(st.shots(cal))[1]
    return WriteSource(bytes(res.block), f"result {res.id} of {cal.name}", dict(res.figures),
                       shots, level, reasons, res.converged, cal, res.id)


def source_from_backup(st: Store, backup_id: int, *, instrument: str | None = None) -> WriteSource:
    """A backup kept by an earlier write, to write it back."""
    b = st.backup(backup_id)
    if instrument is not None and st.instrument(instrument).id != b.instrument_id:
        raise OptionError("--restore", backup_id, f"a backup of {instrument}")
    return WriteSource(bytes(b.block), f"backup {b.id} (read {b.read_at})", is_backup=True)


def _load_json(path: str) -> Any:
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as e:
        raise OptionError("--file", path, f"a readable file ({e.strerror})") from None
    except UnicodeDecodeError:
        raise ParseError("not UTF-8 text", path=path) from None
    try:
        return json.loads(text)
    except RecursionError:
        raise ParseError("JSON nested too deeply to be a calibration result",
                         path=path) from None
    except json.JSONDecodeError as e:
        raise ParseError(e.msg, path=path, line=e.lineno,
                         value=text[e.pos:e.pos + 20]) from None


def source_from_file(path: str) -> WriteSource:
    """A result saved as JSON (``CalibrationResult.to_json``), or a backup file
    (``write-coeff --backup FILE``)."""
    d = _load_json(path)
    if not isinstance(d, dict):
        raise ParseError(f"a JSON object was expected, not {type(d).__name__}", path=path)
    name = os.path.basename(path)
    if "coeff_hex" in d and "family" in d and "image_hex" in d:
        try:
            block = bytes.fromhex(str(d["coeff_hex"]))
        except ValueError:
            raise ParseError("not hex bytes", path=path, field="coeff_hex",
                             value=str(d["coeff_hex"])[:20]) from None
        return WriteSource(block, f"the backup in {name}", is_backup=True)
    try:
        res = CalibrationResult.from_dict(d)
    except RecursionError:
        raise ParseError("JSON nested too deeply to be a calibration result",
                         path=path) from None
    except ParseError as e:
        raise ParseError(e.message, path=path, field=e.field, value=e.value) from None
    level, reasons = _verdict(res)
    return WriteSource(res.coefficients.block, name, res.to_dict(), None, level, reasons,
                       bool(res.converged))


@dataclass(frozen=True)
class Preflight:
    """What speaks against a write: ``errors`` stop it, ``warnings`` ask for a confirmation."""

    source: WriteSource
    family: Family
    firmware: Version | None
    errors: tuple[str, ...]
    warnings: tuple[str, ...]

    @property
    def allowed(self) -> bool:
        """Whether the write may go ahead (after a confirmation if there are warnings)."""
        return not self.errors

    def question(self, link: str) -> str:
        """The question to ask before writing."""
        return (f"Write {self.source.what} to the {self.family.title} on {link}"
                + (", despite the warning" + ("s" if len(self.warnings) > 1 else "")
                   if self.warnings else "") + "?")

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"source": self.source.what, "result_id": self.source.result_id,
                "coeff_hex": self.source.block.hex(), "family": self.family.key,
                "errors": list(self.errors), "warnings": list(self.warnings),
                "verdict": self.source.verdict}


def _coverage_warning(shots: Any) -> str | None:
    from distoxcal.coverage import coverage

    if shots is None or len(shots) == 0:
        return None
    return coverage(shots).warning


def preflight(source: WriteSource, family_name: str | Family,
              firmware: str | Version | None, *, force: bool = False) -> Preflight:
    """Check a block against the instrument it is to be written to; the same everywhere.

    ``force`` lets a ``bad`` verdict through (as a warning).
    """
    fam = family(family_name)
    fw = Version.parse(firmware)
    errors: list[str] = []
    warnings: list[str] = []
    block = source.block
    if len(block) != fam.block_length:
        errors.append(f"the {fam.title} takes a {fam.block_length}-byte block; {source.what} "
                      f"has {len(block)} bytes"
                      + (" (compute both sensor sets)" if fam.sensor_sets == 2 else ""))
    elif is_nonlinear(block):
        ok, why = fam.accepts_nonlinear(fw)
        if not ok:
            errors.append(f"the block has a non-linear term and {why}: compute a linear "
                          "calibration")
    figures = source.figures
    numbers = [(k, figures.get(k)) for k in ("delta_deg", "delta_stddev_deg", "max_error_deg",
                                             "dip_deg")]
    bad = [k for k, v in numbers if isinstance(v, float) and not math.isfinite(v)]
    if bad:
        errors.append(f"{source.what} has figures that are not numbers ({', '.join(bad)}): "
                      "it is no calibration")
    if source.verdict == "bad":
        why = "; ".join(source.verdict_reasons) or "see calib show"
        if force:
            warnings.append(f"the verdict is bad ({why}), written because --force was given")
        else:
            errors.append(f"the verdict is bad ({why}): --force writes it all the same")
    elif source.verdict == "doubtful":
        why = "; ".join(source.verdict_reasons) or "see calib show"
        warnings.append(f"the verdict is doubtful ({why})")
    cov = _coverage_warning(source.shots)
    if cov is not None:
        warnings.append(cov)
    delta = figures.get("delta_deg")
    if isinstance(delta, (int, float)) and math.isfinite(delta) \
            and delta > MEAN_ERROR_WARNING_DEG:
        warnings.append(f"mean error {delta:.2f}° is over {MEAN_ERROR_WARNING_DEG}°")
    if source.converged is False:
        warnings.append("the computation did not converge")
    return Preflight(source, fam, fw, tuple(errors), tuple(warnings))


@dataclass(frozen=True)
class WriteOutcome:
    """How a write ended: ``holds`` is ``new``, ``old``, or ``unknown`` (the link stayed gone;
    ``message`` says what the instrument may hold, and how to restore the backup)."""

    holds: str
    message: str
    written: bool
    restored: bool
    image: bytes
    backup: bytes
    backup_id: int | None
    error: str | None = None

    @property
    def ok(self) -> bool:
        """Whether the instrument holds the new block."""
        return self.holds == "new"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {"holds": self.holds, "ok": self.ok, "written": self.written,
                "restored": self.restored, "message": self.message, "error": self.error,
                "image_hex": self.image.hex(), "backup_hex": self.backup.hex(),
                "backup_id": self.backup_id}


def _write_backup_file(path: str, fam: Family, image: bytes) -> None:
    sets = decode_image(fam, image)
    d = {"family": fam.key, "time": time.time(), "image_hex": image.hex(),
         "coeff_hex": image_to_block(fam, image).hex(),
         "sets": [{k: v.tolist() for k, v in s.items() if k != "block"} for s in sets]}
    tmp = f"{path}.{os.getpid()}.tmp"
    with open(tmp, "w", encoding="utf-8") as fh:
        json.dump(d, fh, indent=1)
    os.replace(tmp, path)


def write(device: Device, pf: Preflight, *, store: Store | None = None, instrument: Any = None,
          backup_file: str | None = None, window: float | None = None,
          restore_hint: str = "distoxcal device write-coeff --restore {id}",
          info: bytes | None = None, identity: Identity | None = None,
          writer: str = "distoxcal") -> WriteOutcome:
    """Write a checked block: backup first (to the store for ``instrument``, and/or to
    ``backup_file``), then write, read back, restore on any mismatch.

    With a ``store``, the write is journaled there (:mod:`distoxcal.workflow.journaled`): the
    instrument's write lock is taken first (a second writer is refused, naming this one,
    ``writer``), the old and the new image are recorded before the first memory write, and the
    row is closed once the instrument holds one whole block. A write the instrument's journal
    holds unfinished is settled first (:func:`~distoxcal.workflow.journaled.settle`): until it
    is, this raises :class:`~distoxcal.store.UnfinishedWriteError` and sends nothing.

    Refuses a pre-flight with errors. ``restore_hint`` is the command that writes a stored backup
    back (``{id}`` is its id), named when the instrument could not be brought back to one block.
    ``info`` is the Cavway's cali-info to write (default: made from the result's figures, or
    the instrument's own for a backup). ``identity`` is the instrument's (asked if not given).
    """
    if pf.errors:
        raise WriteRefusedError(pf.errors)
    fam = device.family
    if fam.key != pf.family.key:
        raise OptionError("family", fam.key, f"the pre-flight's {pf.family.key}")
    if store is None:
        return _write(device, pf, None, None, None, backup_file, window, restore_hint, info)
    from distoxcal.workflow.journaled import claim_for, unfinished_message

    with claim_for(store, device, identity, instrument=instrument, writer=writer) as claim:
        if claim.unfinished:
            e = claim.unfinished[0]
            raise UnfinishedWriteError(e, unfinished_message(e, None)
                                       + ": finish it or restore the old block first; nothing "
                                         "was written")
        claim.begin(pf.source.what)
        try:
            out = _write(device, pf, store, instrument, claim, backup_file, window,
                         restore_hint, info)
        except BaseException:
            mine = claim.entry()
            if mine is not None and not mine.sent_anything:
                claim.close("nothing sent")
            raise
        if out.holds in ("new", "old"):
            claim.close(out.holds)
        return out


def _write(device: Device, pf: Preflight, store: Store | None, instrument: Any,
           claim: WriteClaim | None, backup_file: str | None, window: float | None,
           restore_hint: str, info: bytes | None) -> WriteOutcome:
    fam = device.family
    src = pf.source
    if info is None and fam.key == "cavway" and not src.is_backup and src.figures:
        f = src.figures
        info = cavway_info(time_s=int(time.time()), delta_deg=f.get("delta_deg"),
                           stddev_deg=f.get("delta_stddev_deg"),
                           max_error_deg=f.get("max_error_deg"), dip_deg=f.get("dip_deg"))
    backup_id: list[int] = []

    def keep(image: bytes) -> None:
        if store is not None and instrument is not None:
            b = store.add_backup(instrument, image_to_block(fam, image),
                                 calibration=src.calibration,
                                 origin=f"read from {device.link.name} before writing "
                                        f"{src.what}", read_at=time.time())
            backup_id.append(int(b.id))
        if backup_file:
            _write_backup_file(backup_file, fam, image)
        if claim is not None:  # journaled last: from here on, memory writes may be sent
            new = block_to_image(fam, src.block, info if info is not None
                                 else image_info(fam, image))
            if new != image:
                claim.record_images(image, new)

    try:
        r = write_coefficients(device, src.block, info=info, on_backup=keep, window=window)
    except CoefficientStateError as e:
        bid = backup_id[0] if backup_id else None
        how = (f"to write the backup back when the link is back: {restore_hint.format(id=bid)}"
               if bid is not None else
               f"to write the backup back: distoxcal device write-coeff --file {backup_file}"
               if backup_file else
               f"the block it held before: {image_to_block(fam, e.backup).hex()}")
        journal = ("; the write stays in the store's journal as unfinished: the next command "
                   "on this instrument finishes it or writes the old block back"
                   if claim is not None else "")
        return WriteOutcome("unknown", f"{e}; {how}{journal}", True, False, b"", e.backup, bid,
                            str(e))
    return WriteOutcome(r.holds, r.message, r.written, r.restored, r.image, r.backup,
                        backup_id[0] if backup_id else None, r.error)
