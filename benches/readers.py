"""How the file readers scale: seconds to read files of 10^3 to 10^5 shots in every format.

Run: ``python benches/readers.py``. A reader linear in its input takes about ten times as long
for ten times the shots; the figures go into BENCHMARKS.md by hand.
"""

from __future__ import annotations

import time

import numpy as np

from distoxcal.io import FORMATS
from distoxcal.shots import Shots


def shots(n: int) -> Shots:
    """``n`` random shots in groups of four, with room for every format."""
    rng = np.random.default_rng(1)
    raw = rng.integers(-20000, 20000, size=(n, 6))
    return Shots.from_arrays(raw, groups=np.arange(n) // 4 + 1)


def best(fmt: str, text: str, repeats: int = 3) -> float:
    """Best of ``repeats`` wall times of reading ``text`` in ``fmt``."""
    out = []
    for _ in range(repeats):
        t = time.perf_counter()
        FORMATS[fmt].read("bench", text)
        out.append(time.perf_counter() - t)
    return min(out)


def main() -> None:
    """Print a markdown table: format, then seconds per size and the ratio 10^5 / 10^4."""
    sizes = (1_000, 10_000, 100_000)
    print("| format | " + " | ".join(f"{n} shots" for n in sizes) + " | 10^5 / 10^4 |")
    print("|---|" + "---|" * (len(sizes) + 1))
    for fmt, f in FORMATS.items():
        times = [best(fmt, f.write(shots(n))) for n in sizes]
        cells = " | ".join(f"{t:.3f} s" for t in times)
        print(f"| {fmt} | {cells} | {times[2] / times[1]:.1f} |")


if __name__ == "__main__":
    main()
