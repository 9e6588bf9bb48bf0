"""The caver's whole workflow, once through the command line and once through the web API, on the
simulated instrument (``distoxcal device simulate``), and the two front ends showing the same
objects.

The steps: add an instrument; download 56 shots in calibration mode; delete a shot and undelete
it; renumber the groups; compute with two algorithms and list both stored results; coverage;
write the coefficients with a backup, then write them again (the instrument must still hold the
computed block); report, cross-validate, and validate the calibration against a second one
(``distox2-b.csv`` imported). For every instrument, calibration, shot table and result, the
command line's ``--json`` and the web API's answer carry the same object (the event stream and the
HTML report are exempt).
"""

from __future__ import annotations

import contextlib
import json
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest

from distoxcal.cli.main import main
from distoxcal.store import Store
from distoxcal.web import WorkbenchServer

from ..conftest import DATA, Child

SECOND = DATA / "real/distox2-b.csv"
PATIENCE = 180.0  # seconds: the machine may be busy with other work
SEED = 7


_STEP = [""]


def _step(name: str) -> None:
    """Name the step under way, for the failure message."""
    _STEP[0] = name


class Simulator(Child):
    """``distoxcal device simulate --family x310`` in a child process, on a pseudo-terminal."""

    def __init__(self, where: Path) -> None:
        self.path = where / "pty"
        super().__init__("device", "simulate", "--family", "x310", "--seed", str(SEED),
                         "--path", str(self.path), "--for", "1800", patience=PATIENCE)
        first = self.next_line()
        if first is None or first.strip() != str(self.path):
            self.close()
            pytest.fail(f"device simulate did not start: {first!r} {''.join(self.err)}")

    def close(self) -> None:
        # killed if it will not stop: a simulator that outlives its test fails no workflow step
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.stop(timeout=30)


@pytest.fixture
def simulator(tmp_path: Path) -> Iterator[Any]:
    made: list[Simulator] = []

    def make(name: str) -> Simulator:
        where = tmp_path / f"sim-{name}"
        where.mkdir()
        made.append(Simulator(where))
        return made[-1]

    try:
        yield make
    finally:
        for s in made:
            s.close()


class Cli:
    """The command line in this process, on one database: ``--json`` answers parsed."""

    def __init__(self, db: Path, capsys: pytest.CaptureFixture[str]) -> None:
        self.db = db
        self.capsys = capsys

    def run(self, *args: str, code: int = 0) -> str:
        self.capsys.readouterr()
        got = main(["--db", str(self.db), *args])
        out, err = self.capsys.readouterr()
        assert got == code, f"distoxcal {' '.join(args)}: exit {got}\n{out}\n{err}"
        return out

    def json(self, *args: str, code: int = 0) -> Any:
        return json.loads(self.run(*args, "--json", code=code))


def _same(api: Any, cli: Any, what: str) -> None:
    """The API's answer carries the command line's object: every key, the same value."""
    if isinstance(cli, dict):
        assert isinstance(api, dict), f"{what}: {api!r}"
        missing = [k for k in cli if k not in api]
        assert not missing, f"{what}: the API lacks {missing}"
        for k in cli:
            _same(api[k], cli[k], f"{what}.{k}")
    elif isinstance(cli, list):
        assert isinstance(api, list) and len(api) == len(cli), f"{what}: {api!r} != {cli!r}"
        for i, (a, c) in enumerate(zip(api, cli, strict=True)):
            _same(a, c, f"{what}[{i}]")
    else:
        assert api == cli, f"{what}: API {api!r}, command line {cli!r}"


