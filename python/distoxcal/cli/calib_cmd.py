"""``distoxcal calib new|list|show|results|rename|set|delete|compute|import|export``.

A calibration is named by its name; where two instruments have one of that name, ``--instrument``
picks one, and without it the command says the name is ambiguous (exit code 2).
"""

from __future__ import annotations

import argparse
import math
import sys
from typing import Any

import distoxcal
from distoxcal.calibrate import ALGORITHMS, POLICIES
from distoxcal.cli.options import add_json, print_json
from distoxcal.cli.shot_cmd import format_rows
from distoxcal.cli.store_common import add_db, add_instrument, open_store, table
from distoxcal.errors import OptionError
from distoxcal.io import FORMATS, format_for, writable
from distoxcal.report.text import coefficients_text, histogram_text, stored_text
from distoxcal.store import ALGORITHM_CHOICES, Calibration, Store, StoredResult, export_options


def register(sub: Any) -> None:
    """Add the command and its verbs to the parser."""
    p = sub.add_parser("calib", help="the store's calibrations",
                       description="Create, list, show, compute, import and export "
                                   "calibrations kept in the store.")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=type(p))

    new = verbs.add_parser("new", help="create an empty calibration",
                           description="Create an empty calibration on an instrument.")
    new.add_argument("name", metavar="NAME", help="unique on its instrument, ignoring case")
    add_instrument(new, "its instrument (default: the only one)")
    new.add_argument("--date", help="as you write it (default today, YYYY-MM-DD)")
    new.add_argument("--comment", default="", help="free text")
    new.add_argument("--algorithm", choices=ALGORITHM_CHOICES, default="auto",
                     help="algorithm of its computations: auto (non-linear on an X310 with "
                          "firmware 2.3 or later, else linear), linear or nonlinear")
    new.add_argument("--sensors", type=int, choices=(1, 2), default=1,
                     help="sensor sets (2 for a Cavway X1)")
    _settings_options(new)
    new.set_defaults(run=run_new)

    se = verbs.add_parser("set", help="change a calibration's details and settings",
                          description="Change a calibration's date, comment, algorithm, or the "
                                      "defaults of its computations.")
    se.add_argument("name", metavar="NAME")
    add_instrument(se)
    se.add_argument("--date")
    se.add_argument("--comment")
    se.add_argument("--algorithm", choices=ALGORITHM_CHOICES)
    se.add_argument("--site", metavar="LAT,LON[,ALT]",
                    help="where it was taken (degrees north and east, metres; none removes it): "
                         "compute then shows the dip and declination the World Magnetic Model "
                         "expects there on its date")
    _settings_options(se)
    se.set_defaults(run=run_set)

    ls = verbs.add_parser("list", help="list calibrations",
                          description="List calibrations with their shots and latest result.")
    add_instrument(ls, "only this instrument's")
    ls.set_defaults(run=run_list)

    sh = verbs.add_parser("show", help="a calibration and its latest result", description=(
        "Show a calibration and its latest result as TopoDroid's coefficient dialog does: "
        "coefficients, figures, the block in hex and the error histogram. --json gives the "
        "stored block as coeff_hex."))
    sh.add_argument("name", metavar="NAME")
    add_instrument(sh)
    sh.add_argument("--result", type=int, metavar="ID", help="an earlier result (see results)")
    sh.set_defaults(run=run_show)

    rs = verbs.add_parser("results", help="every stored result of a calibration",
                          description="List every result of a calibration, to compare them.")
    rs.add_argument("name", metavar="NAME")
    add_instrument(rs)
    rs.set_defaults(run=run_results)

    rn = verbs.add_parser("rename", help="rename a calibration",
                          description="Rename a calibration.")
    rn.add_argument("name", metavar="NAME")
    rn.add_argument("new", metavar="NEW")
    add_instrument(rn)
    rn.set_defaults(run=run_rename)

    de = verbs.add_parser("delete", help="delete a calibration",
                          description="Delete a calibration with its shots and results, after a "
                                      "confirmation (asked on a terminal; --yes in a script).")
    de.add_argument("name", metavar="NAME")
    de.add_argument("--yes", action="store_true", help="delete without asking")
    add_instrument(de)
    de.set_defaults(run=run_delete)

    co = verbs.add_parser("compute", help="compute and store a result", description=(
        "Compute the calibration from its stored shots (deleted ones left out) with calibrate's "
        "options, store the result with its settings and each shot's error, and print it."))
    co.add_argument("name", metavar="NAME")
    add_instrument(co)
    co.add_argument("--algorithm", choices=ALGORITHMS, default=None,
                    help="default: the calibration's (auto: by instrument, as TopoDroid)")
    co.add_argument("--groups", choices=POLICIES, default=None,
                    help="the stored groups, TopoDroid's fours or PocketTopo's first 16, for "
                         "this computation (default: the stored groups if any, else four)")
    co.add_argument("--eps", type=float, default=None, help="exit error (default 1e-6)")
    co.add_argument("--max-iterations", type=int, default=None, metavar="N",
                    help="iteration limit (default 200)")
    co.add_argument("--sensor-set", type=int, choices=(1, 2), default=None,
                    help="on two-sensor instruments, only this set (default both)")
    co.add_argument("--shots", action=argparse.BooleanOptionalAction, default=True,
                    help="print the per-shot table (default: yes)")
    from distoxcal.cli.calibrate_cmd import add_algorithm_options

    add_algorithm_options(co)
    co.set_defaults(run=run_compute)

    im = verbs.add_parser("import", help="import a file of shots", description=(
        f"Import a file of shots ({', '.join(FORMATS)}) as a new calibration, in one "
        "transaction: a bad file changes nothing."))
    im.add_argument("file", metavar="FILE")
    im.add_argument("--format", choices=list(FORMATS), help="file format (default: guessed)")
    im.add_argument("--name", help="the calibration's name (default: the file's, else its stem)")
    add_instrument(im, "its instrument (default: by the file's device address, else the only "
                       "one)")
    im.add_argument("--add-instrument", action="store_true",
                    help="add the instrument to the store if it does not know it (named "
                         "--instrument, else after the file's device address)")
    im.add_argument("--append", action=argparse.BooleanOptionalAction, default=False,
                    help="add the shots to the calibration of that name if it exists")
    im.add_argument("--force", action="store_true",
                    help="with --append, add shots that are all in the calibration already")
    im.set_defaults(run=run_import)

    from distoxcal.cli import calib_judge

    calib_judge.register_verbs(verbs)

    ex = verbs.add_parser("export", help="write a calibration to a file", description=(
        "Write a calibration's shots (and, for topodroid-csv, its latest coefficients) to a "
        "file. By suffix: .csv is topodroid-csv, .txt topolinux, .json sexytopo, .cal sap5-cal; "
        "give --format otherwise."))
    ex.add_argument("name", metavar="NAME")
    ex.add_argument("file", metavar="FILE")
    ex.add_argument("--format", choices=writable(), help="file format (default: by suffix)")
    add_instrument(ex)
    ex.set_defaults(run=run_export)

    for q in (new, ls, sh, rs, rn, se, de, co, im, ex):
        add_db(q)
        add_json(q)


