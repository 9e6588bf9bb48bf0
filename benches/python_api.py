"""Time a calibration through the Python API (``make bench``).

Prints one Markdown table row per case, with the machine and the date, for BENCHMARKS.md. Each
figure is the best of several repeats of the mean over many calls, in microseconds. The verdict
is judged when first read (``r.verdict``, ``to_dict``, ``summary``): the last column times a
calibration with its verdict read.
"""

from __future__ import annotations

import datetime
import platform
import timeit
from pathlib import Path

import distoxcal

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "real"


def machine() -> str:
    """A short description of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    import os

    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def main() -> None:
    """Run every case and print the table."""
    print(f"machine: {machine()}; date: {datetime.date.today().isoformat()}")
    print("| case | iterations | microseconds per calibration | with its verdict |")
    print("|---|---|---|---|")
    for name in ("distox2-a", "distox2-b"):
        shots = distoxcal.load(DATA / f"{name}.csv")
        for policy in ("four", "first16"):
            grouped = shots.with_groups(distoxcal.calibrate(shots, groups=policy).groups)
            for algorithm in ("linear", "nonlinear"):
                r = distoxcal.calibrate(grouped, algorithm=algorithm, groups="file")
                number = 2000
                best = min(timeit.repeat(
                    lambda g=grouped, a=algorithm: distoxcal.calibrate(g, algorithm=a,
                                                                       groups="file"),
                    number=number, repeat=5)) / number * 1e6
                judged = min(timeit.repeat(
                    lambda g=grouped, a=algorithm: distoxcal.calibrate(g, algorithm=a,
                                                                       groups="file").verdict,
                    number=100, repeat=3)) / 100 * 1e6
                print(f"| {name} {algorithm} {policy} (Python API) | {r.iterations} | "
                      f"{best:.1f} | {judged:.0f} |")


if __name__ == "__main__":
    main()
