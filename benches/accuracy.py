"""The accuracy benchmark (``make bench``).

Every algorithm and the Cramér-Rao bound on the same simulated calibrations, for each scenario of
``beyond.md`` 4. Score of one seed: the RMS angle over its 400 noise-free test shots between
calibrated and true laser direction. Over seeds: the square root of the mean squared score.
Prints Markdown tables for BENCHMARKS.md, with a progress bar while it runs.
"""

from __future__ import annotations

import argparse
import datetime
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from tqdm import tqdm

import distoxcal
from distoxcal.simulate import Simulation, simulate

ALGORITHMS: dict[str, dict[str, Any]] = {
    "Heeb linear": {"algorithm": "linear"},
    "Heeb non-linear": {"algorithm": "nonlinear"},
    "min": {"algorithm": "min"},
    "ml": {"algorithm": "ml"},
    "ml non-linear": {"algorithm": "ml", "nonlinear": True},
}

SCENARIOS: dict[str, dict[str, Any]] = {
    "sensor noise only": {},
    "pointing scatter 0.3°": {"point": 0.3},
    "2 outliers in 56": {"outliers": 2},
    "non-linear (nL ~ N(0, 0.02))": {"nl": 0.02},
}


def rms(v: list[float]) -> float:
    """Square root of the mean square."""
    return float(np.sqrt(np.mean(np.square(v))))


def run_scenario(seeds: range, sim_kw: dict[str, Any], groups: str | None,
                 bar: Callable[[], None]) -> dict[str, Any]:
    """Scores of every algorithm and the bound over the seeds, and the outlier counts."""
    scores: dict[str, list[float]] = {k: [] for k in ALGORITHMS}
    bounds: list[float] = []
    bounds_nl: list[float] = []
    named = false = injected = 0
    for seed in seeds:
        sim: Simulation = simulate(seed, **sim_kw)
        for name, kw in ALGORITHMS.items():
            r = distoxcal.calibrate(sim.shots, groups=groups, **kw)
            scores[name].append(sim.score(r.angles(sim.test_raw)))
            if name == "ml non-linear":
                assert r.ml.bound_rms_deg is not None
                bounds_nl.append(r.ml.bound_rms_deg)
            if name == "ml":
                assert r.ml.bound_rms_deg is not None and r.ml.outliers is not None
                bounds.append(r.ml.bound_rms_deg)
                truth = set(sim.outlier_shots)
                named += len(truth & set(r.ml.outliers))
                false += len(set(r.ml.outliers) - truth)
                injected += len(truth)
        bar()
    return {"scores": {k: rms(v) for k, v in scores.items()}, "bound": rms(bounds),
            "bound_nl": rms(bounds_nl),
            "named": named, "injected": injected, "false_per_set": false / len(seeds)}


def timing(label: str, f: Callable[[], object], number: int) -> tuple[str, float]:
    """Best mean time of ``f`` over five repeats, milliseconds."""
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(number):
            f()
        best = min(best, (time.perf_counter() - t0) / number)
    return label, best * 1e3


def main() -> None:
    """Run the benchmark and print the tables."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seeds", type=int, default=100, help="seeds per scenario (default 100)")
    args = ap.parse_args()
    seeds = range(1, args.seeds + 1)
    cases = [(name, kw, None) for name, kw in SCENARIOS.items()]
    cases.append(("first16 policy (sensor noise only)", {}, "first16"))
    results = {}
    with tqdm(total=len(cases) * len(seeds), desc="accuracy", unit="set") as pbar:
        for name, kw, groups in cases:
            results[name] = run_scenario(seeds, kw, groups, lambda: pbar.update(1))
    print(f"\nAccuracy over {len(seeds)} seeds per scenario (RMS direction error on the test "
          f"set, degrees); {datetime.date.today().isoformat()}\n")
    print("| scenario | bound (CRB), linear model | bound, non-linear model | "
          + " | ".join(ALGORITHMS) + " | ml / bound | ml non-linear / its bound |")
    print("|---" * (len(ALGORITHMS) + 5) + "|")
    for name, res in results.items():
        row = " | ".join(f"{res['scores'][a]:.3f}" for a in ALGORITHMS)
        print(f"| {name} | {res['bound']:.3f} | {res['bound_nl']:.3f} | {row} | "
              f"{res['scores']['ml'] / res['bound']:.2f} | "
              f"{res['scores']['ml non-linear'] / res['bound_nl']:.2f} |")
    out = results["2 outliers in 56"]
    print(f"\nOutliers named by ml: {out['named']} of {out['injected']} injected "
          f"({100 * out['named'] / max(out['injected'], 1):.0f}%); false names per set: "
          + ", ".join(f"{n} {r['false_per_set']:.2f}" for n, r in results.items()))
    a = distoxcal.load("tests/data/real/distox2-a.csv")
    b = distoxcal.load("tests/data/real/distox2-b.csv")
    print("\n| real set | Heeb linear in-sample RMS | Heeb linear LOGO RMS | ml LOGO RMS |")
    print("|---|---|---|---|")
    for name, s in (("distox2-a", a), ("distox2-b", b)):
        h = distoxcal.cross_validate(s, algorithm="linear")
        m = distoxcal.cross_validate(s, algorithm="ml")
        print(f"| {name} | {h['in_sample']['rms_deg']:.3f} | {h['crossval']['rms_deg']:.3f} | "
              f"{m['crossval']['rms_deg']:.3f} |")
    from distoxcal import _core

    raw, g, st = a.raw_f64, a.groups, a.status
    rows = [
        timing("ml on 56 shots (with its bound)",
               lambda: _core.fit(raw, g, st, algorithm="ml"), 50),
        timing("ml on 56 shots (no bound)",
               lambda: _core.fit(raw, g, st, algorithm="ml", bound=False), 50),
        timing("min on 56 shots", lambda: _core.fit(raw, g, st, algorithm="min"), 50),
        timing("LOGO of Heeb linear (14 refits)",
               lambda: _core.fit(raw, g, st, algorithm="linear", crossval=True), 50),
        timing("LOGO of ml (14 refits)",
               lambda: _core.fit(raw, g, st, algorithm="ml", crossval=True, bound=False), 5),
    ]
    print("\n| engine call (distox2-a) | milliseconds |")
    print("|---|---|")
    for label, ms in rows:
        print(f"| {label} | {ms:.3f} |")


if __name__ == "__main__":
    main()
