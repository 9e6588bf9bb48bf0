"""The first run: a command imports only what it uses (issue 13, "every command pays for modules
it does not use")."""

from __future__ import annotations

import json
import subprocess
import sys

from ..conftest import DATA

PROBE = """
import json, sys
from distoxcal.cli.main import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def modules_of(*argv: str) -> tuple[int, list[str]]:
    out = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    d = json.loads(out.strip().splitlines()[-1])
    return d["code"], d["modules"]


def test_calibrate_imports_neither_device_nor_store_nor_web() -> None:
    code, mods = modules_of("calibrate", str(DATA / "real/distox2-a.csv"), "--algorithm",
                            "linear", "--no-crossval")
    assert code == 0
    heavy = [m for m in mods if m.startswith(("distoxcal.device", "distoxcal.store",
                                              "distoxcal.web", "distoxcal.workflow",
                                              "distoxcal.cli.device_cmd", "asyncio", "fastapi",
                                              "serial", "bleak"))]
    assert heavy == []


def test_store_commands_do_not_import_the_device_layer(tmp_path: object) -> None:
    code, mods = modules_of("--db", f"{tmp_path}/s.sqlite", "calib", "list")
    assert code == 0 and "distoxcal.store" in mods
    assert not [m for m in mods if m.startswith(("distoxcal.device", "distoxcal.web",
                                                 "asyncio"))]
