"""Entry point: the parser, the subcommands and the one place errors become messages and codes."""

from __future__ import annotations

import argparse
import sqlite3
import sys
import warnings
from collections.abc import Sequence
from typing import NoReturn

from distoxcal import __version__
from distoxcal.cli import (
    calib_cmd,
    calibrate_cmd,
    check_cmd,
    check_targets_cmd,
    device_cmd,
    import_topodroid_cmd,
    instrument_cmd,
    shot_cmd,
    simulate_cmd,
    ui_cmd,
)
from distoxcal.cli.store_common import DB_HELP
from distoxcal.errors import (
    DistoxcalError,
    DistoxcalWarning,
    OptionError,
    ParseError,
    UnknownFormatError,
)
from distoxcal.store import StoreInputError

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_NOT_CONVERGED = 3
EXIT_BAD_VERDICT = 4

COMMANDS = (calibrate_cmd, check_cmd, check_targets_cmd, simulate_cmd, instrument_cmd, calib_cmd,
            shot_cmd, import_topodroid_cmd, device_cmd, ui_cmd)


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def build_parser() -> argparse.ArgumentParser:
    """The whole command-line parser."""
    p = _Parser(prog="distoxcal", description="Calibration workbench for DistoX instruments.")
    p.add_argument("--version", action="version", version=f"distoxcal {__version__}")
    p.add_argument("--db", metavar="PATH", default=None, help=DB_HELP)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for mod in COMMANDS:
        mod.register(sub)
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)

    def show_warning(message: Warning | str, category: type[Warning], *_: object,
                     **__: object) -> None:
        sys.stderr.write(f"warning: {message}\n")

    with warnings.catch_warnings():
        warnings.simplefilter("always", DistoxcalWarning)
        warnings.showwarning = show_warning
        try:
            code: int = args.run(args)
        except (ParseError, OptionError, UnknownFormatError, StoreInputError) as e:
            sys.stderr.write(f"error: {e}\n")
            return EXIT_BAD_INPUT
        except FileNotFoundError as e:
            sys.stderr.write(f"error: {e.filename}: no such file\n")
            return EXIT_BAD_INPUT
        except BrokenPipeError:
            return EXIT_OK
        except (DistoxcalError, OSError) as e:
            sys.stderr.write(f"error: {e}\n")
            return EXIT_FAILED
        except sqlite3.Error as e:
            sys.stderr.write(f"error: database {getattr(args, 'db', None) or ''}: {e}\n")
            return EXIT_FAILED
    return code


if __name__ == "__main__":
    raise SystemExit(main())
