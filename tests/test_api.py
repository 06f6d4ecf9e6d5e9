"""sil.api: the example of docs/python-api.md runs, and its two loops (api.run and the loop written
out on the plant contract with api.Log) give the same columns and metrics."""

from __future__ import annotations

import os
import re

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _example() -> str:
    with open(os.path.join(ROOT, "docs", "python-api.md"), encoding="utf-8") as fh:
        blocks = re.findall(r"```python\n(.*?)```", fh.read(), re.S)
    assert len(blocks) == 1
    return blocks[0]


@pytest.mark.slow
def test_python_api_example_runs_and_both_loops_agree(tmp_path, monkeypatch):
    os.symlink(os.path.join(ROOT, "scenarios"), tmp_path / "scenarios")
    monkeypatch.chdir(tmp_path)
    ns: dict = {"__name__": "docs_python_api"}
    exec(compile(_example(), "docs/python-api.md", "exec"), ns)
    res, summary = ns["result"], ns["summary"]
    assert res.status == "ok" and summary["status"] == "ok"
    for f in ("summary.json", "timeseries.parquet", "figures/tracking_error.png"):
        assert (tmp_path / "runs" / "api-example" / f).is_file(), f
    # same loop, same numbers: the written-out loop reproduces the CLI's (no noise, no delay here)
    for group in ("tracking", "traction", "estimation"):
        assert summary[group] == res.summary[group], group
    cols = ns["log"].columns()
    assert sorted(cols) == sorted(res.columns)
    for k, v in res.columns.items():
        if v.dtype != object:
            np.testing.assert_array_equal(cols[k], v, err_msg=k)
    # a real closed loop: the PD law tracks the 5 s straight to well under a centimetre
    assert 0 < summary["tracking"]["output_error_max_m"] < 0.01
    assert summary["sim"]["steps"] == ns["sc"].spec.sim.control_steps + 1


def test_api_surface_is_small_and_documented():
    from sil import api

    doc = open(os.path.join(ROOT, "docs", "python-api.md"), encoding="utf-8").read()
    for name in api.__all__:
        obj = getattr(api, name)
        assert obj.__doc__, name
        if name not in ("RunResult", "Scenario", "Plant"):
            assert f"`{name}" in doc, name
