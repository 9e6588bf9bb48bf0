"""Every page of the workbench at a phone's 390x844 and a laptop's 1280x800, with data in every
table: no page scrolls sideways, the phone's header is one line, nothing sticks out of its panel
(dialogs and plot hover labels aside), no console error. The screenshots go to tests/artifacts/web
for a reviewer (screens-*.png), never compared pixel by pixel.

One server and one browser page for the module: the pages are drawn, not the data made, per size.
"""

from __future__ import annotations

import io
import re
from collections.abc import Iterator
from contextlib import redirect_stdout
from pathlib import Path
from typing import Any

import httpx
import pytest

from distoxcal.cli.main import main as cli
from distoxcal.web import WorkbenchServer

from .conftest import ARTIFACTS, DATA, FAST
from .test_quality import _checks_csv

SIZES = [(390, 844), (1280, 800)]

# What is wrong with the page drawn, as a list of sentences (empty: nothing).
LAYOUT = """() => {
  const bad = [];
  const doc = document.documentElement;
  const W = doc.clientWidth;
  if (doc.scrollWidth > W) bad.push(`the page is ${doc.scrollWidth} px wide in ${W}`);
  const name = (el) => el.tagName.toLowerCase() + (el.id ? '#' + el.id : '')
    + (el.className && typeof el.className === 'string' ? '.' + el.className.split(' ')[0] : '');
  // an element in a scroll box inside the panel may be scrolled to: the box itself counts
  const clipped = (el, panel) => {
    for (let a = el.parentElement; a && a !== panel; a = a.parentElement) {
      const s = getComputedStyle(a);
      if (s.overflowX !== 'visible' || s.overflowY !== 'visible') return true;
    }
    return false;
  };
  for (const panel of document.querySelectorAll('main .panel')) {
    const p = panel.getBoundingClientRect();
    if (p.left < -1 || p.right > W + 1)
      bad.push(`panel ${name(panel)} spans ${p.left}-${p.right} of ${W}`);
    for (const el of panel.querySelectorAll('*')) {
      if (el.closest('.hoverlayer, dialog') || clipped(el, panel)) continue;
      const r = el.getBoundingClientRect();
      if (r.width === 0 && r.height === 0) continue;
      const box = (b) => [b.left, b.right, b.top, b.bottom].map(Math.round).join(' ');
      if (r.left < p.left - 1 || r.right > p.right + 1 || r.top < p.top - 1
          || r.bottom > p.bottom + 1)
        bad.push(`${name(el)} (${box(r)}) outside ${name(panel)} (${box(p)})`);
    }
  }
  // a box with nothing in it, taller than a line or two, is space the page wastes (a plot not
  // drawn yet, say)
  for (const el of document.querySelectorAll('main .panel div')) {
    const h = el.getBoundingClientRect().height;
    if (h > 100 && !el.children.length && !el.textContent.trim())
      bad.push(`${name(el)} is ${Math.round(h)} px tall and empty`);
  }
  // no two words of a plot (its titles and notes) over each other
  for (const plot of document.querySelectorAll('main .js-plotly-plot')) {
    const words = [...plot.querySelectorAll('.gtitle, .g-xtitle, .g-ytitle, .annotation-text')]
      .map((e) => [e.textContent, e.getBoundingClientRect()]).filter(([t, r]) => t && r.width);
    words.forEach(([t, a], i) => words.slice(i + 1).forEach(([u, b]) => {
      if (a.left < b.right - 1 && b.left < a.right - 1 && a.top < b.bottom - 1
          && b.top < a.bottom - 1) bad.push(`in ${name(plot)}: '${t}' over '${u}'`);
    }));
  }
  const header = document.querySelector('header').getBoundingClientRect().height;
  return { bad: bad.slice(0, 8), header };
}"""


