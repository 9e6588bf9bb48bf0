"""The README's examples run as written: every shell block it marks ``<!-- runnable -->``, line by
line, from a directory that has the repository's ``tests/data`` (each command exits 0)."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import pytest

from distoxcal.cli.main import main

ROOT = Path(__file__).parents[1]
BLOCK = re.compile(r"<!-- runnable -->\n```sh\n(.*?)```", re.S)


def runnable_commands(text: str) -> list[list[str]]:
    """The commands of the README's runnable blocks: continuation lines joined, comments off."""
    out = []
    for block in BLOCK.findall(text):
        for line in block.replace("\\\n", " ").splitlines():
            argv = shlex.split(line, comments=True)
            if argv:
                out.append(argv)
    return out


def test_the_readme_has_runnable_blocks() -> None:
    commands = runnable_commands((ROOT / "README.md").read_text())
    assert len(commands) >= 8
    assert all(argv[0] == "distoxcal" for argv in commands), commands


def test_the_readme_s_examples_run_as_written(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests/data").symlink_to(ROOT / "tests/data")
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("DISTOXCAL_DB", str(tmp_path / "store.sqlite"))
    for argv in runnable_commands((ROOT / "README.md").read_text()):
        code = main(argv[1:])
        out = capsys.readouterr()
        assert code == 0, f"{shlex.join(argv)} exited {code}: {out.err}"
    # what the block says it makes is there
    assert (tmp_path / "jan.pdf").read_bytes()[:5] == b"%PDF-"
    original = (ROOT / "tests/data/real/distox2-a.csv").read_bytes()
    assert (tmp_path / "jan.csv").read_bytes() == original


def _layout() -> str:
    text = (ROOT / "README.md").read_text()
    start = text.index("\n## Layout\n")
    return text[start:text.index("\n## ", start + 1)]


@pytest.mark.parametrize("folder", ["", "workflow", "guidance", "store"])
def test_the_layout_names_every_module_of_the_api_and_its_rooms(folder: str) -> None:
    """The Layout section matches the tree: each module of the API, the workflow, the guidance
    and the store is named there (in backticks), so a new module cannot go unmentioned."""
    layout = _layout()
    base = ROOT / "python" / "distoxcal" / folder
    missing = [p.stem for p in sorted(base.glob("*.py"))
               if p.stem != "__init__" and f"`{p.stem}`" not in layout]
    assert not missing, f"README's Layout does not name {missing} (python/distoxcal/{folder})"
