"""Uploads to the workbench's import: the size is checked as the upload streams in, and a
hostile file is one clean refusal, never a 500 (issue 21 items 4 and 5)."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Any

import httpx
import pytest

from distoxcal.web.exporting import MAX_UPLOAD

from .conftest import DATA

CHUNK = 1 << 20
TOKEN = "t" * 32
HEAD = (b'--b\r\nContent-Disposition: form-data; name="instrument"\r\n\r\nX310-1\r\n'
        b'--b\r\nContent-Disposition: form-data; name="file"; filename="big.csv"\r\n'
        b"Content-Type: text/csv\r\n\r\n")


def post(tmp_path: Path, chunks: list[bytes],
         headers: list[tuple[bytes, bytes]]) -> tuple[int, list[dict[str, Any]]]:
    """POST /api/import straight into the application, chunk by chunk: how many bytes the
    application pulled, and what it sent."""
    from distoxcal.web.app import create_app

    app = create_app(tmp_path / "s.sqlite", token=TOKEN)
    it = iter(chunks)
    pulled = 0
    sent: list[dict[str, Any]] = []

    async def receive() -> dict[str, Any]:
        nonlocal pulled
        body = next(it, b"")
        pulled += len(body)
        return {"type": "http.request", "body": body, "more_body": bool(body)}

    async def send(message: dict[str, Any]) -> None:
        sent.append(message)

    scope = {"type": "http", "asgi": {"version": "3.0"}, "http_version": "1.1",
             "method": "POST", "scheme": "http", "path": "/api/import",
             "raw_path": b"/api/import", "query_string": b"", "root_path": "",
             "client": ("127.0.0.1", 1), "server": ("127.0.0.1", 8000),
             "headers": [(b"host", b"127.0.0.1"), (b"x-distoxcal-token", TOKEN.encode()),
                         (b"content-type", b"multipart/form-data; boundary=b"), *headers]}
    asyncio.run(app(scope, receive, send))
    return pulled, sent


def test_an_upload_over_the_limit_is_refused_as_it_streams(tmp_path: Path) -> None:
    """r3-web-upload-memory.sh: 800 MB of '1' took 800 MB of memory before the 20 MB check.
    Streamed without a length, the upload is refused at the limit: the application pulls little
    more than 20 MB of the 800 (the rest is never read, so never held), and answers 413."""
    pulled, sent = post(tmp_path, [HEAD, *([b"1" * CHUNK] * 800)], [])
    assert pulled < MAX_UPLOAD + 2 * CHUNK, pulled
    assert sent[0]["status"] == 413, sent
    assert "larger than the 20 MB a file may have" in json.loads(sent[1]["body"])["detail"]


def test_a_declared_length_over_the_limit_is_refused_before_reading(tmp_path: Path) -> None:
    pulled, sent = post(tmp_path, [HEAD, *([b"1" * CHUNK] * 800)],
                        [(b"content-length", str(800 * CHUNK + len(HEAD)).encode())])
    assert pulled == 0 and sent[0]["status"] == 413
    d = json.loads(sent[1]["body"])
    assert d["field"] == "file" and "20 MB" in d["detail"]


def test_a_file_within_the_limit_still_imports(tmp_path: Path) -> None:
    body = HEAD + (DATA / "real/distox2-a.csv").read_bytes() + b"\r\n--b--\r\n"
    pulled, sent = post(tmp_path, [body[i:i + 999] for i in range(0, len(body), 999)],
                        [(b"content-length", str(len(body)).encode())])
    assert pulled == len(body) and sent[0]["status"] == 201, sent


@pytest.mark.parametrize(("name", "says"), [
    ("npz-bomb-240mb.npz", "declares 240000128 bytes inflated"),
    ("npz-claims-huge.npz", "claims shape (1000000000000,)"),
    ("npz-raw-pickle.npz", "is not a NumPy array"),
])
def test_a_hostile_npz_is_a_422(client: httpx.Client, name: str, says: str) -> None:
    """r3-npz-hostile.py: the 10^12 header and the pickles answered 500."""
    path: Path = DATA / "repro" / name
    r = client.post("/api/import", files={"file": (name, path.read_bytes())},
                    data={"instrument": "sap"})
    assert r.status_code == 422, r.text
    d = r.json()["detail"][0]
    assert d["loc"] == ["body", "file"] and says in d["msg"]
