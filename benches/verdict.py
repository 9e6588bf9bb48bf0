"""The verdict benchmark (``make bench``): how often each level comes out, and how wrong each is.

For every case, 100 simulated calibrations (seeds 2001 to 2100: the verdict's limits were tuned
on seeds 1 to 8 and 1001 to 1100, its tests use 4100 on) computed with the case's algorithms;
each verdict's level is counted with the true direction error of its calibration (RMS angle over
the 400 noise-free test shots between calibrated and true laser direction). The goals: at most 1%
``good`` verdicts on calibrations whose true RMS error is over 1 degree (each listed), at most 5%
over 0.5 degree, the stations near iron named (``field-anomaly`` with their group) in at least
90% of their calibrations, and at most 1% ``doubtful`` on clean standard designs. Prints Markdown
tables for BENCHMARKS.md.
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
#: The noise of the cases met from outside (issue 23): 30 counts on G, 60 on M, 0.2° pointing.
OUTSIDE = {"sigma_g": 30.0, "sigma_m": 60.0, "point": 0.2}
#: Auto without an instrument, and with a DistoX2 of firmware 2.5 (which accepts non-linear terms).
AUTO_NL = {"auto": {}, "auto, DistoX2 2.5": {"family": "distox2", "firmware": "2.5"}}


def _iron(rng: np.random.Generator, count: int) -> list[tuple[int, float, float]]:
    """``count`` stations near iron: |M| off by 3 to 5%, the dip by 2 to 3°, either way."""
    groups = rng.choice(np.arange(1, 15), count, replace=False)
    return [(int(k), float(rng.uniform(0.03, 0.05) * rng.choice([-1, 1])),
             float(rng.uniform(2.0, 3.0) * rng.choice([-1, 1]))) for k in groups]


def cases(seed: int) -> dict[str, tuple[dict[str, Any], dict[str, dict[str, Any]]]]:
    """The simulation options and the calibrations (name: options) of every case for one seed."""
    rng = np.random.default_rng(seed + 7_000_000)
    three = {a: {"algorithm": a} for a in ALGORITHMS}
    return {
        "clean, standard 14 x 4": ({}, three),
        "clean, outside noise": (OUTSIDE, {**three, "auto, DistoX2 2.5": AUTO_NL[
            "auto, DistoX2 2.5"]}),
        "one raw axis negated (gx..mz in turn)": ({"flip": (AXES[seed % 6],)}, three),
        "two axes of one sensor swapped": ({"swap": SWAPS[seed % len(SWAPS)]}, three),
        "rolls within 120°, all level": ({"roll_span": 120.0, "clino_span": 0.0}, three),
        "4 level directions x 4 rolls": ({"directions": 4, "clino_span": 0.0}, three),
        "4 directions x 4 rolls (16 shots)": ({"directions": 4}, three),
        "2 outliers in 56": ({"outliers": 2}, three),
        "one station near iron (strength 3-5%, dip 2-3° off)": (
            {**OUTSIDE, "iron": _iron(rng, 1)}, three),
        "two stations near iron": ({**OUTSIDE, "iron": _iron(rng, 2)}, three),
        "non-linear sensor, nL sd 0.01": ({**OUTSIDE, "nl": 0.01}, AUTO_NL),
        "non-linear sensor, nL sd 0.03": ({**OUTSIDE, "nl": 0.03}, AUTO_NL),
    }


def rms(v: list[float]) -> float:
    """Square root of the mean square (nan when empty)."""
    return float(np.sqrt(np.mean(np.square(v)))) if v else float("nan")


def _named(r: distoxcal.CalibrationResult, group: int) -> bool:
    assert r.verdict is not None
    return any(x.code == "field-anomaly" and (f"group {group} (" in x.text
                                              or f", {group} (shots" in x.text)
               for x in r.verdict.reasons)


def main() -> None:
    """Run the benchmark and print the tables."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=100, help="seeds per case (default 100)")
    ap.add_argument("--first", type=int, default=2001, help="first seed (default 2001)")
    args = ap.parse_args()
    seeds = range(args.first, args.first + args.seeds)
    first = cases(seeds[0])
    # (case, calibration) -> level -> true errors
    errors: dict[tuple[str, str], dict[str, list[float]]] = defaultdict(lambda: defaultdict(list))
    codes: dict[str, dict[str, int]] = defaultdict(lambda: defaultdict(int))
    over_1: dict[tuple[str, str], list[str]] = defaultdict(list)
    iron: dict[tuple[str, str], list[bool]] = defaultdict(list)
    with tqdm(total=len(seeds) * len(first), desc="verdict", unit="set") as bar, \
            warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for seed in seeds:
            for name, (kw, calibrations) in cases(seed).items():
                sim = simulate(seed, **kw)
                for label, options in calibrations.items():
                    try:
                        r = distoxcal.calibrate(sim.shots, **options)
                    except DistoxcalError:
                        errors[name, label]["refused"].append(float("nan"))
                        continue
                    assert r.verdict is not None
                    err = sim.score(r.angles(sim.test_raw))
                    err = err if np.isfinite(err) else 180.0
                    errors[name, label][r.verdict.level].append(err)
                    for c in set(r.verdict.codes):
                        codes[name][c] += 1
                    if r.verdict.level == "good" and err > 1.0:
                        over_1[name, label].append(f"{seed} ({err:.2f}°)")
                    for k, _, _ in kw.get("iron", ()):
                        iron[name, label].append(_named(r, k))
                bar.update(1)
    print(f"\nVerdicts over {len(seeds)} seeds per case and calibration (seeds {seeds[0]} to "
          f"{seeds[-1]}); {datetime.date.today().isoformat()}. Each cell: how many, and the RMS "
          "over them of the true direction error (degrees; 180 where the calibration gives no "
          "direction). Good over 0.5° and over 1°: how many good verdicts have a true error "
          "over that.\n")
    print("| case | calibration | good | doubtful | bad | refused | good over 0.5° "
          "| good over 1° |")
    print("|---|---|---|---|---|---|---|---|")
    for name, (_, calibrations) in first.items():
        for label in calibrations:
            e = errors[name, label]
            cells = [f"{len(e[lv])} ({rms(e[lv]):.2f}°)" if e[lv] else "0"
                     for lv in ("good", "doubtful", "bad")]
            g5 = sum(x > 0.5 for x in e["good"])
            g1 = sum(x > 1.0 for x in e["good"])
            print(f"| {name} | {label} | " + " | ".join(cells)
                  + f" | {len(e['refused'])} | {g5} | {g1} |")
    print("\n| case | reasons named (calibrations, over all its calibrations) |")
    print("|---|---|")
    for name in first:
        named = ", ".join(f"{c} {n}" for c, n in sorted(codes[name].items(), key=lambda x: -x[1]))
        print(f"| {name} | {named or '-'} |")
    if iron:
        print("\n| stations near iron | calibration | named with their group |")
        print("|---|---|---|")
        for (name, label), hits in iron.items():
            print(f"| {name} | {label} | {sum(hits)} of {len(hits)} "
                  f"({100 * sum(hits) / len(hits):.0f}%) |")
    clean = [errors["clean, standard 14 x 4", a] for a in ALGORITHMS]
    total = sum(len(v) for e in clean for v in e.values())
    doubtful = sum(len(e["doubtful"]) + len(e["bad"]) for e in clean)
    outside = errors["clean, outside noise", "auto"]
    n_out = sum(len(v) for v in outside.values())
    d_out = len(outside["doubtful"]) + len(outside["bad"])
    listed = "; ".join(f"{n}, {lb}: {', '.join(s)}" for (n, lb), s in over_1.items()) or "none"
    print(f"\nGoals: good verdicts with a true RMS error over 1°: {listed} (goal at most 1% of "
          f"any case). Clean standard designs judged doubtful or bad: {doubtful} of {total} "
          f"({100 * doubtful / max(total, 1):.1f}%), with the outside noise under auto: {d_out} "
          f"of {n_out} (goal at most 1%).")


if __name__ == "__main__":
    main()
