"""``distoxcal device simulate``: a simulated instrument served on a pseudo-terminal, to try
every ``device`` verb (and the workbench's instrument page) without hardware: shots held from
the start, or taken by a simulated caver as a person would, faults, a changed instrument."""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from distoxcal.cli.options import seconds
from distoxcal.errors import OptionError
from distoxcal.workflow import FAMILIES, DeviceError

__all__ = ["add_simulate"]


def add_simulate(verbs: Any) -> None:
    """Add the ``simulate`` verb to ``device``'s verbs."""
    si = verbs.add_parser("simulate", help="serve a simulated instrument on a pseudo-terminal",
                          description="Serve a simulated instrument on a pseudo-terminal and "
                                      "print its path, to use with --port. Every family, BLE "
                                      "ones included (their framed protocol over the "
                                      "terminal). Runs until interrupted or --for SECONDS.")
    si.add_argument("--family", choices=list(FAMILIES), required=True)
    si.add_argument("--shots", metavar="FILE",
                    help="the shots it holds (default: distoxcal's simulator, --seed)")
    si.add_argument("--seed", type=int, default=1, help="seed of the simulated shots")
    si.add_argument("--no-shots", dest="no_shots", action="store_true",
                    help="hold no shots")
    si.add_argument("--interval", type=seconds, default=None, metavar="SECONDS",
                    help="take a new shot this often in calibration mode, instead of holding "
                         "them all from the start")
    si.add_argument("--retransmit", type=seconds, default=5.0, metavar="SECONDS",
                    help="repeat an unacknowledged packet this often (default 5, as the "
                         "instruments do)")
    si.add_argument("--faults", default="", metavar="SPEC",
                    help="e.g. drop=50,garbage=7,twice,disconnect=20,echo=3,silent=10:2.5")
    si.add_argument("--firmware", metavar="X.Y", help="firmware it reports")
    si.add_argument("--calibration-mode", action=argparse.BooleanOptionalAction, default=False,
                    help="start in calibration mode")
    si.add_argument("--user", action="store_true",
                    help="a simulated caver takes the shots, as a person would: the standard "
                         "design (14 directions x 4 rolls) with pointing scatter, one shot "
                         "every --interval seconds (default 2) in calibration mode, or at once "
                         "on a remote trigger; it holds no shots from the start")
    si.add_argument("--check", metavar="SPEC", nargs="?", const="fore-back", default=None,
                    help="without --user: the caver --user would be (its --seed) shoots a "
                         "check for 'device check', this protocol (default fore-back), a shot "
                         "every --interval seconds (default 2) in calibration mode")
    si.add_argument("--point", type=float, default=0.3, metavar="DEG",
                    help="with --user or --check: the caver's pointing scatter (default 0.3 "
                         "degrees)")
    si.add_argument("--mistake", action="append", default=[], metavar="KIND@SHOT[:SIZE]",
                    help="with --user: a mistake at that shot, e.g. moved@23:4 (KIND moved, "
                         "skipped-roll, iron-field, iron-angle or doubled-roll; SIZE in "
                         "degrees, for iron-field the fraction |M| is off, e.g. 0.03; "
                         "repeatable)")
    si.add_argument("--change", metavar="KIND:SIZE[:X,Y,Z]", default=None,
                    help="the instrument changed after its calibration: hard-iron (a battery), "
                         "soft-iron (a holster), knock or laser, SIZE the RMS direction error "
                         "it causes over the sphere in degrees, along an axis X,Y,Z or one "
                         "drawn from --seed; its readings carry it (with --seed or --user)")
    si.add_argument("--change-after", type=int, default=None, metavar="N",
                    help="with --change: the first N shots taken are of the unchanged "
                         "instrument (default 0; 56 with --user: a calibration, then the change)")
    si.add_argument("--for", dest="duration", type=seconds, default=None, metavar="SECONDS",
                    help="stop after this long")
    si.add_argument("--path", help="where to put the terminal's link (default: a temporary "
                                   "folder)")
    si.set_defaults(run=run_simulate)


def run_simulate(args: argparse.Namespace) -> int:
    """Run ``device simulate``."""
    from distoxcal.device.sim import (
        Faults,
        PtyServer,
        SimulatedInstrument,
        simulated_shots,
        simulated_truth,
    )
    from distoxcal.sim_change import parse_change
    from distoxcal.workflow import Version

    faults = Faults.parse(args.faults)
    firmware = Version.parse(args.firmware) if args.firmware else None
    if args.firmware and firmware is None:
        raise OptionError("--firmware", args.firmware, "a version such as 2.5")
    shots: Any = None
    interval = args.interval
    if args.check is not None and not args.user:
        from distoxcal.device.sim.check_caver import CheckCaver

        shots = CheckCaver.of(args.seed, args.check, point=args.point,
                              two_sensors=args.family == "cavway")
        interval = interval or 2.0
    elif args.user:
        from distoxcal.device.sim.caver import Caver, Mistake

        shots = Caver(args.seed, point=args.point, two_sensors=args.family == "cavway",
                      mistakes=[Mistake.parse(m) for m in args.mistake])
        interval = interval or 2.0
    elif not args.no_shots:
        shots = args.shots or simulated_shots(args.seed, two_sensors=args.family == "cavway")
    change = None if args.change is None else parse_change(args.change)
    after = args.change_after if args.change_after is not None else 56 if args.user else 0
    if after < 0:
        raise OptionError("--change-after", after, "a number of shots >= 0")
    truth = None
    if change is not None and not args.user and args.check is None and not args.shots:
        truth = simulated_truth(args.seed, two_sensors=args.family == "cavway")
    if change is not None and truth is None and not args.user and args.check is None:
        raise OptionError("--change", args.change, "shots of a known truth: --seed or --user "
                          "(a file's shots have none to size the change under)")
    sim = SimulatedInstrument(args.family, shots=shots, shot_interval=interval,
                              firmware=firmware, retransmit=args.retransmit, faults=faults,
                              calibration_mode=args.calibration_mode, truth=truth,
                              change=change, change_after=after,
                              change_seed=args.seed)
    server = PtyServer(sim, path=args.path).start()
    print(server.path, flush=True)
    sys.stderr.write(f"serving a simulated {sim.family.title} (firmware {sim.firmware}) with "
                     f"{sim.shots_taken} shot(s) in its memory to download; use --port "
                     f"{server.path} --family {args.family}; Ctrl-C stops\n")
    if (c := sim.change) is not None:
        sys.stderr.write(f"changed from shot {sim.change_from + 1} on: {c.kind}, {c.size_deg:.3g}"
                         f"° RMS ({c.amount:.4g} {c.unit} along "
                         f"{', '.join(f'{v:.3f}' for v in c.axis)})\n")
    sys.stderr.flush()
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while end is None or time.monotonic() < end:
            time.sleep(0.05)
            if server.error is not None:
                raise DeviceError(f"the simulator stopped: {server.error}")
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
    sys.stderr.write(f"served {sim.packets_sent} packet(s), {sim.acks} acknowledged, "
                     f"{sim.writes} memory write(s)\n")
    return 0
