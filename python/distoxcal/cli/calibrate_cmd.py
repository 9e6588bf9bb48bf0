"""``distoxcal calibrate FILE``: compute a calibration from a file of shots."""

from __future__ import annotations

import argparse
from typing import Any

import distoxcal
from distoxcal.calibrate import ALGORITHMS, FAMILIES, LOSSES, POLICIES
from distoxcal.cli.options import add_json, print_json
from distoxcal.io import FORMATS
from distoxcal.report.text import coefficients_text, histogram_text, shots_table


def register(sub: Any) -> None:
    """Add the command to the parser."""
    p = sub.add_parser("calibrate", help="compute a calibration from a file of shots",
                       description="Compute a calibration from a file of calibration shots.")
    p.add_argument("file", metavar="FILE", help="calibration shots (simple CSV, TopoDroid CSV)")
    p.add_argument("--format", choices=list(FORMATS), help="file format (default: guessed)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="auto",
                   help="auto (default: chosen by cross-validated error and what the instrument "
                        "accepts), Heeb's linear or non-linear, TopoDroid's min, or robust "
                        "maximum likelihood (ml)")
    p.add_argument("--nonlinear", action=argparse.BooleanOptionalAction, default=False,
                   help="with --algorithm ml: fit the quadratic G term too")
    p.add_argument("--loss", choices=LOSSES, default="soft_l1",
                   help="ml's robust loss (default soft_l1)")
    p.add_argument("--f-scale", type=float, default=3.0,
                   help="ml's loss scale in units of the noise (default 3)")
    p.add_argument("--beta", type=float, default=3.0, help="min's G·M weight (default 3.0)")
    p.add_argument("--gamma", type=float, default=0.05, help="min's group weight (default 0.05)")
    p.add_argument("--family", choices=FAMILIES, help="instrument family, for auto")
    p.add_argument("--firmware", help="instrument firmware such as 2.4, for auto")
    p.add_argument("--allow-nonlinear", action=argparse.BooleanOptionalAction, default=False,
                   help="auto without --family: allow non-linear terms")
    p.add_argument("--crossval", action=argparse.BooleanOptionalAction, default=True,
                   help="also compute the cross-validated figures (default: yes)")
    p.add_argument("--groups", choices=POLICIES, default=None,
                   help="the file's groups, TopoDroid's fours or PocketTopo's first 16 "
                        "(default: the file's if it has any, else four)")
    p.add_argument("--eps", type=float, default=1e-6, help="exit error (default 1e-6)")
    p.add_argument("--max-iterations", type=int, default=200, metavar="N",
                   help="iteration limit (default 200)")
    p.add_argument("--sensor-set", type=int, choices=(1, 2), default=1,
                   help="sensor set to calibrate on two-sensor instruments (default 1)")
    p.add_argument("--shots", action=argparse.BooleanOptionalAction, default=True,
                   help="print the per-shot table (default: yes)")
    add_json(p)
    p.set_defaults(run=run)


def calibrate_options(args: argparse.Namespace) -> dict[str, Any]:
    """The keyword options of :func:`distoxcal.calibrate` from the command line's."""
    return {"algorithm": args.algorithm, "groups": args.groups, "eps": args.eps,
            "max_iterations": args.max_iterations, "sensor_set": args.sensor_set,
            "nonlinear": args.nonlinear, "loss": args.loss, "f_scale": args.f_scale,
            "beta": args.beta, "gamma": args.gamma, "family": args.family,
            "firmware": args.firmware, "allow_nonlinear": args.allow_nonlinear,
            "crossval": args.crossval}


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from distoxcal.cli.main import EXIT_NOT_CONVERGED, EXIT_OK

    shots = distoxcal.load(args.file, format=args.format)
    r = distoxcal.calibrate(shots, **calibrate_options(args))
    if args.json:
        d = r.to_dict()
        d["file"] = args.file
        print_json(d)
    else:
        print(f"{args.file}: {len(shots)} shots")
        print(coefficients_text(r))
        print()
        print(histogram_text(r.shot_errors_deg))
        if args.shots:
            print()
            print(shots_table(r, shots))
    if not r.converged:
        import sys

        sys.stderr.write(f"warning: {r.message} ({r.iterations} iterations)\n")
        return EXIT_NOT_CONVERGED
    return EXIT_OK
