"""Entry point: the parser, the subcommands and the one place errors become messages and codes."""

from __future__ import annotations

import argparse
import contextlib
import importlib
import os
import sys
import warnings
from collections.abc import Callable, Iterator, Sequence
from typing import NoReturn

from distoxcal import __version__
from distoxcal.cli.options import DB_HELP
from distoxcal.errors import DistoxcalError, DistoxcalWarning

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_NOT_CONVERGED = 3
EXIT_BAD_VERDICT = 4
EXIT_INTERRUPTED = 130


COMMANDS = {"calibrate": "calibrate_cmd", "check": "check_cmd", "check-raw": "check_cmd",
            "check-targets": "check_targets_cmd", "simulate": "simulate_cmd",
            "instrument": "instrument_cmd", "calib": "calib_cmd", "shot": "shot_cmd",
            "import-topodroid": "import_topodroid_cmd", "device": "device_cmd", "ui": "ui_cmd"}
"""Each command and the module of ``distoxcal.cli`` that registers it. A module is imported
only when its command runs, so that a command pays for its own modules and not for the others'
(the device layer, the store, the web)."""

SUMMARIES = {
    "calibrate": "compute a calibration from a file of shots",
    "check": "check a calibration with survey shots",
    "check-raw": "judge raw check shots against calibrations",
    "check-targets": "check calibrations against shots taken at surveyed targets: the absolute "
                     "error that no figure of the fit shows",
    "simulate": "write simulated calibration shots, their truth and a test set",
    "instrument": "the store's instruments",
    "calib": "the store's calibrations",
    "shot": "a calibration's shots",
    "import-topodroid": "import TopoDroid's device database",
    "device": "talk to an instrument (or a simulated one)",
    "ui": "the web workbench in the browser",
}
"""Each command's line in ``distoxcal --help``, which lists them without importing their
modules; each module registers its command with the same words (``tests/cli/test_startup.py``
holds them equal)."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.print_usage(sys.stderr)
        sys.stderr.write(f"error: {message}\n")
        raise SystemExit(EXIT_BAD_INPUT)


def _command_of(argv: Sequence[str]) -> str | None:
    """The command named in ``argv`` (after the global options), or None."""
    it = iter(argv)
    for a in it:
        if a == "--db":
            next(it, None)
        elif not a.startswith("-"):
            return a
    return None


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The command-line parser: with ``argv`` naming a command, that command's only; with an
    ``argv`` naming none (``--help``, a mistyped command), only the list of the commands;
    without ``argv``, every command's."""
    p = _Parser(prog="distoxcal", description="Calibration workbench for DistoX instruments.")
    p.add_argument("--version", action="version", version=f"distoxcal {__version__}")
    p.add_argument("--db", metavar="PATH", default=None, help=DB_HELP)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    name = None if argv is None else _command_of(argv)
    if argv is not None and name not in COMMANDS:
        for command, summary in SUMMARIES.items():
            sub.add_parser(command, help=summary, add_help=False)
        return p
    chosen = [COMMANDS[name]] if name in COMMANDS else list(COMMANDS.values())
    for module in dict.fromkeys(chosen):
        importlib.import_module(f"distoxcal.cli.{module}").register(sub)
    return p


@contextlib.contextmanager
def _listening(tell: Callable[[str], None]) -> Iterator[None]:
    """Told, while a command runs, when the store makes it wait for another process."""
    from distoxcal.notices import listeners

    listeners.append(tell)
    try:
        yield
    finally:
        listeners.remove(tell)


#: The variables by which OpenBLAS (numpy's linear algebra) takes its number of threads.
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "GOTO_NUM_THREADS", "OMP_NUM_THREADS")


def one_blas_thread() -> None:
    """Let numpy's OpenBLAS start one thread, unless the user set its number or numpy is
    already loaded (a command run from Python).

    A command's arrays are a calibration's few dozen shots: threads gain nothing on them, and
    starting one per core, each spinning a while after every call, cost more CPU than the
    whole rest of ``distoxcal calibrate`` (BENCHMARKS.md, "Start-up of the command line")."""
    if "numpy" not in sys.modules and not any(v in os.environ for v in BLAS_THREADS):
        os.environ["OPENBLAS_NUM_THREADS"] = "1"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code."""
    one_blas_thread()
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)

    def show_warning(message: Warning | str, category: type[Warning], *_: object,
                     **__: object) -> None:
        sys.stderr.write(f"warning: {message}\n")

    if getattr(args, "db", None) == "":
        # an unset variable (--db "$DB"): the default store would be used without a word
        sys.stderr.write("error: --db '': expected the store's file (leave --db out for the "
                         "default store, $DISTOXCAL_DB or the user's data folder)\n")
        return EXIT_BAD_INPUT

    def waiting(message: str) -> None:
        sys.stderr.write(f"note: {message}\n")
        sys.stderr.flush()

    from distoxcal.cli.terminal import shown_streams

    with warnings.catch_warnings(), shown_streams(), _listening(waiting):
        warnings.simplefilter("always", DistoxcalWarning)
        warnings.showwarning = show_warning
        try:
            code: int = args.run(args)
        except DistoxcalError as e:
            # Every error class carries its exit code; nothing else decides it.
            sys.stderr.write(f"error: {e}\n")
            return int(e.exit_code)
        except FileNotFoundError as e:
            sys.stderr.write(f"error: {e.filename}: no such file\n")
            return EXIT_BAD_INPUT
        except BrokenPipeError:
            return EXIT_OK
        except KeyboardInterrupt:
            # A coefficient write holds Ctrl-C off to its end: what is cut short here is safe
            # to cut (a read, a download whose shots are stored one by one, a computation).
            sys.stderr.write("interrupted\n")
            return EXIT_INTERRUPTED
        except IsADirectoryError as e:
            sys.stderr.write(f"error: {e.filename}: is a folder, not a file: name a file in "
                             "it\n")
            return EXIT_BAD_INPUT
        except OSError as e:
            where = f"{e.filename}: " if e.filename else ""
            sys.stderr.write(f"error: {where}{e.strerror or e}\n")
            return EXIT_FAILED
        except Exception as e:
            # A database error (sqlite3 is imported only by the commands that use it).
            sqlite3 = sys.modules.get("sqlite3")
            if sqlite3 is None or not isinstance(e, sqlite3.Error):
                raise
            from distoxcal.store import resolve_path

            sys.stderr.write(f"error: database {resolve_path(getattr(args, 'db', None))}: "
                             f"{e}\n")
            return EXIT_FAILED
    return code


if __name__ == "__main__":
    raise SystemExit(main())
