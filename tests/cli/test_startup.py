"""The first run: a command imports only what it uses (issue 13, "every command pays for modules
it does not use")."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from typing import Any

import pytest

from distoxcal.cli.main import BLAS_THREADS

from ..conftest import DATA

PROBE = """
import json, os, sys
from distoxcal.cli.main import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "modules": sorted(sys.modules),
                  "threads": len(os.listdir("/proc/self/task")),
                  "blas": {k: v for k, v in os.environ.items() if k.endswith("_NUM_THREADS")}}))
"""
CALIBRATE = ("calibrate", str(DATA / "real/distox2-a.csv"), "--algorithm", "linear",
             "--no-crossval")


def probe(*argv: str, **env: str) -> dict[str, Any]:
    """The exit code, the modules imported, the threads at the end and the BLAS variables of a
    command run in a fresh process, whose environment has no BLAS variable but ``env``'s."""
    clean = {k: v for k, v in os.environ.items() if k not in BLAS_THREADS}
    out = subprocess.run([sys.executable, "-c", PROBE, *argv], capture_output=True, text=True,
                         check=True, timeout=120, env={**clean, **env}).stdout
    d: dict[str, Any] = json.loads(out.strip().splitlines()[-1])
    return d


def modules_of(*argv: str) -> tuple[int, list[str]]:
    d = probe(*argv)
    return d["code"], d["modules"]


def test_calibrate_imports_neither_device_nor_store_nor_web() -> None:
    d = probe(*CALIBRATE)
    code, mods = d["code"], d["modules"]
    assert code == 0
    # issue 22: numpy's OpenBLAS started a thread per core (two here), which cost more CPU
    # than the rest of the command; a command has one.
    assert d["blas"] == {"OPENBLAS_NUM_THREADS": "1"} and d["threads"] == 1
    assert "numpy" in mods
    # np.median imports numpy.ma (7 ms): the verdict takes its own median
    assert "numpy.ma" not in mods
    # the readers of the formats sniffed, TopoDroid's CSV then the simple CSV, and no other
    # (SAP's brought zipfile), nor pathlib
    assert [m for m in mods if (m.startswith("distoxcal.io.") and m != "distoxcal.io._fields")
            or m in ("zipfile", "pathlib")] == ["distoxcal.io.simple_csv",
                                                "distoxcal.io.topodroid_csv"]
    assert "distoxcal.site" not in mods  # the magnetic model, only for --site
    heavy = [m for m in mods if m.startswith(("distoxcal.device", "distoxcal.store",
                                              "distoxcal.web", "distoxcal.workflow",
                                              "distoxcal.cli.device_cmd", "asyncio", "fastapi",
                                              "serial", "bleak"))]
    assert heavy == []


@pytest.mark.parametrize("var", ["OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS"])
def test_the_users_blas_threads_are_kept(var: str) -> None:
    d = probe(*CALIBRATE, **{var: "2"})
    # OpenBLAS takes the number asked for, up to one thread per core
    assert d["code"] == 0 and d["blas"] == {var: "2"}
    assert d["threads"] == min(2, os.cpu_count() or 1)


def test_store_commands_do_not_import_the_device_layer(tmp_path: object) -> None:
    code, mods = modules_of("--db", f"{tmp_path}/s.sqlite", "calib", "list")
    assert code == 0 and "distoxcal.store" in mods
    assert not [m for m in mods if m.startswith(("distoxcal.device", "distoxcal.web",
                                                 "asyncio"))]


HELP_PROBE = """
import json, sys
from distoxcal.cli.main import main
try:
    main(["--help"])
except SystemExit as e:
    code = e.code
print(json.dumps({"code": code, "modules": sorted(sys.modules)}))
"""


def test_the_help_imports_no_command_and_not_numpy() -> None:
    # issue 22: `distoxcal --help` imported every command's modules and took longer than
    # `calibrate FILE`; it lists the commands from their summaries alone.
    out = subprocess.run([sys.executable, "-c", HELP_PROBE], capture_output=True, text=True,
                         check=True, timeout=120).stdout
    d = json.loads(out.strip().splitlines()[-1])
    assert d["code"] == 0
    assert [m for m in d["modules"] if (m.startswith("distoxcal.cli.") and m.endswith("_cmd"))
            or m in ("numpy", "sqlite3", "distoxcal.calibrate", "distoxcal.store")] == []


def test_the_help_lists_each_command_as_it_registers() -> None:
    import argparse

    from distoxcal.cli.main import COMMANDS, SUMMARIES, build_parser

    def listed(p: argparse.ArgumentParser) -> dict[str, str | None]:
        sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
        return {a.dest: a.help for a in sub._choices_actions}

    assert set(SUMMARIES) == set(COMMANDS)
    assert listed(build_parser()) == SUMMARIES == listed(build_parser(["--help"]))


def test_the_api_imports_lazily() -> None:
    code = ("import sys, distoxcal, distoxcal.calibrate, distoxcal.simulate; "
            "print('numpy' in sys.modules, callable(distoxcal.calibrate), "
            "callable(distoxcal.simulate), distoxcal.Shots.__name__)")
    out = subprocess.run([sys.executable, "-c", "import sys, distoxcal; "
                          "print(sorted(m for m in sys.modules if m.startswith('distoxcal')))"],
                         capture_output=True, text=True, check=True, timeout=60).stdout
    assert out.strip() == "['distoxcal', 'distoxcal._version']"
    # Importing the modules named as the API's functions leaves the functions in place.
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=60).stdout
    assert out.split() == ["True", "True", "True", "Shots"]
