"""Options shared by several commands."""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any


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
