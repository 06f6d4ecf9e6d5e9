"""The import graph of the code tells the truth: no circles between the project's modules
(imports inside functions count too) and no ``importlib`` in production code."""

from __future__ import annotations

import ast
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PACKAGES = ("rovertrac", "sil")
_NODES: dict[tuple[str, str], list[ast.AST]] = {}

# on one pytest-xdist worker: the files are parsed once for the whole module, not once per worker
pytestmark = pytest.mark.xdist_group("import_graph")


def _nodes(path: str) -> list[ast.AST]:
    """Every node of the file's syntax tree (``ast.walk`` order); parsed once per process and
    file content (the tests here read the same files, a changed file is parsed again)."""
    with open(path, encoding="utf-8") as fh:
        key = (path, fh.read())
    if key not in _NODES:
        _NODES[key] = list(ast.walk(ast.parse(key[1])))
    return _NODES[key]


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
        for node in _nodes(path):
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
    assert "sil.data.derived" in g["sil.run.metrics"] and "sil.scenario.adapters" in g["sil.run.metrics"]
    assert {"sil.data.recorder", "sil.run.outputs", "sil.run.metrics", "sil.scenario.adapters"} <= g["sil.run.loop"]
    assert "sil.record" not in _modules()


# sil's sub-packages from the bottom up (docs/architecture.md): each imports only from those before it
SIL_LAYERS = ("sil.safety", "sil.plants", "sil.twin", "sil.scenario", "sil.data", "sil.view", "sil.run", "sil.campaign",
              "sil.gym", "sil.export")


def _group(m: str) -> str:
    parts = m.split(".")
    return ".".join(parts[:2]) if parts[0] == "sil" and len(parts) > 2 else m


def test_sil_sub_packages_import_only_downwards():
    """Between sil's sub-packages every arrow points down the layers (no circle between folders,
    no arrow back up); the public faces sil.api and sil.cli sit on top and nothing imports them."""
    g = _edges(_modules())
    rank = {p: i for i, p in enumerate(SIL_LAYERS)}
    up = []
    for m, deps in g.items():
        src = _group(m)
        for d in deps:
            dst = _group(d)
            if src == dst or not dst.startswith("sil"):
                continue
            if dst in ("sil.api", "sil.cli"):
                up.append(f"{m} -> {d}")
            elif src in rank and (dst not in rank or rank[dst] > rank[src]):
                up.append(f"{m} -> {d}")
    assert not up, up
    modules = {m for m in _modules() if m.startswith("sil.")}
    assert {_group(m) for m in modules} <= set(SIL_LAYERS) | {"sil.api", "sil.cli"}, "a module outside the layers"


def _imports(path: str) -> set[str]:
    """The top-level names of every module a file imports, at module level or inside functions."""
    out = set()
    for node in _nodes(path):
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and not node.level and node.module:
            out.add(node.module.split(".")[0])
    return out


def _uses_importlib(path: str) -> bool:
    return "importlib" in _imports(path) or any(
        isinstance(n, ast.Name) and n.id == "__import__" for n in _nodes(path))


def _tools() -> dict[str, str]:
    d = os.path.join(ROOT, "tools")
    return {f"tools.{f[:-3]}": os.path.join(d, f) for f in sorted(os.listdir(d)) if f.endswith(".py")}


def test_no_importlib_in_production_code():
    """rovertrac, sil and the tools import statically (tools/bench.py too: its areas are imported by name)."""
    bad = [m for m, path in {**_modules(), **_tools()}.items() if _uses_importlib(path)]
    assert not bad, bad


def test_the_layers_point_down():
    """tools -> sil -> rovertrac, nothing climbs back; rovertrac imports no MuJoCo, Rerun, file
    formats or SIL anywhere, not even inside a function (PyYAML, lazily in params.load_yaml, is the
    one file format it reads)."""
    mods = _modules()
    climbing = {m: _imports(p) & {"sil", "tools", "mujoco", "rerun", "pyarrow", "pydantic", "ray", "matplotlib"}
                for m, p in mods.items() if m.startswith("rovertrac")}
    assert not {m: v for m, v in climbing.items() if v}, climbing
    into_tools = [m for m, p in mods.items() if "tools" in _imports(p)]
    assert not into_tools, into_tools
    assert {m for m, p in mods.items() if m.startswith("rovertrac") and "yaml" in _imports(p)} == {"rovertrac.params"}


def test_the_import_checks_see_imports_inside_functions(tmp_path):
    f = tmp_path / "m.py"
    f.write_text("def g():\n    import importlib.util\n    from sil.run.loop import run\n    return __import__('x')\n")
    assert {"importlib", "sil"} <= _imports(str(f)) and _uses_importlib(str(f))
    f.write_text("import numpy as np\nfrom . import sibling\n")
    assert _imports(str(f)) == {"numpy"} and not _uses_importlib(str(f))
