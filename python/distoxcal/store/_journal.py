"""The write journal: every coefficient write, recorded before its first memory write.

A row is opened when a writer claims an instrument (:func:`claim`), before it reads the backup;
the old and the new image are put in it (:func:`record_images`) before the first byte of the
write is sent, and the row is closed (:func:`close`) once the instrument was read back holding
one whole block. A row left open by a writer that is gone (killed, a power cut, a closed lid)
is an *unfinished write*: the instrument may hold a mix of the two images, and the next command
that talks to it finishes it or writes the old image back.

The claim is also the write lock: an operating-system lock (:mod:`distoxcal.store._oslock`) on
the instrument's key is held for as long as the writer lives, so a second writer is refused with
the words of the first's row, and a writer that died lets go of it at once. The key names the
instrument as the link shows it: its family and serial number where it tells one, else its
Bluetooth address or port (:func:`instrument_key`).
"""

from __future__ import annotations

import os
import socket
import sqlite3
from dataclasses import dataclass
from typing import Any

from distoxcal.errors import DistoxcalError
from distoxcal.store._database import Database
from distoxcal.store._instruments import now
from distoxcal.store._oslock import OsLock

__all__ = ["JournalEntry", "UnfinishedWriteError", "WriteClaim", "WriterBusyError", "claim",
           "instrument_key", "open_entries"]


def instrument_key(family: str, serial: int | None, link: str) -> str:
    """The key one instrument is locked and journaled under: ``x310#10783`` when it tells its
    serial, else ``cavway@LINK`` (its Bluetooth address, or the port it is on)."""
    return f"{family}#{serial}" if serial is not None else f"{family}@{link}"


