"""Thesis §4.5 case (OPID vs ORS, all Ch. 4 uncertainties) on the ideal plant, shortened.

The full case (115 s ≈ 1.2 km) is ``python tools/ch4_figure8.py``; here 35 s at a 5 ms step
(the 40 s results at 5 ms and 1 ms agree to 4 digits, see the tool's report).
"""

from __future__ import annotations

import importlib.util
import os

import numpy as np
import pytest

_spec = importlib.util.spec_from_file_location(
    "ch4_figure8", os.path.join(os.path.dirname(__file__), os.pardir, "tools", "ch4_figure8.py"))
ch4 = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(ch4)


@pytest.fixture(scope="module")
def runs():
    return {k: ch4.run_case(k, duration_s=35.0, dt_s=5e-3) for k in ("opid", "ors")}


def test_ors_error_is_at_most_a_fifth_of_opid(runs):
    """§4.5.1: switching reduces the error by about an order of magnitude (0.2 m → 0.02 m)."""
    assert runs["ors"]["max_err_after_m"] <= 0.2 * runs["opid"]["max_err_after_m"]
    assert runs["ors"]["rms_err_after_m"] <= 0.2 * runs["opid"]["rms_err_after_m"]


def test_errors_within_thesis_bounds(runs):
    """The thesis' maxima over 1.2 km (≈0.2 m OPID, ≈0.02 m ORS, §4.5.1) bound the first 35 s."""
    assert runs["opid"]["max_err_after_m"] <= 0.2
    assert runs["ors"]["max_err_after_m"] <= 0.02


def test_both_outputs_converge_near_tf(runs):
    """From 0.5 m the output error reaches and keeps 2 % of it at about tf = 10 s (Table 4.1):
    between 4 s and 12 s for both laws."""
    for k in ("opid", "ors"):
        assert 4.0 <= runs[k]["t_reach_s"] <= 12.0, (k, runs[k]["t_reach_s"])


def test_v_is_v_eq_plus_v_s_exactly(runs):
    for k in ("opid", "ors"):
        r = runs[k]
        np.testing.assert_array_equal(r["v"], r["v_eq"] + r["v_s"])
    assert np.all(runs["opid"]["v_s"] == 0.0)
    assert np.max(np.abs(runs["ors"]["v_s"])) > 0.0
