"""The JSON API from its OpenAPI schema (schemathesis): no input makes a server error, and no
refused request changes the store.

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
import schemathesis
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from distoxcal.web import WorkbenchServer, create_app

from .conftest import FAST, ONE_SET, dump

_tmp = tempfile.mkdtemp(prefix="distoxcal-schema-")
schema = schemathesis.openapi.from_dict(
    create_app(Path(_tmp) / "s.sqlite", token="s" * 32).openapi()
).exclude(path="/api/device/events")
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


@pytest.fixture(scope="module")
def fuzzed() -> Iterator[tuple[WorkbenchServer, Path]]:
    with tempfile.TemporaryDirectory(prefix="distoxcal-fuzz-") as tmp, \
            WorkbenchServer(Path(tmp) / "store.sqlite", device_settings=FAST) as server:
        _seed(server)
        template = Path(tmp) / "template.sqlite"
        src = sqlite3.connect(server.db_path)
        dst = sqlite3.connect(template)
        src.backup(dst)
        src.close()
        dst.close()
        yield server, template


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
def test_no_server_error_and_refusals_change_nothing(case: Any, fuzzed: Any) -> None:
    server, template = fuzzed
    _restore(server, template)
    before = dump(server.db_path)
    try:
        response = case.call(base_url=server.base,
                             headers={"X-Distoxcal-Token": server.token}, timeout=30)
        case.validate_response(response, checks=[not_a_server_error])
        if response.status_code >= 400:
            assert dump(server.db_path) == before, \
                f"{case.method} {case.formatted_path} was refused ({response.status_code}) " \
                "but changed the store"
    finally:
        server.app.state.workbench.device.disconnect()
