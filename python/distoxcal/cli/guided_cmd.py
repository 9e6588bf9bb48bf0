"""``distoxcal device calibrate``: a whole guided calibration, from mode on to written.

The flow is :class:`distoxcal.workflow.guided.GuidedSession`'s (the workbench runs the same);
this module reads options and keys, prints the guidance and asks before writing.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from distoxcal.cli.live import Keys, show_lines
from distoxcal.cli.live import json_line as _line
from distoxcal.cli.options import add_remote_shot, print_json
from distoxcal.errors import DistoxcalError, OptionError

__all__ = ["add_calibrate", "run_calibrate"]

KEYS = "d: delete the last shot   n: delete a shot by number   s: stop taking shots   " \
       "Ctrl-C: pause (resume with --calib)"


def add_calibrate(verbs: Any, add_link: Callable[[argparse.ArgumentParser], None],
                  add_new_instrument: Callable[[argparse.ArgumentParser], None]) -> None:
    """Add the ``calibrate`` verb to ``device``'s verbs."""
    from distoxcal.guidance import DEFAULT_TARGET

    p = verbs.add_parser(
        "calibrate", help="a guided calibration: shots with live guidance, an honest stop, "
                          "the coefficients computed, checked and written",
        description="A whole calibration on the instrument: its coefficients read and kept as "
                    "a backup, calibration mode on, each shot placed in the standard design "
                    "(14 directions x 4 rolls) as it arrives, with what to shoot next and the "
                    "problems named (a shot that moved, a skipped roll, iron near); from 16 "
                    "shots on the running calibration and its uncertainty. It stops when the "
                    "worst direction's uncertainty is within --target, 6 groups are complete "
                    "and consistent and the verdict is good (or at --max-shots, or when you "
                    "say), computes, shows the result, asks, writes, verifies, and switches "
                    "calibration mode off. Interrupted, it resumes with --calib NAME. " + KEYS)
    p.add_argument("--calib", metavar="NAME",
                   help="the calibration to take the shots into; an existing one resumes "
                        "(default: a new one named after the instrument and the minute, with "
                        "-2, -3, ... if that is taken)")
    p.add_argument("--target", type=float, default=DEFAULT_TARGET, metavar="DEG",
                   help=f"stop when the worst direction's uncertainty is within this (default "
                        f"{DEFAULT_TARGET:g} degrees: a calibration that good adds less to a "
                        "survey shot than a caver's own pointing does)")
    p.add_argument("--max-shots", type=int, default=80, metavar="N",
                   help="stop after this many shots taken (deleted ones count) whatever the "
                        "guidance says (default 80)")
    add_remote_shot(p)
    p.add_argument("--yes", action=argparse.BooleanOptionalAction, default=False,
                   help="write without asking (never a result judged bad: that needs --force)")
    p.add_argument("--force", action="store_true",
                   help="write a result whose verdict is bad all the same")
    p.add_argument("--json-lines", action="store_true",
                   help="stream the session as JSON lines on standard output: each update "
                        "(the shot placed, the problems, what to shoot next, the running fit "
                        "and the stop) as it comes, then the summary as the last line")
    add_new_instrument(p)
    add_link(p)
    p.set_defaults(run=run_calibrate)


def _compute_and_write(args: argparse.Namespace, gs: Any, link: str, quiet: bool,
                       shown: set[str]) -> tuple[Any, Any, Any, int]:
    """Compute, show, check, ask and write: (stored, pre-flight, write outcome, exit code)."""
    from distoxcal.cli.main import EXIT_BAD_VERDICT, EXIT_FAILED, EXIT_OK
    from distoxcal.cli.options import confirm

    code = EXIT_OK
    outcome = None
    stored = gs.compute()
    first = stored.results[0] if stored.results else None
    for note in dict.fromkeys(w for r in stored.results for w in r.warnings):
        sys.stderr.write(f"warning: {note}\n")  # carried by the result as data
    if not quiet and first is not None:
        print(first.summary())  # its verdict and uncertainty included
    for note in gs.notes:  # what the compute says of the result, before the question
        sys.stderr.write(f"note: {note}\n")
        shown.add(note)
    pf = gs.preflight(stored, force=args.force)
    for w in pf.warnings:
        sys.stderr.write(f"warning: {w}\n")
    if pf.errors:
        sys.stderr.write("not written: " + "; ".join(pf.errors) + "\n")
        code = EXIT_BAD_VERDICT if first is not None and first.verdict is not None and \
            first.verdict.level == "bad" else EXIT_FAILED
        return stored, pf, outcome, code
    try:
        confirm(args, pf.question(link))
    except OptionError as e:
        sys.stderr.write(f"not written: {e}\n")
        return stored, pf, outcome, code
    outcome = gs.write(pf)
    if not quiet:
        print(outcome.message)
    return stored, pf, outcome, code if outcome.ok else EXIT_FAILED


