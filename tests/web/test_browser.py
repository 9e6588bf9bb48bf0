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
    if page.locator("#coverage-plot").count():
        page.wait_for_function("document.getElementById('coverage-plot').data.length === 2")
    else:
        assert "not in this build" in page.text_content("#coverage-missing")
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
    page.select_option("#new-instrument [name=family]", "X310")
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
