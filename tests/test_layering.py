"""The package's layers, as the developers' guide states them, checked on every module's imports.

Bottom up: the API (the modules directly in ``distoxcal/``); ``io``, ``guidance``, ``store`` and
``device``; ``workflow``; ``report``; ``cli`` and ``web``.

- the API imports ``io`` and nothing above it, and only the API imports the engine
  (``distoxcal._core``);
- ``io``, ``guidance``, ``store`` and ``device`` import none of each other (the simulator, in
  ``device/sim``, may use the guidance's standard design; the store reads files with ``io``),
  nor anything above them;
- ``workflow`` imports neither ``report``, ``cli`` nor ``web``; ``report`` imports neither
  ``store``, ``device``, ``workflow``, ``cli`` nor ``web``;
- ``web`` imports nothing from ``cli`` (``cli`` starts the workbench: ``distoxcal ui``), and
  neither reaches the instrument but through ``workflow`` (``device.sim``, the simulator,
  aside);
- outside ``store``, nothing reaches into the store's private modules: :class:`Store` and the
  names ``distoxcal.store`` exports are the only door to the database;
- no module imports itself back through others (no import loop).

Imports inside functions count as much as those at the top; for the loops, those under
``if TYPE_CHECKING:`` do not (they never run).
"""

from __future__ import annotations

import ast
from collections.abc import Iterator
from pathlib import Path

import pytest

import distoxcal
import distoxcal.store

PKG = Path(distoxcal.__file__).parent
CORE = "distoxcal._core"
LAYERS = ("top", "io", "guidance", "store", "device", "workflow", "report", "cli", "web")

# The store's modules before they became private: no longer there, and never to come back.
_STORE_SHIMS = ("api", "calibrations", "database", "errors", "instruments", "paths", "results",
                "schema", "shots", "topodroid", "grouping")


def module_of(path: Path, root: Path = PKG) -> str:
    """The dotted name of a file of the package."""
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING")


def _nodes(tree: ast.AST, type_checking: bool) -> Iterator[ast.AST]:
    """Every node, those under ``if TYPE_CHECKING:`` only when ``type_checking``."""
    todo = [tree]
    while todo:
        n = todo.pop()
        if not type_checking and isinstance(n, ast.If) and _is_type_checking(n):
            todo.extend(n.orelse)
            continue
        yield n
        todo.extend(ast.iter_child_nodes(n))


def _exists(module: str, root: Path) -> bool:
    sub = root.joinpath(*module.split(".")[1:])
    return module == CORE or sub.with_suffix(".py").exists() or (sub / "__init__.py").exists()


def imported(path: Path, *, type_checking: bool = True, root: Path = PKG) -> set[str]:
    """Every module a file imports, ``from distoxcal.store import x`` giving
    ``distoxcal.store.x`` when ``x`` is a submodule (and ``distoxcal.store`` when it is not)."""
    me = module_of(path, root) if path.is_relative_to(root) else path.stem
    package = me if path.name == "__init__.py" else me.rpartition(".")[0]
    out = set()
    for node in _nodes(ast.parse(path.read_text()), type_checking):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = package.split(".")[:len(package.split(".")) - (node.level - 1)]
                base = ".".join(up + ([node.module] if node.module else []))
            for a in node.names:
                full = f"{base}.{a.name}"
                if base.startswith("distoxcal") and _exists(full, root):
                    out.add(full)
                elif base:
                    out.add(base)
    return out


def files_of(layer: str) -> list[Path]:
    if layer == "top":
        return sorted(PKG.glob("*.py"))
    return sorted((PKG / layer).rglob("*.py"))


def _forbidden(m: str, prefixes: tuple[str, ...]) -> bool:
    return any(m == p or m.startswith(p + ".") for p in prefixes)


def _pkgs(*names: str) -> tuple[str, ...]:
    return tuple(f"distoxcal.{n}" for n in names)


