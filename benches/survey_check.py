"""How the survey check scales: seconds to check surveys of 2,000 to 1,000,000 legs.

Run: ``python benches/survey_check.py [MAX_LEGS]``. Each survey is a random traverse, as the
workbench's freeze was found with (``../shared/data/repro/r3-web-survey-freeze.sh``), with one
leg in ten shot back and one station in ten tied back to the one two before it (a triangle), so
the legs, the forward/back pairs and the triangles all grow with it. It prints a Markdown table:
legs, seconds through the Python API (``distoxcal.checks.check_survey``, from a parsed survey),
the seconds of reading the file on top, and the ratio to the size before (linear: the ratio of
the sizes, 4). It also checks that a thread keeps running while the engine works (the binding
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
from distoxcal.io.survey import read_survey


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
    print("| legs | check (s) | reading the file (s) | ratio to the size before | "
          "1 ms sleeps of another thread meanwhile |")
    print("|---|---|---|---|---|")
    before = None
    sizes = [n for n in (2_000, 8_000, 32_000, 128_000, 512_000, 1_000_000) if n <= top]
    with tempfile.TemporaryDirectory() as d:
        for n in sizes:
            path = Path(d) / f"s{n}.csv"
            path.write_text(survey_text(n))
            t = time.perf_counter()
            s = read_survey(path)
            read = time.perf_counter() - t
            stop = threading.Event()
            ticks = [0]
            th = threading.Thread(target=_tick, args=(stop, ticks))
            th.start()
            t = time.perf_counter()
            c = check_survey(s)
            took = time.perf_counter() - t
            stop.set()
            th.join()
            ratio = "" if before is None else f"{took / before:.1f}"
            print(f"| {n:,} ({len(c.legs):,} legs, {len(c.triangles):,} triangles) | "
                  f"{took:.3f} | {read:.3f} | {ratio} | {ticks[0]} |")
            before = took


if __name__ == "__main__":
    main()
