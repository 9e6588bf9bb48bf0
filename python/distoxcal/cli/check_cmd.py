"""``distoxcal check FILE`` (survey shots) and ``distoxcal check-raw FILE --calib A ...``."""

from __future__ import annotations

import argparse
import os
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
        "check-raw", help="judge raw check shots against calibrations",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        description="Judge check shots taken in calibration mode (the simple CSV with columns "
                    "leg and back) against each calibration: pass, doubtful or fail, with "
                    "reasons, and rank the calibrations by how well they make each leg's rolls "
                    "and its back shots agree. A calibration is a stored calibration's name "
                    "(its latest result, judged with its own shots) or a result's JSON file "
                    "(distoxcal calibrate --json: ranked, but without its shots nothing to "
                    "score the check against). With --instrument and no --calib, the "
                    "instrument's calibration in force (the result last written). Exit code "
                    "4 when the check fails against the calibration in force (--instrument), "
                    "else against the first --calib.",
        epilog=TEST_HELP)
    r.add_argument("file", metavar="FILE")
    r.add_argument("--calib", action="append", default=None, metavar="NAME",
                   help="a calibration to judge against (repeat for several)")
    r.add_argument("--instrument", metavar="NAME", default=None,
                   help="the instrument checked: the check is stored in its history, judged "
                        "against its calibration in force (the result last written); also "
                        "whose calibration of a --calib name, where two have one")
    r.add_argument("--no-store", dest="store", action="store_false",
                   help="with --instrument, judge only: keep nothing in the store")
    r.add_argument("--pointing", type=float, default=None, metavar="DEG",
                   help="your pointing scatter per axis (default: what the calibration's "
                        "groups showed)")
    r.add_argument("--alpha", type=float, default=0.01, metavar="A",
                   help="the chance that an unchanged instrument fails (default 0.01)")
    r.add_argument("--protocol", default=None, metavar="SPEC",
                   help="the protocol the shots followed, for the record: fore-back, "
                        "four-faces or legs like F4B4 (default: the file's own shape)")
    r.add_argument("--roll-spread", type=float, default=0.5, metavar="DEG",
                   help="flag a leg whose forward shots spread more (RMS, default 0.5)")
    r.add_argument("--back", type=float, default=1.0, metavar="DEG",
                   help="flag a leg whose back shots disagree by more (default 1.0)")
    add_json(r)
    r.set_defaults(run=run_check_raw)


TEST_HELP = """\
the test: the shots' directions have a known covariance: the pointing scatter per shot (the
calibration's groups' spread less the sensors' noise, or --pointing), the sensors' noise (from
the spread of the calibrated |G|, |M| and G-M angle) carried through each shot's readings, and
the calibration's own error (the Cramer-Rao covariance of its coefficients) carried through
each shot. Three statistics: the Mahalanobis (generalised least-squares chi-square) distance of
the shots about one direction per leg and direction shot (roll spread), what one direction per
leg adds to it (fore/back), and the field the shots read (|M|, |G|, dip) from roll to roll over
the calibration's own spread (an F test). Each is judged at alpha/k (Bonferroni over the k
tests), the pointing estimate's uncertainty averaged out: an unchanged instrument fails with
chance at most alpha. A shifted field alone (a new site, iron nearby) is doubtful.
"""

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


def _calibration(name: str, args: argparse.Namespace) -> tuple[Any, Any]:
    """A calibration to judge against and its own shots (None for a result's JSON file): from
    the file or the store."""
    if os.path.isfile(name) and name.lower().endswith(".json"):
        from distoxcal.result import CalibrationResult

        with open(name, encoding="utf-8") as f:
            return CalibrationResult.from_json(f.read()), None
    from distoxcal.cli.store_common import open_store

    with open_store(args) as st:
        stored = st.latest_result(name, instrument=args.instrument)
        if stored is None:
            raise OptionError("--calib", name, "a calibration with a computed or stored result")
        return _stored(st, stored)


