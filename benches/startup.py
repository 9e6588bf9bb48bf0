"""Start-up of the command line: the whole process of a command, against a bare numpy import.

Run from the project root with the built .venv: ``.venv/bin/python benches/startup.py
[ROUNDS]``. Each command runs once to warm the file cache, then ``ROUNDS`` rounds run every
command once each, interleaved, so that the load of a shared machine falls on all alike; the
best and median CPU time (user and system, less disturbed by other work) and wall time are
printed as a Markdown table, with the CPU median against numpy's.

The commands run as an installed package does: with its modules' bytecode cached (pip compiles
it at install; here into a temporary ``PYTHONPYCACHEPREFIX``, written by the warm-up run, even
where ``PYTHONDONTWRITEBYTECODE`` is set), and with no BLAS thread variable set (the command's
own choice, :func:`distoxcal.cli.main.one_blas_thread`, against numpy's default). One more row
runs the calibrate command with no bytecode cache, as from a source tree that cannot write one,
and one numpy's import with one BLAS thread, as the command line has it: what distoxcal itself
adds to numpy's import.
"""

from __future__ import annotations

import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

RUNS = 15
BIN = Path(sys.executable).parent
FILE = "tests/data/real/distox2-a.csv"
LINEAR = [str(BIN / "distoxcal"), "calibrate", FILE, "--algorithm", "linear", "--no-crossval"]
CASES = {
    "python -c 'import numpy'": [sys.executable, "-c", "import numpy"],
    "python -c 'import numpy', one BLAS thread": [sys.executable, "-c", "import numpy"],
    "python -c 'import distoxcal'": [sys.executable, "-c", "import distoxcal"],
    "calibrate FILE --algorithm linear --no-crossval": LINEAR,
    "calibrate FILE (defaults: auto, cross-validation)": [
        str(BIN / "distoxcal"), "calibrate", FILE],
    "--help": [str(BIN / "distoxcal"), "--help"],
    "calibrate FILE --algorithm linear --no-crossval, no bytecode cache": LINEAR,
}
#: The variables by which OpenBLAS takes its number of threads: none is set for the runs.
BLAS = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def environments(cache: str) -> dict[str, dict[str, str]]:
    """Each case's environment: bytecode cached in ``cache``, or none for the last case."""
    clean = {k: v for k, v in os.environ.items()
             if k not in BLAS and k not in ("PYTHONDONTWRITEBYTECODE", "PYTHONPYCACHEPREFIX")}
    cached = {**clean, "PYTHONPYCACHEPREFIX": cache}
    return {name: {**clean, "PYTHONDONTWRITEBYTECODE": "1"} if "no bytecode" in name
            else {**cached, "OPENBLAS_NUM_THREADS": "1"} if "one BLAS thread" in name
            else cached for name in CASES}


def main() -> None:
    """Print the best and the median wall and CPU time of each case, rounds interleaved."""
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else RUNS
    load0 = os.getloadavg()
    cache = tempfile.TemporaryDirectory(prefix="distoxcal-pycache-")
    env = environments(cache.name)
    for name, cmd in CASES.items():
        subprocess.run(cmd, capture_output=True, check=True, env=env[name])
    times: dict[str, list[float]] = {k: [] for k in CASES}
    cpu: dict[str, list[float]] = {k: [] for k in CASES}
    for _ in range(rounds):
        for name, cmd in CASES.items():
            r0 = resource.getrusage(resource.RUSAGE_CHILDREN)
            t = time.perf_counter()
            subprocess.run(cmd, capture_output=True, check=True, env=env[name])
            times[name].append(time.perf_counter() - t)
            r1 = resource.getrusage(resource.RUSAGE_CHILDREN)
            cpu[name].append(r1.ru_utime + r1.ru_stime - r0.ru_utime - r0.ru_stime)
    base = statistics.median(cpu["python -c 'import numpy'"])
    cache.cleanup()
    print(f"{rounds} rounds, the cases interleaved; load average before "
          f"{' '.join(f'{x:.2f}' for x in load0)}, after "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("| command | CPU best / median | CPU median against numpy | wall best / median |")
    print("|---|---|---|---|")
    for name in CASES:
        c, w = cpu[name], times[name]
        print(f"| `{name}` | {min(c):.3f} / {statistics.median(c):.3f} s | "
              f"{statistics.median(c) / base:.2f}x | {min(w):.3f} / {statistics.median(w):.3f} s |")


if __name__ == "__main__":
    main()
