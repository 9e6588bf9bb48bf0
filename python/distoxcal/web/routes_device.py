"""The JSON API of the instrument: connect, calibration mode, live download, coefficients."""

from __future__ import annotations

import asyncio
import json
from collections.abc import AsyncIterator
from typing import Annotated, Any

from fastapi import APIRouter, Header, Query, Request
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from distoxcal.web.device_session import DeviceManager
from distoxcal.web.guided_session import GuidedRunner, GuidedStart
from distoxcal.web.models import (
    MAX_ID,
    Connect,
    Download,
    Mode,
    Unfinished,
    Upload,
    UploadCheck,
)
from distoxcal.workflow import scan_ble

__all__ = ["router"]

router = APIRouter(prefix="/api/device", tags=["instrument"])


def _dm(request: Request) -> DeviceManager:
    dm: DeviceManager = request.app.state.workbench.device
    return dm


@router.get("", summary="The connected instrument")
def status(request: Request) -> dict[str, Any]:
    """Whether an instrument is connected, its family, link, firmware, mode and download."""
    return _dm(request).status()


@router.get("/ports", summary="Serial ports")
def ports(request: Request) -> dict[str, Any]:
    """The serial ports that may be instruments (Bluetooth SPP, USB)."""
    return _dm(request).ports()


@router.post("/scan", summary="Look for BLE instruments")
def scan(timeout: Annotated[float, Query(gt=0, le=30)] = 5.0) -> dict[str, Any]:
    """The BLE instruments in range (needs a Bluetooth adapter)."""
    return {"ble": scan_ble(timeout)}


@router.post("/connect", summary="Connect to an instrument")
def connect(request: Request, body: Connect) -> dict[str, Any]:
    """Connect to an instrument on a serial port, a BLE address, or a simulated one.

    The connection before, if any, is closed. A simulated instrument holds simulated shots
    and, in calibration mode, takes one every ``shot_interval`` seconds.
    """
    return _dm(request).connect(body)


@router.post("/disconnect", summary="Disconnect")
def disconnect(request: Request) -> dict[str, Any]:
    """Close the connection (a running download stops)."""
    return _dm(request).disconnect()


@router.post("/mode", summary="Calibration mode on or off")
def mode(request: Request, body: Mode) -> dict[str, Any]:
    """Switch calibration mode on or off; the mode is read back from the instrument."""
    return _dm(request).set_mode(body.on)


@router.post("/coefficients", summary="Read the instrument's coefficients")
def coefficients(request: Request,
                 store_in: Annotated[int | None, Query(ge=1, le=MAX_ID)] = None
                 ) -> dict[str, Any]:
    """The coefficients the instrument holds; ``store_in`` keeps them as a backup of the
    instrument, read for that calibration (never a result of it)."""
    return _dm(request).read_coefficients(store_in)


@router.post("/download", summary="Start a download", status_code=202)
def start_download(request: Request, body: Download) -> dict[str, Any]:
    """Download calibration shots into a calibration (or a new one), each stored as it arrives.

    Runs until ``count`` shots, ``idle`` seconds without one, or a stop; follow it with the
    event stream.
    """
    return _dm(request).start_download(body)


@router.post("/download/stop", summary="Stop the download")
def stop_download(request: Request) -> dict[str, Any]:
    """Stop the running download."""
    return _dm(request).stop_download()


@router.post("/upload/check", summary="What speaks against writing a result")
def check_upload(request: Request, body: UploadCheck) -> dict[str, Any]:
    """The errors that stop a write and the warnings that ask for a confirmation, with the
    one-time code that the write then takes."""
    return _dm(request).check_upload(body.result_id)


@router.post("/upload", summary="Write a result's coefficients")
def upload(request: Request, body: Upload) -> dict[str, Any]:
    """Write a result's coefficients to the instrument after a backup of its block (kept as a
    backup of the instrument, never a result); read back, and the backup written back on any
    mismatch. ``holds`` says which block the instrument holds: ``new`` or ``old``, or
    ``unknown`` when the link stayed gone (``message`` then says what it may hold and how to
    restore the backup)."""
    return _dm(request).upload(body.result_id, body.confirm)