# -- helpers -----------------------------------------------------------------------------------
def _settings_options(p: argparse.ArgumentParser) -> None:
    """The defaults of a calibration's computations."""
    p.add_argument("--groups", choices=POLICIES, default=None,
                   help="default grouping of its computations")
    p.add_argument("--eps", type=float, default=None, help="default exit error")
    p.add_argument("--max-iterations", type=int, default=None, metavar="N",
                   help="default iteration limit")


def _settings(args: argparse.Namespace) -> dict[str, Any]:
    names = {"groups": "groups", "eps": "eps", "max_iterations": "max_iterations"}
    return {k: getattr(args, a) for k, a in names.items() if getattr(args, a) is not None}


def result_text(stored: StoredResult, *, histogram: bool = True) -> str:
    """A stored result as text: how it was made, then each set as the coefficient dialog."""
    if stored.results:
        head = (f"Result {stored.id}, computed {stored.created}: {stored.algorithm}, groups "
                f"{stored.policy}, eps {stored.eps:g}, at most {stored.max_iterations} "
                f"iterations" + ("" if stored.sensor_set is None
                                 else f", sensor set {stored.sensor_set}"))
        parts = [head]
        for r in stored.results:
            if len(stored.results) > 1:
                parts += ["", f"Sensor set {r.sensor_set}:"]
            parts += ["", coefficients_text(r)]
            if histogram:
                parts += ["", histogram_text(r.figures.shot_errors_deg)]
        return "\n".join(parts)
    head = f"Result {stored.id}, imported {stored.created} from {stored.origin}"
    if stored.block is None:
        return head + ": no coefficients"
    return head + " (stored coefficients, no histogram)\n\n" + stored_text(
        stored.coefficients(), stored.figures)


