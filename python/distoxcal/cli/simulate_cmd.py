"""``distoxcal simulate OUTDIR``: write a simulated calibration with its truth and a test set,
and check shots taken after a change of the instrument."""

from __future__ import annotations

import argparse
from typing import Any

from distoxcal.cli.options import add_json, print_json
from distoxcal.errors import OptionError
from distoxcal.sim_change import CHANGE_KINDS, parse_change
from distoxcal.simulate import AXES, simulate


def register(sub: Any) -> None:
    """Add the command to the parser."""
    p = sub.add_parser(
        "simulate", help="write simulated calibration shots, their truth and a test set",
        description="Simulate a calibration from the benchmark model (a known instrument "
                    "error, noise in every reading, four shots in each of 14 directions): writes "
                    "calib.csv (the shots), truth.json and test.csv (noise-free shots in random "
                    "orientations with their true azimuth, clino and roll). With --change, "
                    "--check-protocol or --check-point it also writes check.csv: raw check "
                    "shots taken after the calibration (the format check-raw reads), with the "
                    "instrument changed in between as --change says; truth.json records the "
                    "change and the check's true directions.")
    p.add_argument("outdir", metavar="OUTDIR", help="folder to write into (made if missing)")
    p.add_argument("--seed", type=int, required=True, help="seed of the random draws")
    p.add_argument("--sigma-g", type=float, default=40.0, metavar="C",
                   help="G noise per raw count (default 40)")
    p.add_argument("--sigma-m", type=float, default=40.0, metavar="C",
                   help="M noise per raw count (default 40)")
    p.add_argument("--point", type=float, default=0.0, metavar="DEG",
                   help="pointing scatter of each shot, degrees (default 0)")
    p.add_argument("--outliers", type=int, default=0, metavar="K",
                   help="shots whose M reading is disturbed by N(0, 1500) counts (default 0)")
    p.add_argument("--nl", type=float, default=0.0, metavar="S",
                   help="standard deviation of the true non-linear G terms (default 0)")
    p.add_argument("--directions", type=int, default=14, metavar="N",
                   help="14: the standard design; otherwise N directions spread evenly")
    p.add_argument("--rolls", type=int, default=4, metavar="R",
                   help="rolls per direction, evenly spaced plus scatter (default 4)")
    p.add_argument("--flip", action="append", default=[], metavar="AXIS", choices=AXES,
                   help="negate this raw axis of sensor set 1, as a miswired sensor would "
                        "(gx gy gz mx my mz; may be given more than once)")
    p.add_argument("--swap", metavar="A,B", default=None,
                   help="exchange two raw axes of one sensor of set 1, e.g. mx,my")
    p.add_argument("--roll-span", type=float, default=360.0, metavar="DEG",
                   help="degrees the rolls of each direction span (default 360: all round; "
                        "less puts them evenly over that arc)")
    p.add_argument("--clino-span", type=float, default=180.0, metavar="DEG",
                   help="degrees the clinos span (default 180; 0: every shot level)")
    p.add_argument("--two-sensors", action=argparse.BooleanOptionalAction, default=False,
                   help="a second sensor set with its own truth, in the same field (Cavway X1)")
    p.add_argument("--iron", action="append", default=[], metavar="GROUP:STRENGTH:DIP",
                   help="a station near iron: every shot of direction GROUP (1-based) reads a "
                        "field STRENGTH (a fraction, e.g. 0.04) stronger and DIP degrees "
                        "steeper (negative: weaker, shallower); may be given more than once")
    p.add_argument("--change", metavar="KIND:SIZE[:X,Y,Z]", default=None,
                   help="change the instrument after its calibration: KIND one of "
                        f"{', '.join(CHANGE_KINDS)} (a battery, a holster, a knock, a laser "
                        "offset); SIZE the RMS direction error it causes over the sphere, "
                        "degrees; X,Y,Z the axis it acts along in the instrument's frame "
                        "(default: drawn from the seed). Writes check.csv")
    p.add_argument("--check-protocol", metavar="SPEC", default=None,
                   help="the check's shots: fore-back (default: one leg forward at 4 rolls, "
                        "then back at 4), four-faces, or legs like F4B4,F4B1; writes check.csv")
    p.add_argument("--check-point", type=float, default=None, metavar="DEG",
                   help="pointing scatter of the check's shots, degrees (default --point); "
                        "writes check.csv")
    add_json(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    swap = None
    if args.swap is not None:
        parts = tuple(p.strip().lower() for p in args.swap.split(","))
        if len(parts) != 2:
            raise OptionError("--swap", args.swap, "two axes of one sensor, e.g. mx,my")
        swap = (parts[0], parts[1])
    iron = []
    for text in args.iron:
        try:
            k, f, d = text.split(":")
            iron.append((int(k), float(f), float(d)))
        except ValueError:
            raise OptionError("--iron", text, "GROUP:STRENGTH:DIP, e.g. 3:0.04:2.5") from None
    sim = simulate(args.seed, sigma_g=args.sigma_g, sigma_m=args.sigma_m, point=args.point,
                   outliers=args.outliers, nl=args.nl, directions=args.directions,
                   rolls=args.rolls, two_sensors=args.two_sensors, flip=tuple(args.flip),
                   swap=swap, roll_span=args.roll_span, clino_span=args.clino_span,
                   iron=iron, change=None if args.change is None else parse_change(args.change),
                   check_protocol=args.check_protocol, check_point=args.check_point)
    files = sim.save(args.outdir)
    if args.json:
        print_json({"files": [str(f) for f in files], "shots": len(sim.shots),
                    "check_shots": 0 if sim.check is None else len(sim.check.checks.legs),
                    "settings": sim.settings, "truth": sim.truth_dict()})
    else:
        # Shots are numbered from 1, as ml's outliers and every shot table name them.
        named = ", ".join(str(i + 1) for i in sim.outlier_shots) or "none"
        print(f"{len(sim.shots)} shots in {sim.settings['directions']} directions; "
              f"outlier shots {named}; dip {sim.truth.dip:.2f}°")
        if sim.check is not None:
            c = sim.change
            what = "unchanged" if c is None else (
                f"after a {c.kind} change of {c.size_deg:.3g}° ({c.amount:.4g} {c.unit} along "
                f"{', '.join(f'{v:.3f}' for v in c.axis)})")
            print(f"{len(sim.check.checks.legs)} check shots ({sim.check.protocol}), {what}")
        for f in files:
            print(f)
    return 0
