"""The package's layers: io/ knows neither the store nor the command line; store/ not the latter."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import distoxcal

PKG = Path(distoxcal.__file__).parent


def imported(path: Path) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
    return out


@pytest.mark.parametrize(("layer", "forbidden"), [
    ("io", ("distoxcal.store", "distoxcal.cli")),
    ("store", ("distoxcal.cli",)),
])
def test_layers(layer: str, forbidden: tuple[str, ...]) -> None:
    files = sorted((PKG / layer).glob("*.py"))
    assert files
    for f in files:
        bad = [m for m in imported(f) if m.startswith(forbidden)]
        assert not bad, f"{f.name} imports {bad}"
