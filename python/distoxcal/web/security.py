"""Who may talk to the workbench: a request needs the token and a local ``Host`` header.

As Jupyter does, the server makes a random token and prints a URL that carries it
(``?token=...``). The token is never put in a cookie: cookies do not know ports, so a cookie set
by the workbench on ``127.0.0.1`` would be sent to every other server on ``127.0.0.1``, and a
second workbench would overwrite the first one's. The page opened with the printed URL keeps the
token in its own origin's ``localStorage`` (which another port, another origin, cannot read),
drops it from the address, and sends it with each request in the ``X-Distoxcal-Token`` header;
scripts send that header, or ``Authorization: Bearer``. The token in the query is taken too, for
what a page cannot send a header with (the event stream, a report opened in a new tab).

Without the token every request of the API is refused (403); the pages' own code (``/`` and
``/static/``, which hold no data) is served without it, so that a page reloaded without the
token in its address can read it back. A request whose ``Host`` header is not ``localhost`` or
``127.0.0.1`` (a page of some other site reaching the server through DNS rebinding) is refused,
the pages too. A request that changes something and names an ``Origin`` must come from the
workbench's own pages: ``http://127.0.0.1:PORT`` or ``http://localhost:PORT`` on the
workbench's own port; any other origin, ``null`` too, is refused (a page served on another local
port is another site). Scripts, which send the token header and no ``Origin``, are let through.
No page of the workbench may be framed by another page (``frame-ancestors 'none'``), and no
address is sent on as a referrer. So no other web page can drive it.
"""

from __future__ import annotations

import hmac
import json
import secrets
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any
from urllib.parse import parse_qsl, urlsplit

__all__ = ["ALLOWED_HOSTS", "HEADER", "PUBLIC", "TokenGuard", "host_allowed", "new_token",
           "origin_allowed", "public"]

ALLOWED_HOSTS = ("localhost", "127.0.0.1")
"""Host names a request may carry in its ``Host`` header."""
HEADER = "x-distoxcal-token"
"""The request header that carries the token (the pages, scripts and tests)."""
PUBLIC = ("/static/",)
"""Path prefixes served without the token (besides ``/``): the pages' code, no data."""
_HEADERS = [(b"referrer-policy", b"no-referrer"), (b"x-content-type-options", b"nosniff"),
            (b"x-frame-options", b"DENY"),
            (b"content-security-policy", b"frame-ancestors 'none'"),
            (b"cross-origin-opener-policy", b"same-origin")]
"""Sent with every answer: no framing by another page, no address as a referrer."""

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

_SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


def new_token() -> str:
    """A fresh random token (48 hex digits, from :mod:`secrets`)."""
    return secrets.token_hex(24)


def _hostname(value: str) -> str | None:
    """The host name of a ``Host`` header value (``name[:port]``), lower case; None if malformed."""
    value = value.strip()
    if not value or any(c in value for c in "/@?# \t"):
        return None
    try:
        parts = urlsplit(f"//{value}")
        host = parts.hostname
        _ = parts.port  # a bad port raises
    except ValueError:
        return None
    return host


def host_allowed(value: str | None) -> bool:
    """Whether a ``Host`` header names this machine as ``localhost`` or ``127.0.0.1``.

    Examples
    --------
    >>> host_allowed("127.0.0.1:8888"), host_allowed("localhost"), host_allowed("evil.example")
    (True, True, False)

    """
    return value is not None and _hostname(value) in ALLOWED_HOSTS


def origin_allowed(origin: str, port: int | None) -> bool:
    """Whether an ``Origin`` header is one of the workbench's own on ``port``.

    Examples
    --------
    >>> origin_allowed("http://127.0.0.1:8888", 8888), origin_allowed("http://LOCALHOST:8888", 8888)
    (True, True)
    >>> origin_allowed("http://127.0.0.1:9999", 8888), origin_allowed("null", 8888)
    (False, False)

    """
    try:
        parts = urlsplit(origin.strip())
        given = parts.port if parts.port is not None else (80 if parts.scheme == "http" else None)
    except ValueError:
        return False
    return (parts.scheme == "http" and parts.hostname in ALLOWED_HOSTS and given == port
            and not parts.path and not parts.query and not parts.username)


