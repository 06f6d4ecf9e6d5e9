"""``controller.compiled`` of a scenario: the C core and the Python reference step give the
same run, bit for bit, and the manifest says which ran."""

from __future__ import annotations

import json
import os

import pyarrow.parquet as pq
import pytest

from rovertrac import ccontrol
from sil.run.loop import run
from sil.scenario import ScenarioError, load_scenario
from tests.ccontrol_helpers import assert_tables_bit_identical

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASE1 = os.path.join(ROOT, "scenarios", "thesis-ch5-case1.yaml")


@pytest.mark.parametrize("variant", ["pinv", "optimal"])
def test_compiled_false_runs_python_and_gives_the_same_bits(tmp_path, variant):
    if ccontrol.unavailable_reason() is not None:
        pytest.skip(f"no C core here: {ccontrol.unavailable_reason()}")
    out = {}
    for compiled in (True, False):
        sc = load_scenario(CASE1, variant=variant, sets=["sim.duration_s=3", f"controller.compiled={str(compiled).lower()}"])
        d = tmp_path / f"{variant}-{compiled}"
        res = run(sc, str(d), recording=False, progress=False)
        assert res.status == "ok", res.reason
        man = json.loads((d / "manifest.json").read_text())
        assert man["controller_core"]["compiled"] is compiled
        assert (man["controller_core"]["reason"] is None) is compiled
        out[compiled] = pq.read_table(d / "timeseries.parquet")
    a, b = out[True], out[False]
    assert a.column_names == b.column_names and a.num_rows == b.num_rows == 301
    assert_tables_bit_identical(a, b)


def test_compiled_must_be_a_boolean():
    with pytest.raises(ScenarioError, match="controller.compiled"):
        load_scenario(CASE1, sets=["controller.compiled=sometimes"])
