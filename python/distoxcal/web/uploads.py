"""The size of an upload, checked while it streams in: a file over the limit is refused at the
limit, before the rest of it is read (issue 21 item 5), not after it was held whole.

A request that declares a ``Content-Length`` over the limit is answered 413 before a byte of its
body is read; one that streams past it (chunked, or lying about its length) is answered 413 as
the byte past the limit arrives.
"""

from __future__ import annotations

import json

from starlette.datastructures import Headers
from starlette.exceptions import HTTPException
from starlette.types import ASGIApp, Message, Receive, Scope, Send

__all__ = ["ENVELOPE", "UploadLimit", "too_large"]

ENVELOPE = 64 * 1024
"""Bytes allowed above a file's limit for the form around it (boundaries, the other fields)."""


def too_large(limit: int) -> str:
    """The refusal of an upload over ``limit`` bytes."""
    return (f"the upload is larger than the {limit // (1024 * 1024)} MB a file may have "
            f"({limit} bytes): no calibration file is that large")


class _TooLarge(HTTPException):
    """Raised from ``receive`` when the body passes the limit: FastAPI lets an HTTPException
    raised while it reads the body through, and its handler answers 413."""

    def __init__(self, limit: int) -> None:
        super().__init__(status_code=413, detail=too_large(limit))


class UploadLimit:
    """ASGI middleware: the bodies of POSTs to ``paths`` are limited to ``limit`` bytes of file
    (plus :data:`ENVELOPE`), counted as they arrive."""

    def __init__(self, app: ASGIApp, *, paths: frozenset[str], limit: int) -> None:
        self.app = app
        self.paths = paths
        self.limit = limit

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Pass the request on, its body counted; answer 413 at the limit."""
        if scope["type"] != "http" or scope.get("path") not in self.paths:
            await self.app(scope, receive, send)
            return
        most = self.limit + ENVELOPE
        declared = Headers(scope=scope).get("content-length", "")
        if declared.strip().isdigit() and int(declared) > most:
            await _refuse(send, self.limit)
            return
        seen = 0

        async def counted() -> Message:
            nonlocal seen
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > most:
                    raise _TooLarge(self.limit)
            return message

        await self.app(scope, counted, send)


async def _refuse(send: Send, limit: int) -> None:
    body = json.dumps({"detail": too_large(limit), "field": "file"}).encode()
    await send({"type": "http.response.start", "status": 413,
                "headers": [(b"content-type", b"application/json"),
                            (b"content-length", str(len(body)).encode()),
                            (b"connection", b"close")]})
    await send({"type": "http.response.body", "body": body})
