"""Who may talk to the workbench: a request needs the token and a local ``Host`` header.

As Jupyter does, the server makes a random token and prints a URL that carries it
(``?token=...``). The first page opened with it gets the token as a cookie (``HttpOnly``,
``SameSite=Strict``) and is sent on to the same address without it; later requests carry the
cookie, or the token in an ``X-Distoxcal-Token`` or ``Authorization: Bearer`` header. Without the
token every request is refused (403), and so is one whose ``Host`` header is not ``localhost`` or
``127.0.0.1`` (a page of some other site reaching the server through DNS rebinding). A request
that changes something and names an ``Origin`` must come from the workbench's own pages:
``http://127.0.0.1:PORT`` or ``http://localhost:PORT`` on the workbench's own port; any other
origin, ``null`` too, is refused (a page served on another local port is another site). Scripts,
which send the token header and no ``Origin``, are let through. So no other web page can drive it.
The redirect that drops the token stays on the workbench.
"""

from __future__ import annotations

import hmac
import json
import secrets
from collections.abc import Awaitable, Callable, MutableMapping
from http.cookies import SimpleCookie
from typing import Any
from urllib.parse import parse_qsl, quote, urlencode, urlsplit

__all__ = ["ALLOWED_HOSTS", "COOKIE", "HEADER", "TokenGuard", "host_allowed", "new_token",
           "origin_allowed"]

ALLOWED_HOSTS = ("localhost", "127.0.0.1")
"""Host names a request may carry in its ``Host`` header."""
COOKIE = "distoxcal_token"
"""The cookie that carries the token after the first page."""
HEADER = "x-distoxcal-token"
"""The request header that may carry the token (scripts and tests)."""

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


def _on_site(path: str) -> str:
    """A path to redirect to that stays on this server: one leading slash, never ``//host``."""
    return "/" + quote(path, safe="/").lstrip("/")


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
        if self._matches(query.get("token")) and not api and method in ("GET", "HEAD"):
            # The printed URL: keep the token as a cookie, and drop it from the address.
            rest = urlencode([(k, v) for k, v in query.items() if k != "token"])
            await _redirect_with_cookie(send, _on_site(path) + (f"?{rest}" if rest else ""),
                                        self.token)
            return
        cookie = SimpleCookie()
        try:
            cookie.load(headers.get("cookie", ""))
        except Exception:  # a malformed cookie header carries no token
            cookie = SimpleCookie()
        auth = headers.get("authorization", "")
        bearer = auth[7:].strip() if auth.lower().startswith("bearer ") else None
        given = [headers.get(HEADER), bearer, query.get("token"),
                 cookie[COOKIE].value if COOKIE in cookie else None]
        if not any(self._matches(t) for t in given):
            await _refuse(send, api, 403, "refused: this needs the token of the URL that "
                                          "'distoxcal ui' printed")
            return
        await self.app(scope, receive, send)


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
                            (b"cache-control", b"no-store")]})
    await send({"type": "http.response.body", "body": body})


async def _redirect_with_cookie(send: Send, location: str, token: str) -> None:
    cookie = f"{COOKIE}={token}; Path=/; HttpOnly; SameSite=Strict"
    await send({"type": "http.response.start", "status": 303,
                "headers": [(b"location", location.encode("latin-1")),
                            (b"set-cookie", cookie.encode("latin-1")),
                            (b"content-length", b"0"), (b"cache-control", b"no-store")]})
    await send({"type": "http.response.body", "body": b""})
