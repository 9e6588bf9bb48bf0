"""The JSON API of the instrument check: live on the connected instrument
(:mod:`distoxcal.web.check_session`), and a raw check file judged under an instrument's
calibration in force and stored."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, File, Form, Request, UploadFile
from starlette.concurrency import run_in_threadpool

from distoxcal.web.check_session import CheckRunner, CheckStart, judge_file
from distoxcal.web.device_session import DeviceManager
from distoxcal.web.errors import ApiError
from distoxcal.web.exporting import MAX_UPLOAD

__all__ = ["router"]

router = APIRouter(prefix="/api")


def _runner(request: Request) -> CheckRunner:
    state = request.app.state
    runner: CheckRunner | None = getattr(state, "check_runner", None)
    if runner is None:
        dm: DeviceManager = state.workbench.device
        runner = state.check_runner = CheckRunner(dm)
    return runner


@router.get("/device/check", tags=["instrument"], summary="The instrument check")
def check_status(request: Request) -> dict[str, Any]:
    """Whether a check runs, its last update and, once ended, its summary."""
    return _runner(request).status()


@router.post("/device/check", tags=["instrument"], summary="Start an instrument check",
             status_code=202)
def check_start(request: Request, body: CheckStart) -> dict[str, Any]:
    """Check the connected instrument against its calibration in force: each shot prompted
    and taken is a ``check`` event, the end a ``check-done`` event with the verdict, stored."""
    return _runner(request).start(body)


@router.post("/device/check/stop", tags=["instrument"], summary="Stop and judge")
def check_stop(request: Request) -> dict[str, Any]:
    """Stop taking shots: the shots taken are judged and stored."""
    return _runner(request).act("stop")


@router.post("/device/check/retake", tags=["instrument"], summary="Shoot the last shot again")
def check_retake(request: Request) -> dict[str, Any]:
    """Drop the last shot: its step is prompted again."""
    return _runner(request).act("retake")


@router.post("/device/check/abandon", tags=["instrument"], summary="Abandon the check")
def check_abandon(request: Request) -> dict[str, Any]:
    """Abandon the check (nothing judged or stored); calibration mode is switched off."""
    runner = _runner(request)
    was = runner.running
    runner.pause()
    return {"abandoned": was}


@router.post("/instruments/{instrument}/checks", tags=["instruments"], status_code=201,
             summary="Judge and store a check file")
async def check_file(
    request: Request, instrument: str,
    file: Annotated[UploadFile, File(description="raw check shots: the simple CSV with two "
                                                 "more columns, leg and back")],
    pointing_deg: Annotated[float | None, Form(gt=0, le=10)] = None,
    alpha: Annotated[float, Form(gt=0, lt=0.5)] = 0.01,
) -> dict[str, Any]:
    """Raw check shots judged under the instrument's calibration in force (the one last
    written to it, else the latest computed) and stored with the verdict, as
    ``distoxcal check-raw FILE --instrument NAME`` does. ``instrument``: its name or id."""
    if file.size is not None and file.size > MAX_UPLOAD:
        raise ApiError(413, f"{file.filename or 'the file'}: {file.size} bytes; a file of at "
                            f"most {MAX_UPLOAD} bytes is taken", "file")
    data = await file.read()
    wb = request.app.state.workbench
    ref: str | int = int(instrument) if instrument.isdigit() else instrument

    def work() -> dict[str, Any]:
        with wb.store() as st:
            return judge_file(st, str(st.instrument(ref).name), data,
                              file.filename or "upload", pointing_deg=pointing_deg, alpha=alpha)

    out: dict[str, Any] = await run_in_threadpool(work)
    return out
