"""The workbench in Debian's chromium, as a caver uses it: import, compute, look at the figures,
delete a shot, compute again, see them change, undelete, export and compare the file."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import httpx

from distoxcal.web import WorkbenchServer

from .conftest import ONE_SET, go, shot


def _figures(page: Any) -> dict[str, Any]:
    return page.evaluate("""() => ({
        delta: document.querySelector('#fig-delta').textContent,
        max: document.querySelector('#fig-max').textContent,
        hist: Array.from(document.getElementById('hist').data[0].y),
        points: document.getElementById('sphere').data[1].x.length,
    })""")


def _compute(page: Any) -> None:
    page.locator("#compute-notes").evaluate("el => el.innerHTML = ''")
    page.click("#compute-button")
    page.wait_for_selector("#computed")
    for plot in ("hist", "sphere"):
        page.wait_for_function(f"document.getElementById('{plot}')?.data !== undefined")


def test_import_compute_delete_recompute_undelete_export(
        page: Any, server: WorkbenchServer, tmp_path: Path) -> None:
    # import a file, onto a new instrument
    page.set_input_files("#f-file", str(ONE_SET))
    page.fill("#import-form [name=instrument]", "X310-1")
    page.click("#import-form button.primary")
    page.wait_for_selector("#import-ok")
    assert "56 shots" in page.text_content("#import-ok")
    shot(page, "01-imported")
    page.click("#import-ok a")
    page.wait_for_selector("#compute-form")
    assert page.locator("#shot-list tr[data-seq]").count() == 56

    # a bad exit error is refused next to its field, and nothing is computed
    page.fill("#compute-form [name=eps]", "abc")
    page.click("#compute-button")
    page.wait_for_selector('.field-error[data-for="eps"]')
    assert "number" in page.text_content('.field-error[data-for="eps"]')
    assert page.locator("#no-result").count() == 1
    shot(page, "02-bad-input")
    page.fill("#compute-form [name=eps]", "")

    # compute, and see the figures
    page.select_option("#compute-form [name=algorithm]", "linear")
    page.select_option("#compute-form [name=groups]", "four")
    _compute(page)
    first = _figures(page)
    assert first["delta"].startswith("0.425°")
    assert sum(first["hist"]) == 56 and first["points"] == 56
    page.wait_for_selector("#latest-cv [data-k=crossval_rms]")
    shot(page, "03-computed")

    # delete shot 4 (1.05°, flagged red), compute again, and the figures change
    row = page.locator('#shot-list tr[data-seq="4"]')
    assert "d-error" in (row.get_attribute("class") or "")
    row.click()
    page.click("#delete-shot")
    page.wait_for_selector('#shot-list tr[data-seq="4"]', state="detached")
    assert page.locator("#shot-list tr[data-seq]").count() == 55
    page.select_option("#compute-form [name=algorithm]", "linear")
    page.select_option("#compute-form [name=groups]", "file")  # four would regroup, misgrouped
    _compute(page)
    second = _figures(page)
    assert second["delta"] != first["delta"] and second["max"] != first["max"]
    assert second["hist"] != first["hist"] and sum(second["hist"]) == 55
    assert second["points"] == 55
    assert page.locator("#history-side th a").count() == 2
    shot(page, "04-recomputed")

    # undelete it: it comes back as it was
    page.check("#f-show-deleted")
    page.click('#shot-list tr[data-seq="4"]')
    page.click("#undelete")
    page.wait_for_function(
        "() => { const r = document.querySelector('#shot-list tr[data-seq=\"4\"]');"
        " return r && !r.className.includes('d-deleted'); }")
    assert page.locator("#shot-list tr.d-deleted").count() == 0

    # the result in full: coefficients, cross-validation, per group, flagged, the plots
    page.click("#latest-link")
    page.wait_for_selector("#diag .main-svg")
    page.wait_for_selector("#cv [data-k=crossval_rms]")
    assert page.locator(".coefficients tr").count() == 8
    page.wait_for_function("document.getElementById('diag').data.length === 3")
    page.wait_for_function("document.getElementById('coverage-plot')?.data?.length === 2")
    assert page.locator("#coverage-missing").count() == 0
    assert page.text_content("#cov-raw") == "98.4 %"
    shot(page, "05-result")

    # export: the file that was imported, byte for byte
    page.go_back()
    page.wait_for_selector("#export")
    page.select_option("#export-format", "csv")
    with page.expect_download() as dl:
        page.click("#export")
    out = tmp_path / "exported.csv"
    dl.value.save_as(out)
    assert dl.value.suggested_filename == "distox2-a.csv"
    assert out.read_bytes() == ONE_SET.read_bytes()


def test_instruments_and_calibrations_page(page: Any, server: WorkbenchServer) -> None:
    # a new instrument; a bad one is refused next to the name
    page.fill("#new-instrument [name=name]", "DistoX-2140")
    page.select_option("#new-instrument [name=family]", "x310")
    page.click("#new-instrument button")
    page.wait_for_selector("#instruments td:text('DistoX-2140')")
    page.fill("#new-instrument [name=name]", "distox-2140")
    page.click("#new-instrument button")
    page.wait_for_selector('#new-instrument .field-error[data-for="name"]')
    assert "already exists" in page.text_content('#new-instrument .field-error')
    # a new calibration, then renamed, then deleted
    page.fill("#new-calibration [name=name]", "march")
    page.click("#new-calibration button")
    page.wait_for_selector("#cal-head")
    go(page, server, "/")
    page.click('#calibrations button[data-act="edit-cal"]')
    page.fill("#edit-form [name=name]", "april")
    page.fill("#edit-form [name=eps]", "-3")
    page.click("#edit-form button.primary")
    page.wait_for_selector('#edit-form .field-error[data-for="eps"]')
    page.fill("#edit-form [name=eps]", "")
    page.click("#edit-form button.primary")
    page.wait_for_selector("#calibrations a:text('april')")
    shot(page, "06-home")
    page.click('#calibrations button[data-act="del-cal"]')
    page.click("#confirm-ok")
    page.wait_for_selector("#calibrations a:text('april')", state="detached")
    token = {"X-Distoxcal-Token": server.token}
    cals = httpx.get(server.base + "/api/calibrations", headers=token).json()["calibrations"]
    assert cals == []


def test_checks_and_validation_pages(page: Any, server: WorkbenchServer) -> None:
    from .conftest import DATA

    go(page, server, "/checks")
    page.set_input_files("#f-survey-file", str(DATA / "checks/survey-bad.csv"))
    page.click("#survey-form button.primary")
    page.wait_for_selector("#survey-flagged")
    assert "Flagged" in page.text_content("#survey-flagged")
    assert page.locator("#legs tr.flagged").count() >= 1
    shot(page, "10-checks")
    token = {"X-Distoxcal-Token": server.token}
    ids = []
    for name in ("distox2-a.csv", "distox2-b.csv"):
        with open(DATA / "real" / name, "rb") as f:
            r = httpx.post(server.base + "/api/import", headers=token,
                           files={"file": (name, f)}, data={"instrument": "X310-1"})
        cid = r.json()["calibration"]["id"]
        httpx.post(f"{server.base}/api/calibrations/{cid}/compute", headers=token,
                   json={"algorithm": "linear"})
        ids.append(cid)
    go(page, server, f"/validate?a={ids[0]}&b={ids[1]}")
    page.wait_for_selector("#validation-result table")
    page.wait_for_function("document.getElementById('hist-diff')?.data !== undefined")
    shot(page, "11-validate")


def _api(server: WorkbenchServer) -> httpx.Client:
    return httpx.Client(base_url=server.base, headers={"X-Distoxcal-Token": server.token},
                        timeout=60)


def test_the_instruments_table_shows_its_buttons_at_1280x800(
        page: Any, server: WorkbenchServer) -> None:
    with _api(server) as c:
        for k in range(3):
            r = c.post("/api/instruments", json={
                "name": f"DistoX-{2140 + k}", "family": "x310", "firmware": "2.5",
                "address": f"00:13:43:0B:2A:{k:02X}",
                "comment": "borrowed from the club, calibrated every spring"})
            assert r.status_code == 201, r.text
    page.set_viewport_size({"width": 1280, "height": 800})
    go(page, server, "/")
    box = page.evaluate("""() => {
        const panel = document.getElementById('instruments');
        const p = panel.getBoundingClientRect();
        const boxes = [...panel.querySelectorAll('#instrument-list button, #instrument-list a')]
            .map((b) => b.getBoundingClientRect());
        const scrolls = [...panel.querySelectorAll('*')].filter((e) =>
            e.scrollWidth > e.clientWidth + 1 && getComputedStyle(e).overflowX !== 'visible');
        return {right: p.right, n: boxes.length, far: Math.max(...boxes.map((b) => b.right)),
                width: window.innerWidth, scrolls: scrolls.length};
    }""")
    shot(page, "17-instruments-1280x800")
    assert box["n"] == 9
    assert box["scrolls"] == 0, "a scroll box hides part of the table"
    assert box["far"] <= box["right"] <= box["width"], box
    # the family column names the family, as the registry does
    assert page.locator("#instrument-list td:text('DistoX2 (X310)')").count() == 3


def test_the_family_lists_come_from_the_registry(page: Any, server: WorkbenchServer) -> None:
    from distoxcal.instruments import FAMILIES

    go(page, server, "/")
    keys = page.eval_on_selector_all("#new-instrument [name=family] option",
                                     "os => os.map((o) => o.value)")
    titles = page.eval_on_selector_all("#new-instrument [name=family] option",
                                       "os => os.map((o) => o.textContent)")
    assert keys == list(FAMILIES) and titles == [f.title for f in FAMILIES.values()]
    go(page, server, "/instrument")
    talking = page.eval_on_selector_all("#connect-form [name=family] option",
                                        "os => os.map((o) => o.value)")
    # "ask the instrument" first (empty: the firmware on a serial port tells), then the registry's
    assert talking == ["", *(k for k, f in FAMILIES.items() if f.link)]


def test_the_instrument_page_tells_its_events_in_words(page: Any,
                                                       server: WorkbenchServer) -> None:
    go(page, server, "/instrument")
    page.select_option("#connect-form [name=family]", "x310")
    page.select_option("#connect-form [name=transport]", "simulated")
    page.click("#connect-button")
    page.wait_for_selector("#connected")
    page.wait_for_selector("#event-log .event")
    page.click("#mode-on")
    page.wait_for_function("document.querySelectorAll('#event-log .event').length >= 2")
    # the event stream closes every 20 s and the browser reconnects: that is no error
    with page.expect_request(lambda r: "/api/device/events" in r.url, timeout=60_000):
        pass
    page.click("#disconnect")
    page.wait_for_function("document.querySelectorAll('#event-log .event').length >= 3")
    lines = page.eval_on_selector_all("#event-log .event", "es => es.map((e) => e.textContent)")
    shot(page, "18-instrument-events")
    assert any("Connected to DistoX2 (X310)" in t for t in lines), lines
    assert any("Calibration mode on." in t for t in lines), lines
    assert any("Disconnected" in t for t in lines), lines
    for t in lines:
        assert "{" not in t and "undefined" not in t and "error" not in t.lower(), t


def _import_compute(server: WorkbenchServer, path: Path, algorithm: str,
                    **form: str) -> tuple[int, dict[str, Any]]:
    with _api(server) as c, open(path, "rb") as f:
        form.setdefault("instrument", "X310-1")
        r = c.post("/api/import", files={"file": (path.name, f)}, data=form)
        assert r.status_code == 201, r.text
        cid = r.json()["calibration"]["id"]
        r = c.post(f"/api/calibrations/{cid}/compute", json={"algorithm": algorithm})
        assert r.status_code == 201, r.text
        full = c.get(f"/api/results/{r.json()['result']['id']}").json()
    return int(cid), full


def test_the_result_page_shows_what_the_command_line_shows(
        page: Any, server: WorkbenchServer) -> None:
    # ml: the uncertainty bound, the noise, the outliers ("none" when there are none), and
    # the verdict, on the result page and the calibration page
    cid, full = _import_compute(server, ONE_SET, "ml")
    ml = full["sets"][0]
    go(page, server, f"/result/{full['id']}")
    page.wait_for_function("document.getElementById('coverage-plot')?.data?.length === 2")
    bound = page.text_content("[data-k=bound]")
    assert f"RMS {ml['bound_rms_deg']:.3f}°" in bound and "worst" in bound
    assert page.text_content("[data-k=noise]") == \
        f"Noise: G {ml['sigma_g']:.1f}, M {ml['sigma_m']:.1f} counts"
    outliers = page.text_content("[data-k=outliers]")
    want = ", ".join(str(i + 1) for i in ml["outliers"]) if ml["outliers"] else "none"
    assert outliers.startswith(f"Outliers: {want}" if not ml["outliers"] else "Outliers: "), \
        outliers
    for i in ml["outliers"]:
        assert str(i + 1) in outliers
    level = full["verdict"]["level"]
    assert page.get_attribute(".verdict", "data-level") == level
    # the coverage discs: whole, each with its N and E
    discs = page.evaluate("""() => {
        const el = document.getElementById('coverage-plot');
        const L = el._fullLayout, n = el.data[0].z.length;
        const inside = (ax, lo, hi) => Math.min(...ax.range) < lo && Math.max(...ax.range) > hi;
        return {marks: L.annotations.map((a) => a.text).filter((t) => /<b>[NE]<\\/b>/.test(t)),
                whole: [L.xaxis, L.yaxis, L.xaxis2, L.yaxis2].every(
                    (ax) => inside(ax, -0.5, n - 0.5))};
    }""")
    assert sorted(discs["marks"]) == ["<b>E</b>", "<b>E</b>", "<b>N</b>", "<b>N</b>"]
    assert discs["whole"]
    shot(page, "12-result-ml")
    go(page, server, f"/calibration/{cid}")
    page.wait_for_selector("#latest-verdict .verdict")
    assert page.get_attribute("#latest-verdict .verdict", "data-level") == level
    assert page.locator("#latest-ml [data-k=bound]").count() == 1
    shot(page, "13-calibration-ml")


def test_two_sensor_sets_show_their_direction_difference(page: Any,
                                                         server: WorkbenchServer) -> None:
    from .conftest import DATA

    with _api(server) as c:
        iid = c.post("/api/instruments", json={"name": "CW-1", "family": "cavway"}).json()["id"]
    _, full = _import_compute(server, DATA / "synthetic/two-sensors/calib.csv", "linear",
                              instrument_id=str(iid), instrument="")
    go(page, server, f"/result/{full['id']}")
    d = full["sensor_difference"]
    text = page.text_content("#sensor-difference")
    assert f"{d['mean_deg']:.3f}° ± {d['stddev_deg']:.3f}° (max {d['max_deg']:.3f}°)" in text
    shot(page, "14-result-two-sensors")


def test_raw_checks_under_a_result_file(page: Any, server: WorkbenchServer,
                                        tmp_path: Path) -> None:
    import distoxcal

    s = distoxcal.load(ONE_SET)
    lines = ["gx,gy,gz,mx,my,mz,leg,back"] + [
        ",".join(map(str, row)) + f",L{g},0"
        for row, g in zip(s.raw.tolist(), s.groups.tolist(), strict=True) if g > 0]
    checks = tmp_path / "checks.csv"
    checks.write_text("\n".join(lines) + "\n")
    result = tmp_path / "mine.json"
    result.write_text(distoxcal.calibrate(s, algorithm="linear").to_json())
    go(page, server, "/checks")
    page.set_input_files("#f-raw-file", str(checks))
    page.set_input_files("#f-result-files", str(result))
    page.click("#raw-form button.primary")
    page.wait_for_selector("#ranking td")
    assert "mine.json" in page.text_content("#ranking")
    shot(page, "15-raw-checks-file")


def test_the_import_error_speaks_of_the_page_not_of_the_command_line(
        page: Any, server: WorkbenchServer) -> None:
    from .conftest import DATA

    db = DATA / "formats/topodroid-device10.sqlite"
    page.set_input_files("#f-file", str(db))
    page.click("#import-form button.primary")
    page.wait_for_selector("#import-ok")
    page.set_input_files("#f-file", str(db))
    page.click("#import-form button.primary")
    page.wait_for_selector('#import-form .field-error[data-for="skip_existing"]')
    message = page.text_content('#import-form .field-error[data-for="skip_existing"]')
    assert "--skip-existing" not in message and "skip what is in the store" in message
    shot(page, "16-import-twice")
    page.check("#f-skip_existing")
    page.click("#import-form button.primary")
    page.wait_for_selector("#import-result p")
    assert "in the store already" in page.text_content("#import-result")


def test_an_export_is_named_with_its_format_s_suffix_on_either_page(
        page: Any, server: WorkbenchServer) -> None:
    with _api(server) as c, open(ONE_SET, "rb") as f:
        r = c.post("/api/import", files={"file": (ONE_SET.name, f)},
                   data={"instrument": "X310-1", "name": "Ωmega"})
        assert r.status_code == 201, r.text
        cid = r.json()["calibration"]["id"]
    go(page, server, "/")
    offered = page.eval_on_selector_all('#calibrations tr[data-id] .fmt option',
                                        "os => os.map((o) => o.value)")
    assert "sap5-npz" not in offered and "topolinux" in offered  # a read-only format is none
    page.select_option("#calibrations tr[data-id] .fmt", "topolinux")
    with page.expect_download() as dl:
        page.click('#calibrations button[data-act="export"]')
    assert dl.value.suggested_filename == "Ωmega.txt"
    go(page, server, f"/calibration/{cid}")
    for fmt, name in (("sexytopo", "Ωmega.json"), ("sap5-cal", "Ωmega.cal")):
        page.select_option("#export-format", fmt)
        with page.expect_download() as dl:
            page.click("#export")
        assert dl.value.suggested_filename == name
    assert page.locator("dialog[open]").count() == 0  # no refusal came instead
    shot(page, "19-export-named")


def test_axis_maps_and_a_site_are_shown_and_set_on_the_pages(
        page: Any, server: WorkbenchServer) -> None:
    go(page, server, "/")
    page.fill("#new-instrument [name=name]", "pony")
    page.select_option("#new-instrument [name=family]", "other")
    page.fill("#new-instrument [name=axes]", "gx,gy,gz")
    page.click("#new-instrument button")
    page.wait_for_selector('#new-instrument .field-error[data-for="axes"]')
    assert "six axes" in page.text_content('#new-instrument .field-error')
    page.fill("#new-instrument [name=axes]", "gx,-gy,gz,mx,my,mz")
    page.click("#new-instrument button")
    page.wait_for_selector("#instruments td:text('pony')")
    assert page.text_content('#instrument-list [data-k=axes]') == "gx,-gy,gz,mx,my,mz"
    page.click('#instruments button[data-act="edit-inst"]')
    assert page.input_value("#edit-form [name=axes]") == "gx,-gy,gz,mx,my,mz"
    page.fill("#edit-form [name=axes]", "")
    page.fill("#edit-form [name=axes2]", "gy,gx,gz,mx,my,mz")
    shot(page, "20-instrument-axes-edit")
    page.click("#edit-form button.primary")
    page.wait_for_selector("#instrument-list [data-k=axes]:has-text('set 2: gy,gx,gz,mx,my,mz')")
    with _api(server) as c:
        inst = c.get("/api/instruments").json()["instruments"][0]
        assert (inst["axes"], inst["axes2"]) == (None, "gy,gx,gz,mx,my,mz")
        cid = c.post("/api/calibrations", json={"name": "march",
                                                "instrument_id": inst["id"]}).json()["id"]
    shot(page, "21-instruments-axes")

    go(page, server, f"/calibration/{cid}")
    assert page.text_content("#cal-site") == "site –"
    page.click("#edit-cal")
    page.fill("#edit-form [name=site]", "95,13")
    page.click("#edit-form button.primary")
    page.wait_for_selector('#edit-form .field-error[data-for="site"]')
    assert "latitude" in page.text_content('#edit-form .field-error')
    page.fill("#edit-form [name=site]", "47.5,13.6,1600")
    page.click("#edit-form button.primary")
    page.wait_for_selector("#cal-site:has-text('47.5,13.6,1600')")
    shot(page, "22-calibration-site")
    page.click("#edit-cal")
    assert page.input_value("#edit-form [name=site]") == "47.5,13.6,1600"
    page.fill("#edit-form [name=site]", "")
    page.click("#edit-form button.primary")
    page.wait_for_selector("#cal-site:has-text('site –')")


def test_a_computation_s_warnings_show_as_the_command_line_prints_them(
        page: Any, server: WorkbenchServer) -> None:
    with _api(server) as c, open(ONE_SET, "rb") as f:
        r = c.post("/api/import", files={"file": (ONE_SET.name, f)},
                   data={"instrument": "X310-1"})
        cid = r.json()["calibration"]["id"]
    go(page, server, f"/calibration/{cid}")
    page.select_option("#compute-form [name=algorithm]", "linear")
    page.fill("#compute-form [name=eps]", "1e-9")
    _compute(page)
    want = "warning: eps=1e-09 is below 1e-06: raised to 1e-06"
    assert page.text_content("#compute-notes li") == want
    page.click("#latest-link")
    page.wait_for_selector(".result-warnings li")
    assert page.eval_on_selector_all(".result-warnings li", "ls => ls.map((l) => l.textContent)") \
        == [want]
    shot(page, "23-result-warnings")