@router.post("/unfinished", summary="Settle an unfinished write")
def unfinished(request: Request, body: Unfinished) -> dict[str, Any]:
    """A coefficient write that was never ended (its process killed, the power cut) may have
    left the instrument holding a mix of two blocks: ``restore`` writes the old block back,
    ``finish`` the new one, and either is read back. ``settled`` says what was done."""
    return _dm(request).settle_unfinished(body.action)


@router.post("/restore", summary="Write a backup back")
def restore(request: Request,
            backup_id: Annotated[int, Query(ge=1, le=MAX_ID)]) -> dict[str, Any]:
    """Write a backup of the connected instrument back to it, with the same backup, read-back
    and restore as any write."""
    return _dm(request).restore(backup_id)


@router.get("/events", summary="The instrument's events, as server-sent events",
            response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}}}})
async def events(
    request: Request,
    after: Annotated[int, Query(ge=0, le=MAX_ID)] = 0,
    wait: Annotated[float, Query(ge=0, le=60)] = 20.0,
    last_event_id: Annotated[str | None, Header(max_length=30)] = None,
) -> StreamingResponse:
    """Events after id ``after`` (or the ``Last-Event-ID`` of a reconnecting page): shots as
    they arrive, the end of a download, mode changes, connections. The stream closes after
    ``wait`` seconds; an ``EventSource`` reconnects and goes on where it left off."""
    dm = _dm(request)
    start = after
    if last_event_id is not None and last_event_id.strip().isdigit():
        start = max(start, int(last_event_id.strip()))

    async def stream() -> AsyncIterator[bytes]:
        cursor = start
        loop = asyncio.get_running_loop()
        deadline = loop.time() + wait
        yield b"retry: 500\n\n"
        while True:
            left = deadline - loop.time()
            got = await run_in_threadpool(dm.events_after, cursor, max(0.0, min(0.5, left)))
            for ev in got:
                cursor = ev.id
                yield (f"id: {ev.id}\nevent: {ev.kind}\ndata: "
                       f"{json.dumps(ev.data, allow_nan=False)}\n\n").encode()
            if loop.time() >= deadline or await request.is_disconnected():
                return

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-store"})


# -- the guided calibration (distoxcal.web.guided_session) ----------------------------------------
def _guided(request: Request) -> GuidedRunner:
    state = request.app.state
    runner: GuidedRunner | None = getattr(state, "guided", None)
    if runner is None:
        runner = state.guided = GuidedRunner(_dm(request))
    return runner


@router.get("/guided", summary="The guided calibration")
def guided_status(request: Request) -> dict[str, Any]:
    """Whether a guided calibration runs, its last update and, once ended, its summary."""
    return _guided(request).status()


@router.post("/guided", summary="Start a guided calibration", status_code=202)
def guided_start(request: Request, body: GuidedStart) -> dict[str, Any]:
    """A whole calibration with live guidance, as ``distoxcal device calibrate``: each update a
    ``guided`` event, the end a ``guided-done`` event with the result to write."""
    return _guided(request).start(body)


@router.post("/guided/stop", summary="Stop taking shots")
def guided_stop(request: Request) -> dict[str, Any]:
    """The caver's stop: the session computes with the shots it has."""
    return _guided(request).act("stop")


@router.post("/guided/delete-last", summary="Delete the last shot")
def guided_delete_last(request: Request) -> dict[str, Any]:
    """Delete the last shot taken (recoverably, in the store)."""
    return _guided(request).act("delete-last")


@router.post("/guided/delete", summary="Delete a named shot")
def guided_delete(request: Request,
                  number: Annotated[int, Query(ge=1, le=MAX_ID)]) -> dict[str, Any]:
    """Delete the shot of this number (a problem names it)."""
    return _guided(request).act("delete", number)


@router.post("/guided/compute", summary="Stop and compute")
def guided_compute(request: Request) -> dict[str, Any]:
    """Stop taking shots and wait for the result; write it with ``/upload/check`` and
    ``/upload`` (its ``result_id``)."""
    return _guided(request).compute()
