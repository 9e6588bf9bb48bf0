"""The verdict benchmark (``make bench``): how often each level comes out, and how wrong each is.

For every case, 100 simulated calibrations (seeds 1 to 100) computed with auto, linear and ml;
each verdict's level is counted with the true direction error of its calibration (RMS angle over
the 400 noise-free test shots between calibrated and true laser direction). The goals: no
``good`` verdict on a calibration whose true RMS error is over 1 degree, and at most 1%
``doubtful`` on clean standard designs. Prints Markdown tables for BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import datetime
import warnings
from collections import defaultdict
from typing import Any

import numpy as np
from tqdm import tqdm

import distoxcal
from distoxcal.errors import DistoxcalError
from distoxcal.simulate import AXES, simulate

ALGORITHMS = ("auto", "linear", "ml")
SWAPS = (("mx", "my"), ("gy", "gz"), ("gx", "gz"), ("my", "mz"))


def cases(seed: int) -> dict[str, dict[str, Any]]:
    """The simulation options of every case for one seed."""
    return {
        "clean, standard 14 x 4": {},
        "one raw axis negated (gx..mz in turn)": {"flip": (AXES[seed % 6],)},
        "two axes of one sensor swapped": {"swap": SWAPS[seed % len(SWAPS)]},
        "rolls within 120°, all level": {"roll_span": 120.0, "clino_span": 0.0},
        "4 level directions x 4 rolls": {"directions": 4, "clino_span": 0.0},
        "4 directions x 4 rolls (16 shots)": {"directions": 4},
        "2 outliers in 56": {"outliers": 2},
    }


def rms(v: list[float]) -> float:
    """Square root of the mean square (nan when empty)."""
    return float(np.sqrt(np.mean(np.square(v)))) if v else float("nan")


def main() -> None:
    """Run the benchmark and print the tables."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=100, help="seeds per case (default 100)")
    args = ap.parse_args()
    seeds = range(1, args.seeds + 1)
    names = list(cases(1))
    # (case, algorithm) -> level -> true errors
    errors: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    codes: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    good_over_1 = 0
    with tqdm(total=len(seeds) * len(names), desc="verdict", unit="set") as bar, \
            warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for seed in seeds:
            for name, kw in cases(seed).items():
                sim = simulate(seed, **kw)
                for alg in ALGORITHMS:
                    try:
                        r = distoxcal.calibrate(sim.shots, algorithm=alg)
                    except DistoxcalError:
                        errors[name, alg]["refused"].append(float("nan"))
                        continue
                    assert r.verdict is not None
                    err = sim.score(r.angles(sim.test_raw))
                    err = err if np.isfinite(err) else 180.0
                    errors[name, alg][r.verdict.level].append(err)
                    for c in set(r.verdict.codes):
                        codes[name][c] += 1
                    good_over_1 += r.verdict.level == "good" and err > 1.0
                bar.update(1)
    print(f"\nVerdicts over {len(seeds)} seeds per case and algorithm; "
          f"{datetime.date.today().isoformat()}. Each cell: how many, and the RMS over them of "
          "the true direction error (degrees; 180 where the calibration gives no direction).\n")
    print("| case | algorithm | good | doubtful | bad | refused (the engine's error) |")
    print("|---|---|---|---|---|---|")
    for name in names:
        for alg in ALGORITHMS:
            e = errors[name, alg]
            cells = [f"{len(e[lv])} ({rms(e[lv]):.2f}°)" if e[lv] else "0"
                     for lv in ("good", "doubtful", "bad")]
            print(f"| {name} | {alg} | " + " | ".join(cells) + f" | {len(e['refused'])} |")
    print("\n| case | reasons named (calibrations, over all three algorithms) |")
    print("|---|---|")
    for name in names:
        named = ", ".join(f"{c} {n}" for c, n in sorted(codes[name].items(), key=lambda x: -x[1]))
        print(f"| {name} | {named or '-'} |")
    clean = [errors["clean, standard 14 x 4", a] for a in ALGORITHMS]
    total = sum(len(v) for e in clean for v in e.values())
    doubtful = sum(len(e["doubtful"]) + len(e["bad"]) for e in clean)
    worst_good = max((max(v["good"]) for v in errors.values() if v["good"]), default=0.0)
    print(f"\nGoals: good verdicts with a true RMS error over 1°: {good_over_1} (goal 0; the "
          f"worst good calibration is {worst_good:.2f}° off); clean standard designs judged "
          f"doubtful or bad: {doubtful} of {total} ({100 * doubtful / max(total, 1):.1f}%, "
          "goal at most 1%).")


if __name__ == "__main__":
    main()
