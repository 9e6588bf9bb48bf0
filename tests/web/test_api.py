"""The JSON API: what the pages do, through the same requests; bad input changes nothing."""

from __future__ import annotations

import json
import re
import typing
from pathlib import Path

import httpx
import pytest

from distoxcal.cli.main import main as cli
from distoxcal.io import FORMATS
from distoxcal.web import WorkbenchServer
from distoxcal.web.routes_store import Format

from .conftest import DATA, ONE_SET, dump, imported

README = Path(__file__).parents[2] / "README.md"


def test_import_compute_and_the_figures(client: httpx.Client) -> None:
    inst = client.post("/api/instruments", json={"name": "X310-1", "family": "X310",
                                                 "firmware": "2.5"}).json()
    cal = imported(client, instrument_id=str(inst["id"]))
    assert (cal["name"], cal["shots"], cal["instrument"]) == ("distox2-a", 56, "X310-1")
    r = client.post(f"/api/calibrations/{cal['id']}/compute",
                    json={"algorithm": "linear", "groups": "file"})
    assert r.status_code == 201, r.text
    res = r.json()["result"]
    assert res["iterations"] == 37 and res["converged"] is True
    full = client.get(f"/api/results/{res['id']}").json()
    assert full["histogram"]["shots"] == 56 and sum(full["histogram"]["counts"]) == 56
    assert full["groups"][0]["seqs"] == [1, 2, 3, 4]
    assert len(full["plot_shots"]) == 56
    assert set(full["diagnostics"]) >= {"g_abs", "m_abs", "gm_angle_deg", "seqs"}
    # beyond.md 2: Heeb linear on distox2-a, in-sample 0.478 and leave-one-group-out 0.552
    cv = client.get(f"/api/results/{res['id']}/crossval").json()
    assert cv["reproduced"] is True
    s = cv["sets"][0]
    assert s["in_sample"]["rms_deg"] == pytest.approx(0.478, abs=0.002)
    assert s["crossval"]["rms_deg"] == pytest.approx(0.552, abs=0.002)
    assert s["crossval"]["max_deg"] == pytest.approx(1.174, abs=0.002)


def test_delete_recompute_undelete(client: httpx.Client) -> None:
    cal = imported(client)
    cid = cal["id"]
    first = client.post(f"/api/calibrations/{cid}/compute", json={"groups": "four",
                                                                   "algorithm": "linear"})
    before = client.get(f"/api/calibrations/{cid}/shots").json()["shots"]
    assert client.post(f"/api/calibrations/{cid}/shots/delete",
                       json={"seqs": [4]}).json() == {"changed": 1}
    second = client.post(f"/api/calibrations/{cid}/compute",
                         json={"groups": "four", "algorithm": "linear"}).json()["result"]
    assert second["delta_deg"] != first.json()["result"]["delta_deg"]
    rows = client.get(f"/api/calibrations/{cid}/shots").json()["shots"]
    assert rows[3]["status"] == 1 and rows[3]["data_colour"] == "deleted"
    assert client.post(f"/api/calibrations/{cid}/shots/undelete",
                       json={"seqs": [4]}).json() == {"changed": 1}
    after = client.get(f"/api/calibrations/{cid}/shots").json()["shots"]
    assert [(r["seq"], r["raw"], r["group"], r["status"]) for r in after] == \
        [(r["seq"], r["raw"], r["group"], r["status"]) for r in before]
    history = client.get(f"/api/calibrations/{cid}/results").json()["results"]
    assert [h["id"] for h in history] == [first.json()["result"]["id"], second["id"]]


