"""Every request body has a limit, enforced while it streams in (issue 21, 6: a survey check of
35 MB had none; origin: ../shared/data/repro/r3-web-survey-freeze.sh)."""

from __future__ import annotations

import asyncio
import concurrent.futures
from collections.abc import Iterator
from typing import Any

import httpx

from distoxcal.web import WorkbenchServer
from distoxcal.web.exporting import MAX_UPLOAD
from distoxcal.web.limits import JSON_LIMIT, BodyLimit, limit_for

from .conftest import dump

OVER = MAX_UPLOAD + 1024 * 1024  # a file one megabyte over what the workbench takes


def _multipart(size: int, boundary: str = "b0undary") -> Iterator[bytes]:
    """A multipart body with one file of ``size`` bytes, in 1 MB chunks (sent chunked: no
    Content-Length says how long it is)."""
    yield (f"--{boundary}\r\nContent-Disposition: form-data; name=\"file\"; "
           f"filename=\"big.csv\"\r\nContent-Type: text/csv\r\n\r\n").encode()
    chunk = b"S1,S2,10.0,0.0,0.0,0\n" * (1024 * 1024 // 21)
    sent = 0
    while sent < size:
        yield chunk[: size - sent]
        sent += len(chunk[: size - sent])
    yield f"\r\n--{boundary}--\r\n".encode()


def _is_413_naming_the_file(r: httpx.Response) -> None:
    assert r.status_code == 413, r.text[:300]
    assert r.json()["field"] == "file" and f"{MAX_UPLOAD} bytes" in r.json()["detail"]


def test_a_survey_upload_over_the_limit_is_refused(client: httpx.Client,
                                                    server: WorkbenchServer) -> None:
    before = dump(server.db_path)
    r = client.post("/api/checks/survey", files={"file": ("big.csv", b"S1,S2,10,0,0,0\n"
                                                          * (OVER // 15))})
    _is_413_naming_the_file(r)
    # sent chunked: the length is known only as the bytes arrive
    r = client.post("/api/checks/survey", content=_multipart(OVER),
                    headers={"Content-Type": "multipart/form-data; boundary=b0undary"})
    _is_413_naming_the_file(r)
    assert dump(server.db_path) == before
    assert client.get("/api/version").status_code == 200  # and the workbench goes on


def test_a_json_body_over_its_limit_is_refused(client: httpx.Client,
                                               server: WorkbenchServer) -> None:
    before = dump(server.db_path)
    r = client.post("/api/instruments", json={"name": "x", "comment": "c" * JSON_LIMIT})
    assert r.status_code == 413 and r.json()["field"] is None, r.text[:300]
    assert str(JSON_LIMIT) in r.json()["detail"]
    assert dump(server.db_path) == before
    ok = client.post("/api/instruments", json={"name": "x", "comment": "fits"})
    assert ok.status_code == 201, ok.text


def test_the_application_never_sees_more_than_the_limit() -> None:
    """The limit holds while the body streams: the application behind it is given at most the
    limit and one chunk, however long the body goes on (here 60 MB without a length)."""
    seen: list[int] = []

    async def app(scope: Any, receive: Any, send: Any) -> None:
        got = 0
        try:
            while True:
                m = await receive()
                got += len(m.get("body", b""))
                if not m.get("more_body"):
                    break
        finally:
            seen.append(got)
        await send({"type": "http.response.start", "status": 200, "headers": []})
        await send({"type": "http.response.body", "body": b"ok"})

    chunk = b"x" * 65536
    total = 60 * 1024 * 1024

    async def run() -> list[Any]:
        sent = {"n": 0}

        async def receive() -> dict[str, Any]:
            sent["n"] += len(chunk)
            return {"type": "http.request", "body": chunk, "more_body": sent["n"] < total}

        out: list[Any] = []

        async def send(m: Any) -> None:
            out.append(m)

        scope = {"type": "http", "path": "/api/checks/survey", "method": "POST",
                 "headers": [(b"content-type", b"multipart/form-data; boundary=x")]}
        await BodyLimit(app)(scope, receive, send)
        assert sent["n"] >= total  # the rest was read and dropped, so that the answer arrives
        return out

    # in a thread of its own: the browser tests' Playwright keeps a loop running in this one
    with concurrent.futures.ThreadPoolExecutor(1) as pool:
        out = pool.submit(asyncio.run, run()).result()
    assert seen and seen[0] <= limit_for("/api/checks/survey") + len(chunk)
    assert out[0]["status"] == 413 and b'"field": "file"' in out[1]["body"]