def _not_converged(stored: StoredResult) -> bool:
    return any(not r.converged for r in stored.results)


def _calibration_head(cal: Calibration) -> str:
    s = "s" if cal.sensors == 2 else ""
    lines = [f"{cal.name} on {cal.instrument}: date {cal.date or '-'}, algorithm "
             f"{cal.algorithm}, {cal.sensors} sensor set{s}, {cal.n_shots} shots "
             f"({cal.n_deleted} deleted)"]
    if cal.comment:
        lines.append(f"comment: {cal.comment}")
    if cal.origin:
        lines.append(f"origin: {cal.origin}")
    if cal.site:
        lines.append(f"site: {cal.site}")
    return "\n".join(lines)


# -- verbs -------------------------------------------------------------------------------------
def _default_instrument(st: Store, name: str | None) -> str:
    if name is not None:
        return name
    every = st.instruments()
    if len(every) == 1:
        return every[0].name
    raise OptionError("--instrument", None, "an instrument's name"
                      + (" (add one with: distoxcal instrument add NAME)" if not every
                         else f" (one of {', '.join(i.name for i in every)})"))


def run_new(args: argparse.Namespace) -> int:
    """Run ``calib new``."""
    with open_store(args) as st:
        cal = st.new_calibration(args.name, instrument=_default_instrument(st, args.instrument),
                                 date=args.date, comment=args.comment,
                                 algorithm=args.algorithm, sensors=args.sensors,
                                 settings=_settings(args))
        d = st.calibration_dict(cal)
    if args.json:
        print_json(d)
    else:
        print(f"created calibration {cal.name} on {cal.instrument}")
    return 0


def run_list(args: argparse.Namespace) -> int:
    """Run ``calib list``."""
    from distoxcal.workflow.history import marked_calibrations

    with open_store(args) as st:
        cals = st.calibrations(instrument=args.instrument)
        latest = [st.latest_result(c) for c in cals]
        out = marked_calibrations(st, instrument=args.instrument)
    if args.json:
        print_json({"calibrations": out})
        return 0
    if not cals:
        print("no calibrations")
        return 0

    def fig(r: StoredResult | None) -> str:
        if r is None:
            return "-"
        d = r.figures.get("delta_deg")
        return "-" if d is None else f"{d:.3f}°"

    rows: list[tuple[Any, ...]] = [
        (c.instrument, c.name, c.date, c.n_shots, c.n_deleted, c.algorithm, fig(r))
        for c, r in zip(cals, latest, strict=True)]
    head: tuple[str, ...] = ("instrument", "name", "date", "shots", "deleted", "algorithm",
                             "error")
    marks = {d["id"]: d for d in out}
    if any(d["written"] for d in out):  # the mark of one written, then failed by its checks
        rows = [(*row, "FAILED its checks" if marks[c.id]["failed_by_checks"] else
                 "yes" if marks[c.id]["written"] else "-")
                for row, c in zip(rows, cals, strict=True)]
        head = (*head, "written")
    print(table(rows, head))
    return 0


