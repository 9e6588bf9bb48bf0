"""``distoxcal calibrate FILE``: compute a calibration from a file of shots."""

from __future__ import annotations

import argparse
import sys
from typing import Any

import distoxcal
from distoxcal.calibrate import ALGORITHMS, LOSSES, POLICIES
from distoxcal.cli.options import add_json, print_json
from distoxcal.coverage import coverage
from distoxcal.instruments import FAMILY_KEYS
from distoxcal.io import FORMATS
from distoxcal.report.text import coefficients_text, histogram_text, shots_table
from distoxcal.validation import diagnostics


def register(sub: Any) -> None:
    """Add the command to the parser."""
    p = sub.add_parser("calibrate", help="compute a calibration from a file of shots",
                       description="Compute a calibration from a file of calibration shots.")
    p.add_argument("file", metavar="FILE",
                   help="calibration shots in any format distoxcal reads, found from the "
                        f"content ({', '.join(FORMATS)}; --format names one); TopoDroid's "
                        "device10.sqlite goes into the store with distoxcal "
                        "import-topodroid")
    p.add_argument("--format", choices=list(FORMATS), help="file format (default: guessed)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="auto",
                   help="auto (default: chosen by cross-validated error and what the instrument "
                        "accepts), Heeb's linear or non-linear, TopoDroid's min, or robust "
                        "maximum likelihood (ml)")
    add_algorithm_options(p)
    p.add_argument("--instrument", metavar="NAME", default=None,
                   help="an instrument of the store: its family and firmware decide, for auto, "
                        "whether non-linear terms may be chosen")
    p.add_argument("--crossval", action=argparse.BooleanOptionalAction, default=True,
                   help="also compute the cross-validated figures (default: yes)")
    p.add_argument("--groups", choices=POLICIES, default=None,
                   help="the file's groups, TopoDroid's fours or PocketTopo's first 16 "
                        "(default: the file's if it has any, else four)")
    p.add_argument("--eps", type=float, default=1e-6, help="exit error (default 1e-6)")
    p.add_argument("--max-iterations", type=int, default=200, metavar="N",
                   help="iteration limit (default 200)")
    p.add_argument("--sensor-set", type=int, choices=(1, 2), default=None,
                   help="sensor set to calibrate on two-sensor instruments (default: both, "
                        "with the direction difference between them)")
    p.add_argument("--report", metavar="OUT", default=None,
                   help="also write a report of the calibration (.html or .pdf)")
    p.add_argument("--shots", action=argparse.BooleanOptionalAction, default=True,
                   help="print the per-shot table (default: yes)")
    p.add_argument("--site", metavar="LAT,LON[,ALT]", default=None,
                   help="where the calibration was taken (degrees north and east, metres): "
                        "shows the dip, field strength and declination the World Magnetic "
                        "Model expects there, against the calibrated dip")
    p.add_argument("--date", metavar="YYYY-MM-DD", default=None,
                   help="when it was taken, for --site (default: the file's date, else today)")
    add_json(p)
    p.set_defaults(run=run)


def add_algorithm_options(p: argparse.ArgumentParser) -> None:
    """The options of the algorithms beyond Heeb's, shared with ``calib compute``."""
    p.add_argument("--nonlinear", action=argparse.BooleanOptionalAction, default=False,
                   help="with --algorithm ml: fit the quadratic G term too")
    p.add_argument("--loss", choices=LOSSES, default="soft_l1",
                   help="ml's robust loss (default soft_l1)")
    p.add_argument("--f-scale", type=float, default=3.0,
                   help="ml's loss scale in units of the noise (default 3)")
    p.add_argument("--beta", type=float, default=3.0, help="min's G·M weight (default 3.0)")
    p.add_argument("--gamma", type=float, default=0.05, help="min's group weight (default 0.05)")
    p.add_argument("--family", choices=[k for k in FAMILY_KEYS if k != "other"],
                   help="instrument family: auto picks among what it accepts")
    p.add_argument("--firmware", help="instrument firmware such as 2.4, for auto")
    p.add_argument("--allow-nonlinear", action=argparse.BooleanOptionalAction, default=False,
                   help="auto without --family: allow non-linear terms")
    p.add_argument("--axes", metavar="MAP", default=None,
                   help="negate or permute the raw axes before anything else, e.g. "
                        "gx,-gy,gz,mx,my,mz (each axis once, G first; default: the "
                        "instrument's map, else none). The stored shots stay as read")
    p.add_argument("--axes2", metavar="MAP", default=None,
                   help="the same for the second sensor set")


def algorithm_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword options of :func:`distoxcal.calibrate` for the algorithms beyond Heeb's."""
    opts = {"nonlinear": args.nonlinear, "loss": args.loss, "f_scale": args.f_scale,
            "beta": args.beta, "gamma": args.gamma, "allow_nonlinear": args.allow_nonlinear}
    if args.family is not None:
        opts.update(family=args.family, firmware=args.firmware)
    from distoxcal.axes import parse_optional

    for name in ("axes", "axes2"):
        value = parse_optional(getattr(args, name, None), name)  # validated up front
        if value is not None:
            opts[name] = str(value)
    return opts


