"""The workbench's calibration list marks a calibration written to the instrument and then
failed by its checks (issue 25, item 5), at laptop and phone size."""

from __future__ import annotations

from typing import Any

import distoxcal
from distoxcal.device.sim import SimulatedInstrument
from distoxcal.store import Store
from distoxcal.web import WorkbenchServer
from distoxcal.workflow import compute

from ..workflow.test_history import judged, write_latest
from .conftest import DATA, go, shot


def test_the_list_marks_a_written_calibration_its_checks_failed(page: Any,
                                                                server: WorkbenchServer) -> None:
    with Store(server.db_path) as st:
        st.add_instrument("cave", family="ble")
        for name, f in (("jan", "distox2-a"), ("feb", "distox2-b"), ("mar", "distox2-b")):
            st.import_shots(distoxcal.load(DATA / f"real/{f}.csv"), name=name, instrument="cave")
            compute(st, name, groups="four", algorithm="linear")
        sim = SimulatedInstrument("ble", serial=4321, ble_name="DistoX-4321")
        write_latest(st, "jan", sim)
        judged(st, "fail", "magnetometer", "roll-spread")
        write_latest(st, "feb", sim)
        judged(st, "pass")
        ids = {c.name: c.id for c in st.calibrations()}
    for size in ({"width": 1400, "height": 1000}, {"width": 390, "height": 844}):
        page.set_viewport_size(size)
        go(page, server, "/")

        def mark(name: str) -> str | None:
            m = page.query_selector(f'#calibrations tr[data-id="{ids[name]}"] [data-k="checks"]')
            return None if m is None else str(m.text_content())

        assert mark("jan") == "failed its checks"
        assert mark("feb") == "written" and mark("mar") is None
        assert page.is_visible(f'#calibrations tr[data-id="{ids["jan"]}"] [data-k="checks"]')
        shot(page, f"history-marks-{size['width']}")
