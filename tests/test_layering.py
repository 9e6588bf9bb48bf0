"""The package's layers, as the developers' guide states them, checked on every module's imports.

- ``io``, ``store`` and ``device`` import neither ``cli`` nor ``web``;
- ``io`` and ``device`` do not import ``store``;
- the top-level API (the modules directly in ``distoxcal/``) imports ``io`` and none of ``cli``,
  ``web``, ``store``, ``device`` or ``report``;
- ``web`` imports nothing from ``cli``;
- outside ``store``, nothing reaches into the store's private modules: :class:`Store` and the
  names ``distoxcal.store`` exports are the only door to the database.

Imports inside functions count as much as those at the top.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import distoxcal
import distoxcal.store

PKG = Path(distoxcal.__file__).parent

# The store's modules before they became private: no longer there, and never to come back.
_STORE_SHIMS = ("api", "calibrations", "database", "errors", "instruments", "paths", "results",
                "schema", "shots", "topodroid")


def imported(path: Path) -> set[str]:
    """Every module a file imports, ``from distoxcal.store import x`` giving
    ``distoxcal.store.x`` when ``x`` is a submodule."""
    out = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.module:
            out.add(node.module)
            for a in node.names:
                sub = PKG.joinpath(*node.module.split(".")[1:], a.name)
                if node.module.startswith("distoxcal") and (
                        sub.with_suffix(".py").exists() or sub.is_dir()):
                    out.add(f"{node.module}.{a.name}")
    return out


def files_of(layer: str) -> list[Path]:
    if layer == "top":
        return sorted(PKG.glob("*.py"))
    return sorted((PKG / layer).rglob("*.py"))


def _forbidden(m: str, prefixes: tuple[str, ...]) -> bool:
    return any(m == p or m.startswith(p + ".") for p in prefixes)


@pytest.mark.parametrize(("layer", "forbidden"), [
    ("io", ("distoxcal.cli", "distoxcal.web", "distoxcal.store", "distoxcal.device")),
    ("store", ("distoxcal.cli", "distoxcal.web")),
    ("device", ("distoxcal.cli", "distoxcal.web", "distoxcal.store")),
    ("top", ("distoxcal.cli", "distoxcal.web", "distoxcal.store", "distoxcal.device",
             "distoxcal.report")),
    ("web", ("distoxcal.cli",)),
])
def test_layers(layer: str, forbidden: tuple[str, ...]) -> None:
    files = files_of(layer)
    assert files
    bad = {f"{f.relative_to(PKG)}: {m}" for f in files for m in imported(f)
           if _forbidden(m, forbidden)}
    assert not bad, sorted(bad)


def test_only_store_reaches_into_the_store() -> None:
    """Nothing outside ``store/`` imports its private modules (nor the deprecated names)."""
    private = tuple(f"distoxcal.store.{p.stem}" for p in (PKG / "store").glob("_*.py")
                    if p.stem != "__init__")
    shims = tuple(f"distoxcal.store.{s}" for s in _STORE_SHIMS)
    bad = {f"{f.relative_to(PKG)}: {m}" for f in PKG.rglob("*.py")
           if "store" not in f.relative_to(PKG).parts[:1]
           for m in imported(f) if _forbidden(m, private + shims)}
    assert not bad, sorted(bad)


def test_the_layer_test_sees_imports_inside_functions(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from distoxcal.store import _shots\n    import distoxcal.cli\n")
    assert {"distoxcal.store._shots", "distoxcal.cli"} <= imported(f)
    assert distoxcal.store.Store is not None