def run_show(args: argparse.Namespace) -> int:
    """Run ``calib show``."""
    with open_store(args) as st:
        cal = st.calibration(args.name, instrument=args.instrument)
        if args.result is not None:
            stored: StoredResult | None = st.result(args.result, calibration=cal)
        else:
            stored = st.latest_result(cal)
        d = st.calibration_dict(cal)
    expected = _expected_field(cal)
    dip = stored.results[0].figures.dip_deg if stored is not None and stored.results else None
    if args.json:
        d["coeff_hex"] = None if stored is None else stored.coeff_hex
        d["result"] = None if stored is None else stored.to_dict()
        if expected is not None and dip is not None:
            d["site"] = expected.compare(dip)
        print_json(d)
        return 0
    print(_calibration_head(cal))
    print()
    print("no result yet (calib compute makes one)" if stored is None else result_text(stored))
    if expected is not None and dip is not None:
        print(expected.describe(dip))
    return 0


def run_results(args: argparse.Namespace) -> int:
    """Run ``calib results``."""
    with open_store(args) as st:
        cal = st.calibration(args.name, instrument=args.instrument)
        every = st.results(cal)
    if args.json:
        print_json({"calibration": cal.name, "instrument": cal.instrument,
                    "results": [r.to_dict(sets=False) for r in every]})
        return 0
    if not every:
        print(f"{cal.name}: no results")
        return 0

    def num(x: Any, fmt: str = "{:.3f}") -> str:
        return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else fmt.format(x)

    rows = []
    for r in every:
        f = r.figures
        rows.append((r.id, r.created, r.origin, r.algorithm or "-", r.policy or "-",
                     num(f.get("delta_deg")), num(f.get("max_error_deg")),
                     num(f.get("iterations"), "{}"), num(f.get("dip_deg"), "{:.2f}"),
                     r.coeff_hex[:16] + "…" if r.coeff_hex else "-"))
    print(table(rows, ("id", "created", "origin", "algorithm", "groups", "error°", "max°",
                       "iter", "dip°", "block")))
    return 0


def run_rename(args: argparse.Namespace) -> int:
    """Run ``calib rename``."""
    with open_store(args) as st:
        cal = st.rename_calibration(args.name, args.new, instrument=args.instrument)
        d = st.calibration_dict(cal)
    if args.json:
        print_json(d)
    else:
        print(f"renamed calibration {args.name} to {cal.name} on {cal.instrument}")
    return 0


def run_set(args: argparse.Namespace) -> int:
    """Run ``calib set``."""
    with open_store(args) as st:
        cal = st.update_calibration(args.name, instrument=args.instrument,
                                    algorithm=args.algorithm, comment=args.comment,
                                    date=args.date, settings=_settings(args), site=args.site)
        d = st.calibration_dict(cal)
    if args.json:
        print_json(d)
    else:
        print(_calibration_head(cal))
        if cal.settings:
            print("settings: " + ", ".join(f"{k} {v}" for k, v in cal.settings.items()))
    return 0


def run_delete(args: argparse.Namespace) -> int:
    """Run ``calib delete``."""
    with open_store(args) as st:
        cal = st.calibration(args.name, instrument=args.instrument)
        question = (f"delete calibration {cal.name} of {cal.instrument} with its {cal.n_shots} "
                    "shots and every result? This cannot be undone.")
        if not args.yes:
            if not sys.stdin.isatty():
                raise OptionError("--yes", False, f"--yes to confirm ({question}): no terminal "
                                                  "to ask; nothing was deleted")
            sys.stderr.write(f"{question} [y/N] ")
            sys.stderr.flush()
            if sys.stdin.readline().strip().lower() not in ("y", "yes"):
                sys.stderr.write("nothing was deleted\n")
                return 1
        st.delete_calibration(cal)
    if args.json:
        print_json({"deleted": cal.name, "instrument": cal.instrument, "shots": cal.n_shots})
    else:
        print(f"deleted calibration {cal.name} of {cal.instrument} ({cal.n_shots} shots)")
    return 0


def _expected_field(cal: Calibration) -> Any:
    """The field the World Magnetic Model expects at the calibration's site on its date."""
    if not cal.site:
        return None
    from distoxcal.site import field_at, parse_date

    try:
        when: float | None = parse_date(cal.date or None)
    except OptionError:
        when = None  # a date the model cannot read: today's field
    return field_at(cal.site, when)


