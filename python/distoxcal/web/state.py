"""What the server keeps between requests: the database's path, the token, the instrument.

Every request opens the store afresh (a SQLite connection belongs to the thread that made it,
and FastAPI runs each request in a worker thread), so the command line and the workbench can
use one database at the same time, as two command-line processes can.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from distoxcal.store import Store, resolve_path
from distoxcal.workflow import Settings

__all__ = ["Workbench"]


class Workbench:
    """The state of one workbench server.

    Parameters
    ----------
    db : path-like, optional
        The store's database (``--db``; default ``$DISTOXCAL_DB``, else the user's data folder).
    token : str
        The token every request must carry.
    device_settings : Settings, optional
        Time-outs and retries for the instrument.

    """

    def __init__(self, db: str | os.PathLike[str] | None, token: str, *,
                 device_settings: Settings | None = None) -> None:
        from distoxcal.web.device_session import DeviceManager

        self.db_path = os.fspath(resolve_path(db))
        if self.db_path == ":memory:":
            raise ValueError("the workbench needs a database file, not ':memory:'")
        self.token = token
        self.device = DeviceManager(self, device_settings or Settings())
        self._cache: dict[tuple[str, int], tuple[Any, Any]] = {}
        self._cache_lock = threading.Lock()
        Store(self.db_path).close()  # make it (and migrate it) now, not in the first request

    @contextmanager
    def store(self) -> Iterator[Store]:
        """The store, open for the length of a ``with`` block."""
        st = Store(self.db_path)
        try:
            yield st
        finally:
            st.close()

    def cached(self, kind: str, key: int, fingerprint: Any) -> Any:
        """A value kept by :meth:`keep` for the same fingerprint, or None.

        The fingerprint tells a stored result from a later one that got the same id (SQLite
        reuses the highest id after a delete).
        """
        with self._cache_lock:
            hit = self._cache.get((kind, key))
        return hit[1] if hit is not None and hit[0] == fingerprint else None

    def keep(self, kind: str, key: int, fingerprint: Any, value: Any) -> None:
        """Keep a value computed from a stored result (a stored result never changes)."""
        with self._cache_lock:
            if len(self._cache) > 500:
                self._cache.clear()
            self._cache[(kind, key)] = (fingerprint, value)

    def close(self) -> None:
        """Disconnect the instrument and stop its download, if any."""
        self.device.close()