def _stored(st: Any, stored: Any) -> tuple[Any, Any]:
    """A stored result's calibration (its first set) and the shots it was computed on."""
    _, shots = stored.computed_shots(st.shots(stored.calibration_id))
    if stored.results:
        return stored.results[0], shots
    sets = stored.coefficients()
    if not sets:
        raise OptionError("--calib", stored.id, "a calibration with coefficients")
    return sets[0], shots


def run_check_raw(args: argparse.Namespace) -> int:
    """Run ``check-raw``."""
    from distoxcal.check_protocol import protocol

    spec = protocol(args.protocol).name if args.protocol is not None else None
    if not 0 < args.alpha < 0.5:
        raise OptionError("--alpha", args.alpha, "a false-alarm rate between 0 and 0.5")
    if args.pointing is not None and not 0 <= args.pointing <= 10:
        raise OptionError("--pointing", args.pointing, "degrees from 0 to 10")
    if not args.calib and args.instrument is None:
        raise OptionError("--calib", None, "a calibration to judge against, or --instrument "
                                           "for its calibration in force")
    cals: dict[str, Any] = {}
    own: dict[str, Any] = {}
    for name in args.calib or ():
        cals[name], shots = _calibration(name, args)
        if shots is not None:
            own[name] = shots
    if not args.calib:
        from distoxcal.cli.store_common import open_store
        from distoxcal.workflow import calibration_in_force

        with open_store(args) as st:
            found = calibration_in_force(st, args.instrument)
            if found is None:
                raise OptionError("--instrument", args.instrument,
                                  "an instrument with a calibration in the store")
            stored = found[0]
            label = f"{st.calibration(stored.calibration_id).name} (in force, result {stored.id})"
            cals[label], own[label] = _stored(st, stored)
    from distoxcal.io.survey import read_raw_checks

    checks = read_raw_checks(args.file)
    rep = check_raw(checks, cals, roll_spread_deg=args.roll_spread, back_deg=args.back,
                    shots=own, pointing_deg=args.pointing, alpha=args.alpha, protocol=spec)
    kept = None
    if args.instrument is not None and args.store:
        from distoxcal.cli.store_common import open_store
        from distoxcal.workflow.checking import judge_and_store

        with open_store(args) as st:
            kept = judge_and_store(st, args.instrument, checks,
                                     origin=f"file:{os.path.abspath(args.file)}",
                                     pointing_deg=args.pointing, alpha=args.alpha)
    first = kept.check if kept is not None else rep.judgements[next(iter(cals))]
    code = 4 if first.level == "fail" else 0
    if args.json:
        d = rep.to_dict()
        d["stored"] = None if kept is None else {k: v for k, v in kept.to_dict().items()
                                                   if k != "check"}
        print_json(d)
        return code
    print(f"{args.file}: judged against each calibration, ranked by the RMS of roll spreads and "
          "forward/back angles")
    for k, r in enumerate(rep.ranking, start=1):
        back = "n/a" if r["back_rms_deg"] is None else f"{r['back_rms_deg']:.3f}°"
        print(f"{k}. {r['name']}: {r['judgement']['level'].upper()}, score "
              f"{r['score_deg']:.3f}° (roll spread RMS {r['spread_rms_deg']:.3f}°, "
              f"forward/back RMS {back})")
        for leg in r["legs"]:
            b = "-" if leg["back_deg"] is None else f"{leg['back_deg']:.3f}°"
            flags = ",".join(w for w, f in (("roll", leg["roll_flagged"]),
                                             ("back", leg["back_flagged"])) if f)
            print(f"     leg {leg['leg']}: {leg['forward']} forward, {leg['back']} back; "
                  f"spread {leg['spread_rms_deg']:.3f}°, back {b}  {flags}")
        for line in rep.judgements[r["name"]].text().splitlines():
            print("   " + line)
    if kept is not None:
        print(f"stored as check {kept.check_id} of {args.instrument}: "
              f"{kept.check.level.upper()} against result {kept.result_id}"
              + (f" ({kept.calibration}, in force)" if kept.calibration else " (in force)"))
        for note in kept.notes:
            print(f"note: {note}")
    return code
