"""``distoxcal import-topodroid DB``: everything of TopoDroid's device database, into the store."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from distoxcal.cli.options import add_json, print_json
from distoxcal.cli.store_common import add_db, open_store


def register(sub: Any) -> None:
    """Add the command to the parser."""
    p = sub.add_parser("import-topodroid", help="import TopoDroid's device database", description=(
        "Import every instrument and calibration of TopoDroid's device database "
        "(device10.sqlite, older versions too) into the store, in one transaction: shots with "
        "their ids, status, groups, errors and times, and each stored coefficient block byte "
        "for byte. The file is only read."))
    p.add_argument("database", metavar="DB", help="TopoDroid's device10.sqlite")
    p.add_argument("--skip-existing", action=argparse.BooleanOptionalAction, default=False,
                   help="leave out calibrations already in the store (same name, same "
                        "instrument) instead of refusing the import")
    add_db(p)
    add_json(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    """Run the command."""
    with open_store(args) as st:
        rep = st.import_topodroid(args.database, skip_existing=args.skip_existing)
    if args.json:
        print_json({
            "file": args.database, "instruments_created": rep.instruments,
            "calibrations": [{"instrument": i, "name": n} for i, n in rep.calibrations],
            "skipped": [{"instrument": i, "name": n} for i, n in rep.skipped],
            "renamed": [{"instrument": i, "name": n, "as": new} for i, n, new in rep.renamed],
            "shots": rep.shots, "warnings": rep.warnings,
        })
        return 0
    for note in rep.warnings:
        sys.stderr.write(f"warning: {note}\n")
    print(f"imported {len(rep.calibrations)} calibration(s), {rep.shots} shots, from "
          f"{args.database}" + (f"; new instruments: {', '.join(rep.instruments)}"
                                if rep.instruments else ""))
    for i, n in rep.calibrations:
        print(f"  {i}: {n}")
    if rep.skipped:
        print(f"skipped {len(rep.skipped)} already in the store: "
              + ", ".join(f"{i}: {n}" for i, n in rep.skipped))
    return 0