def _objects_agree(cli: Cli, web: httpx.Client, instrument: str, names: list[str]) -> None:
    """Every instrument, calibration, shot table and result of the store, both ways."""
    for inst in web.get("/api/instruments").json()["instruments"]:
        _same(web.get(f"/api/instruments/{inst['id']}").json(),
              cli.json("instrument", "show", inst["name"]), f"instrument {inst['name']}")
    _same(web.get("/api/instruments").json()["instruments"],
          cli.json("instrument", "list")["instruments"], "instrument list")
    _same(web.get("/api/calibrations").json()["calibrations"],
          cli.json("calib", "list")["calibrations"], "calibration list")
    cals = {c["name"]: c for c in web.get("/api/calibrations").json()["calibrations"]}
    assert sorted(cals) == sorted(names)
    compared = 0
    for name in names:
        cid = cals[name]["id"]
        shown = cli.json("calib", "show", name, "--instrument", instrument)
        result = shown.pop("result")
        shown.pop("coeff_hex")
        _same(web.get(f"/api/calibrations/{cid}").json(), shown, f"calibration {name}")
        _same(web.get(f"/api/calibrations/{cid}/shots").json()["shots"],
              cli.json("shot", "list", name, "--instrument", instrument)["shots"],
              f"shot table {name}")
        listed = web.get(f"/api/calibrations/{cid}/results").json()["results"]
        _same(listed, cli.json("calib", "results", name, "--instrument", instrument)["results"],
              f"results of {name}")
        assert listed, f"no result of {name}"
        for r in listed:
            one = cli.json("calib", "show", name, "--instrument", instrument, "--result",
                           str(r["id"]))["result"]
            assert one["sets"] and one["coeff_hex"], one
            _same(web.get(f"/api/results/{r['id']}").json(), one, f"result {r['id']}")
            compared += 1
        assert result is not None and result["id"] == listed[-1]["id"]
        _same(web.get(f"/api/results/{result['id']}").json(), result, f"latest of {name}")
    assert compared == 3  # jan's two results and feb's one


def _block_on_instrument_cli(cli: Cli, port: Path) -> str:
    read = cli.json("device", "read-coeff", "--port", str(port), "--family", "x310")
    hexa: str = read["coeff_hex"]
    return hexa


