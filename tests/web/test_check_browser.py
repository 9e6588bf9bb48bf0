"""The instrument check on the workbench's Instrument page, in a real browser (Debian's
chromium): a live check on a simulated DistoX2 played by a simulated caver shooting the check
with the instrument whose shots calibrated it, a check file judged and kept, and the history
plot; at a laptop's and a phone's size, nothing sticking out. Screenshots go to
tests/artifacts/web."""

from __future__ import annotations

from typing import Any

from distoxcal.device.sim import PtyServer
from distoxcal.device.sim.caver import Caver
from distoxcal.web import WorkbenchServer

from ..workflow.check_helpers import calibrated, checking_instrument
from .conftest import go, shot
from .test_screens import LAYOUT


def test_the_check_on_the_instrument_page(page: Any, server: WorkbenchServer,
                                          tmp_path: Any) -> None:
    caver = Caver(51)
    with server.app.state.workbench.store() as st:
        calibrated(st, "x310", caver)
        inst_id = st.instrument("mine").id
    sim, _ = checking_instrument("x310", caver, interval=0.1)
    with PtyServer(sim) as pty:
        go(page, server, f"/instrument?instrument={inst_id}")
        page.wait_for_selector("#check")
        page.fill("#connect-form [name=port]", pty.path)
        page.click("#connect-button")
        page.wait_for_selector("#connected")
        page.click("#check-start")
        page.wait_for_function("document.querySelector('#check-next').textContent"
                               ".startsWith('Next (')")
        # the verdict, with each of the 8 shots in the table as the caver took them
        page.wait_for_selector("#check-level", timeout=20_000)
        assert page.inner_text("#check-level").startswith("pass")
        assert page.locator("#check-shots tr").count() == 1 + 8
        page.wait_for_function("document.querySelector('#mode-pill').textContent === 'off'")
    assert not sim.calibration_mode
    # a check file of the same instrument, judged and kept beside the live one
    _, cc = checking_instrument("x310", caver, seed=8)
    taken = [cc.take() for _ in range(8)]
    rows = ["gx,gy,gz,mx,my,mz,leg,back"] + [",".join(map(str, raw)) + f",1,{int(t.back)}"
                                            for (raw, _), t in zip(taken, cc.taken,
                                                                   strict=True)]
    path = tmp_path / "check.csv"
    path.write_text("\n".join(rows) + "\n")
    page.set_input_files("#check-file", str(path))
    page.click("#check-file-judge")
    page.wait_for_selector("#check-file-level")
    assert page.inner_text("#check-file-level").startswith("pass")
    # the history: both checks' scores over time, the predicted band behind them, the
    # calibration marked
    page.wait_for_function("() => { const el = document.getElementById('check-history');"
                           " return el.data && el.data.some((t) => t.name === 'checks'"
                           " && t.y.length === 2); }")
    plot = page.evaluate("""() => document.getElementById('check-history').data.map(
        (t) => ({name: t.name, x: t.x, y: t.y}))""")
    by = {t["name"]: t for t in plot}
    assert {"fail limit", "predicted .. fail limit", "checks", "calibrations"} <= set(by)
    # one calibration in force: one band, from its result to the last check, behind both
    # checks, each score under its limit (both passed)
    band_lo, band_hi = by["predicted .. fail limit"], by["fail limit"]
    assert len(band_lo["x"]) == 3 and band_lo["x"][1:] == by["checks"]["x"]
    assert band_lo["x"][0] == by["calibrations"]["x"][0]
    assert all(0 < p < lim for p, lim in zip(band_lo["y"], band_hi["y"], strict=True))
    assert all(0 < s < lim for s, lim in zip(by["checks"]["y"], band_hi["y"][1:], strict=True))
    for width, height in ((1280, 800), (390, 844)):
        page.set_viewport_size({"width": width, "height": height})
        page.wait_for_timeout(200)
        judged = page.evaluate(LAYOUT)
        assert not [b for b in judged["bad"] if "check" in b], judged["bad"]
        assert judged["bad"] == [], judged["bad"]
        shot(page, f"check-{width}")
