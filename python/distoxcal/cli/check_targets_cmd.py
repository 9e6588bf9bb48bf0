"""``distoxcal check-targets FILE --calib A [--calib B ...]``: against known directions."""

from __future__ import annotations

import argparse
import os
import types
from typing import Any

from distoxcal.cli.options import add_json, print_json
from distoxcal.errors import OptionError
from distoxcal.io import FORMATS

HELP = ("check calibrations against shots taken at surveyed targets: the absolute error that "
        "no figure of the fit shows")


def register(sub: Any) -> None:
    """Add the command to the parser."""
    p = sub.add_parser(
        "check-targets", help=HELP,
        description="Check calibrations against shots taken at targets whose directions are "
                    "known. A calibration can agree with itself and still be wrong (a sensor "
                    "axis reversed, or both sensors mirrored alike): only known directions "
                    "show it. FILE holds the raw shots: the simple CSV with azimuth and clino "
                    "columns (each shot's known direction), or any calibration file together "
                    "with --targets, a table of its groups' targets.")
    p.add_argument("file", metavar="FILE", help="raw shots taken at the targets")
    p.add_argument("--calib", metavar="A", action="append", required=True,
                   help="a calibration to check: a result JSON file (calibrate FILE --json, or "
                        "a saved result) or a calibration of the store (its latest result); "
                        "repeat it to compare several")
    p.add_argument("--targets", metavar="TABLE", default=None,
                   help="a table of the groups' targets: group,azimuth_deg,inclination_deg "
                        "(then FILE is any calibration file)")
    p.add_argument("--format", choices=list(FORMATS),
                   help="FILE's format with --targets (default: guessed)")
    p.add_argument("--declination", type=float, default=None, metavar="D",
                   help="degrees added to every calibrated azimuth, east positive (default: "
                        "fitted, one constant offset per calibration)")
    p.add_argument("--axes", metavar="MAP", default=None,
                   help="the axis map (as calibrate --axes) for calibrations that record none, "
                        "such as another program's result computed on mapped shots")
    p.add_argument("--instrument", metavar="NAME", default=None,
                   help="the instrument of the stored calibrations, where two have that name")
    p.add_argument("--db", metavar="PATH", default=argparse.SUPPRESS,
                   help="the store's database, for stored calibrations")
    p.add_argument("--items", action=argparse.BooleanOptionalAction, default=False,
                   help="also list every target (or shot) with its error")
    add_json(p)
    p.set_defaults(run=run)


def _calibration(spec: str, args: argparse.Namespace) -> Any:
    """A result from a JSON file, else the latest result of a stored calibration."""
    from distoxcal.targets import load_calibration_file

    if os.path.isfile(spec):
        return load_calibration_file(spec)
    if spec.lower().endswith(".json"):
        raise FileNotFoundError(2, "no such file", spec)
    from distoxcal.cli.store_common import open_store

    with open_store(args) as st:
        stored = st.latest_result(spec, instrument=args.instrument)
        if stored is None:
            raise OptionError("calib", spec, "a calibration with a result (compute it first) "
                              "or a result JSON file")
        if stored.results:
            return stored.results[0]
        block = stored.coefficients()[0]
        return types.SimpleNamespace(settings={}, sensor_set=1,
                                     **{k: block[k] for k in ("aG", "bG", "aM", "bM", "nL")})


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    import distoxcal
    from distoxcal.targets import check_targets, read_group_targets, read_target_shots

    if args.targets is not None:
        shots = distoxcal.load(args.file, format=args.format)
        targets = read_group_targets(args.targets)
    else:
        if args.format is not None:
            raise OptionError("format", args.format,
                              "no --format without --targets (FILE is the simple CSV with "
                              "azimuth and clino columns)")
        shots, targets = read_target_shots(args.file)
    names: dict[str, Any] = {}
    for spec in args.calib:
        names[spec if spec not in names else f"{spec} ({len(names) + 1})"] = \
            _calibration(spec, args)
    result = check_targets(shots, targets, names, declination=args.declination,
                           axes=args.axes)
    if args.json:
        d = result.to_dict()
        d["file"] = args.file
        if not args.items:
            for c in d["calibrations"]:
                del c["items"]
        print_json(d)
        return 0
    print(f"{args.file}: {len(shots)} shots" + (f", targets {args.targets}"
                                                 if args.targets else ""))
    print(result.summary())
    if args.items:
        for c in result.checks:
            print(f"\n{c.name}:")
            for it in c.items:
                key = f"group {it['group']}" if "group" in it else f"shot {it['shot']}"
                print(f"  {key}: {it['azimuth_deg']:7.2f} {it['clino_deg']:+6.2f} against "
                      f"{it['known_azimuth_deg']:7.2f} {it['known_clino_deg']:+6.2f}: "
                      f"{it['error_deg']:.3f}°")
    return 0
