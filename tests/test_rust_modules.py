"""The Rust crates' modules use each other without a loop, and none is over 600 lines.

Each source file of a crate is a module (``heeb/mod.rs`` is ``heeb``, ``heeb/pass.rs`` is
``heeb::pass``). A module uses another when its code names a path into it: ``use crate::a::b``,
``crate::a::f(..)`` in a function or a doc link, ``super::x`` or ``self::x``, its tests included;
a name the crate root re-exports (``crate::Shot``) counts as a use of the module it comes from.
The crate root (``lib.rs``) only declares and re-exports, and is left out; so is a parent
declaring its children (``mod pass;``), which is not a use.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
CRATES = ("crates/core/src", "crates/python/src")
#: The one file allowed over the guide's 600 lines: the SIMD kernels of Heeb's passes.
EXEMPT = {"crates/core/src/heeb/pass.rs"}

_PATH = re.compile(r"\b(crate|super|self)((?:::\w+)*)(::\{([^}]*)\})?")
_INLINE_MOD = re.compile(r"^\s*(?:pub(?:\([^)]*\))?\s+)?mod\s+\w+\s*\{")
_REEXPORT = re.compile(r"pub use (\w+)::(?:\{([^}]*)\}|(\w+))")
_RELATIVE = re.compile(r"(?<![:\w])(\w+)::")


def module_of(src: Path, f: Path) -> tuple[str, ...]:
    """The module path of file ``f`` in the crate whose sources are ``src``."""
    parts = f.relative_to(src).with_suffix("").parts
    if parts[-1] in ("mod", "lib"):
        parts = parts[:-1]
    return tuple(parts)


def _code(text: str) -> str:
    """The text without string literals and non-doc comments (doc links count as uses)."""
    text = re.sub(r'"(?:\\.|[^"\\])*"', '""', text)
    text = re.sub(r"\bpub\([^)]*\)", "pub", text)
    return re.sub(r"^\s*//(?![/!]).*$", "", text, flags=re.M)


def graph(src: Path) -> dict[tuple[str, ...], set[tuple[str, ...]]]:
    """Which modules each module of the crate uses."""
    files = {module_of(src, f): f for f in sorted(src.rglob("*.rs"))}
    reexports: dict[str, tuple[str, ...]] = {}
    for m in _REEXPORT.finditer(files[()].read_text()):
        for name in (m.group(2) or m.group(3)).split(","):
            name = name.strip().split(" as ")[-1].strip()
            if name:
                reexports[name] = (m.group(1),)

    def resolve(base: tuple[str, ...], segments: list[str]) -> tuple[str, ...]:
        path = base
        for s in segments:
            if (*path, s) in files:
                path = (*path, s)
            else:
                if path == () and s in reexports:
                    return reexports[s]
                break
        return path

    out: dict[tuple[str, ...], set[tuple[str, ...]]] = {}
    for mod, f in files.items():
        if mod == ():
            continue
        uses: set[tuple[str, ...]] = set()
        inline = False
        for line in _code(f.read_text()).splitlines():
            inline = inline or bool(_INLINE_MOD.match(line))
            for m in _PATH.finditer(line):
                kind, segs = m.group(1), [s for s in m.group(2).split("::") if s]
                if kind == "crate":
                    base: tuple[str, ...] = ()
                elif kind == "self" or (kind == "super" and inline):
                    # `super` inside an inline `mod tests { .. }` is the file's own module.
                    base = mod
                else:
                    base = mod[:-1]
                names = [n.strip().split("::")[0] for n in (m.group(4) or "").split(",")]
                targets = [resolve(base, [*segs, n]) for n in names if n and n != "self"] \
                    if m.group(3) else [resolve(base, segs)]
                uses |= {t for t in targets if t not in (mod, ())}
            # A path from a child module by its name: `use pass::Pass`, `bound::Bound`.
            uses |= {(*mod, m.group(1)) for m in _RELATIVE.finditer(line)
                     if (*mod, m.group(1)) in files}
        out[mod] = uses
    return out


def cycles(g: dict[tuple[str, ...], set[tuple[str, ...]]]) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[tuple[str, ...], int] = {}
    low: dict[tuple[str, ...], int] = {}
    stack: list[tuple[str, ...]] = []
    found: list[list[str]] = []

    def visit(v: tuple[str, ...]) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(g.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append("::".join(w))
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(g):
        if v not in index:
            visit(v)
    return found


@pytest.mark.parametrize("crate", CRATES)
def test_no_module_loop(crate: str) -> None:
    g = graph(ROOT / crate)
    assert len(g) > 1
    assert cycles(g) == []


def test_a_loop_is_found() -> None:
    g = graph(ROOT / "crates/core/src")
    # The loop there was before the shared geometry and Termination had their own modules.
    assert ("geometry",) in g[("figures",)] and ("termination",) in g[("min",)]
    g[("geometry",)] = {*g[("geometry",)], ("figures",)}
    assert cycles(g) == [["figures", "geometry"]]


@pytest.mark.parametrize("crate", CRATES)
def test_no_source_over_600_lines(crate: str) -> None:
    long = {str(f.relative_to(ROOT)): n for f in sorted((ROOT / crate).rglob("*.rs"))
            if (n := len(f.read_text().splitlines())) > 600}
    assert {f: n for f, n in long.items() if f not in EXEMPT} == {}
