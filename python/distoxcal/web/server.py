"""Serving the workbench with uvicorn on 127.0.0.1, on a free port unless one is given."""

from __future__ import annotations

import asyncio
import json
import os
import socket
import threading
import time
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

import uvicorn

from distoxcal.errors import OptionError
from distoxcal.web.app import create_app
from distoxcal.web.security import new_token
from distoxcal.workflow import Settings

__all__ = ["HOST", "WorkbenchServer"]

HOST = "127.0.0.1"
"""The only address the workbench listens on."""


Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
ASGIApp = Callable[[Scope, Callable[[], Awaitable[Message]], Callable[[Message], Awaitable[None]]],
                   Awaitable[None]]
_STOPPING = json.dumps({"detail": "the workbench is stopping: this request was not finished",
                        "field": None}).encode()


class _StopAnswers:
    """ASGI middleware: a request still unanswered when the server stops (uvicorn cancels it
    after its graceful time) is answered 503 "stopping", not with a 500 and a traceback in the
    caver's terminal. Its computation, if any, is left to end in its worker thread."""

    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Callable[[], Awaitable[Message]],
                       send: Callable[[Message], Awaitable[None]]) -> None:
        started = False

        async def watched(message: Message) -> None:
            nonlocal started
            started = started or message["type"] == "http.response.start"
            await send(message)

        try:
            await self.app(scope, receive, watched)
        except asyncio.CancelledError:
            if scope["type"] != "http" or started:
                raise
            await send({"type": "http.response.start", "status": 503,
                        "headers": [(b"content-type", b"application/json"),
                                    (b"content-length", str(len(_STOPPING)).encode()),
                                    (b"connection", b"close")]})
            await send({"type": "http.response.body", "body": _STOPPING})


def _socket(port: int) -> socket.socket:
    # IPPROTO_TCP, not 0: asyncio turns Nagle's algorithm off only on sockets that say they are
    # TCP, and with it on each small response waited some 40 ms for a delayed ACK.
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM, socket.IPPROTO_TCP)
    if os.name != "nt":
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((HOST, port))
    except OSError:
        sock.close()
        raise
    sock.listen(128)
    sock.set_inheritable(True)
    return sock


class WorkbenchServer:
    """The workbench served in a background thread.

    Parameters
    ----------
    db : path-like, optional
        The store's database, as the command line's ``--db``.
    port : int, optional
        The port on 127.0.0.1; by default a free one.
    token : str, optional
        The token (default: a fresh random one).
    device_settings : Settings, optional
        Time-outs and retries for the instrument.

    Examples
    --------
    >>> import tempfile, os, urllib.request
    >>> with WorkbenchServer(os.path.join(tempfile.mkdtemp(), "s.sqlite")) as server:
    ...     server.url.startswith("http://127.0.0.1:") and "?token=" in server.url
    True

    """

    def __init__(self, db: str | os.PathLike[str] | None = None, *, port: int | None = None,
                 token: str | None = None, device_settings: Settings | None = None,
                 log_level: str = "warning") -> None:
        if port is not None and (isinstance(port, bool) or not isinstance(port, int)
                                 or not 0 <= port <= 65535):
            raise OptionError("port", port, "a port number from 1 to 65535")
        self.token = token or new_token()
        self.app = create_app(db, token=self.token, device_settings=device_settings)
        self._sock = _socket(port or 0)
        self.port: int = self._sock.getsockname()[1]
        config = uvicorn.Config(_StopAnswers(self.app), log_level=log_level, lifespan="on",
                                timeout_graceful_shutdown=2)
        self._server = uvicorn.Server(config)
        self._thread: threading.Thread | None = None

    @property
    def base(self) -> str:
        """``http://127.0.0.1:PORT``."""
        return f"http://{HOST}:{self.port}"

    @property
    def url(self) -> str:
        """The URL to open: the address with the token."""
        return f"{self.base}/?token={self.token}"

    @property
    def db_path(self) -> str:
        """The database the workbench uses."""
        path: str = self.app.state.workbench.db_path
        return path

    def start(self, timeout: float = 20.0) -> WorkbenchServer:
        """Start serving in a background thread; returns once the server accepts requests."""
        def run() -> None:
            self._server.run(sockets=[self._sock])

        self._thread = threading.Thread(target=run, name="distoxcal-ui", daemon=True)
        self._thread.start()
        end = time.monotonic() + timeout
        while not self._server.started:
            if not self._thread.is_alive():
                raise RuntimeError("the workbench server stopped while starting")
            if time.monotonic() > end:
                raise TimeoutError("the workbench server did not start")
            time.sleep(0.02)
        return self

    @property
    def running(self) -> bool:
        """Whether the server thread is serving (or still stopping)."""
        return self._thread is not None and self._thread.is_alive()

    def wait(self, stop: threading.Event | None = None) -> None:
        """Block until the server stops, ``stop`` is set, or a KeyboardInterrupt comes; then
        stop it."""
        try:
            while self.running and not (stop is not None and stop.wait(0.25)):
                if stop is None:
                    time.sleep(0.25)
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    def stop(self, timeout: float = 10.0) -> bool:
        """Stop serving and disconnect the instrument; True once the server thread has ended.

        The server first finishes the requests in hand (at most 2 s); if it has not stopped
        within ``timeout`` seconds, it is told to stop at once, and waited for as long again
        and a minute more: the disconnect at its shutdown waits for a coefficient write under
        way, whose restore may take half a minute.
        """
        self._server.should_exit = True
        if self._thread is not None:
            self._thread.join(timeout)
            if self._thread.is_alive():
                self._server.force_exit = True
                self._thread.join(timeout + 60.0)
        self._sock.close()
        return not self.running

    def __enter__(self) -> WorkbenchServer:
        return self.start()

    def __exit__(self, *exc: Any) -> None:
        self.stop()