def test_row_colours_follow_topodroid(client: httpx.Client) -> None:
    cid = imported(client)["id"]
    client.post(f"/api/calibrations/{cid}/compute", json={"algorithm": "linear"})
    client.patch(f"/api/calibrations/{cid}/shots/1", json={"group": 0})
    client.post(f"/api/calibrations/{cid}/shots/delete", json={"seqs": [9]})
    rows = {r["seq"]: r for r in client.get(f"/api/calibrations/{cid}/shots",
                                            params={"min_error": 0.8}).json()["shots"]}
    assert rows[1]["group_colour"] == "none"          # group 0: light gray
    assert rows[2]["group_colour"] == "odd"           # group 1: light blue
    assert rows[5]["group_colour"] == "even"          # group 2: light pink
    assert rows[9]["data_colour"] == "deleted"
    assert rows[4]["data_colour"] == "error"          # 1.05 degrees
    assert rows[4]["found"] and not rows[3]["found"]  # the search of 8.1


def test_edit_a_group_then_regroup_from_that_shot(client: httpx.Client) -> None:
    cid = imported(client)["id"]
    r = client.patch(f"/api/calibrations/{cid}/shots/5", json={"group": 7, "regroup": "four"})
    assert r.status_code == 200, r.text
    groups = [s["group"] for s in client.get(f"/api/calibrations/{cid}/shots").json()["shots"]]
    assert groups[:12] == [1, 1, 1, 1, 7, 7, 7, 7, 8, 8, 8, 8]
    r = client.post(f"/api/calibrations/{cid}/regroup", json={"policy": "reset"})
    assert r.json()["changed"] == 56
    client.post(f"/api/calibrations/{cid}/regroup", json={"policy": "angle", "tolerance": 40})
    groups = [s["group"] for s in client.get(f"/api/calibrations/{cid}/shots").json()["shots"]]
    assert max(groups) == 14


def test_export_gives_back_the_file_and_the_command_lines_export(
        client: httpx.Client, server: WorkbenchServer, tmp_path: Path) -> None:
    cal = imported(client)
    r = client.get(f"/api/calibrations/{cal['id']}/export", params={"format": "csv"})
    assert r.status_code == 200
    assert r.content == ONE_SET.read_bytes()
    assert 'filename="distox2-a.csv"' in r.headers["content-disposition"]
    client.post(f"/api/calibrations/{cal['id']}/compute", json={"algorithm": "linear"})
    ui = client.get(f"/api/calibrations/{cal['id']}/export",
                    params={"format": "topodroid-csv"}).content
    out = tmp_path / "cli.csv"
    assert cli(["--db", server.db_path, "calib", "export", "distox2-a", str(out)]) == 0
    assert ui == out.read_bytes()


def test_the_command_line_and_the_workbench_share_the_store(
        client: httpx.Client, server: WorkbenchServer) -> None:
    assert cli(["--db", server.db_path, "instrument", "add", "from-cli", "--family", "A3"]) == 0
    names = [i["name"] for i in client.get("/api/instruments").json()["instruments"]]
    assert names == ["from-cli"]


def test_a_topodroid_database_imports_every_calibration(client: httpx.Client) -> None:
    r = client.post("/api/import", files={"file": ("device10.sqlite", (
        DATA / "formats/topodroid-device10.sqlite").read_bytes())})
    assert r.status_code == 201, r.text
    assert r.json()["calibrations"]
    again = client.post("/api/import", files={"file": ("device10.sqlite", (
        DATA / "formats/topodroid-device10.sqlite").read_bytes())})
    # the page's words, not the command line's flag
    assert again.status_code == 409, again.text
    assert again.json()["field"] == "skip_existing"
    assert "--skip-existing" not in again.text and "skip what is in the store" in again.text
    skipped = client.post("/api/import", data={"skip_existing": "true"}, files={
        "file": ("device10.sqlite", (DATA / "formats/topodroid-device10.sqlite").read_bytes())})
    assert skipped.status_code == 201, skipped.text
    assert skipped.json()["calibrations"] == []
    assert all("in the store already" in w for w in skipped.json()["warnings"])


