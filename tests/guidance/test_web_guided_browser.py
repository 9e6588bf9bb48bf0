"""The guided calibration on the workbench's Instrument page, in a real browser, against the
simulated instrument played by a simulated caver: screenshots at the start, halfway and the
stop go to tests/artifacts/web."""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from distoxcal.device import Settings
from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.device.sim.caver import Caver
from distoxcal.web import WorkbenchServer

ARTIFACTS = Path(__file__).parents[1] / "artifacts" / "web"
CHROMIUM = os.environ.get("CHROMIUM") or "/usr/bin/chromium"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic"]
FAST = Settings(read_timeout=0.3, write_timeout=0.3, gap=0.005, retries=4, mode_settle=0.0,
                reconnect_delay=0.02, reconnect_attempts=20)


@pytest.fixture
def page(tmp_path: Path) -> Iterator[tuple[Any, WorkbenchServer]]:
    from playwright.sync_api import sync_playwright

    if not Path(CHROMIUM).exists():
        pytest.fail(f"{CHROMIUM} is missing: 'make test' installs Debian's chromium")
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    with WorkbenchServer(tmp_path / "store.sqlite", device_settings=FAST) as server, \
            tempfile.TemporaryDirectory() as profile, sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(profile, executable_path=CHROMIUM,
                                                   headless=True, args=FLAGS,
                                                   viewport={"width": 1400, "height": 1300})
        ctx.set_default_timeout(30_000)
        pg = ctx.new_page()
        errors: list[str] = []
        pg.on("pageerror", lambda e: errors.append(str(e)))
        pg.goto(server.url)
        pg.wait_for_selector("main[data-ready]")
        yield pg, server
        ctx.close()
        assert not errors, errors


def test_the_guided_session_on_the_instrument_page(page: tuple[Any, WorkbenchServer]) -> None:
    pg, server = page
    sim = SimulatedInstrument("x310", shots=Caver(15), shot_interval=0.25, retransmit=0.05)
    with PtyServer(sim) as pty:
        pg.goto(server.url + "#/instrument")
        pg.wait_for_selector("#guided")
        pg.fill("#connect-form [name=port]", pty.path)
        pg.click("#connect-button")
        pg.wait_for_selector("#connected")
        pg.click("#guided-start")
        pg.wait_for_function("document.querySelector('#guided-next').textContent"
                             ".startsWith('Next:')")
        pg.screenshot(path=str(ARTIFACTS / "guided-start.png"), full_page=True)
        # Halfway, read in one go (the page moves on with every shot): 20 shots or more, not
        # stopped yet, the bound with its 95% limit shown, and the mode pill on.
        pg.wait_for_function("""() => {
            const rule = document.querySelector('#guided-stop-rule').textContent;
            return parseInt(rule) >= 20 && rule.includes('19 times in 20')
              && document.querySelector('#guided-next').textContent.startsWith('Next:')
              && document.querySelector('#mode-pill').textContent === 'on'; }""",
                             timeout=60_000, polling=50)
        pg.screenshot(path=str(ARTIFACTS / "guided-halfway.png"), full_page=True)
        pg.wait_for_selector("#guided-result .okmsg", timeout=90_000)
        pg.screenshot(path=str(ARTIFACTS / "guided-stop.png"), full_page=True)
        assert pg.inner_text("#guided-next").startswith("Stop: enough")
        assert "uncertainty 0." in pg.inner_text("#guided-result")
        assert "verdict good" in pg.inner_text("#guided-result")
        assert pg.inner_text("#mode-pill") == "off"  # the session switched it off
        pg.on("dialog", lambda d: d.accept())
        pg.click("#guided-write")
        end = time.monotonic() + 30
        while "written" not in pg.inner_text("#guided-result") and time.monotonic() < end:
            time.sleep(0.1)
        assert "written" in pg.inner_text("#guided-result")
    assert not sim.calibration_mode
