"""The JSON API of the store: instruments, calibrations, their shots, import and export."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, File, Form, Query, Request, UploadFile
from fastapi.responses import Response

from distoxcal.io import FORMATS
from distoxcal.store import (
    DEFAULT_TOLERANCE,
    Calibration,
    DuplicateNameError,
    Store,
)
from distoxcal.web.errors import ApiError
from distoxcal.web.exporting import MAX_UPLOAD, SUFFIX, attachment, export_text, read_upload
from distoxcal.web.models import (
    MAX_ID,
    CalibrationChange,
    CalibrationNew,
    GroupEdit,
    InstrumentChange,
    InstrumentNew,
    Regroup,
    SeqList,
)
from distoxcal.web.state import Workbench
from distoxcal.workflow.history import marked_calibrations

__all__ = ["router"]

router = APIRouter(prefix="/api")

Format = Literal["topodroid-csv", "csv", "topolinux", "pockettopo", "sexytopo", "sap6", "sap5-cal",
                 "sap5-npz"]
"""The formats of :data:`distoxcal.io.FORMATS` (a test keeps the two the same)."""
SQLITE_MAGIC = b"SQLite format 3\x00"


def _wb(request: Request) -> Workbench:
    wb: Workbench = request.app.state.workbench
    return wb


def _check_id(value: int, what: str = "id") -> int:
    if not 1 <= value <= MAX_ID:
        raise ApiError(404, f"no {what} {value}")
    return value


def _calibration(st: Store, cid: int) -> Calibration:
    return st.calibration(_check_id(cid, "calibration"))


# -- instruments --------------------------------------------------------------------------------
@router.get("/instruments", tags=["instruments"], summary="Every instrument")
def list_instruments(request: Request) -> dict[str, Any]:
    """Every instrument, with how many calibrations it has."""
    with _wb(request).store() as st:
        return {"instruments": [st.instrument_dict(i) for i in st.instruments()]}


@router.post("/instruments", tags=["instruments"], status_code=201, summary="Add an instrument")
def add_instrument(request: Request, body: InstrumentNew) -> dict[str, Any]:
    """Add an instrument; its name is unique, ignoring case."""
    with _wb(request).store() as st:
        inst = st.add_instrument(body.name, family=body.family, address=body.address,
                                 firmware=body.firmware, comment=body.comment,
                                 axes=body.axes, axes2=body.axes2)
        return st.instrument_dict(inst)


@router.get("/instruments/{instrument_id}", tags=["instruments"], summary="An instrument")
def get_instrument(request: Request, instrument_id: int) -> dict[str, Any]:
    """An instrument, its calibrations, its coefficient backups (``backup_list``: the blocks
    read from it, before each write or on request; ``POST /api/device/restore?backup_id=ID``
    writes one back) and its journaled writes not ended (``unfinished_writes``)."""
    with _wb(request).store() as st:
        inst = st.instrument(_check_id(instrument_id, "instrument"))
        d = st.instrument_dict(inst)
        d["calibration_list"] = marked_calibrations(st, instrument=inst.id)
        d["backup_list"] = [b.to_dict() for b in st.backups(instrument=inst.id)]
        d["unfinished_writes"] = [e.to_dict() for e in st.open_writes(instrument=inst.id)]
        return d


@router.patch("/instruments/{instrument_id}", tags=["instruments"],
              summary="Rename or change an instrument")
def change_instrument(request: Request, instrument_id: int,
                      body: InstrumentChange) -> dict[str, Any]:
    """Rename an instrument, or change its family, address, firmware, comment or axis maps
    (``axes``, ``axes2``: "" or "none" removes one)."""
    with _wb(request).store() as st, st.atomic():
        inst = st.instrument(_check_id(instrument_id, "instrument"))
        if body.name is not None and body.name != inst.name:
            inst = st.rename_instrument(inst.name, body.name)
        inst = st.update_instrument(inst.name, family=body.family, address=body.address,
                                    firmware=body.firmware, comment=body.comment,
                                    axes=body.axes, axes2=body.axes2)
        return st.instrument_dict(inst)


@router.delete("/instruments/{instrument_id}", tags=["instruments"],
               summary="Delete an instrument")
def delete_instrument(request: Request, instrument_id: int,
                      force: bool = False) -> dict[str, Any]:
    """Delete an instrument; one with calibrations or coefficient backups only with ``force``
    (and them with it; without, 409 names them)."""
    with _wb(request).store() as st, st.atomic():
        inst = st.instrument(_check_id(instrument_id, "instrument"))
        kept = len(st.backups(instrument=inst.id))
        n = st.delete_instrument(inst.name, force=force)
        return {"deleted": inst.name, "calibrations": n, "backups": kept}


# -- calibrations -------------------------------------------------------------------------------
@router.get("/calibrations", tags=["calibrations"], summary="Every calibration")
def list_calibrations(request: Request,
                      instrument_id: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None
                      ) -> dict[str, Any]:
    """Every calibration (of one instrument, if given), with its latest result's figures,
    ``written`` (one of its results was written to the instrument) and ``failed_by_checks``
    (written, and its checks since failed: the last one, or two of the last three)."""
    with _wb(request).store() as st:
        return {"calibrations": marked_calibrations(st, instrument=instrument_id)}


def _settings(body: CalibrationNew | CalibrationChange) -> dict[str, Any]:
    return {k: getattr(body, k) for k in ("groups", "eps", "max_iterations")
            if getattr(body, k) is not None}


@router.post("/calibrations", tags=["calibrations"], status_code=201,
             summary="Create an empty calibration")
def new_calibration(request: Request, body: CalibrationNew) -> dict[str, Any]:
    """Create an empty calibration on an instrument (to download shots into, say)."""
    with _wb(request).store() as st:
        inst = st.instrument(body.instrument_id)
        cal = st.new_calibration(body.name, instrument=inst.name, date=body.date,
                                 comment=body.comment, algorithm=body.algorithm,
                                 sensors=body.sensors, settings=_settings(body))
        return st.calibration_dict(cal)


@router.get("/calibrations/{calibration_id}", tags=["calibrations"], summary="A calibration")
def get_calibration(request: Request, calibration_id: int) -> dict[str, Any]:
    """A calibration, with the summary of every result (oldest first)."""
    with _wb(request).store() as st:
        cal = _calibration(st, calibration_id)
        d = st.calibration_dict(cal)
        d["results"] = [r.to_dict(sets=False) for r in st.results(cal)]
        d["default_algorithm"] = cal.algorithm
        return d


@router.patch("/calibrations/{calibration_id}", tags=["calibrations"],
              summary="Rename or change a calibration")
def change_calibration(request: Request, calibration_id: int,
                       body: CalibrationChange) -> dict[str, Any]:
    """Rename a calibration, or change its date, comment, algorithm, computation defaults or
    site (``LAT,LON[,ALT]``; "" or "none" removes it)."""
    with _wb(request).store() as st, st.atomic():
        cal = _calibration(st, calibration_id)
        if body.name is not None and body.name != cal.name:
            cal = st.rename_calibration(cal, body.name)
        cal = st.update_calibration(cal, algorithm=body.algorithm, comment=body.comment,
                                    date=body.date, settings=_settings(body), site=body.site)
        return st.calibration_dict(cal)


@router.delete("/calibrations/{calibration_id}", tags=["calibrations"],
               summary="Delete a calibration")
def delete_calibration(request: Request, calibration_id: int) -> dict[str, Any]:
    """Delete a calibration with its shots and results (not recoverable)."""
    with _wb(request).store() as st:
        cal = _calibration(st, calibration_id)
        st.delete_calibration(cal)
        return {"deleted": cal.name, "instrument": cal.instrument, "shots": cal.n_shots}


@router.post("/import", tags=["calibrations"], status_code=201, summary="Import a file")
async def import_file(
    request: Request,
    file: Annotated[UploadFile, File(description="a calibration file, or TopoDroid's "
                                                 "device10.sqlite")],
    format: Annotated[Format | None, Form()] = None,
    name: Annotated[str | None, Form(max_length=200)] = None,
    instrument_id: Annotated[int | None, Form(ge=1, le=MAX_ID)] = None,
    instrument: Annotated[str | None, Form(max_length=200)] = None,
    append: Annotated[bool, Form()] = False,
    force: Annotated[bool, Form()] = False,
    skip_existing: Annotated[bool, Form()] = False,
) -> dict[str, Any]:
    """Import a file of shots as a new calibration, in one transaction.

    The format is found from the file unless given. The instrument is ``instrument_id``, else
    the one named ``instrument`` (made if new), else the file's device address, else the only
    one. A TopoDroid device database brings every instrument and calibration it holds; one
    already in the store is refused, or left as it is with ``skip_existing``. Appending shots
    that are all in the calibration already (the same file twice) is refused (422, ``append``)
    unless ``force``.
    """
    data = await file.read(MAX_UPLOAD + 1)  # the upload's size was checked as it came in
    filename = file.filename or "upload"
    for field, v in (("name", name), ("instrument", instrument)):
        if v is not None:
            try:
                v.encode("utf-8")
            except UnicodeEncodeError:
                raise ApiError(422, "text must be valid Unicode", field) from None
            if "\x00" in v:
                raise ApiError(422, "text must not contain NUL characters", field)
    wb = _wb(request)

    def work() -> dict[str, Any]:
        if data.startswith(SQLITE_MAGIC):
            return _import_topodroid(wb, data, skip_existing)
        shots_, notes = read_upload(data, filename, format)
        with wb.store() as st:
            inst = None
            if instrument_id is not None:
                inst = st.instrument(instrument_id).name
            elif instrument and instrument.strip():
                inst = instrument.strip()
            elif not shots_.meta.get("device") and len(st.instruments()) != 1:
                raise ApiError(422, "say which instrument the shots are of: pick one, or name "
                                    "a new one", "instrument_id")
            elif shots_.meta.get("device") and st.instrument_by_address(
                    str(shots_.meta["device"])) is None:
                # an instrument is made only when asked: by naming it (issue 26 item 7)
                raise ApiError(422, f"the file's instrument ({shots_.meta['device']}) is not in "
                                    "the store: pick it, or name it to add it", "instrument_id")
            cal = st.import_shots(shots_, name=name.strip() if name and name.strip() else None,
                                  instrument=inst, append=append, force=force,
                                  create_instrument=instrument_id is None and inst is not None)
            d = st.calibration_dict(cal)
            d.update(file=filename, imported=len(shots_), warnings=notes)
            return {"calibration": d, "calibrations": [d], "warnings": notes}

    from starlette.concurrency import run_in_threadpool

    result: dict[str, Any] = await run_in_threadpool(work)
    return result


def _import_topodroid(wb: Workbench, data: bytes, skip_existing: bool) -> dict[str, Any]:
    with wb.store() as st:
        try:
            report = st.import_topodroid(data, name="device10.sqlite",
                                         skip_existing=skip_existing)
        except DuplicateNameError as e:
            raise ApiError(409, f"{e.kind} {e.name!r} is in the store already: tick "
                                "\"skip what is in the store already\" to import the rest",
                           "skip_existing") from None
        cals = [st.calibration_dict(c) for c in st.calibrations()]
    made = {(i.lower(), n.lower()) for i, n in report.calibrations}
    picked = [c for c in cals if (c["instrument"].lower(), c["name"].lower()) in made]
    notes = list(report.warnings)
    notes += [f"{n} of {i} is in the store already: left as it is" for i, n in report.skipped]
    return {"calibration": picked[0] if picked else None, "calibrations": picked,
            "warnings": notes}


@router.get("/formats", tags=["calibrations"], summary="The file formats")
def list_formats() -> dict[str, Any]:
    """The formats of import and export, with what each file carries."""
    return {"formats": [{"name": f.name, "description": f.description,
                         "suffixes": list(f.suffixes), "carries": sorted(f.carries),
                         "writes": f.write is not None}
                        for f in FORMATS.values()]}


@router.get("/calibrations/{calibration_id}/export", tags=["calibrations"],
            summary="Export a calibration as a file",
            responses={200: {"content": {"text/plain": {}}}})
def export_calibration(request: Request, calibration_id: int,
                       format: Format = "topodroid-csv") -> Response:
    """The calibration's shots as a file; TopoDroid's CSV also has the latest coefficients.

    The writer's warnings (shots a format cannot hold are left out) are in the
    ``X-Distoxcal-Warnings`` header, one per line.
    """
    with _wb(request).store() as st:
        cal = _calibration(st, calibration_id)
        table = st.shots(cal)
        latest = st.latest_result(cal)
    text, notes = export_text(table, latest, format)
    media = "application/json" if format == "sexytopo" else "text/plain; charset=utf-8"
    headers = {"Content-Disposition": attachment(cal.name, SUFFIX[format]),
               "X-Distoxcal-Warnings": " | ".join(notes).encode("ascii", "replace").decode()}
    return Response(text.encode("utf-8"), media_type=media, headers=headers)


# -- shots --------------------------------------------------------------------------------------
@router.get("/calibrations/{calibration_id}/shots", tags=["shots"], summary="The shot list")
def list_shots(request: Request, calibration_id: int,
               tolerance: Annotated[float, Query(ge=0, le=180)] = DEFAULT_TOLERANCE,
               min_error: Annotated[float | None, Query(ge=0, le=180)] = None
               ) -> dict[str, Any]:
    """Every shot (deleted ones too) as TopoDroid's list shows it, with its colours and flags.

    ``tolerance`` is the far-from-group angle; ``min_error`` marks the shots of a search.
    """
    with _wb(request).store() as st:
        cal = _calibration(st, calibration_id)
        table = st.shots(cal)
    return table.to_dict(tolerance=tolerance, min_error=min_error)


@router.post("/calibrations/{calibration_id}/shots/delete", tags=["shots"],
             summary="Delete shots (recoverable)")
def delete_shots(request: Request, calibration_id: int, body: SeqList) -> dict[str, Any]:
    """Delete shots: they keep everything, and undelete brings them back as they were."""
    with _wb(request).store() as st:
        cal = _calibration(st, calibration_id)
        return {"changed": st.delete_shots(cal, body.seqs)}


@router.post("/calibrations/{calibration_id}/shots/undelete", tags=["shots"],
             summary="Bring deleted shots back")
def undelete_shots(request: Request, calibration_id: int, body: SeqList) -> dict[str, Any]:
    """Bring deleted shots back, as they were."""
    with _wb(request).store() as st:
        cal = _calibration(st, calibration_id)
        return {"changed": st.undelete_shots(cal, body.seqs)}


@router.patch("/calibrations/{calibration_id}/shots/{seq}", tags=["shots"],
              summary="Edit a shot's group")
def edit_group(request: Request, calibration_id: int, seq: int,
               body: GroupEdit) -> dict[str, Any]:
    """Set a shot's group; then, if asked, regroup the shots after it by a policy.

    As TopoDroid's datum dialog: the shot keeps the group just set,
    which goes on for the next three shots, and the shots after are numbered on.
    """
    with _wb(request).store() as st, st.atomic():
        cal = _calibration(st, calibration_id)
        _check_id(seq, "shot")
        changed = st.set_groups(cal, {seq: body.group})
        if body.regroup != "none":
            changed += st.regroup(cal, body.regroup, start=seq, tolerance=body.tolerance)
        return {"changed": changed}


@router.post("/calibrations/{calibration_id}/regroup", tags=["shots"],
             summary="Assign groups by policy")
def regroup(request: Request, calibration_id: int, body: Regroup) -> dict[str, Any]:
    """Assign groups: ``four``, ``first16`` or ``angle``, from the beginning or from a shot
    (which keeps its group, or takes ``start_group``); ``reset`` sets every group to 0."""
    with _wb(request).store() as st, st.atomic():
        cal = _calibration(st, calibration_id)
        if body.policy == "reset":
            return {"changed": st.reset_groups(cal)}
        changed = 0
        if body.from_seq is not None and body.start_group is not None:
            changed += st.set_groups(cal, {body.from_seq: body.start_group})
        elif body.start_group is not None:
            raise ApiError(422, "a start group needs the shot to start from", "start_group")
        changed += st.regroup(cal, body.policy, start=body.from_seq, tolerance=body.tolerance)
        return {"changed": changed}

