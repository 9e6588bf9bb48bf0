"""Coverage, validation, checks and the report through the workbench (the package's tools)."""

from __future__ import annotations

import httpx
import pytest

from distoxcal.web import WorkbenchServer

from .conftest import DATA, dump, imported


def _computed(client: httpx.Client, path=DATA / "real/distox2-a.csv", **form: str) -> int:
    cal = imported(client, path, **form)
    r = client.post(f"/api/calibrations/{cal['id']}/compute", json={"algorithm": "linear"})
    assert r.status_code == 201, r.text
    return int(cal["id"])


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


def _checks_csv() -> bytes:
    """distox2-a's shots as raw check shots: each group of four (one direction, four rolls) a
    leg, none of them back."""
    import distoxcal

    s = distoxcal.load(DATA / "real/distox2-a.csv")
    lines = ["gx,gy,gz,mx,my,mz,leg,back"]
    for row, g in zip(s.raw.tolist(), s.groups.tolist(), strict=True):
        if g > 0:
            lines.append(",".join(map(str, row)) + f",L{g},0")
    return ("\n".join(lines) + "\n").encode()


def test_raw_checks_under_a_result_s_json_file(client: httpx.Client,
                                               server: WorkbenchServer) -> None:
    # as 'distoxcal check-raw FILE --calib result.json' does
    import distoxcal

    s = distoxcal.load(DATA / "real/distox2-a.csv")
    good = distoxcal.calibrate(s, algorithm="linear").to_json().encode()
    other = distoxcal.calibrate(distoxcal.load(DATA / "real/distox2-b.csv"),
                                algorithm="linear").to_json().encode()
    cid = _computed(client)
    before = dump(server.db_path)
    r = client.post("/api/checks/raw", files=[("file", ("c.csv", _checks_csv())),
                                              ("result_files", ("a.json", good)),
                                              ("result_files", ("b.json", other))],
                    data={"calibration_ids": str(cid)})
    assert r.status_code == 200, r.text
    ranking = r.json()["ranking"]
    assert {c["name"] for c in ranking} == {"a.json (file)", "b.json (file)",
                                            "distox2-a (X310-1), result 1"}
    # the shots' own calibration, stored or from its file, ranks above the other one
    assert ranking[-1]["name"] == "b.json (file)"
    only = client.post("/api/checks/raw", files=[("file", ("c.csv", _checks_csv())),
                                                 ("result_files", ("a.json", good))])
    assert only.status_code == 200 and [c["name"] for c in only.json()["ranking"]] == [
        "a.json (file)"]
    bad = client.post("/api/checks/raw", files=[("file", ("c.csv", _checks_csv())),
                                                ("result_files", ("x.json", b"{[")) ])
    assert bad.status_code == 422
    assert bad.json()["detail"][0]["loc"] == ["body", "result_files"]
    assert "x.json" in bad.json()["detail"][0]["msg"]
    none = client.post("/api/checks/raw", files={"file": ("c.csv", _checks_csv())})
    assert none.status_code == 422
    assert dump(server.db_path) == before


def test_a_result_shows_what_the_command_line_shows(client: httpx.Client) -> None:
    # ml: the uncertainty bound, the noise, and "outliers: none" as an empty list
    cal = imported(client, DATA / "real/distox2-a.csv")
    r = client.post(f"/api/calibrations/{cal['id']}/compute", json={"algorithm": "ml"})
    assert r.status_code == 201, r.text
    full = client.get(f"/api/results/{r.json()['result']['id']}").json()
    import distoxcal

    s = distoxcal.load(DATA / "real/distox2-a.csv")
    ml = next(x for x in full["sets"])
    want = distoxcal.calibrate(s, algorithm="ml", groups="file", crossval=False)
    assert ml["bound_rms_deg"] == pytest.approx(want.ml.bound_rms_deg, rel=1e-6)
    assert ml["sigma_g"] == pytest.approx(want.ml.sigma_g, rel=1e-6)
    assert ml["sigma_m"] == pytest.approx(want.ml.sigma_m, rel=1e-6)
    assert ml["outliers"] == list(want.ml.outliers or ())
    assert full["sensor_difference"] is None


def test_two_sensor_sets_show_their_direction_difference(client: httpx.Client) -> None:
    import distoxcal
    from distoxcal.validation import sensor_difference

    path = DATA / "synthetic/two-sensors/calib.csv"
    inst = client.post("/api/instruments", json={"name": "CW-1", "family": "cavway"}).json()
    with open(path, "rb") as f:
        r = client.post("/api/import", files={"file": ("calib.csv", f)},
                        data={"instrument_id": str(inst["id"])})
    assert r.status_code == 201, r.text
    cid = r.json()["calibration"]["id"]
    r = client.post(f"/api/calibrations/{cid}/compute", json={"algorithm": "linear"})
    assert r.status_code == 201, r.text
    full = client.get(f"/api/results/{r.json()['result']['id']}").json()
    assert len(full["sets"]) == 2
    s = distoxcal.load(path)
    one = distoxcal.calibrate(s, algorithm="linear", groups="file", sensor_set=1,
                              crossval=False)
    two = distoxcal.calibrate(s, algorithm="linear", groups="file", sensor_set=2,
                              crossval=False)
    want = sensor_difference(s, one, two)
    got = full["sensor_difference"]
    assert got["mean_deg"] == pytest.approx(want["mean_deg"], rel=1e-6)
    assert got["max_deg"] == pytest.approx(want["max_deg"], rel=1e-6)
