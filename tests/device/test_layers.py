"""The device layer hands shots to a sink: it imports neither the store nor the command line."""

from __future__ import annotations

import ast
from pathlib import Path

import distoxcal.device

DEVICE = Path(distoxcal.device.__file__).parent


def test_device_imports_neither_store_nor_cli() -> None:
    files = sorted(DEVICE.rglob("*.py"))
    assert len(files) > 10
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            bad = [n for n in names if n.startswith(("distoxcal.store", "distoxcal.cli"))]
            assert not bad, f"{f.relative_to(DEVICE)} imports {bad}"
