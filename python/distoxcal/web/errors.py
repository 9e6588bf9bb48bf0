"""The one place where exceptions become HTTP answers.

Bad input is 422 with FastAPI's shape, ``{"detail": [{"loc": [...], "msg": ..., "type": ...}]}``,
the field in ``loc`` where one is known, so that a page can show the message next to it. A name
that is taken, or an instrument that still has calibrations, is 409; something that does not
exist, 404; an instrument that does not answer, 424 (the request failed because the instrument
did). No refusal changes the store: every write is one transaction.
"""

from __future__ import annotations

import sqlite3
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import JSONResponse

from distoxcal.device.errors import DeviceError
from distoxcal.errors import DistoxcalError, OptionError, ParseError, UnknownFormatError
from distoxcal.store.errors import (
    AmbiguousNameError,
    DuplicateNameError,
    NotEmptyError,
    NotFoundError,
    StoreInputError,
)

__all__ = ["ApiError", "field_error", "install"]

# the store's and the engine's option names, as the API's fields are called
_FIELDS = {"new name": "name", "--instrument": "instrument_id", "instrument": "instrument_id",
           "min_error_deg": "min_error", "start": "from_seq", "NAME": "result_id"}


class ApiError(Exception):
    """An error answer: ``status``, a message, and the field it is about (if any)."""

    def __init__(self, status: int, message: str, field: str | None = None,
                 where: str = "body") -> None:
        super().__init__(message)
        self.status = status
        self.message = message
        self.field = field
        self.where = where


def field_error(field: str | None, message: str, where: str = "body",
                kind: str = "value_error") -> dict[str, Any]:
    """One entry of ``detail``."""
    loc: Sequence[str] = [where] if field is None else [where, field]
    return {"loc": list(loc), "msg": message, "type": kind}


def _body(status: int, message: str, field: str | None, where: str = "body") -> JSONResponse:
    if status == 422:
        return JSONResponse({"detail": [field_error(field, message, where)]}, status_code=422)
    return JSONResponse({"detail": message, "field": field}, status_code=status)


def _classify(e: BaseException) -> tuple[int, str | None]:
    if isinstance(e, NotFoundError):
        return 404, None
    if isinstance(e, DuplicateNameError):
        return 409, "name"
    if isinstance(e, (NotEmptyError, AmbiguousNameError)):
        return 409, None
    if isinstance(e, OptionError):
        return 422, _FIELDS.get(e.option, e.option.lstrip("-").replace("-", "_"))
    if isinstance(e, (ParseError, UnknownFormatError)):
        return 422, "file"
    if isinstance(e, StoreInputError):
        return 422, None
    if isinstance(e, DeviceError):
        return 424, None
    return 422, None  # the engine's refusals: too few shots, a singular matrix, ...


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""

    async def api_error(_: Request, e: Exception) -> JSONResponse:
        assert isinstance(e, ApiError)
        return _body(e.status, e.message, e.field, e.where)

    async def distoxcal_error(_: Request, e: Exception) -> JSONResponse:
        status, field = _classify(e)
        return _body(status, str(e), field)

    async def database_error(_: Request, e: Exception) -> JSONResponse:
        return JSONResponse({"detail": f"database: {e}"}, status_code=503)

    app.add_exception_handler(ApiError, api_error)
    app.add_exception_handler(DistoxcalError, distoxcal_error)
    app.add_exception_handler(sqlite3.OperationalError, database_error)