@pytest.fixture(scope="module")
def world(tmp_path_factory: pytest.TempPathFactory) -> Iterator[dict[str, Any]]:
    """A served store with data in every table: two computed calibrations of one instrument
    (one computed twice), a two-sensor one, and TopoDroid's database imported."""
    tmp = tmp_path_factory.mktemp("screens")
    with WorkbenchServer(tmp / "store.sqlite", device_settings=FAST) as server, \
            httpx.Client(base_url=server.base, headers={"X-Distoxcal-Token": server.token},
                         timeout=60) as c:
        def imported(path: Path, **form: str) -> int:
            with open(path, "rb") as f:
                r = c.post("/api/import", files={"file": (path.name, f)}, data=form)
            assert r.status_code == 201, r.text
            return int(r.json()["calibration"]["id"])

        def computed(cid: int, **options: Any) -> int:
            r = c.post(f"/api/calibrations/{cid}/compute", json=options)
            assert r.status_code == 201, r.text
            return int(r.json()["result"]["id"])

        a = imported(DATA / "real/distox2-a.csv", instrument="X310-1")
        computed(a, algorithm="nonlinear")
        ra = computed(a, algorithm="linear")
        b = imported(DATA / "real/distox2-b.csv", instrument="X310-1")
        computed(b, algorithm="linear")
        two = imported(DATA / "formats/topodroid-export-two-sensors.csv", instrument="Cavway-1")
        r2 = computed(two, algorithm="linear")
        imported(DATA / "formats/topodroid-device10.sqlite")
        bad = imported(DATA / "real/distox2-a.csv", instrument="X310-1", name="mirrored")
        computed(bad, algorithm="linear", axes="gx,gy,gz,mx,-my,mz")
        checks = tmp / "checks.csv"
        checks.write_bytes(_checks_csv())
        yield {"server": server, "a": a, "b": b, "ra": ra, "two": two, "r2": r2, "bad": bad,
               "checks": checks}


@pytest.fixture(scope="module")
def tab(browser_context: Any, world: dict[str, Any]) -> Iterator[Any]:
    """One browser page for the module, its console errors and page errors kept."""
    pg = browser_context.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(f"page error: {e}"))
    pg.on("console", lambda m: errors.append(f"console: {m.text} ({m.location.get('url')})")
          if m.type == "error" else None)
    pg.errors = errors
    pg.goto(world["server"].url)  # the token, kept as a cookie
    pg.wait_for_selector("main[data-ready]")
    try:
        yield pg
    finally:
        pg.close()


def _open(tab: Any, world: dict[str, Any], route: str) -> None:
    tab.goto(f"{world['server'].base}/#{route}")
    tab.wait_for_selector(f'main[data-ready="{route}"]')


def _plots_drawn(tab: Any) -> None:
    tab.wait_for_function("[...document.querySelectorAll('.plot')].every((p) => p.data"
                          " !== undefined || p.querySelector('p'))")


def _judge(tab: Any, name: str, size: tuple[int, int]) -> None:
    w, h = size
    out = tab.evaluate(LAYOUT)
    ARTIFACTS.mkdir(parents=True, exist_ok=True)
    tab.evaluate("window.scrollTo(0, 0)")  # a full-page capture keeps the sticky header at the top
    tab.screenshot(path=str(ARTIFACTS / f"screens-{name}-{w}x{h}.png"), full_page=True)
    assert not out["bad"], f"{name} at {w}x{h}: {out['bad']}"
    if w < 500:
        assert out["header"] <= 64, f"{name} at {w}x{h}: the header is {out['header']} px tall"
    assert not tab.errors, f"{name} at {w}x{h}: {tab.errors}"


def _home(tab: Any, world: dict[str, Any]) -> None:
    _open(tab, world, "/")
    assert tab.locator("#calibrations tr[data-id]").count() >= 4
    # issue 26, 12: the import's label names every maker whose files are read, SAP's too
    label = tab.text_content('label[for="f-file"]')
    for maker in ("TopoDroid", "CSV", "TopoLinux", "PocketTopo", "SexyTopo", "SAP5", "SAP6",
                  "device10.sqlite"):
        assert maker in label, label


def _calibration(tab: Any, world: dict[str, Any]) -> None:
    _open(tab, world, f"/calibration/{world['a']}")
    tab.wait_for_selector("#latest-cv table")
    tab.select_option("#f-raw", "gm-hex")  # the widest shot table
    _plots_drawn(tab)


