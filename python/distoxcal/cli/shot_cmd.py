"""``distoxcal shot list|delete|undelete|group|search``: a calibration's shots.

``list`` shows each shot as TopoDroid's list does: number, group, error, the uncalibrated
azimuth, clino and roll, optionally the raw G and/or M (decimal or 16-bit hex), and the flags
``saturated``, ``g-zero``, ``deleted``, ``error`` (over 1°) and ``far`` (from its group's
direction). The rows are :meth:`distoxcal.store.ShotTable.rows`, as the workbench shows them.
"""

from __future__ import annotations

import argparse
from typing import Any

import numpy as np

from distoxcal import grouping
from distoxcal.cli.options import add_json, print_json
from distoxcal.cli.store_common import add_db, add_instrument, open_store, parse_shots
from distoxcal.errors import OptionError
from distoxcal.grouping import DEFAULT_TOLERANCE, GROUP_POLICIES

RAW_MODES = ("none", "gm", "g", "m")


def register(sub: Any) -> None:
    """Add the command and its verbs to the parser."""
    p = sub.add_parser("shot", help="a calibration's shots",
                       description="List, delete, undelete, group and search shots.")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=type(p))

    ls = verbs.add_parser("list", help="list the shots", description=(
        "List a calibration's shots: number, group, error of the latest computation, "
        "uncalibrated azimuth, clino and roll, and flags (saturated, g-zero, deleted, "
        "error over 1°, far from its group)."))
    ls.add_argument("name", metavar="NAME", help="the calibration")
    ls.add_argument("--deleted", action=argparse.BooleanOptionalAction, default=False,
                    help="show deleted shots too")
    ls.add_argument("--raw", choices=RAW_MODES, default="none",
                    help="show the raw readings: G and M, G only, M only (default none)")
    ls.add_argument("--hex", action=argparse.BooleanOptionalAction, default=False,
                    help="raw readings as 16-bit hex (two's complement) instead of decimal")
    ls.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE,
                    metavar="DEG", help="angle for the far-from-group flag (default 40)")
    ls.set_defaults(run=run_list)

    de = verbs.add_parser("delete", help="delete shots (recoverable)",
                          description="Delete shots; undelete brings them back as they were.")
    un = verbs.add_parser("undelete", help="bring deleted shots back",
                          description="Bring deleted shots back.")
    for q, fn in ((de, run_delete), (un, run_undelete)):
        q.add_argument("name", metavar="NAME", help="the calibration")
        q.add_argument("shots", metavar="SHOT", nargs="+",
                       help="shot numbers: 7, 3-6 or 1,4,9 (a range takes the shots in it)")
        q.set_defaults(run=fn)

    gr = verbs.add_parser("group", help="assign groups", description=(
        "Assign groups by policy: four (TopoDroid's groups of four), first16 (PocketTopo's "
        "four groups of four, then one group per shot) or angle (consecutive shots within "
        "--tolerance degrees of their group's mean laser direction; the roll does not count). "
        "--from SHOT renumbers from that shot on: it keeps its group (or takes --start-group), "
        "which continues, and shots with a negative group keep it. --reset sets every group "
        "to 0; --set G SHOT... (or SHOT... --set G) sets the group of some shots. Deleted "
        "shots keep their group."))
    gr.add_argument("name", metavar="NAME", help="the calibration")
    gr.add_argument("shots", metavar="SHOT", nargs="*", help="with --set: the shots")
    gr.add_argument("--policy", choices=GROUP_POLICIES, default="four",
                    help="grouping policy (default four)")
    gr.add_argument("--tolerance", type=float, default=DEFAULT_TOLERANCE,
                    metavar="DEG", help="the angle policy's tolerance (default 40 degrees)")
    gr.add_argument("--from", dest="start", type=int, metavar="SHOT",
                    help="renumber from this shot on")
    gr.add_argument("--start-group", type=int, metavar="G",
                    help="with --from: the group of that shot, set first")
    mode = gr.add_mutually_exclusive_group()
    mode.add_argument("--reset", action="store_true", help="set every group to 0")
    mode.add_argument("--set", dest="set_group", nargs="+", metavar=("G", "SHOT"),
                      help="set the group of the SHOTs given (before or after --set G)")
    gr.set_defaults(run=run_group)

    se = verbs.add_parser("search", help="shots with a large error, worst first",
                          description="List grouped shots whose error in the latest "
                                      "computation is at least --min-error, worst first.")
    se.add_argument("name", metavar="NAME", help="the calibration")
    se.add_argument("--min-error", type=float, default=1.0, metavar="DEG",
                    help="threshold in degrees (default 1.0)")
    se.set_defaults(run=run_search)

    for q in (ls, de, un, gr, se):
        add_instrument(q)
        add_db(q)
        add_json(q)


def _word(v: int, hexa: bool) -> str:
    return f"{int(v) & 0xFFFF:04x}" if hexa else str(int(v))


