"""Issue 9 acceptance on the shipped slope scenarios (shortened): the slope-aware estimates
meet the issue's limits against the aligned contact truth, the thesis-flat ones do not.

Full-length figures with their commands: docs/results.md (issue 9 section).
"""

from __future__ import annotations

import os

import pytest

pytest.importorskip("mujoco")

from sil.run.loop import run  # noqa: E402
from sil.scenario import load_scenario  # noqa: E402

pytestmark = pytest.mark.slow

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _est(name: str, variant: str, duration_s: float) -> dict:
    sc = load_scenario(os.path.join(ROOT, "scenarios", f"{name}.yaml"), variant=variant,
                       sets=[f"sim.duration_s={duration_s}"])
    res = run(sc, None, recording=False, progress=False)
    assert res.status == "ok", res.reason
    return res.summary["estimation"]


def test_incline_climb():
    """10° climb, rest then rising speed (20 s of the 40 s file): normal ≤ 2 %, longitudinal ≤ 5 %
    slope-aware; the flat estimates miss the slope's pull (longitudinal > 5 %) and ΣN = m gu."""
    a = _est("incline-climb", "attitude", 20.0)
    f = _est("incline-climb", "flat", 20.0)
    assert a["estimator"] == "attitude" and f["estimator"] == "thesis-flat"
    assert a["normal"]["rel_rmse"] <= 0.02 and a["longitudinal"]["rel_rmse"] <= 0.05
    assert f["longitudinal"]["rel_rmse"] > 0.05 and f["normal"]["rel_rmse"] > a["normal"]["rel_rmse"]
    assert a["phases"]["slip"]["samples"] == 0


def test_cross_slope():
    """10° cross-slope traverse (20 s): normal ≤ 3 % slope-aware; the flat estimates put no
    lateral force against the 238 N of lateral gravity (lateral rel. RMSE ≈ 1)."""
    a = _est("cross-slope", "attitude", 20.0)
    f = _est("cross-slope", "flat", 20.0)
    assert a["normal"]["rel_rmse"] <= 0.03 and a["lateral"]["rel_rmse"] <= 0.05
    assert f["normal"]["rel_rmse"] > 0.03 and f["lateral"]["rel_rmse"] > 0.9