def _two_sensors(tab: Any, world: dict[str, Any]) -> None:
    _open(tab, world, f"/calibration/{world['two']}")
    tab.wait_for_selector("#latest-cv table")
    tab.select_option("#f-raw", "gm-dec")
    _plots_drawn(tab)


def _result(tab: Any, world: dict[str, Any]) -> None:
    _open(tab, world, f"/result/{world['ra']}")
    tab.wait_for_selector("#cv table")
    tab.wait_for_function("document.getElementById('coverage-plot')?.data?.length === 2")
    _plots_drawn(tab)


def _result_two(tab: Any, world: dict[str, Any]) -> None:
    _open(tab, world, f"/result/{world['r2']}")
    tab.wait_for_selector("#cv table")
    _plots_drawn(tab)
    # issue 26, 5: no panel of one line (the sets' difference is among the errors), and the
    # coverage says which sensor set it shows
    assert tab.evaluate("document.getElementById('sensor-difference').closest('.panel')"
                        ".querySelector('#cv') !== null")
    assert tab.text_content("#coverage-title") == "Coverage of sensor set 1"


def _validate(tab: Any, world: dict[str, Any]) -> None:
    _open(tab, world, f"/validate?a={world['a']}&b={world['b']}")
    tab.wait_for_selector("#validation-result table")
    tab.wait_for_function("document.getElementById('hist-diff')?.data !== undefined")
    # issue 26, 12: the pair in the command line's order, whose words the page says
    out = io.StringIO()
    with redirect_stdout(out):
        assert cli(["--db", str(world["server"].db_path), "calib", "validate", "distox2-a",
                    "distox2-b"]) == 0
    assert tab.text_content("#validation-title") == out.getvalue().splitlines()[0] \
        == "Validation of distox2-a against distox2-b"


def _checks(tab: Any, world: dict[str, Any]) -> None:
    _open(tab, world, "/checks")
    tab.set_input_files("#f-survey-file", str(DATA / "checks/survey-bad.csv"))
    tab.click("#survey-form button.primary")
    tab.wait_for_selector("#legs")
    tab.set_input_files("#f-raw-file", str(world["checks"]))
    tab.select_option("#f-calibration_ids", [str(world["a"]), str(world["b"])])
    tab.click("#raw-form button.primary")
    tab.wait_for_selector("#ranking")


# How many downloads the instrument page has shown the end of.
_ENDS = ("[...document.querySelectorAll('#event-log div.event')]"
         ".filter((d) => d.textContent.includes('Download finished')).length")


def _instrument(tab: Any, world: dict[str, Any]) -> None:
    _open(tab, world, "/instrument")
    if tab.locator("#connected").count() == 0:
        tab.select_option("#connect-form [name=family]", "x310")
        tab.select_option("#connect-form [name=transport]", "simulated")
        tab.fill("#connect-form [name=shot_interval]", "0.05")
        tab.click("#connect-button")
        tab.wait_for_selector("#connected")
    # at the second size the page drawn at the first stays (the same address draws nothing
    # again), its shots and words too: each wait is for this download's, and its end shown
    ends = tab.evaluate(_ENDS)
    shots = tab.locator("#live-shots tr.live-shot").count()
    tab.select_option("#download-form [name=calibration_id]", str(world["b"]))
    tab.fill("#download-form [name=count]", "3")
    tab.click("#download-start")
    tab.wait_for_function(f"{_ENDS} === {ends + 1}")
    assert tab.locator("#live-shots tr.live-shot").count() == shots + 3
    tab.wait_for_selector("#download-state:text('downloaded into distox2-b')")  # the end read
    tab.wait_for_selector("#download-start:not([disabled])")  # and the start's answer shown
    assert tab.is_disabled("#download-stop")
    with tab.expect_response("**/api/device/coefficients") as read:
        tab.click("#read-coeff")
    assert read.value.ok, read.value.text()
    tab.wait_for_selector("#coeff-read table")
    # issue 26, 5: a write refused ("Cannot write") leaves no stale message under the next one
    tab.select_option("#upload-form [name=result_id]", str(world["r2"]))  # two sets, on an X310
    tab.click("#upload-check")
    tab.wait_for_selector("#upload-result .error")
    tab.select_option("#upload-form [name=result_id]", str(world["ra"]))
    tab.click("#upload-check")
    tab.wait_for_selector("dialog[open] #upload-confirm")
    assert tab.text_content("#upload-result") == ""
    tab.click("#upload-cancel")
    tab.wait_for_function(
        "document.getElementById('upload-result').textContent === 'Not written.'")
    # "Stop" after the download ended says how it ended, and opens no "Refused"
    assert tab.is_disabled("#download-stop")


