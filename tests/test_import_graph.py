"""The import graph of the code tells the truth: no circles between the project's modules
(imports inside functions count too) and no ``importlib`` in production code."""

from __future__ import annotations

import ast
import os

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ("rovertrac", "sil")


def _modules() -> dict[str, str]:
    out = {}
    for pkg in PACKAGES:
        for d, _, files in os.walk(os.path.join(ROOT, pkg)):
            for f in files:
                if f.endswith(".py"):
                    rel = os.path.relpath(os.path.join(d, f), ROOT)[:-3].replace(os.sep, ".")
                    out[rel.removesuffix(".__init__")] = os.path.join(d, f)
    return out


def _edges(mods: dict[str, str]) -> dict[str, set[str]]:
    """Module -> project modules it imports (``from a import b`` counts a.b when that is a module)."""
    g: dict[str, set[str]] = {m: set() for m in mods}
    for m, path in mods.items():
        pkg = m if path.endswith("__init__.py") else m.rpartition(".")[0]
        for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    parts = pkg.split(".")
                    base = ".".join(parts[:len(parts) - node.level + 1] + ([base] if base else []))
                names = [f"{base}.{a.name}" if f"{base}.{a.name}" in mods else base for a in node.names]
            for n in names:
                while n and n not in mods:
                    n = n.rpartition(".")[0]
                if n and n != m and not m.startswith(n + "."):  # a package's own __init__ is not a circle
                    g[m].add(n)
    return g


def _cycle(g: dict[str, set[str]]) -> list[str] | None:
    colour: dict[str, int] = {}
    stack: list[str] = []

    def visit(u: str) -> list[str] | None:
        colour[u] = 1
        stack.append(u)
        for v in sorted(g[u]):
            if colour.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if v not in colour:
                c = visit(v)
                if c:
                    return c
        stack.pop()
        colour[u] = 2
        return None

    for u in sorted(g):
        if u not in colour:
            c = visit(u)
            if c:
                return c
    return None


def test_no_import_circle():
    c = _cycle(_edges(_modules()))
    assert c is None, " -> ".join(c)


def test_the_checker_finds_a_circle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None


def test_the_split_modules_import_what_they_use():
    g = _edges(_modules())
    assert "sil.derived" in g["sil.metrics"] and "sil.adapters" in g["sil.metrics"]
    assert {"sil.recorder", "sil.outputs", "sil.metrics", "sil.adapters"} <= g["sil.loop"]
    assert "sil.record" not in _modules()


def test_no_importlib_in_production_code():
    bad = []
    for m, path in _modules().items():
        for node in ast.walk(ast.parse(open(path, encoding="utf-8").read())):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + [getattr(node, "module", None) or ""]
                if any(n.split(".")[0] == "importlib" for n in names):
                    bad.append(m)
            elif isinstance(node, ast.Name) and node.id == "__import__":
                bad.append(m)
    assert not bad, bad
