"""Shared pieces of the workbench tests: a served workbench, an API client, a browser page."""

from __future__ import annotations

import os
import sqlite3
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from distoxcal.device import Settings
from distoxcal.web import WorkbenchServer

DATA = Path(__file__).parents[1] / "data"
ONE_SET = DATA / "real/distox2-a.csv"
ARTIFACTS = Path(__file__).parents[1] / "artifacts" / "web"
# `make test` passes CHROMIUM on; Debian's path otherwise.
CHROMIUM = os.environ.get("CHROMIUM") or "/usr/bin/chromium"
# Debian's chromium, headless, with nothing that reaches for the network (polyglot.md)
CHROMIUM_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
                  "--no-first-run", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync"]
# Short time-outs: the simulator answers in microseconds.
FAST = Settings(read_timeout=0.3, write_timeout=0.3, gap=0.005, retries=4, mode_settle=0.05,
                reconnect_delay=0.02, reconnect_attempts=20)


def dump(db: str | Path) -> str:
    """Everything in a store, as SQL text: to see that a request changed nothing."""
    conn = sqlite3.connect(db)
    try:
        return "\n".join(conn.iterdump())
    finally:
        conn.close()


@pytest.fixture
def server(tmp_path: Path) -> Iterator[WorkbenchServer]:
    with WorkbenchServer(tmp_path / "store.sqlite", device_settings=FAST) as s:
        yield s


@pytest.fixture
def client(server: WorkbenchServer) -> Iterator[httpx.Client]:
    with httpx.Client(base_url=server.base, headers={"X-Distoxcal-Token": server.token},
                      timeout=30) as c:
        yield c


def imported(client: httpx.Client, path: Path = ONE_SET, **form: Any) -> dict[str, Any]:
    """Import a file through the API (onto a new instrument X310-1 unless told otherwise);
    returns the calibration."""
    if "instrument_id" not in form:
        form.setdefault("instrument", "X310-1")
    with open(path, "rb") as f:
        r = client.post("/api/import", files={"file": (path.name, f)}, data=form)
    assert r.status_code == 201, r.text
    cal: dict[str, Any] = r.json()["calibration"]
    return cal


@pytest.fixture(scope="session")
def browser_context() -> Iterator[Any]:
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: 'make test' installs Debian's chromium")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="distoxcal-chromium-") as profile, \
            sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(
            profile, executable_path=CHROMIUM, headless=True, args=CHROMIUM_FLAGS,
            viewport={"width": 1400, "height": 1000}, accept_downloads=True)
        ctx.set_default_timeout(20_000)
        try:
            yield ctx
        finally:
            ctx.close()


@pytest.fixture
def page(browser_context: Any, server: WorkbenchServer) -> Iterator[Any]:
    pg = browser_context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.goto(server.url)
    pg.wait_for_selector("main[data-ready]")
    try:
        yield pg
    finally:
        pg.close()
    assert not errors, f"errors on the page: {errors}"


def go(page: Any, server: WorkbenchServer, route: str) -> None:
    """Open a page of the workbench and wait until it has drawn."""
    page.goto(f"{server.base}/#{route}")
    page.wait_for_selector(f'main[data-ready="{route}"]')


def shot(page: Any, name: str) -> Path:
    """Keep a screenshot as a test artefact."""
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    path = ARTIFACTS / f"{name}.png"
    page.screenshot(path=str(path), full_page=True)
    return path
