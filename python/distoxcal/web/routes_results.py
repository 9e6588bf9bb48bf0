"""The JSON API of computations: compute, the results, their figures, plots and quality."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, File, Form, Query, Request, UploadFile
from fastapi.responses import HTMLResponse
from starlette.concurrency import run_in_threadpool

from distoxcal.store import DEFAULT_TOLERANCE, StoredResult
from distoxcal.web import quality
from distoxcal.web.errors import ApiError
from distoxcal.web.exporting import MAX_UPLOAD
from distoxcal.web.models import MAX_ID, Compute
from distoxcal.web.routes_store import _calibration, _check_id, _wb
from distoxcal.web.views import crossval_figures, result_dict

__all__ = ["router"]

router = APIRouter(prefix="/api")


@router.post("/calibrations/{calibration_id}/compute", tags=["results"], status_code=201,
             summary="Compute and store a result")
def compute(request: Request, calibration_id: int, body: Compute) -> dict[str, Any]:
    """Compute the calibration from its stored shots (deleted ones left out) and store it.

    Options left out come from the calibration's settings, then the defaults (``auto`` for the
    algorithm is the cross-validated choice among what the instrument accepts). A result that
    did not converge is stored all the same, and says so. ``warnings`` lists what was adjusted
    (an exit error below 1e-6 is raised to it).
    """
    from distoxcal.workflow import compute as compute_stored

    with _wb(request).store() as st:
        cal = _calibration(st, calibration_id)
        maps = {k: v for k, v in (("axes", body.axes), ("axes2", body.axes2)) if v is not None}
        stored = compute_stored(st, cal, algorithm=body.algorithm, groups=body.groups,
                                eps=body.eps, max_iterations=body.max_iterations,
                                sensor_set=body.sensor_set, **maps)
        cal_d = st.calibration_dict(cal)
    return {"result": stored.to_dict(sets=False), "calibration": cal_d,
            "warnings": compute_warnings(stored)}


def compute_warnings(stored: StoredResult) -> list[str]:
    """What a computation warns of, as ``calib compute`` prints it: each set's warnings (data on
    the result, never caught from ``warnings``), then a result that did not converge."""
    notes = list(dict.fromkeys(w for r in stored.results for w in r.warnings))
    for r in stored.results:
        if not r.converged:
            notes.append(f"{r.message} ({r.iterations} iterations); stored all the same")
            break
    return notes


@router.get("/calibrations/{calibration_id}/results", tags=["results"],
            summary="Every result of a calibration")
def list_results(request: Request, calibration_id: int) -> dict[str, Any]:
    """Every stored result, oldest first, with its settings and figures: to set side by side."""
    with _wb(request).store() as st:
        cal = _calibration(st, calibration_id)
        return {"calibration_id": cal.id, "calibration": cal.name, "instrument": cal.instrument,
                "results": [r.to_dict(sets=False) for r in st.results(cal)]}


def _result(request: Request, result_id: int) -> tuple[StoredResult, Any, Any]:
    with _wb(request).store() as st:
        stored = st.result(_check_id(result_id, "result"))
        cal = st.calibration_dict(stored.calibration_id)
        table = st.shots(stored.calibration_id)
    return stored, cal, table


def _fingerprint(stored: StoredResult) -> tuple[Any, ...]:
    return (stored.calibration_id, stored.created, stored.coeff_hex)


@router.get("/results/{result_id}", tags=["results"], summary="A result in full")
def get_result(request: Request, result_id: int,
               tolerance: Annotated[float, Query(ge=0, le=180)] = DEFAULT_TOLERANCE
               ) -> dict[str, Any]:
    """A result: each sensor set's coefficients and figures, the error histogram (0.1° bins),
    per-group errors, flagged shots, per-shot calibrated |G|, |M| and G-M angle, and the
    calibrated direction of each shot for the sphere."""
    stored, cal, table = _result(request, result_id)
    d = result_dict(stored, table, tolerance=tolerance)
    d["calibration"] = cal
    d["coverage"] = quality.coverage_for(stored, table)
    d["sensor_difference"] = quality.sensor_difference_for(stored, table)
    return d


@router.get("/results/{result_id}/crossval", tags=["results"],
            summary="In-sample and cross-validated errors")
def get_crossval(request: Request, result_id: int) -> dict[str, Any]:
    """The in-sample spread of each set, and the spread with each group left out of the fit in
    turn and computed from the others."""
    stored, _, table = _result(request, result_id)
    wb = _wb(request)
    hit = wb.cached("crossval", stored.id, _fingerprint(stored))
    if hit is None:
        hit = crossval_figures(stored, table)
        wb.keep("crossval", stored.id, _fingerprint(stored), hit)
    out: dict[str, Any] = {"result_id": stored.id, **hit}
    return out


@router.get("/validate", tags=["quality"], summary="Validate two calibrations")
def validate(request: Request,
             a: Annotated[int, Query(ge=1, le=MAX_ID, description="the current calibration")],
             b: Annotated[int, Query(ge=1, le=MAX_ID, description="the other calibration")]
             ) -> dict[str, Any]:
    """Each calibration's latest coefficients on the other's shots, and the direction
    differences (the angle between the directions the two give for the same shot), with both
    calibrations' figures side by side."""
    with _wb(request).store() as st:
        cal_a, cal_b = _calibration(st, a), _calibration(st, b)
        ra, rb = st.latest_result(cal_a), st.latest_result(cal_b)
        ta, tb = st.shots(cal_a), st.shots(cal_b)
        da, db = st.calibration_dict(cal_a), st.calibration_dict(cal_b)
    for cal, r, field in ((cal_a, ra, "a"), (cal_b, rb, "b")):
        if r is None or r.block is None:
            raise ApiError(422, f"calibration {cal.name!r} has no coefficients yet: compute it "
                                "first", field, where="query")
    assert ra is not None and rb is not None
    return {"a": da, "b": db,
            "validation": quality.validation_for(ra, ta, rb, tb)}


