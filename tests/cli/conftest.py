"""What the command-line tests share: a store file of their own, and running ``main`` on it."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import pytest

from distoxcal.cli.main import main

from ..conftest import DATA

A = str(DATA / "real/distox2-a.csv")
TD = str(DATA / "formats/topodroid-device10.sqlite")


@pytest.fixture
def db(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> str:
    """A store file in the test's folder, and no DISTOXCAL_DB to point elsewhere."""
    monkeypatch.delenv("DISTOXCAL_DB", raising=False)
    return str(tmp_path / "s.sqlite")


def run(capsys: pytest.CaptureFixture[str], db: str, *argv: str) -> tuple[int, str, str]:
    """``distoxcal --db DB ARGV...``: its exit code, standard output and standard error."""
    code = main(["--db", db, *argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def js(capsys: pytest.CaptureFixture[str], db: str, *argv: str) -> Any:
    """``run`` with ``--json``, which must succeed: the object printed."""
    code, out, err = run(capsys, db, *argv, "--json")
    assert code == 0, err
    return json.loads(out)


def subcommands(p: argparse.ArgumentParser, prefix: tuple[str, ...] = ()
                ) -> list[tuple[str, ...]]:
    """Every command and verb of a parser, as tuples of words."""
    out = [prefix] if prefix else []
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                out += subcommands(sp, (*prefix, name))
    return out
