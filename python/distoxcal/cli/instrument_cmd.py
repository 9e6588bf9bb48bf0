"""``distoxcal instrument add|list|show|backups|history|rename|set|delete``: the instruments of
the store."""

from __future__ import annotations

import argparse
from typing import Any

from distoxcal.cli.options import add_json, print_json
from distoxcal.cli.store_common import add_db, open_store, table
from distoxcal.instruments import FAMILY_KEYS

_AXES_HELP = ("an axis map that every computation of its calibrations applies unless given its "
              "own, e.g. gx,-gy,gz,mx,my,mz (as calibrate --axes; none removes it)")


def register(sub: Any) -> None:
    """Add the command and its verbs to the parser."""
    p = sub.add_parser("instrument", help="the store's instruments",
                       description="Add, list, show, rename and delete instruments.")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True,
                             parser_class=type(p))

    a = verbs.add_parser("add", help="add an instrument", description="Add an instrument.")
    a.add_argument("name", metavar="NAME", help="its name, unique ignoring case")
    a.add_argument("--family", default="other", type=str,
                   help=f"one of {', '.join(FAMILY_KEYS)}, or a name such as DistoX2 "
                   "(default other)")
    a.add_argument("--address", metavar="MAC", help="Bluetooth address")
    a.add_argument("--firmware", metavar="VERSION", help="firmware version, as 2.5")
    a.add_argument("--comment", default="", help="free text")
    a.add_argument("--axes", metavar="MAP", default=None, help=_AXES_HELP)
    a.add_argument("--axes2", metavar="MAP", default=None,
                   help="the same for the second sensor set")
    a.set_defaults(run=run_add)

    ls = verbs.add_parser("list", help="list the instruments",
                          description="List the instruments with their calibration counts.")
    ls.set_defaults(run=run_list)

    sh = verbs.add_parser("show", help="an instrument and its calibrations",
                          description="Show an instrument and its calibrations.")
    sh.add_argument("name", metavar="NAME")
    sh.set_defaults(run=run_show)

    rn = verbs.add_parser("rename", help="rename an instrument",
                          description="Rename an instrument.")
    rn.add_argument("name", metavar="NAME")
    rn.add_argument("new", metavar="NEW")
    rn.set_defaults(run=run_rename)

    se = verbs.add_parser("set", help="change an instrument's details",
                          description="Change an instrument's family, address, firmware or "
                                      "comment.")
    se.add_argument("name", metavar="NAME")
    se.add_argument("--family", help=f"one of {', '.join(FAMILY_KEYS)}")
    se.add_argument("--address", metavar="MAC", help="Bluetooth address")
    se.add_argument("--firmware", metavar="VERSION", help="firmware version, as 2.5")
    se.add_argument("--comment", help="free text")
    se.add_argument("--axes", metavar="MAP", default=None, help=_AXES_HELP)
    se.add_argument("--axes2", metavar="MAP", default=None,
                    help="the same for the second sensor set")
    se.set_defaults(run=run_set)

    de = verbs.add_parser("delete", help="delete an instrument",
                          description="Delete an instrument. One with calibrations or "
                                      "coefficient backups (the blocks it held before writes) "
                                      "is deleted only with --force, which deletes them too.")
    de.add_argument("name", metavar="NAME")
    de.add_argument("--force", action=argparse.BooleanOptionalAction, default=False,
                    help="delete its calibrations and backups too")
    de.set_defaults(run=run_delete)

    bk = verbs.add_parser("backups", help="list an instrument's coefficient backups",
                          description="List the coefficient blocks kept of an instrument: "
                                      "read before each write, or by read-coeff --store. "
                                      "distoxcal device write-coeff --restore ID writes one "
                                      "back.")
    bk.add_argument("name", metavar="NAME")
    bk.set_defaults(run=run_backups)

    hi = verbs.add_parser(
        "history", help="an instrument's life as one timeline",
        description="One timeline of an instrument: its calibrations and results (verdict, "
                    "bound), the writes (which result went in, and when), the coefficient "
                    "backups, the checks and their verdicts, and the firmware it reported; "
                    "between successive calibrations, how far a survey shot moves (RMS and "
                    "worst over the sphere). It says when the recent checks disagree with the "
                    "calibration in force (the last check failed, or two of the last three "
                    "did), the likely sensor, and that it is time to recalibrate.")
    hi.add_argument("name", metavar="NAME")
    hi.set_defaults(run=run_history)

    for q in (a, ls, sh, rn, se, de, bk, hi):
        add_db(q)
        add_json(q)


def run_add(args: argparse.Namespace) -> int:
    """Run ``instrument add``."""
    with open_store(args) as st:
        inst = st.add_instrument(args.name, family=args.family, address=args.address,
                                 firmware=args.firmware, comment=args.comment, axes=args.axes,
                                 axes2=args.axes2)
        d = st.instrument_dict(inst)
    if args.json:
        print_json(d)
    else:
        print(f"added instrument {inst.name} ({inst.family_title})")
    return 0