def public(method: str, path: str) -> bool:
    """Whether a request may go without the token: reading the pages' code (``/``, ``/static/``)
    and the icon a browser asks of every page (``/favicon.ico``).

    Examples
    --------
    >>> public("GET", "/"), public("GET", "/static/app.js"), public("GET", "/api/version")
    (True, True, False)
    >>> public("POST", "/"), public("GET", "//evil.example/static/x")
    (False, False)

    """
    return method in ("GET", "HEAD") and (path in ("/", "/favicon.ico")
                                          or path.startswith(PUBLIC))


class TokenGuard:
    """ASGI middleware that refuses requests without the token or with a foreign ``Host``.

    Parameters
    ----------
    app : ASGI application
        The application behind the guard.
    token : str
        The token a request must carry.

    """

    def __init__(self, app: ASGIApp, token: str) -> None:
        if not isinstance(token, str) or len(token) < 16:
            raise ValueError("the token must be a string of at least 16 characters")
        self.app = app
        self.token = token

    def _matches(self, candidate: str | None) -> bool:
        return candidate is not None and hmac.compare_digest(candidate.encode(),
                                                             self.token.encode())

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        """Check an HTTP request, then pass it on or refuse it."""
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1")
                   for k, v in scope.get("headers", [])}
        path = str(scope.get("path", "/"))
        api = path.startswith("/api/") or path == "/openapi.json"
        if not host_allowed(headers.get("host")):
            await _refuse(send, api, 403, "refused: the Host header must be localhost or "
                                          "127.0.0.1")
            return
        method = str(scope.get("method", "GET")).upper()
        origin = headers.get("origin")
        if method not in _SAFE_METHODS and origin is not None \
                and not origin_allowed(origin, _own_port(scope)):
            await _refuse(send, api, 403, "refused: a request from another site (only the "
                                          "workbench's own pages may change something)")
            return
        query = dict(parse_qsl(scope.get("query_string", b"").decode("latin-1"),
                               keep_blank_values=True))
        auth = headers.get("authorization", "")
        bearer = auth[7:].strip() if auth.lower().startswith("bearer ") else None
        given = [headers.get(HEADER), bearer, query.get("token")]
        if "token" in query and not api and not self._matches(query.get("token")):
            # a page opened with a token that is not this server's: say so, not an empty page
            await _refuse(send, api, 403, "refused: this is not the token of the URL that "
                                          "'distoxcal ui' printed")
            return
        if not public(method, path) and not any(self._matches(t) for t in given):
            await _refuse(send, api, 403, "refused: this needs the token of the URL that "
                                          "'distoxcal ui' printed")
            return

        async def guarded(message: Message) -> None:
            if message["type"] == "http.response.start":
                message = dict(message)
                message["headers"] = [*message.get("headers", []), *_HEADERS]
            await send(message)

        await self.app(scope, receive, guarded)


def _own_port(scope: Scope) -> int | None:
    server = scope.get("server")
    if isinstance(server, (tuple, list)) and len(server) == 2 and isinstance(server[1], int):
        return server[1]
    return None


async def _refuse(send: Send, api: bool, status: int, message: str) -> None:
    if api:
        body = json.dumps({"detail": message}).encode()
        ctype = b"application/json"
    else:
        body = (f"<!doctype html><meta charset=utf-8><title>distoxcal</title>"
                f"<p>{message}.</p>").encode()
        ctype = b"text/html; charset=utf-8"
    await send({"type": "http.response.start", "status": status,
                "headers": [(b"content-type", ctype),
                            (b"content-length", str(len(body)).encode()),
                            (b"cache-control", b"no-store"), *_HEADERS]})
    await send({"type": "http.response.body", "body": body})