def test_an_upload_s_file_name_with_nul_names_no_calibration_with_nul(
        client: httpx.Client) -> None:
    # made by hand: httpx would escape the NUL, as browsers do; a script need not
    body = (b'--b\r\nContent-Disposition: form-data; name="instrument"\r\n\r\nX310-1\r\n'
            b'--b\r\nContent-Disposition: form-data; name="file"; filename="jan\x00uary\x07.csv"'
            b"\r\nContent-Type: text/csv\r\n\r\n" + ONE_SET.read_bytes() + b"\r\n--b--\r\n")
    r = client.post("/api/import", content=body,
                    headers={"Content-Type": "multipart/form-data; boundary=b"})
    assert r.status_code == 201, r.text
    assert r.json()["calibration"]["name"] == "january"
    names = [c["name"] for c in client.get("/api/calibrations").json()["calibrations"]]
    assert names == ["january"]


def test_the_families_come_from_the_registry(client: httpx.Client) -> None:
    from distoxcal.instruments import FAMILIES

    got = client.get("/api/families").json()["families"]
    assert [f["key"] for f in got] == list(FAMILIES)
    x310 = next(f for f in got if f["key"] == "x310")
    assert x310["title"] == FAMILIES["x310"].title and "X310" in x310["aliases"]
    assert x310["nonlinear_since"] == str(FAMILIES["x310"].nonlinear_since)
    assert next(f for f in got if f["key"] == "cavway")["sensor_sets"] == 2


def test_an_import_makes_an_instrument_only_when_it_is_named(client: httpx.Client) -> None:
    # issue 26 item 7: the file's device address made an instrument nobody asked for
    path = DATA / "formats" / "topodroid-export.csv"
    with open(path, "rb") as f:
        r = client.post("/api/import", files={"file": (path.name, f)})
    assert r.status_code == 422 and "not in the store" in r.text, r.text
    assert r.json()["detail"][0]["loc"] == ["body", "instrument_id"]
    assert client.get("/api/instruments").json()["instruments"] == []
    cal = imported(client, path, instrument="club")
    assert cal["instrument"] == "club"


def test_the_grouping_policies_come_from_the_api(client: httpx.Client) -> None:
    # issue 22: the policies were listed in five places, and the page's compute form lacked
    # angle; now one list (distoxcal.grouping) that the page reads from this endpoint
    from distoxcal.calibrate import POLICIES
    from distoxcal.grouping import DEFAULT_TOLERANCE

    got = client.get("/api/policies").json()["policies"]
    assert [p["name"] for p in got] == list(POLICIES) == ["file", "four", "first16", "angle"]
    assert {p["name"]: p["tolerance"] for p in got}["angle"] == DEFAULT_TOLERANCE == 40.0
    # the page's scripts list no policy and no tolerance of their own
    import distoxcal.web

    static = Path(distoxcal.web.__file__).parent / "static"
    for js in static.glob("*.js"):
        text = js.read_text()
        assert '"first16"' not in text and '"by angle"' not in text, js.name
        assert '"tolerance (°)", "40"' not in text, js.name


@pytest.mark.parametrize("body", [
    '{"name": "\\ud800"}', '{"name": "n", "family": "X310", "firmware": NaN}',
    '{"name": "n", "firmware": Infinity}', '{"name": 1e400}', '{"\\ud800": 1}'])
def test_what_json_cannot_carry_is_refused_in_json(client: httpx.Client, body: str) -> None:
    # the 422 once could not be written, and answered 500 (web-500.sh)
    r = client.post("/api/instruments", content=body.encode(),
                    headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][0] == "body"