def run_list(args: argparse.Namespace) -> int:
    """Run ``instrument list``."""
    with open_store(args) as st:
        rows = [st.instrument_dict(i) for i in st.instruments()]
    if args.json:
        print_json({"instruments": rows})
    elif rows:
        print(table([(d["name"], d["family"], d["address"] or "-", d["firmware"] or "-",
                      d["calibrations"]) for d in rows],
                    ("name", "family", "address", "firmware", "calibrations")))
    else:
        print("no instruments")
    return 0


def run_show(args: argparse.Namespace) -> int:
    """Run ``instrument show``."""
    from distoxcal.workflow.history import marked_calibrations

    with open_store(args) as st:
        inst = st.instrument(args.name)
        cals = st.calibrations(instrument=inst.id)
        d = st.instrument_dict(inst)
        d["calibration_list"] = marked_calibrations(st, instrument=inst.id)
        kept = st.backups(instrument=inst.id)
        d["backup_list"] = [b.to_dict() for b in kept]
        opened = st.open_writes(instrument=inst.id)
        d["unfinished_writes"] = [e.to_dict() for e in opened]
    if args.json:
        print_json(d)
        return 0
    print(f"{inst.name}: {inst.family_title}, address {inst.address or '-'}, "
          f"firmware {inst.firmware or '-'}")
    if inst.comment:
        print(f"comment: {inst.comment}")
    if inst.axes or inst.axes2:
        print(f"axes: {inst.axes or 'as read'}" + (f", second set: {inst.axes2}"
                                                    if inst.axes2 else ""))
    print(f"{len(cals)} calibration(s)")
    if cals:
        print(table([(c.name, c.date, c.n_shots, c.n_deleted, c.algorithm) for c in cals],
                    ("name", "date", "shots", "deleted", "algorithm")))
    _print_backups(kept, inst.name)
    for e in opened:
        print(f"UNFINISHED WRITE: {e.describe()}, never ended: any distoxcal device verb on the "
              "instrument settles it")
    return 0


def _print_backups(kept: list[Any], name: str) -> None:
    print(f"{len(kept)} coefficient backup(s)")
    if kept:
        print(table([(b.id, b.read_at, b.origin, b.coeff_hex[:16] + "...") for b in kept],
                    ("id", "read", "origin", "block")))
        print(f"write one back: distoxcal device write-coeff --restore ID --instrument {name}")


def run_backups(args: argparse.Namespace) -> int:
    """Run ``instrument backups``."""
    with open_store(args) as st:
        inst = st.instrument(args.name)
        kept = st.backups(instrument=inst.id)
    if args.json:
        print_json({"instrument": inst.name, "backups": [b.to_dict() for b in kept]})
    else:
        _print_backups(kept, inst.name)
    return 0


def run_history(args: argparse.Namespace) -> int:
    """Run ``instrument history``."""
    from distoxcal.workflow.history import instrument_history

    with open_store(args) as st:
        h = instrument_history(st, args.name)
    if args.json:
        print_json(h.to_dict())
    else:
        print(h.text())
    return 0


def run_rename(args: argparse.Namespace) -> int:
    """Run ``instrument rename``."""
    with open_store(args) as st:
        inst = st.rename_instrument(args.name, args.new)
        d = st.instrument_dict(inst)
    if args.json:
        print_json(d)
    else:
        print(f"renamed instrument {args.name} to {inst.name}")
    return 0


def run_set(args: argparse.Namespace) -> int:
    """Run ``instrument set``."""
    with open_store(args) as st:
        inst = st.update_instrument(args.name, family=args.family, address=args.address,
                                    firmware=args.firmware, comment=args.comment,
                                    axes=args.axes, axes2=args.axes2)
        d = st.instrument_dict(inst)
    if args.json:
        print_json(d)
    else:
        print(f"{inst.name}: {inst.family_title}, address {inst.address or '-'}, "
              f"firmware {inst.firmware or '-'}")
    return 0


def run_delete(args: argparse.Namespace) -> int:
    """Run ``instrument delete``."""
    with open_store(args) as st:
        inst = st.instrument(args.name)
        kept = len(st.backups(instrument=inst.id))
        n = st.delete_instrument(inst.name, force=args.force)
    if args.json:
        print_json({"deleted": inst.name, "calibrations_deleted": n, "backups_deleted": kept})
    else:
        gone = ([f"{n} calibration(s)"] if n else []) + (
            [f"{kept} coefficient backup(s)"] if kept else [])
        print(f"deleted instrument {inst.name}" + (" and " + " and ".join(gone) if gone else ""))
    return 0
