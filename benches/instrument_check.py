"""The instrument-check benchmark (``make bench``): how often an 8-shot check passes, is doubtful
or fails, on unchanged instruments and on instruments changed since their calibration.

Each simulated instrument (seeds 70001 to 71000 by default, which no rule of the check was set
on) is calibrated once per pointing scatter (0.2 and 0.5 degrees: the calibration's 56 shots of
``beyond.md`` 4's model, 40 counts of sensor noise, ``distoxcal.calibrate`` with its defaults),
and that one calibration judges every case's check (``judge_check`` under ``check_basis``). A
check is the default protocol, ``fore-back``: one leg forward at 4 rolls, then back at 4, taken
by the same caver (the same pointing scatter, :func:`distoxcal.sim_check.simulate_check`). The
cases: unchanged, and each kind of change (``hard-iron`` a battery, ``soft-iron`` a holster,
``knock``, ``laser``) at 0.25, 0.5, 1 and 2 degrees of RMS direction error over the sphere under
the unchanged calibration, along one random axis per instrument and kind (the same for the four
sizes). Every case of one instrument and scatter takes the same check draw (legs, rolls,
pointing, noise): the cases differ by the change alone.

Goals (issue 25): at most 1.5% fail on unchanged instruments; at least 90% fail for any change
of 1 degree or more at 0.2 degrees of scatter (the rate at 0.5 stated); the detection rate at
0.5 degrees of change stated; the reasons named in at least 80% of the failures those of the
README's table. Prints Markdown for BENCHMARKS.md and the README's table; ``--json FILE`` keeps
every count.

    nice -n 10 .venv/bin/python benches/instrument_check.py [--instruments 1000]
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
import warnings
from collections import Counter, defaultdict
from typing import Any

import numpy as np
from tqdm import tqdm

import distoxcal
from distoxcal.check_basis import check_basis
from distoxcal.instrument_check import judge_check
from distoxcal.sim_change import CHANGE_KINDS, change_for_size
from distoxcal.sim_check import simulate_check
from distoxcal.simulate import simulate

SIZES = (0.25, 0.5, 1.0, 2.0)
SCATTERS = (0.2, 0.5)
LEVELS = ("pass", "doubtful", "fail")
SENSOR = {"hard-iron": "magnetometer", "soft-iron": "magnetometer", "knock": "accelerometer",
          "laser": "laser"}
"""The sensor a check should name for each kind of change."""
EXPECTED = {"hard-iron": ("field-anomaly",), "soft-iron": ("field-anomaly",),
            "knock": ("field-anomaly",), "laser": ("roll-spread",)}
"""The reason each kind of change was expected to show, set before the benchmark ran from what
each does (the issue's words): a battery, a holster and a knock change |M| or the G-M angle
(``field-anomaly``, beside the failing test); a laser offset leaves the field alone and spreads
one leg's shots over a cone about it as the instrument rolls (``roll-spread``)."""
ROW_SHARE = 0.25
"""A reason belongs to a kind's row of the README's table when at least this share of the
kind's failures name it."""


def _axis(seed: int, kind: str) -> tuple[float, float, float]:
    """One random axis per instrument and kind (for ``laser`` across the laser)."""
    rng = np.random.default_rng([seed, 26, CHANGE_KINDS.index(kind)])
    if kind == "laser":
        phi = float(rng.uniform(0, 2 * np.pi))
        return (0.0, float(np.cos(phi)), float(np.sin(phi)))
    v = rng.normal(size=3)
    v /= np.linalg.norm(v)
    return (float(v[0]), float(v[1]), float(v[2]))


def cases() -> list[tuple[str, str | None, float]]:
    """Every case: its name, the kind of change (None: unchanged) and its size."""
    return [("unchanged", None, 0.0)] + [(f"{k} {s:g}°", k, s) for k in CHANGE_KINDS
                                         for s in SIZES]


def one_instrument(seed: int, scatter: float, si: int) -> list[dict[str, Any]]:
    """Every case's check of one instrument at one scatter: level, reasons and sensor."""
    sim = simulate(seed, point=scatter, test_shots=1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = distoxcal.calibrate(sim.shots, crossval=False)
    basis = check_basis(result, sim.shots)
    out = []
    for name, kind, size in cases():
        change = None if kind is None else change_for_size(kind, size, result,
                                                           axis=_axis(seed, kind))
        check = simulate_check(sim.truth, rng=np.random.default_rng([seed, 27, si]),
                               point=scatter, change=change)
        r = judge_check(check.checks, basis)
        out.append({"case": name, "kind": kind, "size": size, "level": r.level,
                    "reasons": sorted({x.code for x in r.reasons}),
                    "fail_reasons": sorted({x.code for x in r.reasons if x.level == "fail"}),
                    "sensor": r.sensor, "score_deg": r.figures.get("score_deg")})
    return out


def _pct(n: int, total: int) -> str:
    return f"{100.0 * n / total:.1f}%" if total else "–"


def table(rows: list[dict[str, Any]], scatter: float) -> list[str]:
    """The Markdown table of one scatter: each case's levels, the reasons of its failures and
    the sensor they name."""
    lines = [f"Pointing scatter {scatter:g}° ({len(rows) // len(cases())} instruments):", "",
             "| case | pass | doubtful | fail | reasons named in the failures | sensor named "
             "in the failures | reasons of the doubtful |",
             "|---|---|---|---|---|---|---|"]
    by: dict[str, list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        by[r["case"]].append(r)
    for name, _, _ in cases():
        rs = by[name]
        n = len(rs)
        lv = Counter(r["level"] for r in rs)
        fails = [r for r in rs if r["level"] == "fail"]
        codes = Counter(c for r in fails for c in r["reasons"])
        sensors = Counter(r["sensor"] or "none" for r in fails)
        doubt = Counter(c for r in rs if r["level"] == "doubtful" for c in r["reasons"])
        why = ", ".join(f"{c} {_pct(k, len(fails))}" for c, k in codes.most_common()) or "–"
        who = ", ".join(f"{s} {_pct(k, len(fails))}" for s, k in sensors.most_common()) or "–"
        dwhy = ", ".join(f"{c} {k}" for c, k in doubt.most_common()) or "–"
        lines.append(f"| {name} | {_pct(lv['pass'], n)} | {_pct(lv['doubtful'], n)} | "
                     f"{_pct(lv['fail'], n)} | {why} | {who} | {dwhy} |")
    return lines


def _fails(rows: list[dict[str, Any]], kind: str) -> list[dict[str, Any]]:
    return [r for r in rows if r["kind"] == kind and r["level"] == "fail"]


def row(rows: list[dict[str, Any]], kind: str) -> tuple[list[str], str]:
    """A kind's row of the README's table, as the benchmark finds it: the reasons named in at
    least :data:`ROW_SHARE` of its failures (every size and scatter), most named first, and the
    sensor its failures name most."""
    fails = _fails(rows, kind)
    codes = Counter(c for r in fails for c in r["reasons"])
    sensors = Counter(r["sensor"] or "none" for r in fails)
    return ([c for c, n in codes.most_common() if n >= ROW_SHARE * len(fails)],
            sensors.most_common(1)[0][0] if sensors else "none")


def of_the_table(rows: list[dict[str, Any]], kind: str) -> tuple[float, float, float, int]:
    """Of a kind's failures: the share whose reasons are those of its row (at least one of
    them, none else), the share that also name the row's sensor, the share naming the
    reasons of :data:`EXPECTED`, and how many failures there were."""
    fails = _fails(rows, kind)
    if not fails:
        return 0.0, 0.0, 0.0, 0
    reasons, sensor = row(rows, kind)
    ok = [r for r in fails if r["reasons"] and set(r["reasons"]) <= set(reasons)]
    named = [r for r in ok if r["sensor"] == sensor]
    expected = [r for r in fails if all(c in r["reasons"] for c in EXPECTED[kind])]
    n = len(fails)
    return len(ok) / n, len(named) / n, len(expected) / n, n


def goals(rows: dict[float, list[dict[str, Any]]]) -> list[str]:
    """Each goal, the figure measured and whether it holds."""
    def rate(sc: float, pred: Any) -> tuple[int, int]:
        rs = [r for r in rows[sc] if pred(r)]
        return sum(r["level"] == "fail" for r in rs), len(rs)

    out = []
    for sc in rows:
        f, n = rate(sc, lambda r: r["kind"] is None)
        out.append(f"- unchanged instruments failed, scatter {sc:g}°: {f} of {n} "
                   f"({_pct(f, n)}; goal at most 1.5%: {'holds' if f <= 0.015 * n else 'FAILS'})")
    for sc in rows:
        worst = []
        for k in CHANGE_KINDS:
            for s in SIZES:
                if s >= 1.0:
                    f, n = rate(sc, lambda r, k=k, s=s: r["kind"] == k and r["size"] == s)
                    worst.append((f / n if n else 0.0, f"{k} {s:g}°"))
        lo, which = min(worst)
        tag = ("goal at least 90%: " + ("holds" if lo >= 0.9 else "FAILS")) if sc == 0.2 else \
            "stated"
        out.append(f"- changes of 1° or more, scatter {sc:g}°: the lowest fail rate "
                   f"{100 * lo:.1f}% ({which}); {tag}")
    for sc in rows:
        parts = []
        for k in CHANGE_KINDS:
            f, n = rate(sc, lambda r, k=k: r["kind"] == k and r["size"] == 0.5)
            parts.append(f"{k} {_pct(f, n)}")
        out.append(f"- detection (fail) at 0.5° of change, scatter {sc:g}°: " + ", ".join(parts))
    allrows = [r for rs in rows.values() for r in rs]
    for k in CHANGE_KINDS:
        ok, named, expected, n = of_the_table(allrows, k)
        reasons, sensor = row(allrows, k)
        out.append(f"- {k}: of {n} failures, {100 * ok:.1f}% name the reasons of its row "
                   f"({', '.join(reasons) or 'none'}) and no other (goal at least 80%: "
                   f"{'holds' if ok >= 0.8 else 'FAILS'}), {100 * named:.1f}% with the row's "
                   f"sensor ({sensor}; expected the {SENSOR[k]}); {100 * expected:.1f}% name "
                   f"{' and '.join(EXPECTED[k])}, the reason expected before the run")
    return out


def readme_table(rows: dict[float, list[dict[str, Any]]]) -> list[str]:
    """The README's table: each kind, the reasons a check names for it and the sensor."""
    allrows = [r for rs in rows.values() for r in rs]
    what = {"hard-iron": "a hard-iron shift (a new battery, a magnetised part)",
            "soft-iron": "a soft-iron change (a holster with a steel clip)",
            "knock": "a knock: the accelerometer turned against the magnetometer",
            "laser": "a laser offset: the laser turned against both sensors"}
    lines = ["| change | reasons a check names (share of its failures) | likely sensor named | "
             "fails at 0.5° / 1° / 2° (scatter 0.2°) | at 0.5° / 1° / 2° (scatter 0.5°) |",
             "|---|---|---|---|---|"]
    for k in CHANGE_KINDS:
        fails = _fails(allrows, k)
        codes = Counter(c for r in fails for c in r["reasons"])
        reasons, s = row(allrows, k)
        why = ", ".join(f"`{c}` ({_pct(codes[c], len(fails))})" for c in reasons)
        n = sum(r["sensor"] == s for r in fails)
        at = []
        for sc in rows:
            cell = []
            for size in (0.5, 1.0, 2.0):
                rs = [r for r in rows[sc] if r["kind"] == k and r["size"] == size]
                cell.append(_pct(sum(r["level"] == "fail" for r in rs), len(rs)))
            at.append(" / ".join(cell))
        lines.append(f"| {what[k]} | {why} | {s} ({_pct(n, len(fails))}) | {' | '.join(at)} |")
    return lines


def machine() -> str:
    """The processor's name and the cores."""
    name = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            name = next((ln.split(":", 1)[1].strip() for ln in f if ln.startswith("model name")),
                        name)
    except OSError:
        pass
    return f"{name}, {os.cpu_count()} cores, Python {platform.python_version()}"


def main() -> None:
    """Run the benchmark and print its tables."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--instruments", type=int, default=1000, help="per case (default 1000)")
    ap.add_argument("--first", type=int, default=70001, help="first seed (default 70001)")
    ap.add_argument("--json", metavar="FILE", help="keep every check's outcome here")
    args = ap.parse_args()
    seeds = range(args.first, args.first + args.instruments)
    rows: dict[float, list[dict[str, Any]]] = {sc: [] for sc in SCATTERS}
    load0, t0 = os.getloadavg(), time.perf_counter()
    with tqdm(total=len(seeds) * len(SCATTERS), desc="instrument check", unit="instrument") \
            as bar:
        for seed in seeds:
            for si, sc in enumerate(SCATTERS):
                rows[sc] += one_instrument(seed, sc, si)
                bar.update()
    took, load1 = time.perf_counter() - t0, os.getloadavg()
    print(f"\n8-shot fore-back checks of {len(seeds)} simulated instruments per case (seeds "
          f"{seeds[0]} to {seeds[-1]}), {datetime.datetime.now():%Y-%m-%d %H:%M}; "
          f"{machine()}; load average "
          f"{load0[0]:.2f} at the start, {load1[0]:.2f} at the end; {took:.0f} s.\n")
    for sc in SCATTERS:
        print("\n".join(table(rows[sc], sc)) + "\n")
    print("Goals:\n" + "\n".join(goals(rows)) + "\n")
    print("README table:\n\n" + "\n".join(readme_table(rows)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"seeds": [seeds[0], seeds[-1]], "rows": {str(k): v for k, v in
                                                               rows.items()}}, f)


if __name__ == "__main__":
    main()
