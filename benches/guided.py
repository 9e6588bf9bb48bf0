"""Guided calibration sessions of simulated cavers: shots to stop, true error at the stop, the
mistakes named, and the time of each shot's update.

Each case runs ``--sessions`` simulated cavers (0.3 degrees of pointing scatter, 40 counts of
sensor noise, a fresh instrument each), guided by :class:`distoxcal.guidance.Guide` until its
stop rule holds or 80 shots; each named shot is deleted and taken again, as a careful caver
does. The true RMS direction error is that of the final calibration (of the running fit's kind,
as ``device calibrate`` computes it: :func:`distoxcal.guidance.fitting.model_options`, with the
non-linear terms the simulated DistoX2 accepts) over 400 noise-free random orientations of the
known truth. The fixed
56-shot protocol runs on the same cavers (the same instrument and seed, no guidance).

    .venv/bin/python benches/guided.py [--sessions 100]
"""

from __future__ import annotations

import argparse
import itertools
import platform
import time
import warnings
from dataclasses import dataclass, field
from typing import Any

import numpy as np

import distoxcal
from distoxcal.coverage import WARN_BELOW, coverage
from distoxcal.device.sim.caver import (
    Caver,
    GuidedRun,
    Mistake,
    doubled_roll,
    one_of_each,
)
from distoxcal.fields import gm_angle
from distoxcal.guidance import Guide
from distoxcal.guidance.fitting import model_options
from distoxcal.guidance.fitting import quick_refit as _quick_fit  # the guide's own quick fit
from distoxcal.instruments import nonlinear_allowed
from distoxcal.simulate import FV, Truth, _truth

ACCEPT = {"moved": ("moved",), "skipped-roll": ("doubled-roll",),
          "iron-field": ("iron-field", "iron-angle"), "iron-angle": ("iron-angle", "iron-field"),
          "doubled-roll": ("doubled-roll",)}


def named_in_time(run: GuidedRun, caver: Caver
                  ) -> tuple[list[tuple[str, float, bool]], list[str], list[str]]:
    """Each mistake made (its kind, its size, named in time?), the check that named each clean
    shot (or pair of shots), and a line for each mistake not named in time (when it was named,
    if ever)."""
    start = next((u.shot for u in run.updates if u.fit is not None and u.shot), 10**9)
    made = {t.number: t for t in caver.made if t.number <= run.taken}
    mistakes = []
    late = []
    for t in made.values():
        deadline = max(t.number, start) + 2
        named_at = [u.shot for u in run.updates if u.shot is not None for p in u.problems
                    if t.number in p.shots and p.code in ACCEPT[t.mistake or ""]]
        ok = any(k <= deadline for k in named_at)
        mistakes.append((t.mistake or "", float(t.size or 0.0), ok))
        if not ok:
            late.append(f"{t.mistake} {float(t.size or 0.0):.3g} at shot {t.number} (the "
                        f"running fit from shot {start}, deadline {deadline}): "
                        + (f"named at shot {named_at[0]}" if named_at else "never named"))
    false: dict[tuple[int, ...], str] = {}
    for u in run.updates:
        for p in u.problems:
            if p.code == "doubled-roll":
                if not any(s in made for s in p.shots):
                    false.setdefault(p.shots, p.code)
            elif p.shots[0] not in made:
                false.setdefault(p.shots, p.code)
    return mistakes, sorted(false.values()), late


def true_angles(caver: Caver) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The G-M angle of every shot the caver took, under the true calibration, off the median
    of the clean shots' (degrees), which shots are angle faults and which are clean: what a
    check of each shot's own reading that knew the instrument perfectly would judge."""
    ang = gm_angle(caver.truth.fields(np.array(caver.raws, dtype=np.float64)))
    fault = np.array([t.mistake == "iron-angle" for t in caver.taken])
    clean = np.array([t.mistake is None for t in caver.taken])
    return ang - np.median(ang[clean]), fault, clean


