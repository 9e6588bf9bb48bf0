"""``distoxcal ui``: the command, its URL and token, and the package's layers."""

from __future__ import annotations

import ast
import os
import signal
import subprocess
import sys
from pathlib import Path

import httpx
import pytest

import distoxcal
from distoxcal.cli.main import build_parser, main
from distoxcal.errors import OptionError
from distoxcal.web import WorkbenchServer

PKG = Path(distoxcal.__file__).parent


def test_ui_prints_a_url_with_a_token_and_serves_the_store(tmp_path: Path) -> None:
    db = tmp_path / "cal.sqlite"
    assert main(["--db", str(db), "instrument", "add", "X310-1", "--family", "X310"]) == 0
    env = {**os.environ, "DISTOXCAL_DB": str(db)}
    proc = subprocess.Popen([sys.executable, "-m", "distoxcal.cli.main", "ui", "--no-browser"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    try:
        assert proc.stdout is not None
        first = proc.stdout.readline()
        assert str(db) in first
        url = proc.stdout.readline().split()[-1]
        assert url.startswith("http://127.0.0.1:") and "/?token=" in url
        base, token = url.split("/?token=")
        assert httpx.get(base + "/api/instruments").status_code == 403
        r = httpx.get(base + "/api/instruments", headers={"X-Distoxcal-Token": token})
        assert [i["name"] for i in r.json()["instruments"]] == ["X310-1"]
    finally:
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=15)
    assert proc.returncode == 0, err


def test_ui_options() -> None:
    args = build_parser().parse_args(["ui", "--port", "8123", "--no-browser"])
    assert (args.port, args.browser) == (8123, False)
    for bad in ("0", "70000", "x"):
        with pytest.raises(SystemExit) as e:
            build_parser().parse_args(["ui", "--port", bad])
        assert e.value.code == 2
    with pytest.raises(OptionError):
        WorkbenchServer(port=-1)


def test_a_port_in_use_is_refused(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    with WorkbenchServer(tmp_path / "a.sqlite") as busy:
        assert main(["--db", str(tmp_path / "b.sqlite"), "ui", "--no-browser", "--port",
                     str(busy.port)]) == 1
    assert "cannot listen" in capsys.readouterr().err


def _imports(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


@pytest.mark.parametrize("layer", ["io", "store", "device"])
def test_no_layer_below_imports_the_workbench(layer: str) -> None:
    files = sorted((PKG / layer).rglob("*.py"))
    assert files
    for f in files:
        bad = [m for m in _imports(f) if m.startswith("distoxcal.web")]
        assert not bad, f"{f} imports {bad}"


def test_the_workbench_does_not_import_the_command_line() -> None:
    for f in sorted((PKG / "web").glob("*.py")):
        bad = [m for m in _imports(f) if m.startswith("distoxcal.cli")]
        assert not bad, f"{f} imports {bad}"