def _delete_shown(gs: Any, number: int | None, show: Callable[[Any], None]) -> None:
    """``d``: delete the last shot shown when the key was pressed, and say which (shots that
    came in after it stay)."""
    if number is None or number not in gs.guide.numbers:
        if not gs.guide.numbers:
            raise OptionError("d", "the last shot", "a session with a shot")
        number = gs.guide.numbers[-1]
    later = [k for k in gs.guide.numbers if k > number]
    show(gs.delete(number))
    sys.stderr.write(f"deleted shot {number}" + (
        f" (shot{'s' if len(later) > 1 else ''} {', '.join(map(str, later))} came in after "
        "it and stay)" if later else "") + "\n")
    sys.stderr.flush()


def run_calibrate(args: argparse.Namespace) -> int:
    """Run ``device calibrate``."""
    from distoxcal.cli.connecting import link_option, matched, session
    from distoxcal.cli.main import EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
    from distoxcal.workflow import open_calibration
    from distoxcal.workflow.guided import GuidedSession, check_options, default_name

    opts = {"target": args.target, "max_shots": args.max_shots,
            "shot_timeout": args.shot_timeout, "remote_shot": args.remote_shot}
    check_options(**opts)  # before anything is connected, made or switched
    lines = bool(args.json_lines)
    if lines and args.json:
        raise OptionError("--json-lines", True, "not with --json (the last line is the summary)")
    quiet = bool(args.json) or lines

    keys = Keys({"d": "delete-shown", "s": "stop", "q": "stop"}, number_key="n")

    def show(u: Any) -> None:
        keys.shown = max((p.number for p in u.placements), default=None)
        if lines:
            _line(u.to_dict())
        show_lines(u, quiet)

    with session(args, calibration=args.calib) as (dev, ident, s):
        # the remote shot needs the firmware: refused before a calibration is made
        check_options(**opts, family_name=dev.family.key, firmware=ident.firmware.short)
        st = s.store
        name = args.calib or default_name(st, ident, args.instrument)
        cal, inst, created, made = open_calibration(
            st, ident, name, instrument=args.instrument, address=args.ble,
            add_instrument=args.add_instrument)
        matched(inst, ident, made)
        gs = GuidedSession(st, dev, cal, inst, target=args.target, max_shots=args.max_shots,
                           remote_shot=args.remote_shot, firmware=ident.firmware.short,
                           shot_timeout=args.shot_timeout)
        u = gs.start()
        if not quiet:
            sys.stderr.write(f"calibration {cal.name} on {inst.name}"
                             + ("" if created else f", resumed with {u.n_shots} shots") + "\n"
                             + KEYS + "\n")
        show(u)

        def act(what: str, n: int | None) -> None:
            if what == "stop":
                gs.stop()
            elif what == "delete-shown":
                _delete_shown(gs, n, show)
            elif n is not None:
                show(gs.delete(n))
                sys.stderr.write(f"deleted shot {n}\n")

        reason = keys.drive(gs, show, act)
        stored = pf = outcome = None
        code = EXIT_OK
        shown: set[str] = set()  # notes told before the write question, not told again
        hint = (f"distoxcal device calibrate --calib {cal.name} --instrument {inst.name} "
                f"{link_option(args)}")
        if gs.paused or reason == "link-lost":
            mode_off = gs.finish() if reason != "link-lost" else None
            sys.stderr.write(("paused" if gs.paused else "the link was lost") + f" after "
                             f"{len(gs.guide.numbers)} shots, each kept; resume with: {hint}\n")
            code = EXIT_INTERRUPTED if gs.paused else EXIT_FAILED  # Ctrl-C: 130
        else:
            try:
                stored, pf, outcome, code = _compute_and_write(args, gs, dev.link.name, quiet,
                                                               shown)
            except KeyboardInterrupt:
                # Before the write or after it (the write itself holds Ctrl-C off to its end):
                # the mode off, the shots kept, the way back said.
                gs.paused, code, outcome = True, EXIT_INTERRUPTED, gs.write_outcome
                stored = gs.computed  # kept in the store: the summary shows it
                sys.stderr.write(f"interrupted after {len(gs.guide.numbers)} shots, each kept"
                                 + ("" if outcome is not None else ", nothing written")
                                 + f"; go on with: {hint}\n")
            except DistoxcalError:
                gs.finish()  # the mode off before the error is told
                raise
            mode_off = gs.finish()
        summary = gs.summary(stored=stored, pf=pf, outcome=outcome, mode_off=mode_off)
    for note in summary.notes:
        if note not in shown:
            sys.stderr.write(f"note: {note}\n")
    if lines:
        _line(summary.to_dict())
    elif args.json:
        print_json(summary.to_dict())
    elif stored is not None:
        print(f"{summary.shots} shots, stopped: {summary.stop_reason}; "
              + ("written and verified" if summary.written else "not written")
              + f"; backup {summary.backup_id} kept")
    return code
