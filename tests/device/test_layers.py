"""The layers around the instrument service: the device layer imports neither the store, the
workflow nor a front end; the store does not import the workflow; the workflow imports no front
end; the front ends reach the instrument flows only through the workflow."""

from __future__ import annotations

import ast
from pathlib import Path

import distoxcal

PACKAGE = Path(distoxcal.__file__).parent


def _imports(folder: Path) -> list[tuple[Path, str]]:
    files = sorted(folder.rglob("*.py")) if folder.is_dir() else [folder]
    assert files
    out = []
    for f in files:
        for node in ast.walk(ast.parse(f.read_text())):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import)
                     else [node.module or ""] if isinstance(node, ast.ImportFrom) else [])
            out += [(f, n) for n in names]
    return out


def _forbidden(folder: str, *prefixes: str) -> list[str]:
    return [f"{f.relative_to(PACKAGE)} imports {n}" for f, n in _imports(PACKAGE / folder)
            if n.startswith(prefixes)]


def test_device_imports_neither_store_workflow_nor_front_ends() -> None:
    assert len(list((PACKAGE / "device").rglob("*.py"))) > 10
    assert _forbidden("device", "distoxcal.store", "distoxcal.workflow", "distoxcal.cli",
                      "distoxcal.web") == []


def test_store_does_not_import_the_workflow() -> None:
    assert _forbidden("store", "distoxcal.workflow") == []


def test_workflow_imports_no_front_end() -> None:
    assert _forbidden("workflow", "distoxcal.cli", "distoxcal.web") == []


def test_front_ends_leave_the_flows_to_the_workflow() -> None:
    # the device verbs and the workbench's instrument store nothing themselves: no store
    # module but the Store object, no download or coefficient write of the device layer
    for front in ("cli/device_cmd.py", "web/device_session.py"):
        names = [n for _, n in _imports(PACKAGE / front)]
        assert not [n for n in names if n.startswith("distoxcal.store.")], front
        text = (PACKAGE / front).read_text()
        assert "write_coefficients" not in text and "add_downloaded_shots" not in text, front