def _api_page(tab: Any, world: dict[str, Any]) -> None:
    _open(tab, world, "/api")
    # issue 26, 5: each route's words whole, not cut at a line's end, and no reST markup
    cells = tab.eval_on_selector_all("main table tr td:nth-child(4)",
                                     "ts => ts.map((t) => t.textContent)")
    assert len(cells) > 30
    for t in cells:
        assert "``" not in t and t.count("(") == t.count(")"), t
    assert "``" not in tab.text_content("main")


PAGES = {"home": _home, "calibration": _calibration, "calibration-two-sensors": _two_sensors,
         "result": _result, "result-two-sensors": _result_two, "validate": _validate,
         "checks": _checks, "instrument": _instrument, "api": _api_page}


@pytest.mark.parametrize("name", list(PAGES))
def test_every_page_fits_a_phone_and_a_laptop(tab: Any, world: dict[str, Any],
                                              name: str) -> None:
    for size in SIZES:
        tab.set_viewport_size({"width": size[0], "height": size[1]})
        tab.errors.clear()
        PAGES[name](tab, world)
        _judge(tab, name, size)


def test_the_home_list_and_a_calibration_read_on_a_phone(tab: Any, world: dict[str, Any]) -> None:
    # issue 26, 2-3
    tab.set_viewport_size({"width": 390, "height": 844})
    _open(tab, world, "/")
    rows = tab.evaluate("""() => [...document.querySelectorAll('#calibrations tr[data-id]')]
      .map((tr) => {
        const date = tr.querySelector('td.date');
        const range = document.createRange();
        range.selectNodeContents(date);
        return {id: tr.dataset.id, date: date.textContent, lines: range.getClientRects().length,
                verdict: tr.querySelector('[data-k=verdict]')?.textContent ?? null};
    })""")
    # a verdict column: the bad calibration looks bad
    verdicts = {int(r["id"]): r["verdict"] for r in rows}
    assert verdicts[world["bad"]] == "bad" and verdicts[world["a"]] == "good", rows
    # dates on one line, TopoDroid's as ISO dates
    for r in rows:
        assert r["lines"] == 1 and re.fullmatch(r"\d{4}-\d{2}-\d{2}", r["date"]), r
    # a page opened from far down the list opens at its top, its verdict in view
    link = tab.locator(f'#calibrations tr[data-id="{world["bad"]}"] a')
    link.scroll_into_view_if_needed()
    tab.evaluate("window.scrollBy(0, 400)")
    assert tab.evaluate("window.scrollY") > 400
    link.click()
    tab.wait_for_selector(f'main[data-ready="/calibration/{world["bad"]}"]')
    tab.wait_for_selector("#latest-verdict .verdict")
    assert tab.evaluate("window.scrollY") == 0
    # the algorithm once, and what the latest result used
    assert tab.text_content("#cal-algorithm") == "algorithm auto (the latest result: linear)"
    # the compute form keeps what it was last asked
    tab.select_option("#compute-form [name=algorithm]", "nonlinear")
    tab.fill("#compute-form [name=axes]", "gx,gy,gz,mx,my,mz")
    tab.click("#compute-button")
    tab.wait_for_selector("#computed")
    assert tab.input_value("#compute-form [name=algorithm]") == "nonlinear"
    assert tab.input_value("#compute-form [name=axes]") == "gx,gy,gz,mx,my,mz"
    tab.wait_for_selector("#latest-verdict .verdict-good")
    assert not tab.errors, tab.errors