@pytest.mark.parametrize(("url", "body"), [
    ("/api/calibrations/{cid}/compute", '{"eps": Infinity}'),
    ("/api/calibrations/{cid}/compute", '{"eps": NaN}'),
    ("/api/calibrations/{cid}/compute", '{"max_iterations": 1e400}'),
    ("/api/calibrations/{cid}/shots/1", '{"group": 1, "regroup": "angle", "tolerance": Infinity}'),
])
def test_non_finite_numbers_are_refused_in_json(client: httpx.Client, url: str,
                                                body: str) -> None:
    cid = imported(client)["id"]
    method = "PATCH" if "/shots/" in url else "POST"
    r = client.request(method, url.format(cid=cid), content=body.encode(),
                       headers={"Content-Type": "application/json"})
    assert r.status_code == 422, r.text
    assert r.json()["detail"][0]["loc"][0] == "body"


def test_every_refusal_takes_its_status_from_the_error_class() -> None:
    # one taxonomy: the status comes from the class's http_status, nothing else
    from distoxcal.errors import DistoxcalError, OptionError
    from distoxcal.store import DuplicateNameError, NotFoundError
    from distoxcal.web.errors import ApiError, _status

    assert issubclass(ApiError, DistoxcalError)
    assert _status(ApiError(409, "taken")) == 409
    for cls, e in ((NotFoundError, NotFoundError("calibration", "x")),
                   (DuplicateNameError, DuplicateNameError("instrument", "x")),
                   (OptionError, OptionError("eps", -1, "a positive number"))):
        assert _status(e) == cls.http_status


BAD = [
    ("post", "/api/instruments", {"name": ""}, "name"),
    ("post", "/api/instruments", {"name": "a", "family": "Leica"}, "family"),
    ("post", "/api/instruments", {"name": "X310-1"}, "name"),  # taken, ignoring case: 409
    ("post", "/api/calibrations", {"name": "c", "instrument_id": 1, "eps": "abc"}, "eps"),
    ("post", "/api/calibrations", {"name": "c", "instrument_id": 1, "max_iterations": 0},
     "max_iterations"),
    ("post", "/api/calibrations", {"name": "distox2-a", "instrument_id": 1}, "name"),
    ("post", "/api/calibrations", {"name": "c", "instrument_id": 99}, None),
    ("patch", "/api/calibrations/{cid}", {"name": "  "}, "name"),
    ("patch", "/api/calibrations/{cid}/shots/3", {"group": "x"}, "group"),
    ("patch", "/api/calibrations/{cid}/shots/3", {"group": 2.5}, "group"),
    ("patch", "/api/calibrations/{cid}/shots/999", {"group": 2}, None),
    ("post", "/api/calibrations/{cid}/compute", {"eps": "-1"}, "eps"),
    ("post", "/api/calibrations/{cid}/compute", {"algorithm": "magic"}, "algorithm"),
    ("post", "/api/calibrations/{cid}/compute", {"max_iterations": "ten"}, "max_iterations"),
    ("post", "/api/calibrations/{cid}/regroup", {"policy": "angle", "tolerance": 200},
     "tolerance"),
    ("post", "/api/calibrations/{cid}/shots/delete", {"seqs": [1, 999]}, None),
]


@pytest.mark.parametrize(("method", "url", "body", "field"), BAD)
def test_bad_input_names_its_field_and_stores_nothing(
        client: httpx.Client, server: WorkbenchServer, method: str, url: str,
        body: dict[str, typing.Any], field: str | None) -> None:
    client.post("/api/instruments", json={"name": "X310-1", "family": "X310"})
    cid = imported(client, instrument_id="1")["id"]
    before = dump(server.db_path)
    r = client.request(method.upper(), url.format(cid=cid), json=body)
    assert 400 <= r.status_code < 500, r.text
    detail = r.json()["detail"]
    if field is not None:
        fields = [d["loc"][-1] for d in detail] if isinstance(detail, list) \
            else [r.json()["field"]]
        assert field in fields, detail
    assert dump(server.db_path) == before