@dataclass(frozen=True)
class JournalEntry:
    """One write as journaled: what was written where, by whom, and how it ended.

    ``old_image`` and ``new_image`` are None until the backup was read (nothing was sent
    before); ``ended`` is None while the write is under way or unfinished; ``outcome`` is
    ``new``, ``old``, or how an unfinished write was settled.
    """

    id: int
    key: str
    instrument_id: int | None
    instrument: str | None
    family: str
    link: str
    what: str
    writer: str
    pid: int
    host: str
    old_image: bytes | None
    new_image: bytes | None
    started: str
    ended: str | None
    outcome: str | None

    @property
    def sent_anything(self) -> bool:
        """Whether memory writes may have been sent (the images were recorded)."""
        return self.old_image is not None

    def describe(self) -> str:
        """The write in words: what, to which instrument, where, when, by whom."""
        who = f"{self.writer} (process {self.pid} on {self.host})"
        inst = self.instrument or self.key
        return f"{self.what} to {inst} on {self.link}, started {self.started} by {who}"

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (the images in hex)."""
        return {"id": self.id, "key": self.key, "instrument_id": self.instrument_id,
                "instrument": self.instrument, "family": self.family, "link": self.link,
                "what": self.what, "writer": self.writer, "pid": self.pid, "host": self.host,
                "old_image_hex": None if self.old_image is None else self.old_image.hex(),
                "new_image_hex": None if self.new_image is None else self.new_image.hex(),
                "started": self.started, "ended": self.ended, "outcome": self.outcome,
                "description": self.describe()}


class WriterBusyError(DistoxcalError):
    """Another writer holds the instrument: ``entry`` is its journal row, when it has one
    (exit 1, HTTP 409)."""

    exit_code = 1
    http_status = 409

    def __init__(self, key: str, entry: JournalEntry | None) -> None:
        self.key = key
        self.entry = entry
        who = (f"{entry.writer} (process {entry.pid} on {entry.host}) is writing "
               f"{entry.what} to it since {entry.started}" if entry is not None
               else "another distoxcal process is writing to it")
        super().__init__(f"instrument {entry.instrument if entry and entry.instrument else key}"
                         f" is busy: {who}; nothing was done: wait for it to end")


class UnfinishedWriteError(DistoxcalError):
    """A journaled write was never finished; ``entry`` says which (exit 1, HTTP 409)."""

    exit_code = 1
    http_status = 409

    def __init__(self, entry: JournalEntry, message: str) -> None:
        self.entry = entry
        super().__init__(message)


_SELECT = ("SELECT w.*, i.name AS instrument FROM writes w "
           "LEFT JOIN instruments i ON i.id = w.instrument_id")


def _row(r: sqlite3.Row) -> JournalEntry:
    return JournalEntry(
        id=r["id"], key=r["key"], instrument_id=r["instrument_id"], instrument=r["instrument"],
        family=r["family"], link=r["link"], what=r["what"], writer=r["writer"], pid=r["pid"],
        host=r["host"], old_image=None if r["old_image"] is None else bytes(r["old_image"]),
        new_image=None if r["new_image"] is None else bytes(r["new_image"]),
        started=r["started"], ended=r["ended"], outcome=r["outcome"])


def open_entries(db: Database, *, key: str | None = None,
                 instrument_id: int | None = None) -> list[JournalEntry]:
    """Writes not closed (under way, or unfinished), oldest first; of ``key`` and/or
    ``instrument_id`` if given."""
    where: list[str] = ["w.ended IS NULL"]
    args: list[object] = []
    if key is not None:
        where.append("w.key = ?")
        args.append(key)
    if instrument_id is not None:
        where.append("w.instrument_id = ?")
        args.append(instrument_id)
    sql = f"{_SELECT} WHERE {' AND '.join(where)} ORDER BY w.id"
    return [_row(r) for r in db.conn.execute(sql, args)]


def get(db: Database, entry_id: int) -> JournalEntry:
    """The journal row with that id."""
    r = db.conn.execute(f"{_SELECT} WHERE w.id = ?", (entry_id,)).fetchone()
    if r is None:
        from distoxcal.store._errors import NotFoundError

        raise NotFoundError("journaled write", entry_id)
    return _row(r)


class WriteClaim:
    """One writer's hold on one instrument, from :func:`claim` to :meth:`release`.

    ``unfinished`` lists the writes of this instrument that writers now gone left open: settle
    each (:meth:`settle`) before writing. :meth:`begin` opens this writer's own row,
    :meth:`record_images` fills it in before the first memory write, :meth:`close` ends it.
    """

    def __init__(self, db: Database, key: str, lock: OsLock, *, instrument_id: int | None,
                 family: str, link: str, writer: str) -> None:
        self._db = db
        self.key = key
        self._lock = lock
        self.instrument_id = instrument_id
        self.family = family
        self.link = link
        self.writer = writer
        self.entry_id: int | None = None
        self.unfinished = open_entries(db, key=key)

    def begin(self, what: str) -> int:
        """Open this writer's row (nothing sent yet); returns its id."""
        with self._db.atomic() as c:
            cur = c.execute(
                "INSERT INTO writes (key, instrument_id, family, link, what, writer, pid, host, "
                "started) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
                (self.key, self.instrument_id, self.family, self.link, what, self.writer,
                 os.getpid(), socket.gethostname(), now()))
            self.entry_id = int(cur.lastrowid or 0)
        return self.entry_id

    def record_images(self, old: bytes, new: bytes) -> None:
        """Put the image read (the backup) and the one to write in this writer's row."""
        assert self.entry_id is not None, "begin() first"
        with self._db.atomic() as c:
            c.execute("UPDATE writes SET old_image = ?, new_image = ? WHERE id = ?",
                      (bytes(old), bytes(new), self.entry_id))

    def close(self, outcome: str, entry_id: int | None = None) -> None:
        """End a row (this writer's, or an unfinished one it settled) with its outcome."""
        eid = self.entry_id if entry_id is None else entry_id
        if eid is None:
            return
        with self._db.atomic() as c:
            c.execute("UPDATE writes SET ended = ?, outcome = ? WHERE id = ? AND ended IS NULL",
                      (now(), outcome, eid))
        if entry_id is not None:
            self.unfinished = [e for e in self.unfinished if e.id != entry_id]

    def settle(self, entry: JournalEntry, outcome: str) -> None:
        """Close an unfinished write of this instrument: ``outcome`` says how it was settled."""
        self.close(outcome, entry.id)

    def entry(self) -> JournalEntry | None:
        """The row of this writer, as it stands."""
        return None if self.entry_id is None else get(self._db, self.entry_id)

    def release(self) -> None:
        """Let go of the instrument (this writer's row stays as it is: closed, or open if the
        write could not be brought to one whole block)."""
        self._lock.release()

    def __enter__(self) -> WriteClaim:
        return self

    def __exit__(self, *exc: object) -> None:
        self.release()


def claim(db: Database, *, key: str, instrument_id: int | None, family: str, link: str,
          writer: str) -> WriteClaim:
    """Take the write lock of instrument ``key``; raise :class:`WriterBusyError` (naming the
    writer) when another live writer holds it."""
    lock = OsLock(db.path, key)
    if not lock.acquire():
        live = open_entries(db, key=key)
        raise WriterBusyError(key, live[-1] if live else None)
    try:
        return WriteClaim(db, key, lock, instrument_id=instrument_id, family=family, link=link,
                          writer=writer)
    except BaseException:
        lock.release()
        raise