ORACLE_LIMITS = (0.6, 0.7, 0.75, 0.8, 0.9)
"""G-M angle limits (degrees) at which the check that knows the truth is counted."""

ANGLE_BINS = (1.0, 1.25, 1.5, 2.0, 3.0)
"""Edges of the angle faults' sizes (degrees) for the rate named in time."""


FIRMWARE = "2.5"
"""The simulated DistoX2's firmware (``device simulate --family x310``): it accepts non-linear
terms, so the session fits them as ``device calibrate`` does on that instrument (and the fixed
protocol's ``auto`` weighs them)."""

NONLINEAR = nonlinear_allowed("x310", FIRMWARE)[0]
"""Whether the simulated instrument accepts non-linear terms: the session's model."""

MAX_SHOTS = {0.3: 80, 0.15: 120}
"""``--max-shots`` of each target: the default 80 at 0.3; at 0.15 the bound's worst direction
needs about 1.5 times the standard 56 shots, so 120 lets most sessions reach it."""


@dataclass(frozen=True)
class QuadraticM(Truth):
    """A truth the fitted models cannot represent: the magnetometer reads the field scaled by
    ``1 + k (u . m)^2``, m the field's unit direction in the instrument's frame and u a fixed
    unit vector."""

    u: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0]))
    k: float = 0.003

    def raw(self, g_unit: np.ndarray, m_unit: np.ndarray) -> np.ndarray:
        """Raw counts of unit fields, the magnetometer's reading scaled."""
        m = np.atleast_2d(m_unit)
        scale = 1.0 + self.k * (m @ self.u) ** 2
        return super().raw(g_unit, m * scale[:, None])


CASES = {
    "careful": "careful cavers, the standard truth",
    "mistakes": "one mistake of each kind (moved, skipped roll, |M|, G-M angle) and a doubled "
                "roll",
    "nl003": "non-linear terms nL, sd 0.003 per axis (the fits have them: a DistoX2 accepts "
             "them)",
    "nl01": "non-linear terms nL, sd 0.01 per axis",
    "mquad": "a magnetometer scaled by 1 + 0.003 (u . m)^2",
}
"""The cases: what the caver and the instrument are."""


def make_caver(seed: int, case: str) -> Caver:
    """The caver of a case: its instrument's truth and its mistakes."""
    mistakes: list[Mistake] = []
    truth = None
    if case == "mistakes":
        mistakes = one_of_each(seed)
        mistakes.append(doubled_roll(seed, mistakes))
    elif case in ("nl003", "nl01"):
        rng = np.random.default_rng(30_000 + seed)
        truth = _truth(rng, 0.003 if case == "nl003" else 0.01)
    elif case == "mquad":
        rng = np.random.default_rng(40_000 + seed)
        t = _truth(rng, 0.0)
        u = rng.normal(size=3)
        truth = QuadraticM(t.aG, t.bG, t.aM, t.bM, t.nL, t.dip, u / np.linalg.norm(u))
    return Caver(seed, mistakes=mistakes, truth=truth)