@router.get("/calibrations/{calibration_id}/report", tags=["quality"],
            summary="The report of a calibration", response_class=HTMLResponse,
            responses={200: {"content": {"text/html": {}}}})
def report(request: Request, calibration_id: int) -> HTMLResponse:
    """The calibration's report (HTML) of its latest computed result: instrument, settings,
    coefficients, in-sample and cross-validated errors, histogram, coverage discs, shots."""
    with _wb(request).store() as st:
        cal = _calibration(st, calibration_id)
        return HTMLResponse(quality.report_for(st, cal))


Degrees = Annotated[float, Form(gt=0, le=90)]


async def _read(file: UploadFile, field: str = "file") -> bytes:
    """An uploaded file's bytes, or 413 if it is larger than the workbench takes (the whole
    request's body was limited while it arrived: :mod:`distoxcal.web.limits`)."""
    if file.size is not None and file.size > MAX_UPLOAD:
        raise ApiError(413, f"{file.filename or 'the file'}: {file.size} bytes; a file of at "
                            f"most {MAX_UPLOAD} bytes is taken", field)
    return await file.read()


@router.post("/checks/survey", tags=["quality"], summary="Check survey shots")
async def check_survey(
    file: Annotated[UploadFile, File(description="survey shots: CSV from,to,length,azimuth,"
                                                 "clino,roll, or Survex .svx")],
    roll_spread_deg: Degrees = 0.5, back_deg: Degrees = 1.0,
) -> dict[str, Any]:
    """Legs shot at several rolls and forward and back, and triangle closures (5.2, done
    right); a leg is flagged when a shot is more than ``roll_spread_deg`` from its mean, or its
    forward and back disagree by more than ``back_deg``."""
    data = await _read(file)
    out: dict[str, Any] = await run_in_threadpool(
        quality.check_survey_file, data, file.filename or "upload",
        roll_spread_deg=roll_spread_deg, back_deg=back_deg)
    return out


@router.post("/checks/raw", tags=["quality"], summary="Judge raw check shots")
async def check_raw(
    request: Request,
    file: Annotated[UploadFile, File(description="raw check shots: the simple CSV with two more "
                                                 "columns, leg and back")],
    calibration_ids: Annotated[list[int], Form(description="calibrations to judge")] = [],  # noqa: B006
    result_files: Annotated[list[UploadFile], File(description="results' JSON files (as "
                                                   "'distoxcal calibrate --json' writes) "
                                                   "to judge")] = [],  # noqa: B006
    roll_spread_deg: Degrees = 0.5, back_deg: Degrees = 1.0,
) -> dict[str, Any]:
    """Raw check shots (taken in calibration mode) judged under each calibration's latest
    result and each result file, best first: the spread of each leg's forward shots and its
    forward-back angle."""
    data = await _read(file)
    result_data = [(f.filename or "result.json", await _read(f, "result_files"))
                   for f in result_files]
    wb = _wb(request)

    def work() -> dict[str, Any]:
        with wb.store() as st:
            cals = [_calibration(st, i) for i in dict.fromkeys(calibration_ids)]
            return quality.check_raw_file(st, data, file.filename or "upload", cals,
                                          roll_spread_deg=roll_spread_deg, back_deg=back_deg,
                                          result_files=result_data)

    out: dict[str, Any] = await run_in_threadpool(work)
    return out
