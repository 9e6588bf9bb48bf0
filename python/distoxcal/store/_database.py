"""The connection to the store's SQLite file, and transactions.

One :class:`Database` wraps one :mod:`sqlite3` connection in autocommit mode, so that
transactions are explicit: :meth:`Database.atomic` opens one (``BEGIN IMMEDIATE``, which takes
the write lock at once, so two processes queue instead of failing half-way), and a nested
:meth:`~Database.atomic` is a ``SAVEPOINT``. Any exception, ``KeyboardInterrupt`` included, rolls
back what the block did. A process killed outright leaves SQLite's own journal to undo the
unfinished transaction on the next open.
"""

from __future__ import annotations

import contextlib
import os
import sqlite3
import time
from collections.abc import Iterator
from pathlib import Path

from distoxcal.store._errors import SchemaError
from distoxcal.store._paths import resolve_path

__all__ = ["BUSY_TIMEOUT", "Database"]

BUSY_TIMEOUT = 60.0
"""Seconds to wait for another process's write to end before giving up."""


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
        if not memory:
            self.path.parent.mkdir(parents=True, exist_ok=True)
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
            raise SchemaError(f"{self.path}: not a usable distoxcal database ({e})") from None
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
        conn.execute(f"SAVEPOINT {savepoint}" if savepoint else "BEGIN IMMEDIATE")
        self._depth += 1
        try:
            yield conn
        except BaseException:
            self._depth -= 1
            if savepoint:
                conn.execute(f"ROLLBACK TO {savepoint}")
                conn.execute(f"RELEASE {savepoint}")
            elif conn.in_transaction:
                conn.execute("ROLLBACK")
            raise
        self._depth -= 1
        if savepoint:
            conn.execute(f"RELEASE {savepoint}")
            return
        try:
            conn.execute("COMMIT")
        except BaseException:
            if conn.in_transaction:
                conn.execute("ROLLBACK")
            raise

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
