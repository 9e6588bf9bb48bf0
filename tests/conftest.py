"""Shared fixtures: the test data folder, hypothesis profiles, and a command in a child
process."""

from __future__ import annotations

import json
import os
import queue
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import pytest
from hypothesis import settings

DATA = Path(__file__).parent / "data"

settings.register_profile("fast", max_examples=50, deadline=None)
settings.register_profile("slow", max_examples=1000, deadline=None)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "fast"))


def reference_files(*algorithms: str) -> list[Path]:
    """The reference results of the given algorithms, sorted."""
    return sorted(p for p in (DATA / "reference").glob("*.json")
                  if p.name.split(".")[-2] in algorithms)


def read_json(p: Path) -> Any:
    return json.loads(p.read_text())


@pytest.fixture
def data() -> Path:
    return DATA


@pytest.fixture(autouse=True)
def _own_data_folder(tmp_path_factory: pytest.TempPathFactory,
                     monkeypatch: pytest.MonkeyPatch) -> None:
    """Each test its own user data folder, so that a command run without ``--db`` (a device
    write keeping its backup, say) finds the default database there and not in the user's:
    nothing a test writes outlives it, and tests running side by side share no file."""
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path_factory.mktemp("xdg-data")))


class Child:
    """``distoxcal ARGV...`` in a child process, its output read by threads, so that no read
    blocks for ever and both pipes are closed however the test ends."""

    def __init__(self, *argv: str, env: dict[str, str] | None = None,
                 patience: float = 120.0) -> None:
        self.patience = patience
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "distoxcal.cli.main", *argv],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
            env={**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})})
        self.lines: queue.Queue[str | None] = queue.Queue()
        self.err: list[str] = []
        self._threads = [threading.Thread(target=self._pump, args=(self.proc.stdout, True),
                                          daemon=True),
                         threading.Thread(target=self._pump, args=(self.proc.stderr, False),
                                          daemon=True)]
        for t in self._threads:
            t.start()

    def _pump(self, pipe: Any, out: bool) -> None:
        for line in pipe:
            (self.lines.put if out else self.err.append)(line)
        if out:
            self.lines.put(None)

    def next_line(self) -> str | None:
        """The next line of its standard output; None at its end or after ``patience``."""
        try:
            return self.lines.get(timeout=self.patience)
        except queue.Empty:
            return None

    def stop(self, timeout: float | None = None) -> int:
        """SIGINT, as Ctrl-C sends; the exit code. A child that does not stop within
        ``timeout`` (default ``patience``) seconds is killed, and TimeoutExpired raised."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            return self.proc.wait(timeout=self.patience if timeout is None else timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            for t in self._threads:
                t.join(10)
            for pipe in (self.proc.stdout, self.proc.stderr):
                if pipe is not None:
                    pipe.close()