def final(shots: Any) -> Any:
    """The calibration ``device calibrate`` computes at the stop: the running fit's kind."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return distoxcal.calibrate(shots, **model_options(NONLINEAR))


def session(seed: int, target: float, case: str) -> dict[str, Any]:
    """One guided session and what came of it: stopped by the rule (the bound), and, shots
    going on after it, where the angle coverage also reaches TopoDroid's 95%."""
    caver = make_caver(seed, case)
    guide = Guide(target=target, nonlinear=NONLINEAR)
    caver.follow(lambda: guide.next)
    updates: list[Any] = []
    max_shots = MAX_SHOTS[target]
    at_rule: dict[str, Any] | None = None
    at_cov: dict[str, Any] | None = None
    while len(caver.taken) < max_shots:
        raw, raw2 = caver.take()
        updates.append(guide.add(raw, raw2))
        for p in updates[-1].new_problems:
            if p.code != "doubled-roll" and p.shots[0] in guide.numbers:
                updates.append(guide.delete(p.shots[0]))
        if not guide.last.stop.ready:
            continue
        shots = guide.shots()
        cov = coverage(shots).raw
        if at_rule is None:
            r = final(shots)
            at_rule = {"shots": len(caver.taken), "true": caver.score(r.coefficients),
                       "coverage": cov, "updates": len(updates)}
        if cov >= WARN_BELOW:
            r = final(shots)
            at_cov = {"shots": len(caver.taken), "true": caver.score(r.coefficients)}
            break
    run = GuidedRun(tuple(updates[:at_rule["updates"]] if at_rule else updates),
                    "target" if at_rule else "max-shots",
                    at_rule["shots"] if at_rule else len(caver.taken))
    if at_rule is None:
        r = final(guide.shots())
        at_rule = {"shots": len(caver.taken), "true": caver.score(r.coefficients),
                   "coverage": coverage(guide.shots()).raw}
    named, false, late = named_in_time(run, caver)
    dev, fault, clean = true_angles(caver)
    times = [u.elapsed_ms for u in run.updates if u.event == "shot" and u.fit is not None]
    doubled = [ok for kind, _, ok in named if kind == "doubled-roll"]
    return {"shots": run.taken, "reason": run.stop_reason, "true": at_rule["true"],
            "coverage": at_rule["coverage"],
            "cov_shots": None if at_cov is None else at_cov["shots"],
            "cov_true": None if at_cov is None else at_cov["true"],
            "mistakes": named, "doubled": doubled,
            "false": false, "late": late, "times": times, "true_angle": dev,
            "angle_fault": fault, "clean": clean}


def fixed(seed: int) -> dict[str, Any]:
    """The fixed 56-shot protocol on the same caver."""
    caver = Caver(seed)
    rows = [caver.take()[0] for _ in range(56)]
    shots = distoxcal.Shots.from_arrays(np.array(rows), groups=np.repeat(np.arange(1, 15), 4))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        r = distoxcal.calibrate(shots, algorithm="auto", family="x310", firmware=FIRMWARE)
    return {"true": caver.score(r.coefficients)}


def angle_report(label: str, target: float, rs: list[dict[str, Any]]) -> str:
    """A table row: the angle faults named in time by size, and what a check of each shot's own
    reading under the true calibration does at each limit of :data:`ORACLE_LIMITS` (the faults
    within the limit, which it misses; the sessions with a clean shot beyond it, which it
    names)."""
    sizes = [(size, ok) for r in rs for kind, size, ok in r["mistakes"] if kind == "iron-angle"]
    cells = []
    for lo, hi in itertools.pairwise(ANGLE_BINS):
        inside = [ok for size, ok in sizes if lo <= size < hi or size == hi == ANGLE_BINS[-1]]
        cells.append(f"{sum(inside)}/{len(inside)}" if inside else "-")
    for lim in ORACLE_LIMITS:
        missed = sum(int(np.sum(np.abs(r["true_angle"][r["angle_fault"]]) < lim)) for r in rs)
        clean = sum(1 for r in rs if np.any(np.abs(r["true_angle"][r["clean"]]) > lim))
        cells.append(f"{missed if sizes else '-'} / {clean}")
    return f"| {label} | {target} | " + " | ".join(cells) + " |"


def angle_header() -> str:
    """The header of :func:`angle_report`'s table."""
    bins = [f"named, {lo:g}-{hi:g} deg" for lo, hi in itertools.pairwise(ANGLE_BINS)]
    lims = [f"true cal. at {lim:g} deg: faults within / sessions naming" for lim in ORACLE_LIMITS]
    cols = ["case", "target", *bins, *lims]
    return "| " + " | ".join(cols) + " |\n|" + "---|" * len(cols)


LEVERAGE_AT = (16, 18, 20, 24, 28, 32, 40, 56)
"""Shot counts at which :func:`leverage` measures."""


