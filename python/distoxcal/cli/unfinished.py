"""Unfinished coefficient writes on the command line: every ``device`` verb, once the instrument
is identified, looks in the store's journal for a write to it that was never ended (its process
killed, the power cut), says so, and settles it (:func:`distoxcal.workflow.journaled.settle`).

Where the instrument holds a mix of the two blocks the caver chooses: ``--unfinished restore``
(or ``--yes``) writes the old block back, ``--unfinished finish`` the new one; on a terminal the
question is asked. Without a choice the verb stops before doing anything, but for the verbs
that only look (``device info``, ``device read-coeff`` without ``--store``): they show the
unfinished write and go on.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from distoxcal.store import JournalEntry, UnfinishedWriteError
from distoxcal.workflow.journaled import Settled, claim_for, settle, unfinished_message

__all__ = ["add_option", "settle_unfinished"]


def add_option(p: argparse.ArgumentParser) -> None:
    """Add ``--unfinished restore|finish``."""
    p.add_argument("--unfinished", choices=("restore", "finish"), default=None,
                   help="an unfinished coefficient write to this instrument (its process was "
                        "killed, the power cut) left a mix of two blocks: restore writes the "
                        "old block back (as --yes does), finish the new one (default: ask on a "
                        "terminal, else stop)")


def _ask(question: str) -> str | None:
    sys.stderr.write(f"{question} [r]estore the old block, [f]inish the new one, or Enter to "
                     "leave it: ")
    sys.stderr.flush()
    answer = sys.stdin.readline().strip().lower()
    return {"r": "restore", "restore": "restore", "f": "finish", "finish": "finish"}.get(answer)


def settle_unfinished(args: argparse.Namespace, session: Any, dev: Any,
                      identity: Any) -> tuple[list[JournalEntry], list[Settled]]:
    """Settle the unfinished writes of the instrument on ``dev``; returns those left open (only
    the verbs that look leave any) and those settled. Told on standard error."""
    from distoxcal.store import resolve_path

    db = getattr(args, "db", None)
    if db != ":memory:" and not resolve_path(db).exists():
        return [], []  # no store, no journal: nothing is made for a look
    left: list[JournalEntry] = []
    done: list[Settled] = []
    with claim_for(session.store, dev, identity, writer=f"device {args.verb}") as c:
        for e in list(c.unfinished):
            image = dev.read_image() if e.sent_anything else None
            msg = unfinished_message(e, image)
            sys.stderr.write(f"warning: {msg}\n")
            action = getattr(args, "unfinished", None) or (
                "restore" if getattr(args, "yes", False) else None)
            mixed = image is not None and image not in (e.old_image, e.new_image)
            if action is None and mixed and sys.stdin.isatty():
                action = _ask("Settle it?")
            try:
                r = settle(dev, c, e, action, image=image)
            except UnfinishedWriteError:
                if args.verb == "info" or (args.verb == "read-coeff" and not args.store):
                    left.append(e)
                    continue
                raise UnfinishedWriteError(
                    e, msg + ": nothing was done; --unfinished restore (or --yes) writes the old "
                             "block back, --unfinished finish the new one") from None
            sys.stderr.write(f"{r.message}\n")
            done.append(r)
    return left, done