@pytest.mark.parametrize(("layer", "forbidden"), [
    ("top", _pkgs("guidance", "store", "device", "workflow", "report", "cli", "web")),
    ("io", _pkgs("guidance", "store", "device", "workflow", "report", "cli", "web")),
    ("guidance", _pkgs("io", "store", "device", "workflow", "report", "cli", "web")),
    # the store stores: it never computes (the workflow calls the API, then the store)
    ("store", _pkgs("calibrate", "guidance", "device", "workflow", "report", "cli", "web")),
    ("device", _pkgs("store", "workflow", "report", "cli", "web")),
    ("workflow", _pkgs("report", "cli", "web")),
    ("report", _pkgs("store", "device", "workflow", "cli", "web")),
    ("web", _pkgs("cli",)),
])
def test_layers(layer: str, forbidden: tuple[str, ...]) -> None:
    files = files_of(layer)
    assert files
    bad = {f"{f.relative_to(PKG)}: {m}" for f in files for m in imported(f)
           if _forbidden(m, forbidden)}
    assert not bad, sorted(bad)


def test_the_device_layer_uses_no_guidance_but_in_the_simulator() -> None:
    bad = {f"{f.relative_to(PKG)}: {m}" for f in files_of("device")
           if "sim" not in f.relative_to(PKG).parts for m in imported(f)
           if _forbidden(m, _pkgs("guidance", "io"))}
    assert not bad, sorted(bad)


@pytest.mark.parametrize("layer", ["cli", "web"])
def test_front_ends_reach_the_instrument_through_the_workflow(layer: str) -> None:
    """``cli`` and ``web`` never import ``device`` (the simulator aside): ``workflow`` is the
    door, and re-exports what they need of it."""
    bad = {f"{f.relative_to(PKG)}: {m}" for f in files_of(layer) for m in imported(f)
           if _forbidden(m, _pkgs("device")) and not _forbidden(m, _pkgs("device.sim"))}
    assert not bad, sorted(bad)


def test_only_the_api_imports_the_engine() -> None:
    api = set(files_of("top"))
    bad = {str(f.relative_to(PKG)) for f in PKG.rglob("*.py") if f not in api
           and CORE in imported(f)}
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


def import_loops(root: Path = PKG) -> list[list[str]]:
    """The import loops among the package's modules: each strongly connected component of more
    than one module (or a module importing itself), sorted; ``TYPE_CHECKING`` imports left out."""
    files = {module_of(p, root): p for p in root.rglob("*.py")}
    graph = {m: {i for i in imported(p, type_checking=False, root=root) if i in files and i != m}
             for m, p in files.items()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    loops: list[list[str]] = []
    for start in sorted(graph):  # Tarjan's, iteratively (no recursion limit to meet)
        if start in index:
            continue
        work = [(start, iter(sorted(graph[start])))]
        index[start] = low[start] = len(index)
        stack.append(start)
        on.add(start)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = len(index)
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    x = stack.pop()
                    on.discard(x)
                    comp.append(x)
                    if x == v:
                        break
                if len(comp) > 1:
                    loops.append(sorted(comp))
    return sorted(loops)


def test_no_import_loop() -> None:
    assert import_loops() == []


def test_the_loop_finder_sees_a_loop_through_a_function(tmp_path: Path) -> None:
    pkg = tmp_path / "distoxcal"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "sub" / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from distoxcal.sub import b\n")
    (pkg / "sub" / "b.py").write_text("def f():\n    from distoxcal import c\n")
    (pkg / "c.py").write_text("import distoxcal.a\n")
    (pkg / "d.py").write_text("from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n"
                              "    from distoxcal import a\n")
    (pkg / "e.py").write_text("from . import d\n")
    assert import_loops(pkg) == [["distoxcal.a", "distoxcal.c", "distoxcal.sub.b"]]
    assert imported(pkg / "e.py", root=pkg) == {"distoxcal.d"}


def test_the_layer_test_sees_imports_inside_functions(tmp_path: Path) -> None:
    f = tmp_path / "m.py"
    f.write_text("def f():\n    from distoxcal.store import _shots\n    import distoxcal.cli\n"
                 "    from distoxcal import _core\n")
    assert {"distoxcal.store._shots", "distoxcal.cli", CORE} <= imported(f)
    assert distoxcal.store.Store is not None
