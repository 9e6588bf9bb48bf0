"""Start-up of the command line: the whole process of a command, against a bare numpy import.

Run from the project root with the built .venv: ``.venv/bin/python benches/startup.py``. Each
command runs once to warm the file cache, then ``RUNS`` times; the median wall time and the
median CPU time (user and system, less disturbed by other work on the machine) are printed, in
seconds and against numpy's. ``--help`` loads every command's modules, as every command
did before the command line imported only the command that runs.
"""

from __future__ import annotations

import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

RUNS = 10
BIN = Path(sys.executable).parent
FILE = "tests/data/real/distox2-a.csv"
CASES = {
    "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
    "python -c 'import distoxcal'": [sys.executable, "-c", "import distoxcal"],
    "calibrate FILE --algorithm linear --no-crossval": [
        str(BIN / "distoxcal"), "calibrate", FILE, "--algorithm", "linear", "--no-crossval"],
    "calibrate FILE (defaults: auto, cross-validation)": [
        str(BIN / "distoxcal"), "calibrate", FILE],
    "--help (every command's modules)": [str(BIN / "distoxcal"), "--help"],
}


def main() -> None:
    """Print the median, fastest and slowest run of each case."""
    base = None
    for name, cmd in CASES.items():
        subprocess.run(cmd, capture_output=True, check=True)
        times, cpu = [], []
        for _ in range(RUNS):
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            subprocess.run(cmd, capture_output=True, check=True)
            times.append(time.perf_counter() - t)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu.append(r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime)
        med, cmed = statistics.median(times), statistics.median(cpu)
        base = base or (med, cmed)
        print(f"{name:50s} wall {med:.3f} s ({med / base[0]:.2f}x), "
              f"CPU {cmed:.3f} s ({cmed / base[1]:.2f}x); wall min {min(times):.3f}")


if __name__ == "__main__":
    main()
