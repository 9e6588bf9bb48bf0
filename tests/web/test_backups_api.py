"""An instrument's coefficient backups in the workbench's API (issue 26 item 8), and a delete
that would drop them refused without ``force`` (issue 21 item 3)."""

from __future__ import annotations

import httpx

from distoxcal.store import Store
from distoxcal.web import WorkbenchServer


def test_the_instrument_shows_its_backups_and_a_delete_names_them(
        client: httpx.Client, server: WorkbenchServer) -> None:
    with Store(server.db_path) as st:
        inst = st.add_instrument("cave", family="x310")
        b = st.add_backup("cave", bytes(range(52)), origin="read from /dev/rfcomm0",
                          read_at="2026-12-20T10:00:00+00:00")
    got = client.get(f"/api/instruments/{inst.id}").json()
    assert [(x["id"], x["coeff_hex"]) for x in got["backup_list"]] == [(b.id, b.coeff_hex)]
    assert got["backups"] == 1 and got["unfinished_writes"] == []
    r = client.delete(f"/api/instruments/{inst.id}")
    assert r.status_code == 409 and "backup 1" in r.json()["detail"], r.text
    r = client.delete(f"/api/instruments/{inst.id}", params={"force": True})
    assert r.status_code == 200 and r.json()["backups"] == 1, r.text
