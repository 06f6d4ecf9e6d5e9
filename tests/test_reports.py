"""comparison.md is a valid Markdown table (rendered with markdown-it-py), and an interrupted
compare marks the variants that never ran."""

from __future__ import annotations

import json
import os
import sys

import pytest
from markdown_it import MarkdownIt

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from sil_fakes import fake_scenario  # noqa: E402
  # noqa: E402
from sil import cli  # noqa: E402

GOOD = fake_scenario("report-test", "{duration_s: 0.4, dt_s: 0.002, control_rate_hz: 100.0}",
                     {"slow": "{sim: {duration_s: 0.3}}", "fast": "{}", "third": "{}"}, extra="output: {settle_s: 0.1}")


def rendered_tables(md: str) -> list[list[list[str]]]:
    """Every table of ``md`` as rows of cell texts (header row first), as a CommonMark+GFM-table
    renderer sees them."""
    tokens = MarkdownIt("commonmark").enable("table").parse(md)
    tables, rows, row, inside = [], None, None, False
    for tok in tokens:
        if tok.type == "table_open":
            rows = []
        elif tok.type == "tr_open":
            row = []
        elif tok.type in ("th_open", "td_open"):
            inside = True
            row.append("")
        elif tok.type in ("th_close", "td_close"):
            inside = False
        elif tok.type == "inline" and inside:  # the cell's rendered text (escapes resolved)
            row[-1] = "".join(c.content for c in tok.children or ())
        elif tok.type == "tr_close":
            rows.append(row)
        elif tok.type == "table_close":
            tables.append(rows)
    return tables


def _check_table(md: str, variants: list[str]) -> dict[str, list[str]]:
    tables = rendered_tables(md)
    assert len(tables) == 1, md
    head, *rows = tables[0]
    assert head == ["metric", *variants]
    assert len(rows) == len(cli._TABLE)
    for r in rows:
        assert len(r) == len(head), r  # an unescaped pipe would add cells
    return {r[0]: r[1:] for r in rows}


def test_comparison_md_renders_with_one_cell_per_column(tmp_path, fakes):
    p = tmp_path / "s.yaml"
    p.write_text(GOOD)
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(p), "--out", str(out), "--quiet", "--no-figures", "--workers", "1"]) == 0
    by = _check_table((out / "comparison.md").read_text(), ["slow", "fast", "third"])
    summaries = json.loads((out / "comparison.json").read_text())["summaries"]
    for label in ("|e| max [m]", "|e| rms [m]", "|e| max after settle [m]"):
        assert label in by, sorted(by)  # the pipes of |e| survive as text
    for j, v in enumerate(["slow", "fast", "third"]):
        assert float(by["|e| max [m]"][j]) == pytest.approx(summaries[v]["tracking"]["output_error_max_m"], rel=1e-3)
        assert by["status"][j] == "ok"


def test_md_cell_escapes_pipes_and_backslashes():
    md = "| a | b |\n|---|---|\n| " + cli.md_cell("x|y\\") + " | " + cli.md_cell("p\nq") + " |\n"
    (head, row), = rendered_tables(md)
    assert row == ["x|y\\", "p q"]


def test_interrupted_compare_marks_the_variants_never_run(tmp_path, fakes, monkeypatch):
    import sil.run.loop

    real = sil.run.loop.run
    calls = []

    def run_then_ctrl_c(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise KeyboardInterrupt
        return real(*a, **k)

    monkeypatch.setattr(sil.run.loop, "run", run_then_ctrl_c)
    p = tmp_path / "s.yaml"
    p.write_text(GOOD)
    out = tmp_path / "cmp"
    assert cli.main(["compare", str(p), "--out", str(out), "--quiet", "--no-figures", "--workers", "1"]) == 130
    md = (out / "comparison.md").read_text()
    by = _check_table(md, ["slow", "fast", "third"])
    assert by["status"] == ["ok", "not run", "not run"]
    assert by["|e| max [m]"][1:] == ["-", "-"]
    assert "not run: fast, third" in md
    cmp = json.loads((out / "comparison.json").read_text())
    assert cmp["variants"] == ["slow", "fast", "third"] and cmp["not_run"] == ["fast", "third"]
    assert list(cmp["summaries"]) == ["slow"]


def test_a_campaign_report_groups_its_runs_by_grid_point_in_one_pass():
    """sweep.md's per-point tables and the figures against the axis take each grid point's runs
    from one pass over the run table (sil.campaign.report._rows_by_point): the same rows, in run
    order, as filtering the whole table once per point and variant (which took runs x points:
    11.6 s against 1.5 s for the table of 20 000 runs at 2 000 points)."""
    import random

    from sil.campaign import report

    rnd = random.Random(7)
    n = 500
    cols = {"variant": [rnd.choice(["pinv", "optimal", "minimax"]) for _ in range(n)],
            "axis.terrain.friction.mu_long": [rnd.choice([0.1, 0.2, 0.30000000000000004, 1, 1.0]) for _ in range(n)],
            "status": [rnd.choice(["ok", "diverged", "error", "lost", "interrupted"]) for _ in range(n)]}
    ax = cols["axis.terrain.friction.mu_long"]
    for results in (False, True):
        got = report._rows_by_point(cols, "terrain.friction.mu_long", results=results)
        want = {}
        for v in dict.fromkeys(cols["variant"]):
            for x in sorted(set(ax)):
                rows = [i for i in range(n) if cols["variant"][i] == v and ax[i] == x
                        and (not results or cols["status"][i] in report._RESULT)]
                if rows:
                    want[(v, x)] = rows
        assert got == want
        assert sum(map(len, got.values())) == (n if not results else sum(s in report._RESULT for s in cols["status"]))
