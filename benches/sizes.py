"""How the default ``calibrate`` scales with the number of shots: 10^3, 10^4 and 10^5.

The shots are distox2-a's 56, repeated with a little noise (seeded) and renumbered into groups of
four; each size is written to a CSV file and calibrated through the command line, as a caver
would run it (``distoxcal calibrate FILE --no-shots``, the defaults: auto and cross-validation),
and with ``--algorithm linear --no-crossval``. Above 200 groups cross-validation, and so auto's
choice by it, is skipped with a warning. Run: ``.venv/bin/python benches/sizes.py``; the figures
go to BENCHMARKS.md by hand, with the machine and the date.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import distoxcal

ROOT = Path(__file__).resolve().parent.parent
SIZES = (1_000, 10_000, 100_000)


def shots_of(n: int, seed: int = 0) -> distoxcal.Shots:
    """``n`` shots: distox2-a repeated, with +-3 counts of noise, in groups of four."""
    s = distoxcal.load(ROOT / "tests/data/real/distox2-a.csv")
    rng = np.random.default_rng(seed)
    k = -(-n // len(s))
    raw = (np.tile(s.raw, (k, 1)) + rng.integers(-3, 4, (k * len(s), 6)))[:n]
    groups = (np.tile(s.groups, k) + np.repeat(np.arange(k) * 14, len(s)))[:n]
    return s.replace(raw=raw, groups=groups, status=np.zeros(n, np.int8), raw2=None)


def seconds(args: list[str]) -> tuple[float, int]:
    """Wall time of one command-line run, and its exit code."""
    t = time.perf_counter()
    exe = Path(sys.executable).with_name("distoxcal")
    p = subprocess.run([str(exe), *args], capture_output=True,
                       check=False)
    return time.perf_counter() - t, p.returncode


def main() -> None:
    """Print one table row per size."""
    print("| shots | groups | defaults (auto, cross-validation) | linear, --no-crossval |")
    print("|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for n in SIZES:
            path = Path(d) / f"shots{n}.csv"
            s = shots_of(n)
            distoxcal.save(s, path)
            default, rc1 = seconds(["calibrate", str(path), "--no-shots"])
            linear, rc2 = seconds(["calibrate", str(path), "--no-shots", "--algorithm", "linear",
                                   "--no-crossval"])
            groups = len(set(s.groups.tolist()))
            print(f"| {n} | {groups} | {default:.2f} s (exit {rc1}) | {linear:.2f} s "
                  f"(exit {rc2}) |", flush=True)


if __name__ == "__main__":
    main()
