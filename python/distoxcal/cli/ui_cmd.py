"""``distoxcal ui``: the web workbench, over the same store as the command line."""

from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import webbrowser
from typing import Any

from distoxcal.cli.store_common import add_db


def _port(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 1 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"not a port number from 1 to 65535: {v}")
    return v


def register(sub: Any) -> None:
    """Add the command to the parser."""
    p = sub.add_parser("ui", help="the web workbench in the browser", description=(
        "Serve the workbench on 127.0.0.1 (a free port unless --port) over the store's "
        "database, print its URL with a random token, and open it in the browser. Requests "
        "without the token, or with a Host other than localhost or 127.0.0.1, are refused. "
        "Ctrl-C stops it."))
    p.add_argument("--port", type=_port, default=None, metavar="N",
                   help="the port on 127.0.0.1 (default: a free one)")
    p.add_argument("--browser", action=argparse.BooleanOptionalAction, default=True,
                   help="open the URL in the browser (default: yes)")
    add_db(p)
    p.set_defaults(run=run_ui)


def run_ui(args: argparse.Namespace) -> int:
    """Run ``distoxcal ui``: serve until Ctrl-C (SIGINT) or SIGTERM, then stop.

    The signals only set a flag that the main thread waits on, so that one arriving at any
    moment (while starting, printing, or opening the browser) stops the server cleanly; a
    second one, or a server that will not stop, ends the process at once.
    """
    from distoxcal.web import WorkbenchServer

    stop = threading.Event()

    def on_signal(signum: int, _frame: Any) -> None:
        if stop.is_set():
            os._exit(128 + signum)  # asked twice: do not wait any longer
        stop.set()

    main_thread = threading.current_thread() is threading.main_thread()
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)
           if main_thread}
    try:
        try:
            server = WorkbenchServer(getattr(args, "db", None), port=args.port,
                                     log_level="warning")
        except OSError as e:
            sys.stderr.write(f"error: cannot listen on 127.0.0.1:{args.port}: {e.strerror}\n")
            return 1
        try:
            server.start()
            print(f"distoxcal workbench on {server.db_path}", flush=True)
            print(f"open {server.url}", flush=True)
            sys.stderr.write("Ctrl-C stops it\n")
            if args.browser and not stop.is_set():
                webbrowser.open(server.url)
        finally:
            server.wait(stop)
        if server.running:
            sys.stderr.write("error: the workbench did not stop in time; ending it\n")
            sys.stderr.flush()
            os._exit(1)
        if threading.active_count() > 1:
            # Stopped, the instrument and the store closed; what is left is a computation
            # whose answer nobody will read (a survey check of a large file): it ends with the
            # process now, not seconds later at the interpreter's exit.
            sys.stdout.flush()
            sys.stderr.flush()
            os._exit(0)
        return 0
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
