"""The JSON API from its OpenAPI schema: no input makes a server error, and no refused request
changes the store. Schemathesis generates requests from the schema; and every operation is sent
what the schema does not describe: non-finite and huge numbers, lone surrogates, NUL, bytes
that are not UTF-8, in each path, query, body and form field, and hostile upload file names.

Every case starts from the same store (two instruments, a calibration with shots and two
results, an empty one), so that the ids the generator tries often exist; the event stream,
which does not end by itself, is tested with the instrument instead.
"""

from __future__ import annotations

import shutil
import sqlite3
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import requests
import schemathesis
from hypothesis import HealthCheck, settings

from distoxcal.web import WorkbenchServer, create_app

from .conftest import FAST, ONE_SET, dump

_tmp = tempfile.mkdtemp(prefix="distoxcal-schema-")
SPEC: dict[str, Any] = create_app(Path(_tmp) / "s.sqlite", token="s" * 32).openapi()
schema = schemathesis.openapi.from_dict(SPEC).exclude(path="/api/device/events")
shutil.rmtree(_tmp, ignore_errors=True)


def _seed(server: WorkbenchServer) -> None:
    h = {"X-Distoxcal-Token": server.token}
    with httpx.Client(base_url=server.base, headers=h) as c:
        c.post("/api/instruments", json={"name": "X310-1", "family": "X310", "firmware": "2.5"})
        c.post("/api/instruments", json={"name": "A3-1", "family": "A3"})
        with open(ONE_SET, "rb") as f:
            c.post("/api/import", files={"file": ("distox2-a.csv", f)},
                   data={"instrument_id": "1"})
        c.post("/api/calibrations/1/compute", json={"algorithm": "linear"})
        c.post("/api/calibrations/1/compute", json={"algorithm": "auto"})
        c.post("/api/calibrations", json={"name": "empty", "instrument_id": 2})


class Fuzzed:
    """The seeded server, its store's template and what it holds, and one HTTP client of each
    kind for all the cases (a new httpx client costs about 50 ms, the request itself 1 or 2)."""

    def __init__(self, server: WorkbenchServer, template: Path) -> None:
        self.server, self.template = server, template
        self.seeded = dump(template)
        self.dirty = False  # the store may differ from the template
        self.client = httpx.Client(base_url=server.base, timeout=60,
                                   headers={"X-Distoxcal-Token": server.token})
        self.session = requests.Session()

    def fresh(self) -> str:
        """Put the store back as seeded, if a request may have changed it, for the request
        about to be sent (which may change it, until :meth:`settled`); returns its dump."""
        if self.dirty:
            _restore(self.server, self.template)
        self.dirty = True
        return self.seeded

    def settled(self, status: int) -> None:
        """The request answered ``status`` and passed its checks: a refused one was checked to
        have changed nothing, so only an accepted one needs a restore."""
        self.dirty = status < 400


@pytest.fixture(scope="module")
def fuzzed() -> Iterator[Fuzzed]:
    with tempfile.TemporaryDirectory(prefix="distoxcal-fuzz-") as tmp, \
            WorkbenchServer(Path(tmp) / "store.sqlite", device_settings=FAST) as server:
        _seed(server)
        template = Path(tmp) / "template.sqlite"
        src = sqlite3.connect(server.db_path)
        dst = sqlite3.connect(template)
        src.backup(dst)
        src.close()
        dst.close()
        f = Fuzzed(server, template)
        try:
            yield f
        finally:
            f.client.close()
            f.session.close()


# The database being busy (503) is a failure outside the workbench that it reports as such (the
# instrument not answering is 424, a 4xx); a 500 would be the workbench itself failing.
OUTSIDE = frozenset({503})


def _not_a_crash(status: int) -> bool:
    return status < 500 or status in OUTSIDE


def _restore(server: WorkbenchServer, template: Path) -> None:
    src = sqlite3.connect(template)
    dst = sqlite3.connect(server.db_path)
    try:
        src.backup(dst)
    finally:
        src.close()
        dst.close()


