"""The command line's --json and the workbench's API carry the same objects (issue 10, "one
serialisation"): instruments, calibrations, shot tables and results, key for key and value for
value."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import httpx
import pytest

from distoxcal.cli.main import main
from distoxcal.web import WorkbenchServer

from ..conftest import DATA


def test_cli_json_and_api_give_the_same_objects(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    db = str(tmp_path / "s.sqlite")

    def cli(*argv: str) -> Any:
        code = main(["--db", db, *argv, "--json"])
        out = capsys.readouterr().out
        assert code == 0, out
        return json.loads(out)

    cli("instrument", "add", "X310-1", "--family", "DistoX2", "--firmware", "2.5")
    cli("calib", "import", "--add-instrument", str(DATA / "real/distox2-a.csv"), "--name", "jan",
        "--instrument", "X310-1")
    cli("shot", "delete", "jan", "3")
    cli("calib", "compute", "jan", "--algorithm", "linear")
    cli("import-topodroid", str(DATA / "formats/topodroid-device10.sqlite"))
    with WorkbenchServer(db) as server, httpx.Client(
            base_url=server.base, headers={"X-Distoxcal-Token": server.token},
            timeout=30) as api:

        def get(path: str) -> Any:
            r = api.get(f"/api{path}")
            assert r.status_code == 200, r.text
            return r.json()

        assert cli("instrument", "list")["instruments"] == get("/instruments")["instruments"]
        cals = cli("calib", "list")["calibrations"]
        assert cals == get("/calibrations")["calibrations"]
        for c in cals:
            assert c["format_version"] == 1
            inst = cli("instrument", "show", c["instrument"])
            assert inst == get(f"/instruments/{c['instrument_id']}")
            shots = cli("shot", "list", c["name"], "--instrument", c["instrument"], "--deleted")
            assert shots == get(f"/calibrations/{c['id']}/shots")
            results = cli("calib", "results", c["name"], "--instrument", c["instrument"])
            assert results["results"] == get(f"/calibrations/{c['id']}/results")["results"]
            shown = cli("calib", "show", c["name"], "--instrument", c["instrument"])["result"]
            if shown is not None:
                full = get(f"/results/{shown['id']}")  # the result, and the page's views
                assert {k: full[k] for k in shown if k != "sets"} == {
                    k: v for k, v in shown.items() if k != "sets"}
                for mine, theirs in zip(shown["sets"], full["sets"], strict=True):
                    assert {k: theirs[k] for k in mine} == mine
                    # what the page shows of a set is the result's own dict, --json's too
                    assert {"sigma_g", "sigma_m", "outlier_weights", "verdict"} <= mine.keys()
                if shown["imported"]:
                    assert shown["verdict"] is None
                else:
                    assert shown["verdict"] == shown["sets"][0]["verdict"] is not None
    jan = next(c for c in cals if c["name"] == "jan")
    assert jan["latest_result"]["algorithm"] == "linear" and jan["deleted"] == 1
