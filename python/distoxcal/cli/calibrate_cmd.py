"""``distoxcal calibrate FILE``: compute a calibration from a file of shots."""

from __future__ import annotations

import argparse
from typing import Any

import distoxcal
from distoxcal.calibrate import ALGORITHMS, POLICIES
from distoxcal.cli.options import add_json, print_json
from distoxcal.io import FORMATS
from distoxcal.report.text import coefficients_text, histogram_text, shots_table


def register(sub: Any) -> None:
    """Add the command to the parser."""
    p = sub.add_parser("calibrate", help="compute a calibration from a file of shots",
                       description="Compute a calibration from a file of calibration shots.")
    p.add_argument("file", metavar="FILE", help="calibration shots (simple CSV, TopoDroid CSV)")
    p.add_argument("--format", choices=list(FORMATS), help="file format (default: guessed)")
    p.add_argument("--algorithm", choices=ALGORITHMS, default="linear",
                   help="Heeb's linear or non-linear algorithm (default: linear)")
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


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    from distoxcal.cli.main import EXIT_NOT_CONVERGED, EXIT_OK

    shots = distoxcal.load(args.file, format=args.format)
    r = distoxcal.calibrate(shots, algorithm=args.algorithm, groups=args.groups, eps=args.eps,
                            max_iterations=args.max_iterations, sensor_set=args.sensor_set)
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