@schema.parametrize()
@settings(max_examples=30, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_error_and_refusals_change_nothing(case: Any, fuzzed: Fuzzed) -> None:
    server = fuzzed.server
    before = fuzzed.fresh()
    try:
        response = case.call(base_url=server.base, session=fuzzed.session,
                             headers={"X-Distoxcal-Token": server.token}, timeout=30)
        assert _not_a_crash(response.status_code), \
            f"{case.method} {case.formatted_path}: {response.status_code} {response.text[:300]}"
        if response.status_code >= 400:
            assert dump(server.db_path) == before, \
                f"{case.method} {case.formatted_path} was refused ({response.status_code}) " \
                "but changed the store"
        fuzzed.settled(response.status_code)
    finally:
        server.app.state.workbench.device.disconnect()


# -- hostile values to every operation ----------------------------------------------------------
# What JSON cannot carry or a store must not take: the values that once answered 500 because the
# 422 itself could not be written (NaN, Infinity, 1e400, a lone surrogate), NUL, huge numbers.
HOSTILE_JSON = ["NaN", "Infinity", "-Infinity", "1e400", "-1e400", '"\\ud800"', '"\\udfff x"',
                '"a\\u0000b"', "1" + "0" * 400, "[1e400]", '{"\\ud800": NaN}']
HOSTILE_TEXT = ["NaN", "inf", "-inf", "1e400", "%ED%A0%80", "%00", "%FF%FE", "9" * 400]
HOSTILE_FORM: list[bytes] = [b"NaN", b"inf", b"1e400", b"\xed\xa0\x80", b"a\x00b", b"\xff\xfe",
                             b"9" * 400]


def _deref(spec: dict[str, Any], node: dict[str, Any]) -> dict[str, Any]:
    while "$ref" in node:
        target: Any = spec
        for part in node["$ref"].lstrip("#/").split("/"):
            target = target[part]
        node = target
    return node


def _operations() -> list[tuple[str, str, dict[str, Any]]]:
    return [(method.upper(), path, {"op": op, "spec": SPEC})
            for path, item in SPEC["paths"].items() for method, op in item.items()]


def _requests(method: str, path: str, info: dict[str, Any]) -> Iterator[dict[str, Any]]:
    """Requests to one operation, each with one hostile value in one place."""
    spec, op = info["spec"], info["op"]
    params = [_deref(spec, p) for p in op.get("parameters", [])]
    in_path = [p["name"] for p in params if p["in"] == "path"]

    # the event stream lasts ``wait`` seconds: none, unless that is the value under test
    quiet = {p["name"]: "0" for p in params if p["in"] == "query" and p["name"] == "wait"}

    def url(**hostile: str) -> str:
        out = path
        for name in in_path:
            out = out.replace("{" + name + "}", hostile.get(name, "1"))
        query = {**quiet, **{k: v for k, v in hostile.items() if k not in in_path}}
        return out + ("?" + "&".join(f"{k}={v}" for k, v in query.items()) if query else "")

    for name in in_path:
        for v in HOSTILE_TEXT:
            yield {"method": method, "url": url(**{name: v})}
    for p in params:
        if p["in"] == "query":
            for v in HOSTILE_TEXT:
                yield {"method": method, "url": url(**{p["name"]: v})}
    content = op.get("requestBody", {}).get("content", {})
    if "application/json" in content:
        schema = _deref(spec, content["application/json"]["schema"])
        names = list(_deref(spec, schema).get("properties", {})) or ["x"]
        for name in names:
            for v in HOSTILE_JSON:
                yield {"method": method, "url": url(), "json_text": f'{{"{name}": {v}}}'}
        for v in HOSTILE_JSON:
            yield {"method": method, "url": url(), "json_text": v}
    if not content:
        # no body expected: an unexpected one, of what JSON cannot carry, changes nothing
        for v in HOSTILE_JSON:
            yield {"method": method, "url": url(), "json_text": v}
    if "multipart/form-data" in content:
        schema = _deref(spec, content["multipart/form-data"]["schema"])
        props = schema.get("properties", {})
        files = [n for n, s in props.items()
                 if s.get("format") == "binary" or s.get("contentMediaType")
                 or _deref(spec, s.get("items", {})).get("format") == "binary"
                 or _deref(spec, s.get("items", {})).get("contentMediaType")]
        for name in props:
            if name in files:
                continue
            for v in HOSTILE_FORM:
                yield {"method": method, "url": url(), "form": {name: v}, "files": files}
        for fname in ("a\x00b.csv", "\x00", "..", "x" * 300 + ".csv", "a\ud800.csv"):
            yield {"method": method, "url": url(), "form": {"instrument": b"X"}, "files": files,
                   "filename": fname}


def _send(client: httpx.Client, req: dict[str, Any]) -> httpx.Response:
    headers: dict[str, str] = {}
    kw: dict[str, Any] = {}
    if "json_text" in req:
        headers["Content-Type"] = "application/json"
        kw["content"] = req["json_text"].encode("utf-8")
    elif "form" in req:
        # a hand-made multipart body: httpx would refuse the bytes we mean to send
        boundary = "hostileboundary"
        parts = []
        for k, v in req["form"].items():
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n'
                         .encode() + v + b"\r\n")
        fname = req.get("filename", "a.csv")
        for k in req["files"]:
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"; '
                         f'filename="{fname}"\r\nContent-Type: text/csv\r\n\r\n'
                         .encode("utf-8", "surrogatepass")
                         + ONE_SET.read_bytes() + b"\r\n")
        kw["content"] = b"".join(parts) + f"--{boundary}--\r\n".encode()
        headers["Content-Type"] = f"multipart/form-data; boundary={boundary}"
    return client.send(client.build_request(req["method"], req["url"], headers=headers, **kw))


OPERATIONS = _operations()


@pytest.mark.parametrize(("method", "path", "info"), OPERATIONS,
                         ids=[f"{m} {p}" for m, p, _ in OPERATIONS])
def test_hostile_values_to_every_operation_are_refused_in_json(
        method: str, path: str, info: dict[str, Any], fuzzed: Fuzzed) -> None:
    server = fuzzed.server
    tried = 0
    for req in _requests(method, path, info):
        before = fuzzed.fresh()
        try:
            r = _send(fuzzed.client, req)
        finally:
            server.app.state.workbench.device.disconnect()
        tried += 1
        shown = {k: v for k, v in req.items() if k != "files"}
        assert _not_a_crash(r.status_code), f"{shown}: {r.status_code} {r.text[:300]}"
        if r.headers.get("content-type", "").startswith("application/json"):
            r.json()  # valid JSON, whatever was refused
        if r.status_code >= 400:
            assert dump(server.db_path) == before, f"{shown} was refused but changed the store"
        fuzzed.settled(r.status_code)
        if r.status_code < 300 and "filename" in req:
            names = [c["name"] for c in
                     fuzzed.client.get("/api/calibrations").json()["calibrations"]]
            assert all("\x00" not in n and n.isprintable() for n in names), names
    assert tried or method in ("GET", "HEAD"), f"no hostile request for {method} {path}"
