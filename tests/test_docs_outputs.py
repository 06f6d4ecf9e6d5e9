"""docs/outputs.md against real runs: every column and summary key documented, nothing documented that is not written.

The column table and the summary table of docs/outputs.md are read as patterns (``{a,b}``
alternatives, an empty one for "optional", ``<W>`` a wheel, ``<i>`` an index, ``<body>`` a
visual body, ``<mode>`` an allocator mode, ``<phase>`` an estimation phase, ``[]`` every
element of a list) and matched both ways against the Parquet
columns and the summary.json keys of three short real runs that together produce every kind of
column: the twin with the thesis optimum (visual poses on), the ideal plant with 8 inputs
(Ch. 4), the ideal plant with the observer and a friction so low that it "would slip".
"""

from __future__ import annotations

import json
import os
import re

import pytest

from sil.data.tables import read_timeseries
from sil.run.loop import run
from sil.scenario import load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DOC = os.path.join(ROOT, "docs", "outputs.md")
HOLES = {"W": "(?:FL|FR|CL|CR|RL|RR)", "i": r"\d+", "body": r"[A-Za-z0-9_]+", "mode": r"[a-z_-]+",
         "phase": "(?:all|straight|turning|slip)"}
RUNS = (  # (scenario, variant, extra --set, visual poses)
    ("thesis-ch5-case1", "optimal", [], True),
    ("thesis-ch4-figure8", "ors", [], False),
    ("thesis-ch6-observer", "observer", ["terrain.friction.mu_long=0.001"], False),
    ("lunar-soil-straight", "optimal", ["terrain.soil.settle_s=0.1"], False),  # the soil columns
    ("single-wheel-rig", None, ["rig.settle_s=0.05", "rig.steady_from_s=0.1", "rig.ramp_s=0.1"], False),  # the rig
)


def _regex(p: str) -> str:
    out, i = "", 0
    while i < len(p):
        if p[i] == "{":
            j = p.index("}", i)
            out += "(?:" + "|".join(_regex(x) for x in p[i + 1:j].split(",")) + ")"
            i = j + 1
        elif p[i] == "<":
            j = p.index(">", i)
            out += HOLES[p[i + 1:j]]
            i = j + 1
        else:
            out += re.escape(p[i])
            i += 1
    return out


def pattern_regex(p: str) -> re.Pattern[str]:
    return re.compile(_regex(p) + r"\Z")


def doc_patterns(section: str) -> list[str]:
    """Backticked patterns in the first cell of each row of the table under ``section``."""
    text = open(DOC, encoding="utf-8").read()
    body = text[text.index(section) + len(section):]
    body = body[:body.index("\n## ")] if "\n## " in body else body
    pats = []
    for line in body.splitlines():
        if line.startswith("| `"):
            first = re.split(r"(?<!\\)\|", line)[1]
            pats += re.findall(r"`([^`]+)`", first)
    assert pats, f"no table under {section!r}"
    return pats


def leaves(d: object, prefix: str = "") -> set[str]:
    """Dotted key paths of the leaves of a summary (list elements that are mappings as ``[]``)."""
    if isinstance(d, dict):
        out: set[str] = set()
        for k, v in d.items():
            out |= leaves(v, f"{prefix}.{k}" if prefix else k)
        return out
    if isinstance(d, list) and d and all(isinstance(x, dict) for x in d):
        return set().union(*(leaves(x, prefix + "[]") for x in d))
    if isinstance(d, list) and not d:
        return set()  # an empty list of events: its element keys come from another run
    return {prefix}


@pytest.fixture(scope="module")
def real_runs(tmp_path_factory):
    cols, keys = set(), set()
    for name, variant, sets, visual in RUNS:
        sc = load_scenario(os.path.join(ROOT, "scenarios", f"{name}.yaml"), variant=variant,
                           sets=["sim.duration_s=0.3", *sets])
        out = str(tmp_path_factory.mktemp(name))
        res = run(sc, out, recording=False, progress=False, visual=visual)
        assert res.status == "ok", res.reason
        cols |= set(read_timeseries(out))
        with open(os.path.join(out, "summary.json"), encoding="utf-8") as fh:
            keys |= leaves(json.load(fh))
    return cols, keys


def _both_ways(names: set[str], patterns: list[str], what: str) -> None:
    regs = [(p, pattern_regex(p)) for p in patterns]
    undocumented = sorted(n for n in names if not any(r.match(n) for _, r in regs))
    stale = [p for p, r in regs if not any(r.match(n) for n in names)]
    assert not undocumented, f"{what} not in docs/outputs.md: {undocumented}"
    assert not stale, f"docs/outputs.md documents {what} that no run writes: {stale}"


@pytest.mark.slow
def test_every_parquet_column_is_documented_and_every_documented_column_exists(real_runs):
    cols, _ = real_runs
    assert any(c.startswith("vis.pos.") for c in cols) and "ctrl.tau_thesis.7" in cols  # the runs cover both kinds
    _both_ways(cols, doc_patterns("## `timeseries.parquet` columns"), "columns")


@pytest.mark.slow
def test_every_summary_key_is_documented_and_every_documented_key_exists(real_runs):
    _, keys = real_runs
    assert any(k.startswith("traction.slip_events[].") for k in keys)  # the low-friction run slips
    _both_ways(keys, doc_patterns("## `summary.json`"), "summary keys")


def test_pattern_syntax():
    r = pattern_regex("truth.force.<W>.{long,lat}")
    assert r.match("truth.force.FL.long") and r.match("truth.force.RR.lat")
    assert not r.match("truth.force.XX.long") and not r.match("truth.force.FL.normal")
    assert not r.match("truth.force.FL.long.extra")
    assert pattern_regex("traction.slip_events[].wheel").match("traction.slip_events[].wheel")
    r = pattern_regex("e{,.phases.<phase>}.n")
    assert r.match("e.n") and r.match("e.phases.slip.n") and not r.match("e.phases.other.n")
    assert leaves({"a": {"b": 1, "c": [{"d": 1}, {"e": 2}]}, "f": []}) == {"a.b", "a.c[].d", "a.c[].e"}
