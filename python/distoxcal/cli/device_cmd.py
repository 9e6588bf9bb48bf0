"""``distoxcal device scan|info|mode|download|read-coeff|write-coeff|reset|shot``, ``simulate``
(:mod:`distoxcal.cli.device_simulate_cmd`), ``calibrate`` (a guided session,
:mod:`distoxcal.cli.guided_cmd`) and ``check`` (an instrument check,
:mod:`distoxcal.cli.device_check_cmd`).

Each verb that talks to an instrument takes ``--port PATH`` (Bluetooth SPP, or a simulator's
pseudo-terminal) or ``--ble ADDRESS`` (default: :func:`distoxcal.workflow.linking.choose_link`'s
choice: the address the store keeps, else the one the scan finds), and ``--family`` (default:
the store's, for the calibration or instrument named). The instrument is identified before
anything else. The flows themselves (download, coefficient write) are
:mod:`distoxcal.workflow`'s, which the workbench calls too; this module only reads options and
prints.
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import TYPE_CHECKING, Any

from distoxcal.cli.connecting import link_option, matched, session
from distoxcal.cli.options import (
    add_json,
    add_link,
    add_new_instrument,
    add_yes,
    confirm,
    print_json,
    seconds,
)
from distoxcal.errors import OptionError
from distoxcal.workflow import (
    CalibrationShot,
    DeviceError,
    list_serial_ports,
    scan_ble,
)

if TYPE_CHECKING:
    from distoxcal.workflow import CoefficientsRead, Preflight, WriteOutcome

__all__ = ["register"]


def register(sub: Any) -> None:
    """Add the command and its verbs to the parser."""
    p = sub.add_parser("device", help="talk to an instrument (or a simulated one)",
                       description="Talk to an instrument over Bluetooth: switch calibration "
                                   "mode, download calibration shots, read and write "
                                   "coefficients safely. 'device simulate' serves a simulated "
                                   "instrument to try every verb without hardware.")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True, parser_class=type(p))

    sc = verbs.add_parser("scan", help="list serial ports and BLE instruments",
                          description="List serial ports that may be instruments and, with "
                                      "--ble, the BLE instruments in range.")
    sc.add_argument("--ble", action=argparse.BooleanOptionalAction, default=True,
                    help="scan for BLE instruments too (default: yes)")
    sc.add_argument("--timeout", type=seconds, default=5.0, metavar="SECONDS",
                    help="BLE scan time (default 5)")
    add_json(sc)
    sc.set_defaults(run=run_scan)

    inf = verbs.add_parser("info", help="family, firmware, hardware, mode, coefficients",
                           description="Show what the instrument says about itself.")
    add_link(inf)
    inf.set_defaults(run=run_info)

    mo = verbs.add_parser("mode", help="calibration mode on, off, or its status",
                          description="Switch calibration mode on or off and read it back, or "
                                      "show it.")
    mo.add_argument("state", choices=("on", "off", "status"))
    add_link(mo)
    mo.set_defaults(run=run_mode)

    dl = verbs.add_parser("download", help="download calibration shots into the store",
                          description="Download calibration shots (G then M) into a "
                                      "calibration of the store, created on the instrument "
                                      "that matches if new, as they arrive, with a live count. "
                                      "Shots the instrument kept come too; nothing is lost or "
                                      "doubled across retransmissions and reconnections, and a "
                                      "stopped download resumes where it stopped. An "
                                      "instrument the store does not know is added only with "
                                      "--add-instrument.")
    dl.add_argument("--calib", metavar="NAME", required=True, help="the calibration")
    dl.add_argument("--count", type=int, metavar="N", help="stop after N shots")
    dl.add_argument("--idle", type=seconds, default=10.0, metavar="SECONDS",
                    help="stop when nothing new comes for this long (default 10; 0: until "
                         "interrupted); the first shot is waited for 6 s at least, as the "
                         "instrument sends it again only every 5 s")
    dl.add_argument("--mode", action=argparse.BooleanOptionalAction, default=False,
                    help="switch calibration mode on first (default: no)")
    add_new_instrument(dl)
    add_link(dl)
    dl.set_defaults(run=run_download)

    rc = verbs.add_parser("read-coeff", help="show the instrument's coefficients",
                          description="Read and show the instrument's coefficients; --store "
                                      "keeps them in the store as a backup of the instrument "
                                      "(a block read from it, with its time; never a result).")
    rc.add_argument("--store", action="store_true",
                    help="keep them as a backup of the instrument in the store")
    rc.add_argument("--calib", metavar="NAME", help="with --store: note the backup as read for "
                                                    "this calibration")
    add_new_instrument(rc)
    add_link(rc)
    rc.set_defaults(run=run_read_coeff)

    wc = verbs.add_parser("write-coeff", help="write a calibration's coefficients safely",
                          description="Write the latest result of calibration NAME to its "
                                      "instrument. The instrument connected is identified "
                                      "first and must be the one the store has; its block is "
                                      "read and kept as a backup; a block of the wrong size, "
                                      "non-linear terms the instrument does not take and a "
                                      "'bad' verdict are refused; an angle coverage under 95%, "
                                      "a mean error over 0.5 degrees and a 'doubtful' verdict "
                                      "ask first. The block is read back and, on any mismatch, "
                                      "the backup is written back. The instrument ends with "
                                      "its old block or the new one, and the command says "
                                      "which; if the link stays gone it says what the "
                                      "instrument may hold and how to write the backup back.")
    wc.add_argument("name", metavar="NAME", nargs="?",
                    help="the calibration in the store")
    wc.add_argument("--result", type=int, metavar="ID", help="this result, not the latest")
    wc.add_argument("--file", metavar="FILE",
                    help="instead of NAME: a result saved as JSON (CalibrationResult.to_json), "
                         "or a backup file written by --backup")
    wc.add_argument("--restore", type=int, metavar="BACKUP",
                    help="instead of NAME: write back the backup with this id")
    wc.add_argument("--force", action="store_true",
                    help="write a calibration whose verdict is 'bad'")
    add_yes(wc)
    add_link(wc)
    wc.set_defaults(run=run_write_coeff)

    rs = verbs.add_parser("reset", help="write the neutral (factory) block, after a backup",
                          description="Write the neutral coefficients (a factory reset of the "
                                      "calibration), after backing up the instrument's block "
                                      "to the store (--store) or a file (--backup FILE) "
                                      "and a confirmation.")
    rs.add_argument("--store", action="store_true",
                    help="keep the backup in the store, as a backup of the instrument")
    add_yes(rs)
    add_link(rs)
    rs.set_defaults(run=run_reset)

    sh = verbs.add_parser("shot", help="take a calibration shot remotely",
                          description="Laser on, take a shot, and download it (into --calib "
                                      "NAME if given).")
    sh.add_argument("--calib", metavar="NAME", help="store the shot in this calibration")
    sh.add_argument("--wait", type=seconds, default=0.5, metavar="SECONDS",
                    help="between laser on and the shot (default 0.5)")
    sh.add_argument("--idle", type=seconds, default=10.0, metavar="SECONDS",
                    help="how long to wait for the shot (default 10; 6 at least)")
    add_new_instrument(sh)
    add_link(sh)
    sh.set_defaults(run=run_shot)

    from distoxcal.cli.device_simulate_cmd import add_simulate

    add_simulate(verbs)

    from distoxcal.cli.guided_cmd import add_calibrate

    add_calibrate(verbs, add_link, add_new_instrument)

    from distoxcal.cli.device_check_cmd import add_check

    add_check(verbs, add_link)


# -- helpers ------------------------------------------------------------------------------------
def _image_text(read: CoefficientsRead) -> str:
    lines = []
    sets = read.sets()
    for i, s in enumerate(sets, start=1):
        if len(sets) > 1:
            lines.append(f"sensor set {i}")
        for sensor in ("G", "M"):
            a, b = s[f"a{sensor}"], s[f"b{sensor}"]
            for k, axis in enumerate("xyz"):
                lines.append(f"{sensor}{axis}  " + "  ".join(f"{v:8.4f}" for v in (b[k], *a[k])))
        lines.append("NL  " + "  ".join(f"{v:8.4f}" for v in s["nL"]))
    lines.append(f"block {read.block.hex()}")
    return "\n".join(lines)


def _restore_hint(args: argparse.Namespace) -> str:
    return f"distoxcal device write-coeff --restore {{id}} {link_option(args)}"


def _write_report(args: argparse.Namespace, pf: Preflight | None, r: WriteOutcome) -> int:
    from distoxcal.cli.main import EXIT_FAILED, EXIT_OK

    if args.json:
        print_json({**r.to_dict(), "source": None if pf is None else pf.source.what,
                    "warnings": [] if pf is None else list(pf.warnings)})
    elif r.ok:
        what = "the neutral block" if pf is None else pf.source.what
        holds = ("the block written back" if pf is not None and pf.source.is_backup
                 else "the new block")
        print(f"the instrument holds {holds} ({what}): {r.message}"
              + ("" if r.backup_id is None else f"; backup {r.backup_id} kept"))
    if not r.ok:
        sys.stderr.write(f"error: {r.message}\n")
        return EXIT_FAILED
    return EXIT_OK


# -- verbs --------------------------------------------------------------------------------------
def run_scan(args: argparse.Namespace) -> int:
    """Run ``device scan``."""
    ports = list_serial_ports()
    found: list[dict[str, Any]] = []
    ble_error = None
    if args.ble:
        try:
            found = scan_ble(args.timeout)
        except DeviceError as e:
            ble_error = str(e)
    if args.json:
        print_json({"serial": ports, "ble": found, "ble_error": ble_error})
        return 0
    for p in ports:
        print(f"serial  {p['port']}  {p['description']}")
    for d in found:
        print(f"ble     {d['address']}  {d['name']}  rssi {d['rssi']}")
    if not ports and not found:
        print("nothing found")
    if ble_error:
        sys.stderr.write(f"warning: {ble_error}\n")
    return 0


def run_info(args: argparse.Namespace) -> int:
    """Run ``device info``."""
    from distoxcal.workflow import read_backup

    with session(args) as (dev, ident, s):
        mode = dev.calibration_mode()
        read = read_backup(dev, ident)
        d: dict[str, Any] = {**ident.to_dict(), "link": dev.link.name,
                             "calibration_mode": mode,
                             "nonlinear_supported": dev.family.supports_nonlinear(ident.firmware),
                             "coeff_hex": read.block.hex(),
                             "unfinished_writes": [e.to_dict() for e in s.unfinished]}
    if args.json:
        print_json(d)
    else:
        print(f"{ident.describe()} on {d['link']}")
        print(f"identified: {ident.how}")
        print(f"calibration mode {'on' if mode else 'off'}; non-linear term "
              f"{'supported' if d['nonlinear_supported'] else 'not supported'}")
        print(_image_text(read))
        for e in s.unfinished:
            print(f"UNFINISHED WRITE: {e.describe()}, never ended: the instrument may hold a "
                  "mix of two blocks (--unfinished restore or finish settles it)")
    return 0


def run_mode(args: argparse.Namespace) -> int:
    """Run ``device mode on|off|status``."""
    with session(args) as (dev, _, _s):
        before = dev.calibration_mode()
        state = before if args.state == "status" else dev.set_calibration_mode(args.state == "on")
    if args.json:
        print_json({"calibration_mode": state, "changed": state != before})
    else:
        print(f"calibration mode {'on' if state else 'off'}"
              + (" (switched)" if state != before else ""))
    return 0


class _Progress:
    """The live count of a download, on standard error."""

    def __init__(self, quiet: bool, total: int) -> None:
        self.tty = sys.stderr.isatty()
        self.quiet = quiet
        self.n = 0
        self.total = total

    def shot(self, _: CalibrationShot, __: int) -> None:
        self.n += 1
        self.total += 1
        if self.tty:
            sys.stderr.write(f"\rdownloaded {self.n} shot(s), {self.total} in the calibration")
        elif not self.quiet:
            sys.stderr.write(f"downloaded {self.n}\n")
        sys.stderr.flush()

    def done(self) -> None:
        if self.tty and self.n:
            sys.stderr.write("\n")


def run_download(args: argparse.Namespace) -> int:
    """Run ``device download``."""
    from distoxcal.workflow import download_into, open_calibration

    if args.count is not None and args.count < 1:
        raise OptionError("--count", args.count, "a positive number")
    with session(args, calibration=args.calib) as (dev, ident, s):
        st = s.store
        cal, inst, created, made = open_calibration(
            st, ident, args.calib, instrument=args.instrument, address=args.ble,
            add_instrument=args.add_instrument)
        matched(inst, ident, made)
        if args.mode:
            dev.set_calibration_mode(True)
        progress = _Progress(args.json, int(cal.n_shots))
        out = download_into(st, dev, cal, count=args.count, idle=args.idle,
                            on_shot=progress.shot)
        progress.done()
    for note in out.notes:
        sys.stderr.write(f"warning: {note}\n")
    if args.json:
        print_json({**out.to_dict(), "created": created, "instrument_added": made,
                    "identity": ident.to_dict()})
    else:
        why = {"count": "as many as asked", "idle": f"nothing new for {args.idle:g} s",
               "interrupted": "interrupted; run again to resume",
               "stopped": "stopped"}[out.reason]
        print(f"{out.downloaded} shot(s) downloaded into {out.calibration} ({out.instrument}), "
              f"{out.total} in all; {why}")
    from distoxcal.cli.main import EXIT_INTERRUPTED

    return EXIT_INTERRUPTED if out.reason == "interrupted" else 0


def run_read_coeff(args: argparse.Namespace) -> int:
    """Run ``device read-coeff``."""
    from distoxcal.workflow import read_backup

    if args.calib and not args.store:
        raise OptionError("--calib", args.calib, "--store as well")
    with session(args, calibration=args.calib) as (dev, ident, s):
        read = read_backup(dev, ident, s.store if args.store else None, calibration=args.calib,
                           instrument=args.instrument, address=args.ble,
                           create=args.add_instrument)
        if read.instrument is not None:
            matched(read.instrument, ident, read.instrument_added)
    if args.json:
        print_json({**read.to_dict(), "unfinished_writes": [e.to_dict() for e in s.unfinished]})
    else:
        print(_image_text(read))
        if read.backup_id is not None:
            print(f"kept as backup {read.backup_id}")
    return 0


def _checked(pf: Preflight, args: argparse.Namespace, link: str) -> None:
    from distoxcal.workflow import WriteRefusedError

    for w in pf.warnings:
        sys.stderr.write(f"warning: {w}\n")
    if pf.errors:
        raise WriteRefusedError(pf.errors)
    confirm(args, pf.question(link))


def run_write_coeff(args: argparse.Namespace) -> int:
    """Run ``device write-coeff``."""
    from distoxcal.workflow import (
        match_instrument,
        preflight,
        restore_source,
        source_from_file,
        source_from_store,
        write,
    )

    given = [x for x in (args.name, args.file, args.restore) if x is not None]
    if len(given) != 1:
        raise OptionError("NAME/--file/--restore", None,
                          "one of a calibration NAME, --file FILE, --restore BACKUP")
    source = source_from_file(args.file) if args.file else None
    if args.name is not None:  # what to write is checked before anything is connected
        from distoxcal.cli.store_common import open_store

        with open_store(args) as st:
            source = source_from_store(st, args.name, instrument=args.instrument,
                                       result_id=args.result)
    with session(args, calibration=args.name, backup=args.restore) as (dev, ident, s):
        inst = None
        if args.name is not None:
            assert source is not None
            inst, _ = match_instrument(s.store, ident, calibration=source.calibration)
        elif args.restore is not None:
            source, inst = restore_source(s.store, args.restore, ident, dev.link.name,
                                          instrument=args.instrument)
        elif args.instrument is not None:
            inst, _ = match_instrument(s.store, ident, name=args.instrument)
        assert source is not None
        pf = preflight(source, dev.family, ident.firmware, force=args.force)
        _checked(pf, args, dev.link.name)
        r = write(dev, pf, store=s.store, instrument=None if inst is None else inst.id,
                  backup_file=args.backup, restore_hint=_restore_hint(args), identity=ident,
                  writer="device write-coeff")
    return _write_report(args, pf, r)


def run_reset(args: argparse.Namespace) -> int:
    """Run ``device reset``."""
    from distoxcal.workflow import (
        CAVWAY_RESET_INFO,
        WriteSource,
        match_instrument,
        neutral_block,
        preflight,
        write,
    )

    if not args.store and not args.backup:
        raise OptionError("--store/--backup", None,
                          "somewhere to keep the backup: --store or --backup FILE")
    with session(args) as (dev, ident, s):
        inst = None
        if args.store:
            inst, made = match_instrument(s.store, ident, name=args.instrument, address=args.ble)
            matched(inst, ident, made)
        source = WriteSource(neutral_block(dev.family), "the neutral block", is_backup=True)
        pf = preflight(source, dev.family, ident.firmware)
        confirm(args, f"reset the coefficients of the {dev.family.title} on {dev.link.name} "
                       "to neutral?")
        r = write(dev, pf, store=s.store, instrument=None if inst is None else inst.id,
                  backup_file=args.backup, restore_hint=_restore_hint(args), identity=ident,
                  writer="device reset",
                  info=CAVWAY_RESET_INFO if dev.family.key == "cavway" else None)
    return _write_report(args, None, r)


def run_shot(args: argparse.Namespace) -> int:
    """Run ``device shot``."""
    from distoxcal.workflow import download

    with session(args, calibration=args.calib) as (dev, ident, s):
        got: list[CalibrationShot] = []
        dev.laser(True)
        time.sleep(args.wait)
        if args.calib:
            from distoxcal.workflow import download_into, open_calibration

            cal, inst, _, made = open_calibration(
                s.store, ident, args.calib, instrument=args.instrument, address=args.ble,
                add_instrument=args.add_instrument)
            matched(inst, ident, made)
            dev.trigger()
            download_into(s.store, dev, cal, count=1, idle=args.idle,
                          on_shot=lambda shot, _: got.append(shot))
        else:
            dev.trigger()
            download(dev, lambda shot, _: None if shot is None else got.append(shot), count=1,
                     idle=args.idle)
        mode = dev.calibration_mode() if not got else None
    if not got:
        if mode is False:
            raise DeviceError("no calibration shot came: the instrument is not in calibration "
                              "mode (distoxcal device mode on)")
        raise DeviceError(f"no calibration shot came within {args.idle:g} s, though the "
                          "instrument is in calibration mode: it took none (it may have run "
                          "out of shots, or the laser did not fire)")
    shot = got[0]
    d = {"raw": list(shot.raw), "raw2": None if shot.raw2 is None else list(shot.raw2),
         "number": shot.number, "stored_in": args.calib}
    if args.json:
        print_json(d)
    else:
        print("shot " + " ".join(str(v) for v in shot.raw)
              + ("" if shot.raw2 is None else " | " + " ".join(str(v) for v in shot.raw2))
              + ("" if args.calib is None else f" -> {args.calib}"))
    return 0
