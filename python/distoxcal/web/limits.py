"""How much a request may send: every request body has a limit, counted while it streams in.

A JSON body is small (a name, a few settings, a list of shot numbers): at most
:data:`JSON_LIMIT` bytes. A file upload (an import, survey shots, raw check shots) is at most
:data:`~distoxcal.web.exporting.MAX_UPLOAD` bytes of file, and the form around it a little more.
The limit is checked on the ``Content-Length`` header before anything is read, and on the bytes
as they arrive, so that a body that does not say its length (chunked) is stopped at the limit
too: nothing past the limit is kept, in memory or on disk. The refusal is 413 in the API's shape
(``{"detail": message, "field": "file" or null}``); the rest of the body is read and dropped
first (up to :data:`DRAIN_LIMIT` bytes), so that the client, which sends its whole body before
it reads an answer, gets the answer rather than a reset connection.
"""

from __future__ import annotations

import json
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from distoxcal.web.exporting import MAX_UPLOAD

__all__ = ["DRAIN_LIMIT", "JSON_LIMIT", "UPLOADS", "BodyLimit", "limit_for"]

JSON_LIMIT = 1024 * 1024
"""The largest body of a request that sends no file, in bytes."""
UPLOADS = frozenset({"/api/import", "/api/checks/survey", "/api/checks/raw"})
"""The paths that take a file upload (multipart), and so a body of up to a file's size."""
_FORM = 64 * 1024  # the multipart form around the file: boundaries, headers, the other fields
DRAIN_LIMIT = 1024 * 1024 * 1024
"""At most this many bytes of a refused body are read (and dropped) before the refusal is sent;
beyond it the connection is closed with the answer sent, as it may be lost."""

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def limit_for(path: str) -> int:
    """The largest body, in bytes, a request to ``path`` may send.

    Examples
    --------
    >>> limit_for("/api/checks/survey") > 20 * 1024 * 1024, limit_for("/api/instruments")
    (True, 1048576)

    """
    return MAX_UPLOAD + _FORM if path in UPLOADS else JSON_LIMIT


class _TooLargeError(Exception):
    """Raised into the application when the body passes its limit."""


def _content_length(scope: Scope) -> int | None:
    for k, v in scope.get("headers", []):
        if k.lower() == b"content-length":
            try:
                return int(v)
            except ValueError:
                return None
    return None


def _megabytes(n: int) -> str:
    return f"{n / (1024 * 1024):g} MB"


class BodyLimit:
    """ASGI middleware that refuses (413) a request whose body passes :func:`limit_for` its path.

    Parameters
    ----------
    app : ASGI application
        The application behind it.

    """

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on with its body counted, or refuse it."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        path = str(scope.get("path", ""))
        limit = limit_for(path)
        declared = _content_length(scope)
        if declared is not None and declared > limit:
            await _drain(receive, 0)
            await _refuse(send, path, limit)
            return
        state = {"size": 0, "over": False, "answered": False}

        async def counted() -> Message:
            message = await receive()
            if message["type"] == "http.request":
                state["size"] += len(message.get("body", b""))
                if state["size"] > limit:
                    state["over"] = True
                    if message.get("more_body", False):
                        await _drain(receive, state["size"])
                    raise _TooLargeError
            return message

        async def guarded_send(message: Message) -> None:
            if state["over"]:
                return  # the application's answer to a body cut short: ours goes instead
            if message["type"] == "http.response.start":
                state["answered"] = True
            await send(message)

        try:
            await self.app(scope, counted, guarded_send)
        except Exception:
            if not state["over"] or state["answered"]:
                raise
        if state["over"] and not state["answered"]:
            await _refuse(send, path, limit)


async def _drain(receive: Receive, seen: int) -> None:
    """Read and drop the rest of a body (at most :data:`DRAIN_LIMIT` bytes in all)."""
    while seen <= DRAIN_LIMIT:
        message = await receive()
        if message["type"] != "http.request":
            return
        seen += len(message.get("body", b""))
        if not message.get("more_body", False):
            return


async def _refuse(send: Send, path: str, limit: int) -> None:
    if path in UPLOADS:
        message = (f"the upload is too large: a file of at most {_megabytes(MAX_UPLOAD)} "
                   f"({MAX_UPLOAD} bytes) is taken")
        field: str | None = "file"
    else:
        message = f"the request body is too large: at most {limit} bytes are taken"
        field = None
    body = json.dumps({"detail": message, "field": field}).encode()
    await send({"type": "http.response.start", "status": 413,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})