def test_a_bad_file_names_file_line_and_field(client: httpx.Client,
                                              server: WorkbenchServer) -> None:
    before = dump(server.db_path)
    r = client.post("/api/import", files={"file": (
        "bad.csv", b"gx,gy,gz,mx,my,mz,group\n1,2,3,4,5,6,1\n1,2,x,4,5,6,1\n")})
    assert r.status_code == 422
    d = r.json()["detail"][0]
    assert d["loc"] == ["body", "file"]
    assert d["msg"] == "bad.csv:3: field gz: expected an integer, got 'x'"
    r = client.post("/api/import", files={"file": ("x.bin", bytes(range(256)))})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "file"]
    assert dump(server.db_path) == before


def test_the_formats_of_the_api_are_those_of_io() -> None:
    assert list(typing.get_args(Format)) == list(FORMATS)


def test_every_path_of_the_api_is_in_the_readme(client: httpx.Client) -> None:
    paths = client.get("/openapi.json").json()["paths"]
    text = README.read_text()
    section = text[text.index("## The workbench"):]
    for path, ops in paths.items():
        for method in ops:
            shown = re.sub(r"\{[a-z_]+\}", "ID", path)
            assert f"{method.upper()} {shown}" in section, f"{method.upper()} {path}"


def test_a_computation_s_warnings_are_the_result_s_as_the_command_line_prints_them(
        client: httpx.Client, server: WorkbenchServer,
        capsys: pytest.CaptureFixture[str]) -> None:
    cal = imported(client)
    r = client.post(f"/api/calibrations/{cal['id']}/compute",
                    json={"algorithm": "linear", "eps": 1e-9})
    assert r.status_code == 201, r.text
    web = r.json()["warnings"]
    assert web == ["eps=1e-09 is below 1e-06: raised to 1e-06"]
    # the stored result carries them as data, and the result page's sets show them
    full = client.get(f"/api/results/{r.json()['result']['id']}").json()
    assert full["sets"][0]["warnings"] == web
    capsys.readouterr()
    assert cli(["--db", server.db_path, "calib", "compute", "distox2-a", "--algorithm",
                "linear", "--eps", "1e-9"]) == 0
    printed = [ln.removeprefix("warning: ") for ln in capsys.readouterr().err.splitlines()
               if ln.startswith("warning: ")]
    assert printed == web


@pytest.mark.parametrize(("fmt", "suffix"), [("topolinux", ".txt"), ("sexytopo", ".json"),
                                             ("sap5-cal", ".cal"), ("csv", ".csv")])
def test_an_export_is_named_with_its_format_s_suffix_whatever_the_name(
        client: httpx.Client, fmt: str, suffix: str) -> None:
    cal = imported(client, name="Ωmega März")
    r = client.get(f"/api/calibrations/{cal['id']}/export", params={"format": fmt})
    assert r.status_code == 200, r.text  # was a 500: a header is Latin-1
    cd = r.headers["content-disposition"]
    assert f'filename="_mega_M_rz{suffix}"' in cd
    assert f"filename*=UTF-8''%CE%A9mega%20M%C3%A4rz{suffix}" in cd
    formats = {f["name"]: f for f in client.get("/api/formats").json()["formats"]}
    assert formats[fmt]["suffixes"][0] == suffix and formats[fmt]["writes"] is True
    assert formats["sap5-npz"]["writes"] is False  # read only: the pages offer no export


