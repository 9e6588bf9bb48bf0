"""The one place where exceptions become HTTP answers.

Every exception of distoxcal carries its HTTP status as the class attribute ``http_status`` (and
its exit code as ``exit_code``, which the command line uses), so the same failure is the same
failure in both front ends; this module reads that attribute and nothing else to pick the status.

Bad input is 422 with FastAPI's shape, ``{"detail": [{"loc": [...], "msg": ..., "type": ...}]}``,
the field in ``loc`` where one is known, so that a page can show the message next to it. Other
refusals are ``{"detail": message, "field": name or null}``. No refusal changes the store: every
write is one transaction. The answer itself is always valid JSON: a refused value that JSON cannot
carry (NaN, Infinity, a lone surrogate) is described, never echoed.
"""

from __future__ import annotations

import math
import sqlite3
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from distoxcal.errors import DistoxcalError

__all__ = ["ApiError", "field_error", "install", "json_safe"]

# the store's and the engine's option names, as the API's fields are called
_FIELDS = {"new name": "name", "--instrument": "instrument_id", "instrument": "instrument_id",
           "min_error_deg": "min_error", "start": "from_seq", "NAME": "result_id"}


class ApiError(DistoxcalError):
    """A refusal of the workbench's own: ``http_status``, a message, and the field it is about.

    It is a :class:`~distoxcal.errors.DistoxcalError` like every other, with the status of this
    refusal as its ``http_status``.
    """

    exit_code = 2
    http_status = 422

    def __init__(self, status: int, message: str, field: str | None = None,
                 where: str = "body") -> None:
        super().__init__(message)
        setattr(self, "http_status", status)  # noqa: B010 (this refusal's own status)
        self.message = message
        self.field = field
        self.where = where


def json_safe(value: Any) -> Any:
    """``value`` with what JSON cannot carry replaced: a non-finite number by its name, a
    string with a lone surrogate by its escaped form; lists, tuples and dicts throughout."""
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if isinstance(value, str):
        try:
            value.encode("utf-8")
        except UnicodeEncodeError:
            return value.encode("utf-8", "backslashreplace").decode("utf-8")
        return value
    if isinstance(value, dict):
        return {json_safe(str(k)): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if value is None or isinstance(value, (bool, int, float)):
        return value
    return json_safe(str(value))


def field_error(field: str | None, message: str, where: str = "body",
                kind: str = "value_error") -> dict[str, Any]:
    """One entry of ``detail``."""
    loc: Sequence[str] = [where] if field is None else [where, field]
    return {"loc": list(loc), "msg": message, "type": kind}


def _body(status: int, message: str, field: str | None, where: str = "body") -> JSONResponse:
    if status == 422:
        content: Any = {"detail": [field_error(field, message, where)]}
    else:
        content = {"detail": message, "field": field}
    return JSONResponse(json_safe(content), status_code=status)


def _field(e: DistoxcalError) -> str | None:
    """The request field an error is about, from what the error carries."""
    from distoxcal.errors import ParseError, UnknownFormatError
    from distoxcal.store import DuplicateNameError

    if isinstance(e, ApiError):
        return e.field
    option = getattr(e, "option", None)
    if isinstance(option, str):
        return _FIELDS.get(option, option.lstrip("-").replace("-", "_"))
    if isinstance(e, (ParseError, UnknownFormatError)):
        return "file"
    if isinstance(e, DuplicateNameError):
        return "name"
    return None


def _status(e: BaseException) -> int:
    status = getattr(e, "http_status", None)
    if isinstance(status, int) and not isinstance(status, bool) and 400 <= status <= 599:
        return status
    return 422  # every DistoxcalError carries one; the root's is 422 (input the engine refuses)


def install(app: FastAPI) -> None:
    """Register the handlers on ``app``."""

    async def distoxcal_error(_: Request, e: Exception) -> JSONResponse:
        assert isinstance(e, DistoxcalError)
        where = e.where if isinstance(e, ApiError) else "body"
        message = e.message if isinstance(e, ApiError) else str(e)
        return _body(_status(e), message, _field(e), where)

    async def validation_error(_: Request, e: Exception) -> JSONResponse:
        assert isinstance(e, RequestValidationError)
        detail = [{"loc": list(d.get("loc", ())), "msg": d.get("msg", "invalid"),
                   "type": d.get("type", "value_error")} for d in e.errors()]
        return JSONResponse({"detail": json_safe(detail)}, status_code=422)

    async def database_error(_: Request, e: Exception) -> JSONResponse:
        return JSONResponse(json_safe({"detail": f"database: {e}"}), status_code=503)

    app.add_exception_handler(DistoxcalError, distoxcal_error)
    app.add_exception_handler(RequestValidationError, validation_error)
    app.add_exception_handler(sqlite3.OperationalError, database_error)