def calibrate_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword options of :func:`distoxcal.calibrate` from the command line's."""
    opts = {"algorithm": args.algorithm, "groups": args.groups, "eps": args.eps,
            "max_iterations": args.max_iterations, "sensor_set": args.sensor_set or 1,
            "crossval": args.crossval, **algorithm_options(args)}
    if args.instrument is not None:
        from distoxcal.cli.store_common import open_store

        with open_store(args) as st:
            stored = st.calibrate_options(args.instrument)
        if args.family is not None:  # --family and --firmware win over the instrument's
            stored.pop("family", None)
            stored.pop("firmware", None)
        for name in ("axes", "axes2"):  # so does --axes over the instrument's map
            if name in opts:
                stored.pop(name, None)
        opts.update(stored)
    return opts


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from distoxcal.cli.main import EXIT_BAD_VERDICT, EXIT_NOT_CONVERGED, EXIT_OK

    shots = distoxcal.load(args.file, format=args.format)
    for note in shots.warnings:
        sys.stderr.write(f"warning: {note}\n")
    opts = calibrate_options(args)
    if shots.raw2 is None and args.axes2 is None:
        opts.pop("axes2", None)  # the instrument's second map, for a file of one set
    expected = None
    if args.site is not None or args.date is not None:
        from distoxcal.site import field_at, file_date

        opts.update(site=args.site, date=args.date or file_date(shots.meta.get("date")))
        if args.site is not None:
            expected = field_at(args.site, opts["date"])  # the field the verdict weighs
    r = distoxcal.calibrate(shots, **opts)
    # What the calibration saw: the shots after the axis map (the file stays as read).
    from distoxcal.axes import apply_axes

    read = shots
    shots = apply_axes(read, opts.get("axes"), opts.get("axes2") if read.raw2 is not None
                       else None)
    second = None
    difference = None
    if shots.raw2 is not None and args.sensor_set is None:
        from distoxcal.validation import sensor_difference

        second = distoxcal.calibrate(read, **{**opts, "sensor_set": 2})
        difference = sensor_difference(shots, r, second)
    # the result carries its warnings as data
    for note in dict.fromkeys(r.warnings + (() if second is None else second.warnings)):
        sys.stderr.write(f"warning: {note}\n")
    cov = coverage(shots, r)
    diag = diagnostics(shots, r)
    if args.json:
        d = r.to_dict()
        d["file"] = args.file
        d["coverage"] = cov.to_dict()
        d["diagnostics"] = diag.to_dict()
        if expected is not None:
            d["site"] = expected.compare(r.figures.dip_deg)
        if second is not None and difference is not None:
            d["second"] = second.to_dict()
            d["sensor_difference"] = {k: v for k, v in difference.items() if k != "shot_deg"}
            d["sensor_difference"]["shot_deg"] = [
                None if v != v else float(v) for v in difference["shot_deg"]]
        print_json(d)
    else:
        print(f"{args.file}: {len(shots)} shots")
        print(coefficients_text(r))
        print(f"Coverage: raw {cov.raw:.1f}%, calibrated {cov.calibrated:.1f}%, G {cov.g:.1f}%, "
              f"M {cov.m:.1f}%, roll {cov.roll:.1f}%" + (f" (warning: {cov.warning})"
                                                         if cov.warning else ""))
        if second is not None and difference is not None:
            print("\nSensor set 2:")
            print(coefficients_text(second))
            print("Direction difference of the two sensor sets: "
                  f"{difference['mean_deg']:.3f} ± {difference['stddev_deg']:.3f}° "
                  f"(max {difference['max_deg']:.3f}°)")
        if expected is not None:
            print(expected.describe(r.figures.dip_deg))
        print()
        print(histogram_text(r.figures.shot_errors_deg))
        if args.shots:
            print()
            print(shots_table(r, shots, diag.flags()))
    if args.report:
        from distoxcal.report.calibration import report_data, write_report

        write_report(report_data(shots, r), args.report)

    if not r.converged:
        sys.stderr.write(f"warning: {r.message} ({r.iterations} iterations)\n")
    bad = [x for x in (r, second) if x is not None and x.verdict is not None
           and x.verdict.level == "bad"]
    if bad:
        # A bad verdict wins over not converged: this calibration must not be written.
        codes = ", ".join(dict.fromkeys(
            c.code for x in bad for c in x.verdict.reasons  # type: ignore[union-attr]
            if c.level == "bad"))
        sys.stderr.write(f"warning: verdict bad ({codes}): do not write this calibration to "
                         "the instrument\n")
        return EXIT_BAD_VERDICT
    if not r.converged:
        return EXIT_NOT_CONVERGED
    return EXIT_OK