def test_an_instrument_s_axis_maps_and_a_calibration_s_site(
        client: httpx.Client, server: WorkbenchServer,
        capsys: pytest.CaptureFixture[str]) -> None:
    r = client.post("/api/instruments", json={"name": "pony", "family": "other",
                                             "axes": "gx, -gy, gz, mx, my, mz"})
    assert r.status_code == 201, r.text
    iid = r.json()["id"]
    assert (r.json()["axes"], r.json()["axes2"]) == ("gx,-gy,gz,mx,my,mz", None)
    r = client.patch(f"/api/instruments/{iid}", json={"axes2": "gy,gx,gz,mx,my,mz"})
    assert (r.json()["axes"], r.json()["axes2"]) == ("gx,-gy,gz,mx,my,mz", "gy,gx,gz,mx,my,mz")
    # the same object as the command line's
    capsys.readouterr()
    assert cli(["--db", server.db_path, "instrument", "show", "pony", "--json"]) == 0
    shown = json.loads(capsys.readouterr().out)
    assert (shown["axes"], shown["axes2"]) == ("gx,-gy,gz,mx,my,mz", "gy,gx,gz,mx,my,mz")
    # a bad map is refused, naming the field, and changes nothing
    before = dump(server.db_path)
    r = client.patch(f"/api/instruments/{iid}", json={"axes": "gx,gy,mz,mx,my,gz"})
    # bad input is 422 with the field in loc, as the README says (it was 400: issue 21, 11)
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "axes"], r.text
    assert dump(server.db_path) == before
    # "" removes a map
    r = client.patch(f"/api/instruments/{iid}", json={"axes2": ""})
    assert (r.json()["axes"], r.json()["axes2"]) == ("gx,-gy,gz,mx,my,mz", None)
    # the map applies when computing: the result says it
    cal = imported(client, instrument_id=str(iid))
    res = client.post(f"/api/calibrations/{cal['id']}/compute",
                      json={"algorithm": "linear"}).json()["result"]
    full = client.get(f"/api/results/{res['id']}").json()
    assert full["sets"][0]["settings"]["axes"] == "gx,-gy,gz,mx,my,mz"

    # a calibration's site, as calib set --site
    r = client.patch(f"/api/calibrations/{cal['id']}", json={"site": "47.5, 13.6, 1600"})
    assert r.status_code == 200 and r.json()["site"] == "47.5,13.6,1600", r.text
    assert client.get(f"/api/calibrations/{cal['id']}").json()["site"] == "47.5,13.6,1600"
    before = dump(server.db_path)
    r = client.patch(f"/api/calibrations/{cal['id']}", json={"site": "95,13"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "site"], r.text
    assert dump(server.db_path) == before
    r = client.patch(f"/api/calibrations/{cal['id']}", json={"site": ""})
    assert r.json()["site"] is None


def test_the_compute_form_s_axis_map_is_calibrate_s_axes(client: httpx.Client) -> None:
    # issue 26, 5: the mirrored verdict says "compute it again with --axes", so the web can
    import distoxcal

    cid = imported(client)["id"]
    mirrored = "gx,gy,gz,mx,-my,mz"
    r = client.post(f"/api/calibrations/{cid}/compute",
                    json={"algorithm": "linear", "axes": mirrored})
    assert r.status_code == 201, r.text
    want = distoxcal.calibrate(distoxcal.load(ONE_SET), algorithm="linear", axes=mirrored)
    got = r.json()["result"]["delta_deg"]
    assert got == pytest.approx(want.figures.delta_deg, abs=1e-9)
    plain = client.post(f"/api/calibrations/{cid}/compute", json={"algorithm": "linear"})
    assert plain.json()["result"]["delta_deg"] != pytest.approx(got, abs=1e-3)
    before = client.get(f"/api/calibrations/{cid}/results").json()
    r = client.post(f"/api/calibrations/{cid}/compute", json={"axes": "gx,gy"})
    assert r.status_code == 422 and r.json()["detail"][0]["loc"] == ["body", "axes"]
    assert client.get(f"/api/calibrations/{cid}/results").json() == before


def test_the_favicon_is_served(client: httpx.Client) -> None:
    # issue 26, 5: a browser asks /favicon.ico of every page without an icon, the report's too,
    # without the token: a 404 was a console error
    for path in ("/favicon.ico", "/static/favicon.svg"):
        r = httpx.get(str(client.base_url) + path)
        assert r.status_code == 200 and r.headers["content-type"].startswith("image/svg+xml")
        assert r.text.startswith("<svg")
