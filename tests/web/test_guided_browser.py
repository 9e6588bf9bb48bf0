"""The guided calibration on the workbench's Instrument page, in a real browser, against the
simulated instrument played by a simulated caver: screenshots at the start, halfway and the
stop go to tests/artifacts/web."""

from __future__ import annotations

import time
from typing import Any

from distoxcal.device.sim import PtyServer, SimulatedInstrument
from distoxcal.device.sim.caver import Caver
from distoxcal.web import WorkbenchServer

from .conftest import go, shot


def _connect(page: Any, server: WorkbenchServer, pty: PtyServer) -> None:
    """The Instrument page, connected to the simulated instrument behind ``pty``."""
    go(page, server, "/instrument")
    page.wait_for_selector("#guided")
    page.fill("#connect-form [name=port]", pty.path)
    page.click("#connect-button")
    page.wait_for_selector("#connected")


def test_the_guided_session_on_the_instrument_page(page: Any, server: WorkbenchServer) -> None:
    sim = SimulatedInstrument("x310", shots=Caver(15), shot_interval=0.25, retransmit=0.05)
    with PtyServer(sim) as pty:
        _connect(page, server, pty)
        page.click("#guided-start")
        page.wait_for_function("document.querySelector('#guided-next').textContent"
                               ".startsWith('Next:')")
        shot(page, "guided-start")
        # Halfway, read in one go (the page moves on with every shot): 20 shots or more, not
        # stopped yet, the bound with its 95% limit shown, and the mode pill on.
        page.wait_for_function("""() => {
            const rule = document.querySelector('#guided-stop-rule').textContent;
            return parseInt(rule) >= 20 && rule.includes('19 times in 20')
              && document.querySelector('#guided-next').textContent.startsWith('Next:')
              && document.querySelector('#mode-pill').textContent === 'on'; }""",
                               timeout=60_000, polling=50)
        shot(page, "guided-halfway")
        page.wait_for_selector("#guided-result .okmsg", timeout=90_000)
        # the session switched the mode off, and the page's mode event says so
        page.wait_for_function("document.querySelector('#mode-pill').textContent === 'off'")
        shot(page, "guided-stop")
        assert page.inner_text("#guided-next").startswith("Stop: enough")
        assert "uncertainty 0." in page.inner_text("#guided-result")
        assert "verdict good" in page.inner_text("#guided-result")
        assert "Calibration mode on." in page.inner_text("#event-log")
        # the sphere shows the 14 directions of the design, their filled rolls adding up to the
        # slots its title counts, inside its frame (the horizon, +-45 deg, the first heading)
        sphere = page.evaluate("""() => { const el = document.getElementById('guided-sphere');
            return {text: el.data[0].text, title: el.layout.title.text,
                    frame: el.data.slice(2).map((t) => t.name)}; }""")
        assert len(sphere["text"]) == 14
        assert sum(int(t.split("/")[0]) for t in sphere["text"]) == int(sphere["title"].split()[0])
        assert {"clino 0", "clino 45", "clino -45", "heading 0"} <= set(sphere["frame"])
        # each group in a table: its direction, rolls filled and spread under the running fit;
        # the complete ones are at least the 6 the stop rule needs
        rows = page.eval_on_selector_all(
            "#guided-group-table tr[data-group]",
            "rs => rs.map((r) => [...r.cells].map((c) => c.textContent))")
        done = [r for r in rows if r[5].startswith("complete")]
        assert len(done) >= 6 and all(r[3] == "4/4" and r[4].endswith("°") for r in done)
        assert all(0 < float(r[4].rstrip("°")) < 2 for r in done)
        assert page.inner_text("#guided-missing").startswith("Missing directions: ")
        page.on("dialog", lambda d: d.accept())
        page.click("#guided-write")
        end = time.monotonic() + 30
        while "written" not in page.inner_text("#guided-result") and time.monotonic() < end:
            time.sleep(0.1)
        assert "written" in page.inner_text("#guided-result")
    assert not sim.calibration_mode


