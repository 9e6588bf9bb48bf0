"""``distoxcal device check``: is the instrument still calibrated? A check before a trip.

The flow is :class:`distoxcal.workflow.checking.CheckSession`'s (the workbench runs the same);
this module reads options and keys, prompts each shot and prints the verdict.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from typing import Any

from distoxcal.cli.live import Keys, json_line, show_lines
from distoxcal.cli.options import add_remote_shot, print_json
from distoxcal.errors import DistoxcalError, OptionError

__all__ = ["add_check", "run_check"]

KEYS = "r: shoot the last shot again   s: stop (judge the shots taken)   Ctrl-C: abandon"


def add_check(verbs: Any, add_link: Callable[[argparse.ArgumentParser], None]) -> None:
    """Add the ``check`` verb to ``device``'s verbs."""
    from distoxcal.check_protocol import DEFAULT_PROTOCOL, PROTOCOLS

    p = verbs.add_parser(
        "check", help="check the instrument before a trip: a few shots judged against its "
                      "calibration (pass, doubtful or fail, with the reasons)",
        description="Is the instrument still calibrated? Shoot one leg as prompted (by "
                    "default forward at four rolls and back at four rolls: 8 shots) and the "
                    "shots are judged against what the calibration in force (the one last "
                    "written to it, else the latest computed) predicts: its own uncertainty, "
                    "its sensors' noise and the pointing scatter its groups showed. The "
                    "test is a Mahalanobis (generalised least-squares chi-square) test of the "
                    "shots' directions against one direction per leg, that noise carried to "
                    "each shot: its part within a leg (roll-spread) and between forward and "
                    "back (fore-back), each at --alpha over the number of tests (Bonferroni), "
                    "so that an unchanged instrument fails at most --alpha (1%) of the time; "
                    "its limit in degrees is the predicted score times the square root of the "
                    "F quantile. |M| and the dip against the calibration's explain a fail (a "
                    "field change alone is 'doubtful'). The shots are taken as raw readings "
                    "in calibration mode, stored with the verdict (see 'distoxcal instrument "
                    "history'), and calibration mode is switched off at the end and on "
                    "Ctrl-C. Exit status 4 when the check fails, 130 on Ctrl-C. " + KEYS)
    p.add_argument("--protocol", default=DEFAULT_PROTOCOL, metavar="SPEC",
                   help=f"the shots to take: {', '.join(PROTOCOLS)} (default "
                        f"{DEFAULT_PROTOCOL}: one leg forward at 4 rolls, then back at 4 "
                        "rolls), or legs such as F4B4 (leg 1: 4 forward, 4 back) or F4B4,F4B1")
    p.add_argument("--pointing", type=float, default=None, metavar="DEG",
                   help="your pointing scatter in degrees, to judge with instead of the one "
                        "the calibration's groups showed (e.g. 0.2 on a tripod)")
    p.add_argument("--alpha", type=float, default=0.01, metavar="RATE",
                   help="the false-alarm rate of 'fail', all reasons together (default 0.01: "
                        "1 check in 100 of an unchanged instrument fails)")
    add_remote_shot(p)
    p.add_argument("--json-lines", action="store_true",
                   help="stream the check as JSON lines on standard output: each update (the "
                        "shot taken, the next to shoot) as it comes, then the summary as the "
                        "last line")
    add_link(p)
    p.set_defaults(run=run_check)


def run_check(args: argparse.Namespace) -> int:
    """Run ``device check``."""
    from distoxcal.cli.connecting import matched, session
    from distoxcal.cli.main import EXIT_BAD_VERDICT, EXIT_FAILED, EXIT_INTERRUPTED, EXIT_OK
    from distoxcal.workflow import match_instrument
    from distoxcal.workflow.checking import CheckSession, check_options

    opts = {"protocol_spec": args.protocol, "pointing_deg": args.pointing,
            "alpha": args.alpha, "shot_timeout": args.shot_timeout,
            "remote_shot": args.remote_shot}
    check_options(**opts)  # before anything is connected or switched
    lines = bool(args.json_lines)
    if lines and args.json:
        raise OptionError("--json-lines", True, "not with --json (the last line is the summary)")
    quiet = bool(args.json) or lines
    keys = Keys({"r": "retake", "s": "stop", "q": "stop"})

    def show(u: Any) -> None:
        if lines:
            json_line(u.to_dict())
        show_lines(u, quiet)

    with session(args) as (dev, ident, s):
        check_options(**opts, family_name=dev.family.key, firmware=ident.firmware.short)
        st = s.store
        conn = s.connection
        inst = conn.instrument if conn is not None and conn.instrument is not None else \
            match_instrument(st, ident, name=args.instrument, address=args.ble)[0]
        matched(inst, ident, False)
        cs = CheckSession(st, dev, inst, protocol_spec=args.protocol,
                          pointing_deg=args.pointing, alpha=args.alpha,
                          remote_shot=args.remote_shot, firmware=ident.firmware.short,
                          shot_timeout=args.shot_timeout)
        code = EXIT_OK
        try:
            u = cs.start()
            if not quiet:
                stored = cs.stored
                sys.stderr.write(f"check of {inst.name} against result {stored.id} "
                                 f"({cs.summary().calibration}), protocol "
                                 f"{cs.protocol.name}: {len(cs.steps)} shots\n{KEYS}\n")
            show(u)

            def act(what: str, _: int | None) -> None:
                if what == "stop":
                    cs.stop()
                elif what == "retake":
                    show(cs.retake_last())

            reason = keys.drive(cs, show, act)
            if cs.paused:
                code = EXIT_INTERRUPTED
                sys.stderr.write(f"abandoned after {len(cs.shots)} of {len(cs.steps)} shots: "
                                 "nothing judged or stored\n")
            elif reason == "link-lost":
                code = EXIT_FAILED
                sys.stderr.write(f"the link was lost after {len(cs.shots)} of "
                                 f"{len(cs.steps)} shots: nothing judged or stored\n")
            elif cs.shots and cs.judge().level == "fail":
                code = EXIT_BAD_VERDICT
        except KeyboardInterrupt:
            cs.paused, code = True, EXIT_INTERRUPTED
            sys.stderr.write("interrupted: calibration mode is switched off\n")
        except DistoxcalError:
            cs.finish()  # the mode off before the error is told
            raise
        mode_off = cs.finish()
        summary = cs.summary(mode_off=mode_off)
    for note in summary.notes:
        sys.stderr.write(f"note: {note}\n")
    if lines:
        json_line(summary.to_dict())
    elif args.json:
        print_json(summary.to_dict())
    elif cs.check is not None:
        print(cs.check.text())
        print(f"check {summary.check_id} stored for {summary.instrument}: "
              f"`distoxcal instrument history {summary.instrument}` shows it")
    return code
