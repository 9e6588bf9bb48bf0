"""``make demo``, the README's first command, run as the Makefile has it (its setup taken as done):
on a new store and again on the same one, as a caver who runs it twice would."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def test_make_demo_runs_twice_on_one_store(tmp_path: Path) -> None:
    # not the jobserver of a ``make test`` this runs under
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    env["DISTOXCAL_DB"] = str(tmp_path / "demo.sqlite")
    cmd = ["make", "--no-print-directory", "-C", str(ROOT), "-o", "setup", "-o", ".stamps/build",
           "-o", ".stamps/venv", f"VENV={sys.prefix}", "demo"]
    for run in (1, 2):
        out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120,
                             stdin=subprocess.DEVNULL)
        assert out.returncode == 0, f"run {run}:\n{out.stdout[-2000:]}\n{out.stderr[-2000:]}"
        # the file's calibration, then the stored one computed and shown
        assert out.stdout.count("Verdict: good") == 3, out.stdout[-2000:]
