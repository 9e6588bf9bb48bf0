"""In Debian's chromium: the token never reaches another server on 127.0.0.1, and a second
workbench does not log the first out (issue 21, 7: the token was a cookie, and cookies do not
know ports; origin: ../shared/data/repro/r3-web-cookie-leak.py and
r3-web-two-workbenches-logout.py); and names reach the plots as text, never as markup (issue
21, 11; origin: r3-web-plotly-link-injection.sh)."""

from __future__ import annotations

import http.server
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from distoxcal.web import WorkbenchServer

from .conftest import DATA, FAST, ONE_SET, go

NAMES = [n for n in (DATA / "repro/r3-web-hostile-names.txt").read_text().splitlines()
         if not n.startswith("# origin")]

# The other local program's page: it calls home, reads the workbench's API as a page may try,
# and frames the workbench.
SPY_PAGE = """<!doctype html><meta charset=utf-8><title>other</title>
<script>
fetch('/beacon', {credentials: 'include'});
window.probe = fetch('http://127.0.0.1:WB/api/instruments', {credentials: 'include'})
  .then((r) => 'status ' + r.status, (e) => 'blocked');
</script>
<iframe id=framed src="http://127.0.0.1:WB/"></iframe>"""


class _Spy(http.server.ThreadingHTTPServer):
    """Another server on 127.0.0.1: it keeps every request's path and headers."""

    def __init__(self, workbench_port: int) -> None:
        self.seen: list[tuple[str, dict[str, str]]] = []
        page = SPY_PAGE.replace("WB", str(workbench_port)).encode()
        spy = self

        class Handler(http.server.BaseHTTPRequestHandler):
            def do_GET(self) -> None:
                spy.seen.append((self.path, dict(self.headers.items())))
                self.send_response(200)
                self.send_header("Content-Type", "text/html")
                self.end_headers()
                self.wfile.write(page)

            def log_message(self, *_: Any) -> None:
                pass

        super().__init__(("127.0.0.1", 0), Handler)


@pytest.fixture
def spy(server: WorkbenchServer) -> Iterator[_Spy]:
    s = _Spy(server.port)
    thread = threading.Thread(target=s.serve_forever, daemon=True)
    thread.start()
    try:
        yield s
    finally:
        s.shutdown()
        s.server_close()


def test_the_token_never_reaches_another_server_on_127_0_0_1(
        browser_context: Any, page: Any, server: WorkbenchServer, spy: _Spy) -> None:
    # the caver opened the printed URL (the fixture) and uses the workbench
    go(page, server, "/instrument")  # its event stream carries the token in its address
    go(page, server, "/checks")
    assert server.token not in page.url  # dropped from the address once kept
    other = browser_context.new_page()
    try:
        port = spy.server_address[1]
        other.goto(f"http://127.0.0.1:{port}/")
        other.wait_for_function("window.probe !== undefined")
        probe = other.evaluate("window.probe")
        other.goto(f"http://127.0.0.1:{port}/api/instruments?after=1")  # the workbench's paths
        other.goto(f"http://localhost:{port}/")
        framed = other.frame_locator("#framed").locator("main[data-ready]")
        assert framed.count() == 0  # no framing: it would run with the token it keeps
    finally:
        other.close()
    paths = [p for p, _ in spy.seen]
    assert "/beacon" in paths and "/api/instruments?after=1" in paths, paths
    for path, headers in spy.seen:
        assert server.token not in path
        for name, value in headers.items():
            assert server.token not in value, (path, name)
    # and the other page read nothing of the workbench (no credential went with its request)
    assert probe in ("blocked", "status 403"), probe


def test_a_second_workbench_does_not_log_the_first_out(
        browser_context: Any, page: Any, server: WorkbenchServer, tmp_path: Path) -> None:
    with WorkbenchServer(tmp_path / "second.sqlite", device_settings=FAST) as second:
        other = browser_context.new_page()
        try:
            other.goto(second.url)
            other.wait_for_selector("main[data-ready]")
            page.reload()  # the first one, its address without the token now
            page.wait_for_selector('main[data-ready="/"]', timeout=5000)
            assert page.locator("#page-error").count() == 0
            page.wait_for_function(
                "document.getElementById('status').textContent.includes('store.sqlite')")
            other.reload()
            other.wait_for_function(
                "document.getElementById('status').textContent.includes('second.sqlite')")
        finally:
            other.close()


def test_a_name_reaches_the_validate_plots_as_text_never_markup(
        page: Any, server: WorkbenchServer) -> None:
    with httpx.Client(base_url=server.base, headers={"X-Distoxcal-Token": server.token},
                      timeout=60) as c:
        ids = []
        for name in (NAMES[0], NAMES[2]):
            r = c.post("/api/import", files={"file": (ONE_SET.name, ONE_SET.read_bytes())},
                       data={"instrument": "X310-1", "name": name})
            assert r.status_code == 201, r.text
            ids.append(r.json()["calibration"]["id"])
            assert c.post(f"/api/calibrations/{ids[-1]}/compute",
                          json={"algorithm": "linear"}).status_code == 201
        r = c.patch(f"/api/calibrations/{ids[1]}", json={"name": NAMES[1] + " " + NAMES[2]})
        assert r.status_code == 200, r.text
        names = [c.get(f"/api/calibrations/{i}").json()["name"] for i in ids]
    go(page, server, f"/validate?a={ids[0]}&b={ids[1]}")
    page.wait_for_function("document.querySelector('#hist-a-on-b .gtitle') !== null")
    titles = page.evaluate("""() => ['#hist-b-on-a', '#hist-a-on-b'].map((id) => ({
        text: document.querySelector(id + ' .gtitle').textContent,
        markup: document.querySelectorAll(id + ' .gtitle a, ' + id + ' .gtitle [style*="bold"]')
            .length}))""")
    assert titles[0]["text"].startswith(f"{names[1]} on {names[0]}"), titles
    assert titles[1]["text"].startswith(f"{names[0]} on {names[1]}"), titles
    assert [t["markup"] for t in titles] == [0, 0]
    assert page.locator("a[href^='https://evil.example']").count() == 0
    assert page.evaluate("document.title") != "1"
    # what a page cannot send a header with still carries the token: the report in a new tab
    go(page, server, f"/calibration/{ids[0]}")
    with page.expect_popup() as popup:
        page.click("#report-link")
    report = popup.value
    report.wait_for_load_state()
    assert "refused" not in report.content() and report.locator("table").count() > 0
    report.close()
