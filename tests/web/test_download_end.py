"""The instrument page shows each download's end, and Stop disabled after it, whatever order the
server's answers reach it in: two downloads in a row on one page, the second with the answer to
its start (and the status read on its first event) held back until the page has shown its end,
as a slow link or a busy server delivers them."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest

from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.web import WorkbenchServer

from .conftest import ONE_SET, go


@pytest.fixture
def pty() -> Iterator[PtyServer]:
    # retransmit: a shot sent while no download reads comes again at once, not 5 s later
    sim = SimulatedInstrument("x310", shots=ONE_SET, shot_interval=0.05, retransmit=0.05)
    with PtyServer(sim) as server:
        yield server
        assert server.error is None


def _finished(page: Any) -> int:
    return int(page.locator("#event-log div.event:has-text('Download finished')").count())


def _download(page: Any, name: str) -> None:
    page.fill("#download-form [name=new_name]", name)
    page.fill("#download-form [name=count]", "3")
    page.click("#download-start")


def _ended(page: Any, name: str, n: int) -> None:
    """The page shows the end of download ``n`` (into ``name``): its words, Stop disabled."""
    page.wait_for_function("n => [...document.querySelectorAll('#event-log div.event')]"
                           ".filter((d) => d.textContent.includes('Download finished')).length"
                           " === n", arg=n)
    # the status read on the end
    page.wait_for_function("t => document.getElementById('download-state').textContent === t",
                           arg=f"downloaded into {name}: 3 shot(s) (count)")
    assert page.is_disabled("#download-stop")


def test_stop_is_disabled_after_each_of_two_downloads(
        page: Any, server: WorkbenchServer, client: httpx.Client, pty: PtyServer) -> None:
    go(page, server, "/instrument")
    page.select_option("#connect-form [name=family]", "x310")
    page.select_option("#connect-form [name=transport]", "serial")
    page.fill("#connect-form [name=port]", pty.path)
    page.click("#connect-button")
    page.wait_for_selector("#connected")
    page.check("#download-form [name=add_instrument]")

    _download(page, "first")
    _ended(page, "first", 1)
    page.wait_for_selector("#download-start:not([disabled])")

    # the second: its start's answer (running, no shot yet) and the status the page reads on
    # the download's first event are held until the page has shown the end
    held: list[tuple[Any, Any]] = []
    asked: list[str] = []

    def hold(route: Any) -> None:  # the start (POST), and the first status read (GET) after it
        method = route.request.method
        first = method not in asked
        asked.append(method)
        if first and asked[0] == "POST":
            held.append((route, route.fetch()))
        else:
            route.continue_()

    page.route("**/api/device/download", hold)
    page.route("**/api/device", hold)
    _download(page, "second")
    _ended(page, "second", 2)
    assert len(held) == 2, held
    assert not client.get("/api/device").json()["download"]["running"]
    # now the answers from before the end arrive: the status read, then the start's
    for route, answer in sorted(held, key=lambda h: h[0].request.method == "POST"):
        route.fulfill(response=answer)
    page.wait_for_selector("#download-start:not([disabled])")  # the start's answer is handled
    page.unroute("**/api/device/download")
    page.unroute("**/api/device")
    assert page.text_content("#download-state") == "downloaded into second: 3 shot(s) (count)"
    assert page.is_disabled("#download-stop")
    assert _finished(page) == 2