def leverage(seeds: int) -> str:
    """How much of a shot's G-M angle fault the running fit takes up, by shot count: a 1 degree
    fault put into one shot's reading (as the simulated caver makes it: M turned across G),
    the guide's quick fit with that shot in, and the part of the fault its angle deviation
    lost (the shot's leverage h; the guide's judged statistic keeps the root of 1 - h of a
    fault and the whole of the noise). Careful cavers following the design by themselves."""
    out: dict[int, list[float]] = {n: [] for n in LEVERAGE_AT}

    def angle(cal: np.ndarray) -> np.ndarray:
        a = gm_angle(cal)
        dev: np.ndarray = a - np.median(a)
        return dev

    for seed in range(seeds):
        caver = Caver(seed)
        for _ in range(max(LEVERAGE_AT)):
            caver.take()
        raws = np.array(caver.raws, dtype=np.float64)
        t = caver.truth
        for n in LEVERAGE_AT:
            raw = raws[:n]
            groups = np.repeat(np.arange(1, n // 4 + 2), 4)[:n]
            base = _quick_fit(raw, groups, set())
            if base is None:
                continue
            a0 = angle(base.apply(raw))
            for i in range(0, n, 2):
                f = t.fields(raw[i])[0]
                g, m = f[:3], f[3:]
                axis = np.cross(g, m) / np.linalg.norm(np.cross(g, m))
                a = np.radians(1.0)
                turned = m * np.cos(a) + np.cross(axis, m) * np.sin(a)
                bad = raw.copy()
                bad[i, 3:] = np.linalg.solve(t.aM, turned - t.bM) * FV
                fit = _quick_fit(bad, groups, set())
                if fit is not None:
                    out[n].append(1.0 - abs(angle(fit.apply(bad))[i] - a0[i]))
    rows = ["| shots | h, median | 10th pct | 90th pct | n h, median | sqrt(1 - h), median |",
            "|---|---|---|---|---|---|"]
    for n, hs in out.items():
        h = np.array(hs)
        if len(h):
            rows.append(f"| {n} | {np.median(h):.2f} | {np.percentile(h, 10):.2f} | "
                        f"{np.percentile(h, 90):.2f} | {n * np.median(h):.1f} | "
                        f"{np.median(np.sqrt(np.clip(1 - h, 0, 1))):.2f} |")
    return "\n".join(rows)


def main() -> None:
    """Run every case and print the table."""
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--sessions", type=int, default=100)
    ap.add_argument("--cases", default=",".join(
        [f"{c}:{x}" for c in CASES for x in ("0.3", "0.15")] + ["fixed"]),
                    help="the cases to run, comma-separated (to share them between processes)")
    ap.add_argument("--times", action="store_true",
                    help="print every update's time too (to pool those of several processes)")
    ap.add_argument("--first-seed", type=int, default=0,
                    help="the first session's seed (the others follow): seeds the rules were "
                         "not tuned on")
    ap.add_argument("--leverage", type=int, default=0, metavar="SEEDS",
                    help="only measure the running fit's leverage on a shot's G-M angle, over "
                         "SEEDS careful cavers")
    ap.add_argument("--misses", action="store_true",
                    help="list each mistake not named in time, by seed, and when it was named, "
                         "and the checks that named a clean shot, by seed")
    args = ap.parse_args()
    if args.leverage:
        print(leverage(args.leverage))
        return
    cases = set(args.cases.split(","))
    n = args.sessions
    seeds = range(args.first_seed, args.first_seed + n)
    print(f"machine: {platform.processor() or platform.machine()}, Python "
          f"{platform.python_version()}, date {time.strftime('%Y-%m-%d')}, {n} sessions per case, "
          f"seeds {seeds.start} to {seeds.stop - 1}")
    print("| case | target (max shots) | stopped by rule | shots to stop, median | 95th pct | "
          "true RMS at stop, median | 95th pct | true RMS <= target (of those stopped) | "
          "coverage at stop, median | with coverage >= 95% too: reached | shots, median | "
          "95th pct | true RMS <= target | mistakes named in time | doubled roll named | "
          "sessions naming a clean shot |")
    print("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    times: list[float] = []
    notes: list[str] = []
    for case in CASES:
        for target in (0.3, 0.15):
            if f"{case}:{target:g}" not in cases:
                continue
            t0 = time.perf_counter()
            rs = [session(s, target, case) for s in seeds]
            shots = np.array([r["shots"] for r in rs])
            true = np.array([r["true"] for r in rs])
            by_rule = [r for r in rs if r["reason"] == "target"]
            honest = np.mean([r["true"] <= target for r in by_rule]) if by_rule else float("nan")
            cov = [r for r in rs if r["cov_shots"] is not None]
            cov_shots = np.array([r["cov_shots"] for r in cov]) if cov else np.array([np.nan])
            cov_honest = np.mean([r["cov_true"] <= target for r in cov]) if cov else np.nan
            made = sum(len(r["mistakes"]) for r in rs)
            named = sum(ok for r in rs for _, _, ok in r["mistakes"])
            doubled = [all(r["doubled"]) for r in rs if r["doubled"]]
            false = sum(1 for r in rs if r["false"])
            by_check = {c: sum(1 for r in rs if c in r["false"])
                        for c in sorted({c for r in rs for c in r["false"]})}
            for r in rs:
                times += r["times"]
            print(f"| {case} | {target} ({MAX_SHOTS[target]}) | {len(by_rule)}/{n} | "
                  f"{np.median(shots):.0f} | {np.percentile(shots, 95):.0f} | "
                  f"{np.median(true):.3f} | {np.percentile(true, 95):.3f} | "
                  f"{100 * honest:.0f}% | {np.median([r['coverage'] for r in rs]):.1f}% | "
                  f"{len(cov)}/{n} | {np.median(cov_shots):.0f} | "
                  f"{np.percentile(cov_shots, 95):.0f} | {100 * cov_honest:.0f}% | "
                  f"{named}/{made} | {sum(doubled)}/{len(doubled)} | {false}/{n} |",
                  flush=True)
            print(f"<!-- {case} {target}: {time.perf_counter() - t0:.0f} s; sessions naming a "
                  "clean shot, by check: " + (", ".join(f"{c} {k}" for c, k in by_check.items())
                                             or "none") + " -->", flush=True)
            notes.append(angle_report(case, target, rs))
            if args.misses:
                for seed, r in zip(seeds, rs, strict=True):
                    for line in r["late"]:
                        print(f"<!-- {case} {target}, seed {seed}: {line} -->", flush=True)
                    if r["false"]:
                        print(f"<!-- {case} {target}, seed {seed}: a clean shot named by "
                              + ", ".join(r["false"]) + " -->", flush=True)
    if "fixed" in cases:
        fx = np.array([fixed(s)["true"] for s in seeds])
        print(f"| fixed 56-shot protocol, same cavers (careful) | - | - | 56 | 56 | "
              f"{np.median(fx):.3f} | {np.percentile(fx, 95):.3f} | "
              f"{100 * np.mean(fx <= 0.3):.0f}% <= 0.3, {100 * np.mean(fx <= 0.15):.0f}% <= 0.15 "
              "| - | - |")
    if notes:
        print("\nG-M angle faults named in time by size, and a check of each shot's own reading "
              "under the true calibration (faults it misses / sessions in which it names a clean "
              "shot):")
        print(angle_header())
        print("\n".join(notes))
    t = np.array(times)
    if not times:
        return
    print(f"\nper-shot update (placement, checks, running fit, bound) over {len(t)} updates from "
          f"the 16th shot on: median {np.median(t):.1f} ms, 95th percentile "
          f"{np.percentile(t, 95):.1f} ms, max {t.max():.1f} ms")
    if args.times:
        print("update times, ms: " + " ".join(f"{x:.2f}" for x in t))


if __name__ == "__main__":
    main()