def test_a_named_shot_is_deleted_from_its_problem(page: Any, server: WorkbenchServer) -> None:
    # The caver moves 5 deg at shot 22; the problem that names it has a button that deletes it
    # (recoverably), and the session goes on without it.
    from distoxcal.device.sim.caver import Mistake
    from distoxcal.store import Store

    caver = Caver(3, mistakes=[Mistake("moved", 22, 5.0)])
    # a shot every 0.4 s: the stop comes some 3 s after shot 22 is named, time enough for the
    # click on a busy machine (a delete once the session computes is refused)
    sim = SimulatedInstrument("x310", shots=caver, shot_interval=0.4, retransmit=0.05)
    with PtyServer(sim) as pty:
        _connect(page, server, pty)
        page.fill("#guided-form [name=new_name]", "moved")
        page.click("#guided-start")
        button = "#guided-problems button.guided-delete[data-shot='22']"
        page.wait_for_selector(button, timeout=60_000)
        shot(page, "guided-named")
        page.click(button)
        page.wait_for_function("""() => [...document.querySelectorAll(
            '#guided-group-table tr[data-group] td:nth-child(3)')].every(
            (c) => !c.textContent.split(', ').includes('22'))""", timeout=20_000)
        # and the session goes on to its stop rule (a Stop clicked here could come after it)
        page.wait_for_selector("#guided-result .okmsg", timeout=90_000)
    with Store(server.db_path) as st:
        table = st.shots("moved")
        deleted = [int(n) for n, k in zip(table.seq, table.shots.status, strict=True) if k]
    assert deleted == [22]


def test_a_reload_keeps_the_session_and_a_finished_one_can_still_be_written(
        page: Any, server: WorkbenchServer) -> None:
    # Reloaded mid-session, the panel shows the session where it is and follows it on; reloaded
    # after the end, it shows the summary and its plots, and Write works (it forgot them, and
    # Write answered "Compute first" while GET /api/device/guided still held the result).
    sim = SimulatedInstrument("x310", shots=Caver(16), shot_interval=0.25, retransmit=0.05)
    with PtyServer(sim) as pty:
        _connect(page, server, pty)
        page.fill("#guided-form [name=new_name]", "reloaded")
        page.click("#guided-start")
        page.wait_for_function("parseInt(document.querySelector('#guided-stop-rule')"
                               ".textContent) >= 18", timeout=60_000, polling=100)
        page.reload()
        page.wait_for_selector('main[data-ready="/instrument"]')
        page.wait_for_selector("#guided")
        # drawn from the server's session at once, then moving on with its events
        page.wait_for_function("parseInt(document.querySelector('#guided-stop-rule')"
                               ".textContent) >= 18", timeout=10_000, polling=100)
        page.wait_for_selector("#guided-result .okmsg", timeout=120_000)
        page.reload()
        page.wait_for_selector('main[data-ready="/instrument"]')
        page.wait_for_selector("#guided-result .okmsg", timeout=10_000)
        shot(page, "guided-reloaded-after-the-end")
        assert page.inner_text("#guided-result").startswith("Stopped (target)")
        assert page.inner_text("#guided-next").startswith("Stop: enough")
        curve = page.evaluate("""() => { const el = document.getElementById('guided-curve');
            return {n: el.data[0].x.length, range: el.layout.yaxis.range}; }""")
        assert curve["n"] > 10 and curve["range"][0] == 0 and curve["range"][1] <= 0.9
        page.on("dialog", lambda d: d.accept())
        page.click("#guided-write")
        end = time.monotonic() + 30
        while "written" not in page.inner_text("#guided-result") and time.monotonic() < end:
            time.sleep(0.1)
        assert "written" in page.inner_text("#guided-result"), page.inner_text("#guided-result")
    assert not sim.calibration_mode
