"""What the command line's live sessions share: single keys read at the terminal while shots
come in, and the ``--json-lines`` stream.

``device calibrate`` (:mod:`distoxcal.cli.guided_cmd`) and ``device check``
(:mod:`distoxcal.cli.device_check_cmd`) both read their keys with :class:`Keys` and stream with
:func:`json_line`; Ctrl-C reaches the session, which switches calibration mode off
(:mod:`distoxcal.workflow.live`), and the command exits with 130.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import sys
import threading
from collections.abc import Callable, Iterator, Mapping
from typing import Any, Protocol

from distoxcal.errors import OptionError

__all__ = ["Keys", "LiveSession", "json_line", "show_lines"]


class LiveSession(Protocol):
    """What :meth:`Keys.drive` needs of a live session (the guided session, the check)."""

    @property
    def paused(self) -> bool:
        """Whether the caver paused (Ctrl-C or a key) the session."""
        ...

    def take(self, *, on_update: Callable[[Any], None],
             should_pause: Callable[[], bool]) -> str | None:
        """Take shots until the session ends (its reason) or an action waits (None)."""
        ...


class Keys:
    """Single keys at the terminal, read on a thread, each queued as an action.

    ``actions`` maps a key to the action it queues (with :attr:`shown` as its number); the key
    ``number_key``, if given, asks for a number (digits, Enter) queued as ``(number_action,
    number)``. Nothing is read when standard input is not a terminal.
    """

    def __init__(self, actions: Mapping[str, str] | None = None, *,
                 number_key: str | None = None, number_action: str = "delete",
                 number_prompt: str = "shot to delete (number, Enter): ") -> None:
        self.keys = dict(actions if actions is not None else
                         {"d": "delete-shown", "s": "stop", "q": "stop"})
        self.number_key, self.number_action = number_key, number_action
        self.number_prompt = number_prompt
        self.actions: queue.Queue[tuple[str, int | None]] = queue.Queue()
        self._old: Any = None
        self._fd = -1
        self._stop = threading.Event()
        self.shown: int | None = None
        """The last shot the caver was shown: what ``d`` deletes, even when a shot more has
        come in since the key was pressed."""

    @contextlib.contextmanager
    def reading(self) -> Iterator[Keys]:
        """Read keys (cbreak mode) while in the block; the terminal is put back after it."""
        if not sys.stdin.isatty():
            yield self
            return
        import termios
        import tty

        self._fd = sys.stdin.fileno()
        self._old = termios.tcgetattr(self._fd)
        tty.setcbreak(self._fd)
        t = threading.Thread(target=self._run, daemon=True)
        t.start()
        try:
            yield self
        finally:
            self._stop.set()
            termios.tcsetattr(self._fd, termios.TCSADRAIN, self._old)

    def _run(self) -> None:
        import select

        number = None
        while not self._stop.is_set():
            ready, _, _ = select.select([self._fd], [], [], 0.2)
            if not ready:
                continue
            ch = os.read(self._fd, 1).decode(errors="ignore")
            if number is not None:
                if ch.isdigit():
                    number += ch
                    sys.stderr.write(ch)
                elif ch in "\r\n":
                    sys.stderr.write("\n")
                    if number:
                        self.actions.put((self.number_action, int(number)))
                    number = None
                continue
            if self.number_key is not None and ch == self.number_key:
                sys.stderr.write(self.number_prompt)
                sys.stderr.flush()
                number = ""
            elif ch in self.keys:
                self.actions.put((self.keys[ch], self.shown))

    def pending(self) -> bool:
        """Whether an action waits."""
        return not self.actions.empty()

    def drive(self, session: LiveSession, show: Callable[[Any], None],
              act: Callable[[str, int | None], None]) -> str | None:
        """Run a live session with the keys read: take shots, and hand each key's action to
        ``act`` as it comes (an :class:`~distoxcal.errors.OptionError` it raises is printed, and
        the session goes on). Returns the session's reason for ending, or None once paused."""
        reason = None
        with self.reading():
            while reason is None:
                reason = session.take(on_update=show, should_pause=self.pending)
                if reason is None and session.paused:
                    break
                while not self.actions.empty():
                    what, n = self.actions.get()
                    try:
                        act(what, n)
                    except OptionError as e:
                        sys.stderr.write(f"{e}\n")
        return reason


def json_line(obj: Any) -> None:
    """One JSON line on standard output, flushed (``--json-lines``)."""
    sys.stdout.write(json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n")
    sys.stdout.flush()


def show_lines(update: Any, quiet: bool) -> None:
    """A live session's update as its lines on standard error (nothing when ``quiet``)."""
    if quiet:
        return
    for line in update.lines():
        sys.stderr.write(line + "\n")
    sys.stderr.flush()