def _through_the_command_line(tmp_path: Path, simulator: Any,
                              capsys: pytest.CaptureFixture[str]) -> list[str]:
    sim = simulator("cli")
    cli = Cli(tmp_path / "cli.sqlite", capsys)

    _step("add an instrument; download 56 shots in calibration mode")
    inst = cli.json("instrument", "add", "X310-1", "--family", "x310", "--firmware", "2.5")
    assert (inst["name"], inst["family"]) == ("X310-1", "x310")
    cli.json("device", "download", "--calib", "jan", "--instrument", "X310-1", "--port",
             str(sim.path), "--count", "56", "--mode")
    shots = cli.json("shot", "list", "jan")["shots"]
    assert [s["seq"] for s in shots] == list(range(1, 57))

    _step("delete a shot and undelete it")
    cli.json("shot", "delete", "jan", "5")
    assert next(s for s in cli.json("shot", "list", "jan", "--deleted")["shots"]
                if s["seq"] == 5)["status"] != 0
    cli.json("shot", "undelete", "jan", "5")
    assert cli.json("shot", "list", "jan")["shots"] == shots

    _step("renumber the groups: four at a time")
    cli.json("shot", "group", "jan", "--policy", "four")
    groups = [s["group"] for s in cli.json("shot", "list", "jan")["shots"]]
    assert groups == [1 + i // 4 for i in range(56)]

    _step("compute with two algorithms, then list both stored results")
    linear = cli.json("calib", "compute", "jan", "--algorithm", "linear")["result"]
    ml = cli.json("calib", "compute", "jan", "--algorithm", "ml")["result"]
    results = cli.json("calib", "results", "jan")["results"]
    assert [(r["id"], r["algorithm"]) for r in results] == [(linear["id"], "linear"),
                                                            (ml["id"], "ml")]

    _step("coverage")
    cov = cli.json("calib", "coverage", "jan")
    assert 90 < cov["raw"] <= 100

    _step("write the coefficients with a backup, then again")
    backup = tmp_path / "backup.json"
    cli.json("device", "write-coeff", "jan", "--port", str(sim.path), "--yes", "--backup",
             str(backup))
    assert backup.exists()
    assert _block_on_instrument_cli(cli, sim.path) == ml["coeff_hex"]
    cli.json("device", "write-coeff", "jan", "--port", str(sim.path), "--yes")
    assert _block_on_instrument_cli(cli, sim.path) == ml["coeff_hex"]
    with Store(cli.db) as st:
        assert len(st.backups(instrument="X310-1")) == 2
        latest = st.latest_result("jan")
        assert latest is not None and latest.id == ml["id"]

    _step("report, cross-validate, validate against a second calibration")
    report = tmp_path / "jan.html"
    cli.run("calib", "report", "jan", "-o", str(report))
    assert "jan" in report.read_text(encoding="utf-8")
    cv = cli.json("calib", "crossval", "jan")
    assert cv
    cli.json("calib", "import", "--add-instrument",
             str(SECOND), "--name", "feb", "--instrument", "X310-1")
    cli.json("calib", "compute", "feb", "--algorithm", "linear")
    v = cli.json("calib", "validate", "jan", "feb")
    assert v

    _step("the web API shows the same objects of this store")
    with WorkbenchServer(cli.db) as server, httpx.Client(
            base_url=server.base, headers={"X-Distoxcal-Token": server.token},
            timeout=PATIENCE) as web:
        _objects_agree(cli, web, "X310-1", ["jan", "feb"])
    return [linear["coeff_hex"], ml["coeff_hex"]]


def _wait_download(web: httpx.Client) -> dict[str, Any]:
    end = time.monotonic() + PATIENCE
    while True:
        st = web.get("/api/device").json()
        dl = st.get("download")
        if dl is not None and not dl["running"]:
            return dict(dl)
        assert time.monotonic() < end, f"the download did not end: {st}"
        time.sleep(0.2)


def _write(web: httpx.Client, result_id: int) -> dict[str, Any]:
    check = web.post("/api/device/upload/check", json={"result_id": result_id})
    assert check.status_code == 200, check.text
    assert check.json()["errors"] == [], check.json()
    w = web.post("/api/device/upload", json={"result_id": result_id,
                                             "confirm": check.json()["confirm"]})
    assert w.status_code == 200, w.text
    assert w.json()["ok"] is True, w.json()
    return dict(w.json())


def _through_the_web_api(tmp_path: Path, simulator: Any,
                         capsys: pytest.CaptureFixture[str]) -> list[str]:
    sim = simulator("web")
    db = tmp_path / "web.sqlite"
    with WorkbenchServer(db) as server, httpx.Client(
            base_url=server.base, headers={"X-Distoxcal-Token": server.token},
            timeout=PATIENCE) as web:
        _step("add an instrument; download 56 shots in calibration mode")
        r = web.post("/api/instruments", json={"name": "X310-1", "family": "x310",
                                               "firmware": "2.5"})
        assert r.status_code == 201, r.text
        iid = r.json()["id"]
        r = web.post("/api/device/connect", json={"family": "x310", "transport": "serial",
                                                  "port": str(sim.path), "instrument_id": iid})
        assert r.status_code == 200, r.text
        r = web.post("/api/device/mode", json={"on": True})
        assert r.status_code == 200 and r.json()["calibration_mode"] is True, r.text
        r = web.post("/api/device/download", json={"new_name": "jan", "count": 56})
        assert r.status_code == 202, r.text
        dl = _wait_download(web)
        assert dl["taken"] == 56 and not dl.get("error"), dl
        cal = next(c for c in web.get("/api/calibrations").json()["calibrations"]
                   if c["name"] == "jan")
        cid = cal["id"]
        assert cal["instrument_id"] == iid
        shots = web.get(f"/api/calibrations/{cid}/shots").json()["shots"]
        assert [s["seq"] for s in shots] == list(range(1, 57))

        _step("delete a shot and undelete it")
        assert web.post(f"/api/calibrations/{cid}/shots/delete",
                        json={"seqs": [5]}).status_code == 200
        assert next(s for s in web.get(f"/api/calibrations/{cid}/shots").json()["shots"]
                    if s["seq"] == 5)["status"] != 0
        assert web.post(f"/api/calibrations/{cid}/shots/undelete",
                        json={"seqs": [5]}).status_code == 200
        assert web.get(f"/api/calibrations/{cid}/shots").json()["shots"] == shots

        _step("renumber the groups: four at a time")
        r = web.post(f"/api/calibrations/{cid}/regroup", json={"policy": "four"})
        assert r.status_code == 200, r.text
        groups = [s["group"] for s in web.get(f"/api/calibrations/{cid}/shots").json()["shots"]]
        assert groups == [1 + i // 4 for i in range(56)]

        _step("compute with two algorithms, then list both stored results")
        computed = []
        for algorithm in ("linear", "ml"):
            r = web.post(f"/api/calibrations/{cid}/compute", json={"algorithm": algorithm})
            assert r.status_code == 201, r.text
            computed.append(r.json()["result"])
        listed = web.get(f"/api/calibrations/{cid}/results").json()["results"]
        assert [(r["id"], r["algorithm"]) for r in listed] == [
            (computed[0]["id"], "linear"), (computed[1]["id"], "ml")]
        ml = web.get(f"/api/results/{computed[1]['id']}").json()

        _step("coverage")
        assert 90 < ml["coverage"]["raw_percent"] <= 100

        _step("write the coefficients with a backup, then again")
        for _ in range(2):
            _write(web, ml["id"])
            read = web.post("/api/device/coefficients")
            assert read.status_code == 200, read.text
            assert read.json()["coeff_hex"] == ml["coeff_hex"]
        with Store(db) as st:
            assert len(st.backups(instrument=iid)) == 2
            latest = st.latest_result(cid)
            assert latest is not None and latest.id == ml["id"]

        _step("report, cross-validate, validate against a second calibration")
        r = web.get(f"/api/calibrations/{cid}/report")
        assert r.status_code == 200 and "jan" in r.text, r.text[:300]
        r = web.get(f"/api/results/{ml['id']}/crossval")
        assert r.status_code == 200 and r.json()["sets"], r.text
        with open(SECOND, "rb") as f:
            r = web.post("/api/import", files={"file": (SECOND.name, f)},
                         data={"name": "feb", "instrument_id": str(iid)})
        assert r.status_code == 201, r.text
        feb = r.json()["calibration"]["id"]
        assert web.post(f"/api/calibrations/{feb}/compute",
                        json={"algorithm": "linear"}).status_code == 201
        r = web.get("/api/validate", params={"a": cid, "b": feb})
        assert r.status_code == 200 and r.json()["validation"]["available"], r.text
        web.post("/api/device/disconnect")

        _step("the command line shows the same objects of this store")
        _objects_agree(Cli(db, capsys), web, "X310-1", ["jan", "feb"])
    return [computed[0]["coeff_hex"], ml["coeff_hex"]]


def test_the_workflow_through_the_command_line_and_the_web_api(
        tmp_path: Path, simulator: Any, capsys: pytest.CaptureFixture[str]) -> None:
    # both halves run, so that a failure of one does not hide the other's
    failures = []
    blocks = {}
    for name, half in (("command line", _through_the_command_line),
                       ("web API", _through_the_web_api)):
        where = tmp_path / name.replace(" ", "-")
        where.mkdir()
        _step("start")
        try:
            blocks[name] = half(where, simulator, capsys)
        except Exception as e:  # an assertion, or what the code under test raised
            failures.append(f"{name}, step '{_STEP[0]}': {type(e).__name__}: {e}")
    assert not failures, "\n\n".join(failures)
    # the same shots from the same simulated instrument, the same steps: the same blocks
    assert blocks["command line"] == blocks["web API"]
