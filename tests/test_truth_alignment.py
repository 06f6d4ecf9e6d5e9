"""The SIL compares each estimate with the truth of the same state and torque (sil/run/loop.py)."""

from __future__ import annotations

import numpy as np

from rovertrac.params import builtin
from sil.run.loop import run
from sil.scenario import resolve
from sil.twin import Twin
from sil.twin.settings import TwinSettings

RAW = {"name": "align", "plant": "ideal", "rover": {"set": "thesis-ch5"},
       "trajectory": {"speed_segments": [{"kind": "sin2_speed", "duration_s": 6.0, "gain_mps_per_s": 0.2, "period_s": 3.0}],
                      "steer_segments": [{"kind": "trapezoid", "t_start_s": 2.0, "rise_s": 0.5, "hold_s": 1.0,
                                          "fall_s": 0.5, "angle_rad": 0.1}]},
       "controller": {"tracking": "pid", "distribution": "optimal", "inputs": 7},
       "sim": {"duration_s": 6.0, "dt_s": 0.002, "control_rate_hz": 100.0},
       "output": {"recording": False}}


def test_ideal_plant_estimates_equal_their_aligned_truth():
    """On the exact ideal plant the estimator reproduces the plant's multipliers when both use the
    same state and torque: against the first physics step of each hold the rel. RMSE is at
    rounding level, straight and turning; the previous-step pairing the loop used before was off
    by percent (issue 9). The hold mean differs by the state's motion over the 10 ms hold."""
    res = run(resolve(RAW), None, recording=False, progress=False)
    e = res.summary["estimation"]
    for k in ("longitudinal", "lateral"):
        assert e[k]["rel_rmse"] < 1e-9, (k, e[k])
    assert e["phases"]["turning"]["samples"] > 100 and e["phases"]["straight"]["samples"] > 100
    assert e["phases"]["turning"]["lateral"]["rel_rmse"] < 1e-9
    assert e["phases"]["straight"]["lateral"]["rel_rmse"] is None  # no lateral force: not applicable
    c = res.columns
    # the row's torque is the one the truth's first step used: re-pair with the previous row's truth
    lag = np.abs(c["ctrl.lambda_hat.long_FL"][1:-1] - c["truth.force.FL.long"][:-2])
    same = np.abs(c["ctrl.lambda_hat.long_FL"][3:-1] - c["truth.force.FL.long"][3:-1])
    assert same.max() < 1e-8 < lag.max()


def test_twin_hold_truth_c_and_python_agree():
    """hold_truth(n) on the C and the pure-Python twin: the first of the last n steps' forces and
    their mean, equal to 1e-6 N; the first step's force equals truth() read right after that step."""
    p = builtin("thesis-ch5")
    a = Twin(p, TwinSettings(truth_filter_s=0.02), backend="c")
    b = Twin(p, TwinSettings(truth_filter_s=0.02), backend="python")
    tau = np.full(6, 8.0)
    for tw in (a, b):
        for _ in range(50):
            tw.step(tau, np.zeros(2))
    first = []
    for tw in (a, b):
        tw.step(tau * 1.5, np.zeros(2))
        first.append(tw.truth().force_wheel.copy())
        for _ in range(4):
            tw.step(tau * 1.5, np.zeros(2))
    ha, hb = a.hold_truth(5), b.hold_truth(5)
    assert ha.extra["hold_complete"] and ha.extra["hold_steps"] == 5
    np.testing.assert_allclose(ha.force_wheel, hb.force_wheel, atol=1e-6)
    np.testing.assert_allclose(ha.force_wheel_filtered, hb.force_wheel_filtered, atol=1e-6)
    np.testing.assert_allclose(ha.force_wheel, first[0], atol=1e-9)
    np.testing.assert_allclose(hb.force_wheel, first[1], atol=1e-9)
