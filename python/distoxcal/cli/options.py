"""Options shared by several commands."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

from distoxcal.errors import OptionError


def add_json(p: argparse.ArgumentParser) -> None:
    """``--json`` / ``--no-json``: print one JSON object instead of text; stable keys."""
    p.add_argument("--json", action=argparse.BooleanOptionalAction, default=False,
                   help="print one JSON object (stable keys) instead of text")


def print_json(obj: Any) -> None:
    """Print ``obj`` as indented JSON on standard output."""
    json.dump(obj, sys.stdout, indent=1, allow_nan=False)
    sys.stdout.write("\n")


DB_HELP = ("the store's database file (default: $DISTOXCAL_DB, else calibrations.sqlite in "
           "the user's data folder)")
"""The help of ``--db``, before the command and after it."""


def seconds(text: str) -> float:
    """An argument in seconds: a finite number, 0 or more."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}") from None
    if not v >= 0 or v == float("inf"):
        raise argparse.ArgumentTypeError(f"not a number of seconds: {text!r}")
    return v


def add_link(p: argparse.ArgumentParser) -> None:
    """The options of a verb that talks to an instrument: the link (``--port`` or ``--ble``),
    ``--family``, ``--instrument``, the link settings, ``--db`` and ``--json``."""
    from distoxcal.workflow import CAVWAY_MODES, FAMILIES

    g = p.add_mutually_exclusive_group()
    g.add_argument("--port", metavar="PATH",
                   help="serial port: /dev/rfcomm0, /dev/tty.DistoX-1234, COM5, or the path "
                        "'device simulate' prints (default: the one serial port that can be "
                        "the instrument)")
    g.add_argument("--ble", "--address", dest="ble", metavar="ADDRESS",
                   help="Bluetooth LE address of the instrument (default: the one the store "
                        "keeps for it, else the one BLE instrument in range)")
    p.add_argument("--family", choices=list(FAMILIES),
                   help="a3 (DistoX A3), x310 (DistoX2), ble (DistoX BLE), cavway (Cavway X1); "
                        "default: the store's, for a known --instrument or address; on a "
                        "--port, the one the instrument's firmware tells (a3 or x310)")
    p.add_argument("--instrument", metavar="NAME",
                   help="the instrument's name in the store (default: the one that matches: "
                        "the calibration's, then its serial's DistoX-nnnn, then its address)")
    p.add_argument("--timeout", type=seconds, default=None, metavar="SECONDS",
                   help="wait for each reply (default 2; 5 for writes)")
    p.add_argument("--gap", type=seconds, default=0.05, metavar="SECONDS",
                   help="silence that ends a packet on a serial link (default 0.05)")
    p.add_argument("--settle", type=seconds, default=0.7, metavar="SECONDS",
                   help="wait after a mode command before reading the mode back (default 0.7)")
    p.add_argument("--trigger", choices=("0x38", "0x35"), default="0x38",
                   help="remote-shot opcode of a DistoX2: 0x38 (TopoDroid's, default) or 0x35 "
                        "(Heeb's notes); unverified on hardware")
    p.add_argument("--cavway-mode", choices=CAVWAY_MODES, default="toggle",
                   help="how to switch a Cavway's calibration mode (disputed; default toggle, "
                        "TopoDroid's 0x32); the mode is read back in any case")
    from distoxcal.cli.unfinished import add_option

    add_option(p)
    add_db(p)
    add_json(p)


def add_remote_shot(p: argparse.ArgumentParser) -> None:
    """``--remote-shot`` and ``--shot-timeout``: the live sessions' shots taken from here."""
    p.add_argument("--remote-shot", action="store_true",
                   help="take each shot from here (a DistoX2 from firmware 2.3, a DistoX BLE); "
                        "--trigger chooses a DistoX2's opcode")
    p.add_argument("--shot-timeout", type=float, default=30.0, metavar="SECONDS",
                   help="with --remote-shot: the link counts as lost when no shot comes for "
                        "this long (default 30)")


def add_db(p: argparse.ArgumentParser) -> None:
    """``--db PATH`` after the verb (the store's database file)."""
    p.add_argument("--db", metavar="PATH", default=argparse.SUPPRESS,
                   help="the store's database file (default: $DISTOXCAL_DB, else the user's "
                        "data folder)")


def add_new_instrument(p: argparse.ArgumentParser) -> None:
    """``--add-instrument``: add the instrument connected to the store if it does not know it."""
    p.add_argument("--add-instrument", action="store_true",
                   help="add the instrument to the store if it does not know it (named "
                        "--instrument, else DistoX-nnnn after its serial, else its address)")


def add_yes(p: argparse.ArgumentParser) -> None:
    """``--yes`` (write without asking) and ``--backup FILE``, of a verb that writes."""
    p.add_argument("--yes", action=argparse.BooleanOptionalAction, default=False,
                   help="write without asking")
    p.add_argument("--backup", metavar="FILE",
                   help="also write the instrument's block, read before writing, to this JSON "
                        "file")


def confirm(args: argparse.Namespace, question: str) -> None:
    """Ask ``question`` on the terminal unless ``--yes``; refused (OptionError) without a yes,
    or without a terminal to ask."""
    if args.yes:
        return
    if not sys.stdin.isatty():
        raise OptionError("--yes", False, f"--yes to confirm ({question}): no terminal to ask")
    sys.stderr.write(f"{question} [y/N] ")
    sys.stderr.flush()
    if sys.stdin.readline().strip().lower() not in ("y", "yes"):
        raise OptionError("confirmation", "no", "yes")