def format_rows(rows: list[dict[str, Any]], *, raw: str = "none", hexa: bool = False) -> str:
    """The rows of :func:`shot_rows` as text, TopoDroid's list columns."""
    cols = {"gm": slice(0, 6), "g": slice(0, 3), "m": slice(3, 6)}.get(raw)
    names = ["gx", "gy", "gz", "mx", "my", "mz"]
    head = "  seq  group  error°  azimuth°  clino°   roll°"
    width = 6 if not hexa else 4
    if cols is not None:
        head += "  " + " ".join(n.rjust(width) for n in names[cols])
    out = [head + "  flags"]

    def f(x: float | None, w: int, p: int) -> str:
        return "-".rjust(w) if x is None else f"{x:{w}.{p}f}"

    for r in rows:
        line = (f"{r['seq']:5d} {r['group']:6d}  {f(r['error_deg'], 6, 3)}  "
                f"{f(r['azimuth_deg'], 8, 1)} {f(r['clino_deg'], 7, 1)} {f(r['roll_deg'], 7, 1)}")
        if cols is not None:
            line += "  " + " ".join(_word(v, hexa).rjust(width) for v in r["raw"][cols])
            if r["raw2"] is not None:
                line += "  | " + " ".join(_word(v, hexa).rjust(width) for v in r["raw2"][cols])
        out.append(f"{line}  {','.join(r['flags'])}".rstrip())
    return "\n".join(out)


def run_list(args: argparse.Namespace) -> int:
    """Run ``shot list``."""
    grouping.check_tolerance(args.tolerance)
    with open_store(args) as st:
        cal = st.calibration(args.name, instrument=args.instrument)
        table = st.shots(cal, deleted=args.deleted)
    if args.json:
        print_json(table.to_dict(tolerance=args.tolerance))
        return 0
    rows = table.rows(tolerance=args.tolerance)
    saturated = sum("saturated" in r["flags"] for r in rows)
    print(f"{cal.name} on {cal.instrument}: {cal.n_shots} shots, {cal.n_deleted} deleted"
          + ("" if args.deleted or not cal.n_deleted else " (not shown; --deleted shows them)")
          + (f", {saturated} saturated" if saturated else ""))
    print(format_rows(rows, raw=args.raw, hexa=args.hex))
    return 0


def _set_status(args: argparse.Namespace, delete: bool) -> int:
    with open_store(args) as st:
        cal = st.calibration(args.name, instrument=args.instrument)
        seqs = parse_shots(args.shots, existing=st.shot_numbers(cal))
        n = (st.delete_shots if delete else st.undelete_shots)(cal, seqs)
    verb = "deleted" if delete else "undeleted"
    if args.json:
        print_json({"calibration": cal.name, "instrument": cal.instrument, verb: seqs,
                    "changed": n})
    else:
        print(f"{verb} {n} shot(s) of {cal.name}" + (
            f" ({len(seqs) - n} already {verb})" if n < len(seqs) else ""))
    return 0


def run_delete(args: argparse.Namespace) -> int:
    """Run ``shot delete``."""
    return _set_status(args, True)


def run_undelete(args: argparse.Namespace) -> int:
    """Run ``shot undelete``."""
    return _set_status(args, False)


def run_group(args: argparse.Namespace) -> int:
    """Run ``shot group``."""
    grouping.check_tolerance(args.tolerance)
    if args.set_group is not None:
        group, *after = args.set_group
        try:
            args.set_group = int(group)
        except ValueError:
            raise OptionError("--set", group, "a group number, then the shots") from None
        args.shots = [*args.shots, *after]
    if args.set_group is None and args.shots:
        raise OptionError("SHOT", " ".join(args.shots), "shots only with --set G")
    if args.set_group is not None and not args.shots:
        raise OptionError("--set", args.set_group, "a group and the shots to give it")
    if args.start_group is not None and args.start is None:
        raise OptionError("--start-group", args.start_group, "a group with --from SHOT")
    if (args.reset or args.set_group is not None) and args.start is not None:
        raise OptionError("--from", args.start, "a policy's renumbering, not --reset or --set")
    with open_store(args) as st, st.atomic():
        cal = st.calibration(args.name, instrument=args.instrument)
        if args.reset:
            n = st.reset_groups(cal)
            what = "reset to group 0"
        elif args.set_group is not None:
            seqs = parse_shots(args.shots, existing=st.shot_numbers(cal))
            n = st.set_groups(cal, dict.fromkeys(seqs, args.set_group))
            what = f"set to group {args.set_group}"
        else:
            if args.start_group is not None:
                st.set_groups(cal, {args.start: args.start_group})
            n = st.regroup(cal, args.policy, start=args.start, tolerance=args.tolerance)
            what = f"regrouped ({args.policy}" + (
                f", tolerance {args.tolerance:g}°" if args.policy == "angle" else "") + (
                f", from shot {args.start}" if args.start is not None else "") + ")"
        table = st.shots(cal)
    groups = np.unique(table.shots.groups[(table.shots.status == 0) & (table.shots.groups > 0)])
    if args.json:
        print_json({"calibration": cal.name, "instrument": cal.instrument, "changed": n,
                    "groups": {str(int(s)): int(g) for s, g in
                               zip(table.seq, table.shots.groups, strict=True)}})
    else:
        print(f"{cal.name}: {n} shot(s) {what}; {len(groups)} positive group number(s) in use")
    return 0


def run_search(args: argparse.Namespace) -> int:
    """Run ``shot search``."""
    with open_store(args) as st:
        cal = st.calibration(args.name, instrument=args.instrument)
        found = st.search(cal, args.min_error)
    if args.json:
        print_json({"calibration": cal.name, "instrument": cal.instrument,
                    "min_error_deg": args.min_error,
                    "shots": [{"seq": s, "group": g, "error_deg": e} for s, g, e in found]})
        return 0
    if not found:
        print(f"no grouped shot of {cal.name} has an error of {args.min_error:g}° or more")
        return 0
    print("  seq  group  error°")
    for s, g, e in found:
        print(f"{s:5d} {g:6d}  {e:6.3f}")
    return 0
