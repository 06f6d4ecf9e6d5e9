"""The repository's docs stand alone: no paths to material outside it, and every test that
docs/thesis-errata.md names as settling a correction exists."""

from __future__ import annotations

import ast
import os
import re
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _tracked_text_files() -> list[str]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    return [f for f in out if f.endswith((".md", ".py", ".yaml", ".toml", ".c", ".txt"))]


def test_no_paths_outside_the_repository():
    bad = []
    pat = re.compile(r"\.\./shared|/work/(?:shared|main|wt)")
    for f in _tracked_text_files():
        if f == "tests/test_docs_selfcontained.py":
            continue
        with open(os.path.join(ROOT, f), encoding="utf-8", errors="replace") as fh:
            for i, line in enumerate(fh, 1):
                if pat.search(line):
                    bad.append(f"{f}:{i}: {line.strip()[:100]}")
    assert not bad, "\n".join(bad)


def _test_names(path: str) -> set[str]:
    with open(os.path.join(ROOT, path), encoding="utf-8") as fh:
        tree = ast.parse(fh.read())
    return {n.name for n in ast.walk(tree) if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)) and n.name.startswith("test")}


def test_every_test_the_errata_name_exists():
    text = open(os.path.join(ROOT, "docs", "thesis-errata.md"), encoding="utf-8").read()
    rows = [ln for ln in text.splitlines() if re.match(r"\| \d+ \|", ln)]
    assert len(rows) >= 10
    for row in rows:
        last = row.rstrip(" |").split(" | ")[-1]
        refs = re.findall(r"`(tests/[\w/]+\.py)?::(\w+)`", last)
        assert refs, f"row without a settling test: {row[:60]}"
        current = None
        for path, name in refs:
            current = path or current
            assert current, row[:60]
            assert name in _test_names(current), f"{current}::{name} does not exist (docs/thesis-errata.md)"
