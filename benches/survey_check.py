"""How the survey check scales: seconds to check surveys of 2,000 to 1,000,000 legs.

Run: ``python benches/survey_check.py [MAX_LEGS [MIN_LEGS]]``. Each survey is a random
traverse, as the workbench's freeze was found with
(``../shared/data/repro/r3-web-survey-freeze.sh``), with one leg in ten shot back and one
station in ten tied back to the one two before it (a triangle), so the legs, the forward/back
pairs and the triangles all grow with it. Over the readers' 20 MB limit (about 480,000 legs)
the survey is built directly. It prints a Markdown table:
legs, seconds of wall and CPU time through the Python API (``distoxcal.checks.check_survey``,
from a parsed survey), the seconds of reading the file on top, and the CPU time's ratio to the
size before (linear: the ratio of the sizes, 4; the CPU time is the steadier on a shared
machine). It also checks that a thread keeps running while the engine works (the binding
releases the GIL): the number of 1 ms sleeps another thread completed meanwhile.
"""

from __future__ import annotations

import datetime
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from distoxcal.checks import check_survey
from distoxcal.io.survey import Survey, read_survey


def survey_text(legs: int, seed: int = 1) -> str:
    """A checks CSV of about ``legs`` legs: a traverse, back shots and triangle ties."""
    rng = np.random.default_rng(seed)
    az = rng.uniform(0, 360, legs)
    cl = rng.uniform(-30, 30, legs)
    out = ["from,to,length,azimuth,clino,roll"]
    for i in range(legs):
        out.append(f"S{i},S{i + 1},10.0,{az[i]:.2f},{cl[i]:.2f},0")
        if i % 10 == 3:
            out.append(f"S{i + 1},S{i},10.0,{(az[i] + 180) % 360:.2f},{-cl[i]:.2f},0")
        if i % 10 == 7:
            out.append(f"S{i + 1},S{i - 1},12.0,{(az[i] + 150) % 360:.2f},{-cl[i]:.2f},0")
    return "\n".join(out) + "\n"


MAX_FILE = 20 * 2**20
"""The readers refuse a file over 20 MB (about 480,000 legs here)."""


def survey_of(text: str) -> Survey:
    """The survey of ``survey_text``'s text, built directly."""
    rows = [line.split(",") for line in text.splitlines()[1:]]
    return Survey(tuple(r[0] for r in rows), tuple(r[1] for r in rows),
                  np.array([float(r[2]) for r in rows]), np.array([float(r[3]) for r in rows]),
                  np.array([float(r[4]) for r in rows]), np.full(len(rows), np.nan), "bench")


def _tick(stop: threading.Event, ticks: list[int]) -> None:
    """Counts 1 ms sleeps until ``stop``: it runs only while the GIL is free."""
    while not stop.is_set():
        time.sleep(0.001)
        ticks[0] += 1


def main() -> None:
    """Print the table."""
    top = int(sys.argv[1]) if len(sys.argv) > 1 else 1_000_000
    print(f"date: {datetime.date.today().isoformat()}; load average: "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}")
    print("| legs | check, wall (s) | check, CPU (s) | reading the file (s) | CPU ratio to the "
          "size before | 1 ms sleeps of another thread meanwhile |")
    print("|---|---|---|---|---|---|")
    before = None
    low = int(sys.argv[2]) if len(sys.argv) > 2 else 0
    sizes = [n for n in (2_000, 8_000, 32_000, 128_000, 512_000, 1_000_000) if low <= n <= top]
    with tempfile.TemporaryDirectory() as d:
        for n in sizes:
            path = Path(d) / f"s{n}.csv"
            text = survey_text(n)
            path.write_text(text)
            if len(text) <= MAX_FILE:
                t = time.perf_counter()
                s = read_survey(path)
                read = f"{time.perf_counter() - t:.3f}"
            else:  # over the readers' size limit: the survey as the reader would give it
                s = survey_of(text)
                read = "over the 20 MB limit"
            stop = threading.Event()
            ticks = [0]
            th = threading.Thread(target=_tick, args=(stop, ticks))
            th.start()
            t, cpu = time.perf_counter(), time.process_time()
            c = check_survey(s)
            took, cpu = time.perf_counter() - t, time.process_time() - cpu
            stop.set()
            th.join()
            ratio = "" if before is None else f"{cpu / before:.1f}"
            print(f"| {n:,} ({len(c.legs):,} legs, {len(c.triangles):,} triangles) | "
                  f"{took:.3f} | {cpu:.3f} | {read} | {ratio} | {ticks[0]} |")
            before = cpu


if __name__ == "__main__":
    main()
