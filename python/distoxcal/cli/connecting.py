"""The command line's side of the door to the instrument: from the link options to
:func:`distoxcal.workflow.open_instrument`, and back to words.

Every verb that talks to an instrument (``device info|mode|download|read-coeff|write-coeff|
reset|shot|calibrate``) opens it with :func:`session`; the rules of which family, which link
and which instrument are the workflow's, which the workbench's connect follows too.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
from collections.abc import Iterator
from typing import TYPE_CHECKING, Any

from distoxcal.errors import OptionError
from distoxcal.workflow import ClientFactory, Connection, Device, Identity, Settings

if TYPE_CHECKING:
    from distoxcal.store import Store

__all__ = ["CLIENT_FACTORY", "Session", "link_option", "matched", "session", "settings_of"]

CLIENT_FACTORY: ClientFactory | None = None
"""The GATT client behind ``--ble`` (None: bleak's). Tests put the simulator's fake here."""


def settings_of(args: argparse.Namespace) -> Settings:
    """The link settings of ``--timeout``, ``--gap``, ``--settle``, ``--trigger`` and
    ``--cavway-mode``."""
    t = args.timeout
    return Settings(read_timeout=2.0 if t is None else t, write_timeout=5.0 if t is None else t,
                    gap=args.gap, mode_settle=args.settle, trigger=int(args.trigger, 16),
                    cavway_mode=args.cavway_mode)


class Session:
    """One verb's instrument (identified) and, opened when first needed, the store."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self._store: Store | None = None
        self.connection: Connection | None = None
        self.unfinished: list[Any] = []
        """Journaled writes to the instrument left open (``device info`` shows them)."""

    @property
    def store(self) -> Store:
        """The store of ``--db`` (opened on first use: verbs that need none never import it)."""
        if self._store is None:
            from distoxcal.store import Store

            self._store = Store(getattr(self.args, "db", None))
            from distoxcal.cli.store_common import new_store_note

            new_store_note(self._store)
        return self._store

    def close(self) -> None:
        """Close the instrument's link and the store."""
        if self.connection is not None:
            self.connection.close()
        if self._store is not None:
            self._store.close()


def _tell(what: str) -> None:
    sys.stderr.write(what + "\n")
    sys.stderr.flush()


@contextlib.contextmanager
def session(args: argparse.Namespace, *, calibration: str | None = None,
            backup: int | None = None) -> Iterator[tuple[Device, Identity, Session]]:
    """The instrument a verb means, connected and identified, with the store. ``--port`` and
    ``--ble`` are filled in with the link found (for the hints to go on); ``--instrument`` with
    the instrument of the ``backup`` to write back, when not given."""
    from distoxcal.cli.unfinished import settle_unfinished
    from distoxcal.workflow import FAMILIES, FamilyNeededError, open_instrument, set_port_holder

    set_port_holder(f"distoxcal device {args.verb}")
    s = Session(args)
    try:
        if args.instrument is not None and not getattr(args, "add_instrument", False):
            _known(s.store, args)  # a typo is told (did you mean) before connecting
        try:
            conn = open_instrument(lambda: s.store, family=args.family, port=args.port,
                                   ble=args.ble, instrument=args.instrument,
                                   calibration=calibration, backup=backup,
                                   settings=settings_of(args), client_factory=CLIENT_FACTORY,
                                   tell=_tell)
        except FamilyNeededError as e:
            raise OptionError("--family", None, f"one of {', '.join(FAMILIES)} ({e.reason})"
                              ) from None
        s.connection = conn
        args.port, args.ble = conn.link.port, conn.link.ble
        if backup is not None and args.instrument is None and conn.instrument is not None:
            args.instrument = conn.instrument.name
        # a journaled write to it that never ended is settled (or shown) before anything else
        s.unfinished = settle_unfinished(args, s, conn.device, conn.identity)[0]
        yield conn.device, conn.identity, s
    finally:
        s.close()


def link_option(args: argparse.Namespace) -> str:
    """The link of this command as options, with ``--db`` if given: for a hint to go on."""
    link = f"--port {args.port}" if args.port else f"--ble {args.ble}"
    return link + (f" --db {args.db}" if getattr(args, "db", None) else "")


def matched(inst: Any, identity: Identity, made: bool) -> None:
    """Tell which instrument of the store the one connected is, and whether it was added."""
    what = "added" if made else "matched"
    sys.stderr.write(f"instrument {inst.name} {what}: {identity.describe()}\n")


def _known(store: Any, args: argparse.Namespace) -> None:
    """Refuse an ``--instrument`` the store does not have, before connecting: with the names it
    likely meant, and how to add it where the verb can."""
    from distoxcal.store import NotFoundError

    try:
        store.instrument(args.instrument)
    except NotFoundError as e:
        if e.suggestions or not hasattr(args, "add_instrument"):
            raise
        raise NotFoundError("instrument", args.instrument,
                            "in the store: add it with --add-instrument (or `distoxcal "
                            "instrument add`)") from None
