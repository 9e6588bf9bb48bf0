"""``distoxcal ui``: the web workbench, over the same store as the command line."""

from __future__ import annotations

import argparse
import sys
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
    """Run ``distoxcal ui``."""
    from distoxcal.web import WorkbenchServer

    try:
        server = WorkbenchServer(getattr(args, "db", None), port=args.port, log_level="warning")
    except OSError as e:
        sys.stderr.write(f"error: cannot listen on 127.0.0.1:{args.port}: {e.strerror}\n")
        return 1
    server.start()
    print(f"distoxcal workbench on {server.db_path}", flush=True)
    print(f"open {server.url}", flush=True)
    sys.stderr.write("Ctrl-C stops it\n")
    if args.browser:
        webbrowser.open(server.url)
    server.wait()
    return 0
