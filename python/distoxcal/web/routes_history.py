"""The JSON API of an instrument's life: ``GET /api/instruments/{name}/history``."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, Request

from distoxcal.store import Instrument, NotFoundError, Store
from distoxcal.web.state import Workbench
from distoxcal.workflow.history import instrument_history

__all__ = ["router"]

router = APIRouter(prefix="/api")


def _instrument(st: Store, name: str) -> Instrument:
    """The instrument by name (ignoring case), else by id when ``name`` is a number."""
    try:
        return st.instrument(name)
    except NotFoundError:
        if name.isdigit() and len(name) < 12:
            return st.instrument(int(name))
        raise


@router.get("/instruments/{name}/history", tags=["instruments"],
            summary="An instrument's life as one timeline")
def instrument_history_route(request: Request, name: str) -> dict[str, Any]:
    """The instrument's history (by name, or id): its calibrations and results, writes,
    backups, checks and firmware seen in time order, the drift between successive
    calibrations, the result in force, and ``changed`` when its recent checks disagree with it
    (the last check failed, or two of the last three did). Exactly what ``distoxcal instrument
    history NAME --json`` prints."""
    wb: Workbench = request.app.state.workbench
    with wb.store() as st:
        return instrument_history(st, _instrument(st, name)).to_dict()
