"""Coverage, validation, checks and the report through the workbench (the package's tools)."""

from __future__ import annotations

import httpx

from distoxcal.web import WorkbenchServer

from .conftest import DATA, dump, imported


def _computed(client: httpx.Client, path=DATA / "real/distox2-a.csv", **form: str) -> int:
    cal = imported(client, path, **form)
    r = client.post(f"/api/calibrations/{cal['id']}/compute", json={"algorithm": "linear"})
    assert r.status_code == 201, r.text
    return int(cal["id"])


def test_this_build_has_every_tool(client: httpx.Client) -> None:
    assert client.get("/api/quality").json()["missing"] == []


def test_coverage_with_the_result(client: httpx.Client) -> None:
    cid = _computed(client)
    rid = client.get(f"/api/calibrations/{cid}/results").json()["results"][0]["id"]
    cov = client.get(f"/api/results/{rid}").json()["coverage"]
    assert cov["available"] is True
    assert round(cov["raw_percent"], 1) == 98.4 and cov["warning"] is None
    assert [d["kind"] for d in cov["discs"]] == ["raw", "calibrated"]
    assert len(cov["discs"][0]["upper"]) == 121


def test_validate_two_calibrations(client: httpx.Client) -> None:
    a = _computed(client)
    b = _computed(client, DATA / "real/distox2-b.csv", instrument_id="1")
    r = client.get("/api/validate", params={"a": a, "b": b})
    assert r.status_code == 200, r.text
    v = r.json()["validation"]
    assert v["available"] is True
    assert 0 < v["difference"]["mean_deg"] < 2 and len(v["b_on_a"]["values_deg"]) > 40
    empty = client.post("/api/calibrations", json={"name": "none", "instrument_id": 1}).json()
    r = client.get("/api/validate", params={"a": a, "b": empty["id"]})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["query", "b"]


def test_checks_of_survey_and_raw_shots(client: httpx.Client, server: WorkbenchServer) -> None:
    cid = _computed(client)
    bad = (DATA / "checks/survey-bad.csv").read_bytes()
    r = client.post("/api/checks/survey", files={"file": ("survey-bad.csv", bad)})
    assert r.status_code == 200, r.text
    assert r.json()["flagged"]
    good = (DATA / "checks/survey-good.csv").read_bytes()
    r = client.post("/api/checks/survey", files={"file": ("survey-good.csv", good)})
    assert r.json()["flagged"] == []
    before = dump(server.db_path)
    r = client.post("/api/checks/survey", files={"file": ("x.csv", b"from,to\nA\n")})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "file"]
    r = client.post("/api/checks/raw", files={"file": ("c.csv", bytes(range(200)))},
                    data={"calibration_ids": str(cid)})
    assert r.status_code == 422
    assert dump(server.db_path) == before


def test_the_report(client: httpx.Client) -> None:
    cid = _computed(client)
    r = client.get(f"/api/calibrations/{cid}/report")
    assert r.status_code == 200, r.text
    assert r.headers["content-type"].startswith("text/html")
    assert "distox2-a" in r.text and "<img" in r.text
