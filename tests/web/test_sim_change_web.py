"""A simulated instrument changed since its calibration, connected from the workbench: the
change reaches the simulator, and a bad one is refused naming its field."""

from __future__ import annotations

import httpx

from distoxcal.device.sim import simulated_truth
from distoxcal.sim_change import parse_change, realise
from distoxcal.web import WorkbenchServer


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
    want = realise(parse_change("knock:0.5"), simulated_truth(4), rng=4)
    assert sim.change.to_dict() == want.to_dict() and sim.change_from == 0
    assert client.post("/api/device/disconnect").json() == {"connected": False}
