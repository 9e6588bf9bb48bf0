"""A lock per key that the operating system lets go of when its process dies.

The locks are byte-range locks on one file beside the store (``STORE-writers``), one byte per
key (at an offset made from the key): POSIX ``lockf`` records, or ``msvcrt.locking`` on Windows.
A process killed outright, or a machine that lost power, holds none. The operating system's
locks are per process, so a lock per key inside the process (one thread's against another's)
comes first. An in-memory store has the in-process lock alone.
"""

from __future__ import annotations

import os
import threading
import zlib
from pathlib import Path

__all__ = ["OsLock"]

_guard = threading.Lock()
_held: set[tuple[str, str]] = set()
_files: dict[str, int] = {}  # one descriptor per lock file and process, never closed: closing
# any descriptor of a file drops every POSIX lock the process holds on it


def _after_fork() -> None:
    # A child holds none of its parent's locks (POSIX record locks are not inherited).
    global _guard
    _guard = threading.Lock()
    _held.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork)


def _offset(key: str) -> int:
    return 1 + (zlib.crc32(key.encode("utf-8")) & 0x3FFFFFFF)


class OsLock:
    """The lock of ``key`` for the store at ``db_path``; :meth:`acquire` never waits."""

    def __init__(self, db_path: Path, key: str) -> None:
        self.memory = str(db_path) == ":memory:"
        self.file = "" if self.memory else os.path.abspath(f"{db_path}-writers")
        self.key = key
        self._mine = False
        self._os = False

    def _fd(self) -> int:
        fd = _files.get(self.file)
        if fd is None:
            fd = os.open(self.file, os.O_RDWR | os.O_CREAT, 0o600)
            _files[self.file] = fd
        return fd

    def acquire(self) -> bool:
        """Take the lock; False when another thread or process holds it."""
        ident = self._ident()
        with _guard:
            if ident in _held:
                return False
            _held.add(ident)
        self._mine = True
        if self.memory:
            return True
        try:
            if not _os_lock(self._fd(), _offset(self.key)):
                self._drop()
                return False
        except BaseException:
            self._drop()
            raise
        self._os = True
        return True

    def _ident(self) -> tuple[str, str]:
        return ("memory", self.key) if self.memory else (self.file, self.key)

    def _drop(self) -> None:
        with _guard:
            _held.discard(self._ident())
        self._mine = False

    def release(self) -> None:
        """Let go (idempotent)."""
        if self._os:
            self._os = False
            _os_unlock(self._fd(), _offset(self.key))
        if self._mine:
            self._drop()


def _os_lock(fd: int, offset: int) -> bool:
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt

        os.lseek(fd, offset, os.SEEK_SET)
        try:
            msvcrt.locking(fd, msvcrt.LK_NBLCK, 1)  # type: ignore[attr-defined]
        except OSError:
            return False
        return True
    try:
        fcntl.lockf(fd, fcntl.LOCK_EX | fcntl.LOCK_NB, 1, offset, os.SEEK_SET)
    except OSError:
        return False
    return True


def _os_unlock(fd: int, offset: int) -> None:
    try:
        import fcntl
    except ImportError:  # Windows
        import msvcrt

        os.lseek(fd, offset, os.SEEK_SET)
        msvcrt.locking(fd, msvcrt.LK_UNLCK, 1)  # type: ignore[attr-defined]
        return
    fcntl.lockf(fd, fcntl.LOCK_UN, 1, offset, os.SEEK_SET)
