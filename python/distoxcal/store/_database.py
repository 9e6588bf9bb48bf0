"""The connection to the store's SQLite file, and transactions.

One :class:`Database` wraps one :mod:`sqlite3` connection in autocommit mode, so that
transactions are explicit: :meth:`Database.atomic` opens one (``BEGIN IMMEDIATE``, which takes
the write lock at once, so two processes queue instead of failing half-way), and a nested
:meth:`~Database.atomic` is a ``SAVEPOINT``. Any exception, ``KeyboardInterrupt`` included, rolls
back what the block did. A process killed outright leaves SQLite's own journal to undo the
unfinished transaction on the next open.

A new store is made only where it is meant: in its folder if that exists, and with the folder
only at the default place (a path mistyped into a folder that does not exist is refused, not
made). A file that cannot be written (a read-only mount, a full disk) is said to be that, not a
damaged store. Another process's write makes a transaction wait: it is told once
(:func:`distoxcal.notices.tell`: what waits, and for which process where the system tells),
and given up after ``timeout`` seconds with :class:`StoreBusyError`.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path

from distoxcal.notices import tell
from distoxcal.store._errors import SchemaError, StoreError, StoreInputError
from distoxcal.store._paths import default_path, resolve_path

__all__ = ["BUSY_TIMEOUT", "Database", "StoreBusyError", "StoreUnwritableError"]

BUSY_TIMEOUT = 60.0
"""Seconds to wait for another process's write to end before giving up."""
_FIRST_WAIT = 0.5
"""Seconds a transaction waits for the write lock before it tells that it waits."""


class StoreBusyError(StoreError):
    """Another process held the store's write lock for longer than the time-out (exit 1,
    HTTP 503); nothing was changed."""

    http_status = 503


class StoreUnwritableError(StoreError):
    """The store's file or folder cannot be written (read-only, full, no permission); the data
    in it is as it was (exit 1, HTTP 507)."""

    http_status = 507


def _unwritable(path: object, e: BaseException) -> StoreError | None:
    text = str(e).lower()
    why = ("the disk is full" if "full" in text else
           "the file or its folder is read-only (a read-only mount, or its permissions)"
           if "readonly" in text or "read-only" in text or "permission" in text else
           "the file or its folder cannot be opened or written"
           if "unable to open" in text or "disk i/o" in text else None)
    if why is None:
        return None
    return StoreUnwritableError(f"{path}: cannot write the store: {why} ({e}); what it holds is "
                                "intact")


def lock_holder(path: Path) -> str | None:
    """The process holding a lock on the file, in words, where the system tells (Linux)."""
    try:
        # the write lock: on the file itself (rollback journal), or WAL's at byte 120 of -shm
        inodes: dict[str, str | None] = {str(os.stat(path).st_ino): None}
        with contextlib.suppress(OSError):
            inodes[str(os.stat(f"{path}-shm").st_ino)] = "120"
        with open("/proc/locks", encoding="ascii") as fh:
            lines = fh.read().splitlines()
    except OSError:
        return None
    for line in lines:
        parts = line.split()
        if len(parts) < 7 or parts[3] != "WRITE":
            continue
        ino = parts[5].rsplit(":", 1)[-1]
        if ino in inodes and inodes[ino] in (None, parts[6]):
            pid = parts[4]
            if pid == str(os.getpid()):
                continue
            try:
                with open(f"/proc/{pid}/cmdline", "rb") as fh:
                    cmd = fh.read().replace(b"\0", b" ").decode("utf-8", "replace").strip()
            except OSError:
                cmd = ""
            cmd = " ".join(cmd.split())
            return f"process {pid}" + (f" ({cmd[:80]})" if cmd else "")
    return None