def run_compute(args: argparse.Namespace) -> int:
    """Run ``calib compute``."""
    from distoxcal.cli.main import EXIT_BAD_VERDICT, EXIT_NOT_CONVERGED, EXIT_OK

    with open_store(args) as st:
        cal = st.calibration(args.name, instrument=args.instrument)
        from distoxcal.cli.calibrate_cmd import algorithm_options
        from distoxcal.workflow import compute

        stored = compute(st, cal, algorithm=args.algorithm, groups=args.groups, eps=args.eps,
                         max_iterations=args.max_iterations, sensor_set=args.sensor_set,
                         **algorithm_options(args))
        cal = st.calibration(cal)
        shots = st.shots(cal) if args.shots and not args.json else None
        d = st.calibration_dict(cal)
    # each set's warnings, carried by its result as data
    for note in dict.fromkeys(w for r in stored.results for w in r.warnings):
        sys.stderr.write(f"warning: {note}\n")
    expected = _expected_field(cal)
    dip = stored.results[0].figures.dip_deg if stored.results else None
    if args.json:
        d["coeff_hex"] = stored.coeff_hex
        d["result"] = stored.to_dict()
        if expected is not None and dip is not None:
            d["site"] = expected.compare(dip)
        print_json(d)
    else:
        print(_calibration_head(cal))
        print()
        print(result_text(stored))
        if expected is not None and dip is not None:
            print(expected.describe(dip))
        if shots is not None:
            print()
            print(format_rows(shots.rows()))
    if _not_converged(stored):
        r = next(r for r in stored.results if not r.converged)
        sys.stderr.write(f"warning: {r.message} ({r.iterations} iterations); stored all the "
                         "same\n")
    bad = [r.verdict for r in stored.results if r.verdict is not None and r.verdict.level == "bad"]
    if bad:
        # A bad verdict wins over not converged: stored, but not to be written.
        codes = ", ".join(dict.fromkeys(c.code for v in bad for c in v.reasons
                                        if c.level == "bad"))
        sys.stderr.write(f"warning: verdict bad ({codes}): stored, but do not write it to the "
                         "instrument\n")
        return EXIT_BAD_VERDICT
    if _not_converged(stored):
        return EXIT_NOT_CONVERGED
    return EXIT_OK


def run_import(args: argparse.Namespace) -> int:
    """Run ``calib import``."""
    shots = distoxcal.load(args.file, format=args.format)
    for note in shots.warnings:
        sys.stderr.write(f"warning: {note}\n")
    with open_store(args) as st:
        cal = st.import_shots(shots, name=args.name, instrument=args.instrument,
                              append=args.append, force=args.force,
                              create_instrument=args.add_instrument)
        d = st.calibration_dict(cal)
    if args.json:
        d["file"] = args.file
        d["imported"] = len(shots)
        print_json(d)
    else:
        print(f"imported {len(shots)} shots from {args.file} into calibration {cal.name} on "
              f"{cal.instrument} ({cal.n_shots} shots now)")
    return 0


def run_export(args: argparse.Namespace) -> int:
    """Run ``calib export``."""
    fmt = args.format or format_for(args.file)
    with open_store(args) as st:
        cal = st.calibration(args.name, instrument=args.instrument)
        tab = st.shots(cal)
        stored = st.latest_result(cal)
    opts = export_options(stored, tab.error_deg) if fmt == "topodroid-csv" else {}
    notes = distoxcal.save(tab.shots, args.file, format=fmt, **opts)  # says what is lost
    for note in notes:
        sys.stderr.write(f"warning: {note}\n")
    written = len(distoxcal.load(args.file, format=fmt))  # what the file really holds
    if args.json:
        print_json({"calibration": cal.name, "instrument": cal.instrument, "file": args.file,
                    "format": fmt, "shots": written, "coefficients": bool(opts),
                    "warnings": list(notes)})
    else:
        print(f"wrote {written} shots of {cal.name} to {args.file} ({fmt})")
    return 0
