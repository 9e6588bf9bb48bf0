"""A simulated instrument changed since its calibration, connected from the workbench: the
change reaches the simulator, and a bad one is refused naming its field."""

from __future__ import annotations

from typing import Any

import httpx
import numpy as np
import pytest

from distoxcal.device.sim import simulated_truth
from distoxcal.sim_change import parse_change, realise
from distoxcal.web import WorkbenchServer

from .conftest import go


def test_connect_a_changed_simulated_instrument(client: httpx.Client,
                                                server: WorkbenchServer) -> None:
    r = client.post("/api/device/connect", json={"family": "x310", "transport": "simulated",
                                                 "change": "battery:1"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "change"]
    assert "hard-iron" in r.json()["detail"][0]["msg"]
    r = client.post("/api/device/connect", json={"family": "ble", "transport": "simulated",
                                                 "seed": 4, "change": "knock:0.5"})
    assert r.status_code == 200, r.text
    sim = server.app.state.workbench.device.session.simulator
    # the seed's instrument, knocked as the command line's simulator would be
    want = realise(parse_change("knock:0.5"), simulated_truth(4),
                   rng=np.random.default_rng([4, 25]))
    assert sim.change.to_dict() == want.to_dict() and sim.change_from == 0
    assert client.post("/api/device/disconnect").json() == {"connected": False}


def test_the_instrument_page_connects_a_changed_simulator(page: Any,
                                                          server: WorkbenchServer) -> None:
    go(page, server, "/instrument")
    page.select_option("#connect-form [name=family]", "x310")
    page.select_option("#connect-form [name=transport]", "serial")
    assert not page.is_visible("#connect-form [name=change]")  # the simulator's only
    page.select_option("#connect-form [name=transport]", "simulated")
    page.fill("#connect-form [name=change]", "battery:1")
    page.click("#connect-button")
    # refused next to its field, nothing connected
    page.wait_for_selector("#connect-form .field-error")
    assert "hard-iron" in page.text_content("#connect-form .field-error")
    assert page.locator("#connected").count() == 0
    page.fill("#connect-form [name=change]", "hard-iron:1")
    page.click("#connect-button")
    page.wait_for_selector("#connected")
    sim = server.app.state.workbench.device.session.simulator
    assert sim.change.kind == "hard-iron" and sim.change.size_deg == pytest.approx(1.0)