class Database:
    """An open store file: WAL journal, foreign keys on, the schema migrated to this version.

    Parameters
    ----------
    path : path-like, optional
        The file; see :func:`distoxcal.store._paths.resolve_path` for the default. Its folder is
        made when missing. ``":memory:"`` gives a private in-memory store.
    timeout : float
        Seconds to wait for another process's write to finish.

    Raises
    ------
    SchemaError
        The file is not a SQLite database, holds tables of some other program, or was written by
        a newer distoxcal.

    Examples
    --------
    >>> db = Database(":memory:")
    >>> with db.atomic() as conn:
    ...     _ = conn.execute("INSERT INTO instruments (name, created) VALUES ('x', '')")
    >>> db.conn.execute("SELECT count(*) FROM instruments").fetchone()[0]
    1
    >>> db.close()

    """

    def __init__(self, path: str | os.PathLike[str] | None = None, *,
                 timeout: float = BUSY_TIMEOUT) -> None:
        from distoxcal.store._schema import check_is_store, migrate

        memory = path is not None and os.fspath(path) == ":memory:"
        self.path: Path = Path(":memory:") if memory else resolve_path(path)
        self.timeout = timeout
        self.created = False
        if not memory:
            self.created = not self.path.exists()
            folder = self.path.parent
            if self.created and not folder.is_dir():
                if self.path != default_path():
                    raise StoreInputError(
                        f"{self.path}: no folder {folder}: a new store is made only in a folder "
                        "that exists (check the path, or make the folder first)")
                folder.mkdir(parents=True, exist_ok=True)
        self._depth = 0
        self.conn = sqlite3.connect(
            ":memory:" if memory else os.fspath(self.path), timeout=timeout,
            isolation_level=None,
        )
        try:
            self.conn.row_factory = sqlite3.Row
            self.conn.execute(f"PRAGMA busy_timeout = {int(timeout * 1000)}")
            self.conn.execute("PRAGMA foreign_keys = ON")
            check_is_store(self)  # before anything writes to someone else's file
            if not memory:
                self._use_wal(timeout)
            migrate(self)
        except (sqlite3.DatabaseError, UnicodeDecodeError) as e:
            self.conn.close()
            if self.created:
                with contextlib.suppress(OSError):
                    if self.path.stat().st_size == 0:
                        self.path.unlink()
            raise (_unwritable(self.path, e)
                   or SchemaError(f"{self.path}: not a usable distoxcal database ({e})")) from None
        except BaseException:
            self.conn.close()
            raise

    def _use_wal(self, timeout: float) -> None:
        """Switch the file to WAL (kept in the file); retry while another opener holds a lock."""
        deadline = time.monotonic() + timeout
        while True:
            try:
                mode = self.conn.execute("PRAGMA journal_mode").fetchone()[0]
                if str(mode).lower() != "wal":
                    self.conn.execute("PRAGMA journal_mode = WAL")
                return
            except sqlite3.OperationalError as e:
                if "locked" not in str(e) or time.monotonic() > deadline:
                    raise
                time.sleep(0.05)

    @contextlib.contextmanager
    def atomic(self) -> Iterator[sqlite3.Connection]:
        """A transaction, or a savepoint inside one; rolled back on any exception.

        Examples
        --------
        >>> db = Database(":memory:")
        >>> with db.atomic() as conn:
        ...     _ = conn.execute("INSERT INTO instruments (name, created) VALUES ('a', '')")
        ...     try:
        ...         with db.atomic():
        ...             _ = conn.execute("INSERT INTO instruments (name, created) VALUES ('b', '')")
        ...             raise RuntimeError("undo b only")
        ...     except RuntimeError:
        ...         pass
        >>> [r[0] for r in db.conn.execute("SELECT name FROM instruments")]
        ['a']
        >>> db.close()

        """
        conn = self.conn
        savepoint = f"distoxcal_{self._depth}" if self._depth else None
        if savepoint:
            conn.execute(f"SAVEPOINT {savepoint}")
        else:
            self._begin()
        self._depth += 1
        try:
            yield conn
        except BaseException as e:
            self._depth -= 1
            if savepoint:
                conn.execute(f"ROLLBACK TO {savepoint}")
                conn.execute(f"RELEASE {savepoint}")
            elif conn.in_transaction:
                conn.execute("ROLLBACK")
            bad = _unwritable(self.path, e) if isinstance(e, sqlite3.OperationalError) else None
            if bad is not None:
                raise bad from None
            raise
        self._depth -= 1
        if savepoint:
            conn.execute(f"RELEASE {savepoint}")
            return
        try:
            conn.execute("COMMIT")
        except BaseException as e:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            bad = _unwritable(self.path, e) if isinstance(e, sqlite3.OperationalError) else None
            if bad is not None:
                raise bad from None
            raise

    def _begin(self) -> None:
        """``BEGIN IMMEDIATE``: wait for another process's write, telling that it waits (and
        for whom), and give up after the time-out."""
        conn = self.conn
        memory = str(self.path) == ":memory:"
        first = min(_FIRST_WAIT, self.timeout)
        conn.execute(f"PRAGMA busy_timeout = {int(first * 1000)}")
        try:
            conn.execute("BEGIN IMMEDIATE")
            return
        except sqlite3.OperationalError as e:
            if "locked" not in str(e) and "busy" not in str(e):
                raise _unwritable(self.path, e) or e from None
        finally:
            conn.execute(f"PRAGMA busy_timeout = {int(self.timeout * 1000)}")
        who = None if memory else lock_holder(self.path)
        tell(f"the store {self.path} is being written by {who or 'another process'}: "
             f"waiting for it (at most {self.timeout - first:g} s more)")
        try:
            conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as e:
            if "locked" not in str(e) and "busy" not in str(e):
                raise _unwritable(self.path, e) or e from None
            raise StoreBusyError(
                f"the store {self.path} stayed locked by {who or 'another process'} for "
                f"{self.timeout:g} s: nothing was changed; try again when it has ended") from None

    @property
    def in_transaction(self) -> bool:
        """Whether an :meth:`atomic` block is open."""
        return self._depth > 0

    def close(self) -> None:
        """Close the connection."""
        self.conn.close()

    def __enter__(self) -> Database:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"<Database {os.fspath(self.path)!r}>"
