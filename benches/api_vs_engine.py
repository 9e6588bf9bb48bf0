"""The Python API against the engine alone, in one process (``make bench``; issue 22 item 5).

Run: ``python benches/api_vs_engine.py [ROUNDS]``. For each case (distox2-a and distox2-b,
grouped four by four or first16, Heeb linear and non-linear, and min) it alternates, round after
round, three timings of ``CALLS`` calls each on the same shots, already grouped:

- the engine alone: ``_core.time_engine``, ``CALLS`` fits in a Rust loop
  (``distoxcal_core::fit::fit`` on shots converted once: what criterion's ``heeb`` bench
  times, plus the check that the result is finite);
- the binding: ``_core.fit`` from Python, arrays in and its result object out;
- the Python API: ``distoxcal.calibrate(shots, algorithm=..., groups="file")``, the frozen
  nested result (its verdict is judged only when read, so not here).

Each figure is the CPU time of this thread (``time.thread_time``) over the ``CALLS`` calls,
per call: on a machine shared with other work, time spent waiting for a core is not counted,
and the rounds interleave so that what load remains (caches, memory bandwidth) hits all three
alike. It prints a Markdown table with the best and the median over the rounds of each, in
microseconds (min in milliseconds), and the API's median minus the engine's, with the machine,
the date and the load average before and after.
"""

from __future__ import annotations

import datetime
import os
import platform
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import distoxcal
from distoxcal import _core

DATA = Path(__file__).resolve().parent.parent / "tests" / "data" / "real"


def machine() -> str:
    """CPU model, cores and Python."""
    cpu = platform.machine()
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}"


def per_call(f: Callable[[], object], calls: int) -> float:
    """CPU seconds of this thread per call of ``calls`` calls of ``f``."""
    t = time.thread_time()
    for _ in range(calls):
        f()
    return (time.thread_time() - t) / calls


def row(name: str, policy: str, algorithm: str, rounds: int) -> str:
    """The table's row of one case."""
    shots = distoxcal.load(DATA / f"{name}.csv")
    shots = shots.with_groups(distoxcal.calibrate(shots, algorithm="linear",
                                                  groups=policy).groups)
    raw, groups, status = shots.raw_f64, shots.groups, shots.status
    calls = 20 if algorithm == "min" else 1000
    unit, scale = ("ms", 1e3) if algorithm == "min" else ("µs", 1e6)

    def engine(calls: int = calls) -> float:
        t = time.thread_time()
        _core.time_engine(raw, groups, status, algorithm=algorithm, calls=calls)
        return (time.thread_time() - t) / calls

    def binding(calls: int = calls) -> float:
        return per_call(lambda: _core.fit(raw, groups, status, algorithm=algorithm), calls)

    def api(calls: int = calls) -> float:
        return per_call(lambda: distoxcal.calibrate(shots, algorithm=algorithm, groups="file"),
                        calls)

    timings: dict[str, list[float]] = {"engine": [], "binding": [], "api": []}
    for f in (engine, binding, api):
        f(max(calls // 10, 1))  # warm up
    for _ in range(rounds):
        for key, f in (("engine", engine), ("binding", binding), ("api", api)):
            timings[key].append(f() * scale)

    def cell(key: str) -> str:
        v = timings[key]
        return f"{min(v):.2f} / {statistics.median(v):.2f} {unit}"

    gap = statistics.median(timings["api"]) - statistics.median(timings["engine"])
    return (f"| {name} {policy} {algorithm} | {cell('engine')} | {cell('binding')} | "
            f"{cell('api')} | {gap:+.2f} {unit} |")


def main() -> None:
    """Print the table."""
    rounds = int(sys.argv[1]) if len(sys.argv) > 1 else 15
    load0 = os.getloadavg()
    print(f"machine: {machine()}; date: {datetime.datetime.now().isoformat(timespec='minutes')}")
    print(f"{rounds} rounds interleaved; figures best / median over the rounds")
    print()
    print("| case | engine alone | binding (`_core.fit`) | Python API | API − engine, median |")
    print("|---|---|---|---|---|")
    cases = [(n, p, a) for n in ("distox2-a", "distox2-b") for p in ("four", "first16")
             for a in ("linear", "nonlinear")] + [("distox2-a", "four", "min")]
    for name, policy, algorithm in cases:
        print(row(name, policy, algorithm, rounds))
    load1 = os.getloadavg()
    print()
    print(f"load average (1, 5, 15 min): before {' '.join(f'{x:.2f}' for x in load0)}, after "
          f"{' '.join(f'{x:.2f}' for x in load1)}")


if __name__ == "__main__":
    main()
