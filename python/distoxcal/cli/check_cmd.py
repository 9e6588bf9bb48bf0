"""``distoxcal check FILE`` (survey shots) and ``distoxcal check-raw FILE --calib A ...``."""

from __future__ import annotations

import argparse
import os
from types import SimpleNamespace
from typing import Any

from distoxcal.checks import check_raw, check_survey
from distoxcal.cli.options import add_json, print_json
from distoxcal.errors import OptionError


def register(sub: Any) -> None:
    """Add the commands to the parser."""
    p = sub.add_parser(
        "check", help="check a calibration with survey shots",
        description="Check survey legs shot at several rolls, forward against back, and "
                    "triangle closures. FILE is the checks CSV (from,to,length,azimuth,clino,"
                    "roll) or a Survex .svx file.")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--roll-spread", type=float, default=0.5, metavar="DEG",
                   help="flag a leg whose shot is further than this from its mean (default 0.5)")
    p.add_argument("--back", type=float, default=1.0, metavar="DEG",
                   help="flag a leg and its reverse that disagree by more (default 1.0)")
    add_json(p)
    p.set_defaults(run=run_check)
    r = sub.add_parser(
        "check-raw", help="judge raw check shots under calibrations",
        description="Judge check shots taken in calibration mode (the simple CSV with columns "
                    "leg and back) under each calibration, and rank the calibrations by how "
                    "well they make each leg's rolls and its back shots agree. A calibration "
                    "is a stored calibration's name (its latest result) or a result's JSON "
                    "file (distoxcal calibrate --json).")
    r.add_argument("file", metavar="FILE")
    r.add_argument("--calib", action="append", required=True, metavar="NAME",
                   help="a calibration to judge (repeat for several)")
    r.add_argument("--instrument", metavar="NAME", default=None,
                   help="the instrument, where two have a calibration of that name")
    r.add_argument("--roll-spread", type=float, default=0.5, metavar="DEG",
                   help="flag a leg whose forward shots spread more (RMS, default 0.5)")
    r.add_argument("--back", type=float, default=1.0, metavar="DEG",
                   help="flag a leg whose back shots disagree by more (default 1.0)")
    add_json(r)
    r.set_defaults(run=run_check_raw)


def run_check(args: argparse.Namespace) -> int:
    """Run ``check``."""
    c = check_survey(args.file, roll_spread_deg=args.roll_spread, back_deg=args.back)
    if args.json:
        print_json(c.to_dict())
        return 0
    print(f"{args.file}: {len(c.legs)} legs, {len(c.triangles)} triangles")
    print("  leg            shots+back  spread RMS°  max°    back°  flags")
    for leg in c.legs:
        back = "      -" if leg["back_deg"] is None else f"{leg['back_deg']:7.3f}"
        flags = ",".join(w for w, f in (("roll", leg["roll_flagged"]),
                                         ("back", leg["back_flagged"])) if f)
        name = f"{leg['from']}-{leg['to']}"
        counts = f"{leg['shots']}+{leg['back_shots']}"
        print(f"  {name:14s} {counts:>10s}  {leg['spread_rms_deg']:10.3f} "
              f"{leg['spread_max_deg']:6.3f} {back}  {flags}")
    for t in c.triangles:
        print(f"  triangle {'-'.join(t['stations'])}: closure {t['closure']:.3f} m of "
              f"{t['loop_length']:.2f} m ({t['percent']:.2f}%, {t['closure_deg']:.3f}°)"
              + ("  flagged" if t["flagged"] else ""))
    print("flagged: " + (", ".join(c.flagged) if c.flagged else "none"))
    return 0


def _calibration(name: str, args: argparse.Namespace) -> Any:
    """A calibration's coefficients, from a JSON result file or the store."""
    if os.path.isfile(name) and name.lower().endswith(".json"):
        from distoxcal.result import CalibrationResult

        with open(name, encoding="utf-8") as f:
            return CalibrationResult.from_json(f.read())
    from distoxcal.cli.store_common import open_store

    with open_store(args) as st:
        stored = st.latest_result(name, instrument=args.instrument)
    if stored is None:
        raise OptionError("--calib", name, "a calibration with a computed or stored result")
    if stored.results:
        return stored.results[0]
    sets = stored.coefficients()
    if not sets:
        raise OptionError("--calib", name, "a calibration with coefficients")
    return SimpleNamespace(**{k: sets[0][k] for k in ("aG", "bG", "aM", "bM", "nL")})


def run_check_raw(args: argparse.Namespace) -> int:
    """Run ``check-raw``."""
    cals = {name: _calibration(name, args) for name in args.calib}
    rep = check_raw(args.file, cals, roll_spread_deg=args.roll_spread, back_deg=args.back)
    if args.json:
        print_json(rep.to_dict())
        return 0
    print(f"{args.file}: calibrations ranked by the RMS of roll spreads and forward/back angles")
    for k, r in enumerate(rep.ranking, start=1):
        back = "n/a" if r["back_rms_deg"] is None else f"{r['back_rms_deg']:.3f}°"
        print(f"{k}. {r['name']}: score {r['score_deg']:.3f}° (roll spread RMS "
              f"{r['spread_rms_deg']:.3f}°, forward/back RMS {back})")
        for leg in r["legs"]:
            b = "-" if leg["back_deg"] is None else f"{leg['back_deg']:.3f}°"
            flags = ",".join(w for w, f in (("roll", leg["roll_flagged"]),
                                             ("back", leg["back_flagged"])) if f)
            print(f"     leg {leg['leg']}: {leg['forward']} forward, {leg['back']} back; "
                  f"spread {leg['spread_rms_deg']:.3f}°, back {b}  {flags}")
    return 0
