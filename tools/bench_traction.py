#!/usr/bin/env python3
"""Benchmark of the traction stage (thesis Ch. 5-6) inside the full controller step.

``run(quick)`` returns::

    {"controller_step_us": {"ors_optimal": {"median", "p99"}, "ors_optimal_observer": {...},
                            "ors_ratio_nlp": {...}, "ors_minimax": {...}, "ors_pinv": {...},
                            "ors_optimal_observer_matrix": {...}, "ors_pinv_python": {...},
                            "ors_optimal_python": {...}, "ors_optimal_observer_python": {...},
                            "ors_optimal_fused": {...} (controller.estimator "fused", C core)},
     "traction_step_us": {... the traction hook alone, same keys but *_python ...},
     "allocator_cost_ratio": {"ratio_nlp_over_optimal": median time ratio, "minimax_over_optimal": ...,
                              "structured_over_matrix": ors_optimal_observer / ..._matrix,
                              "compiled_over_python": ors_optimal_observer / ..._python,
                              "fused_over_observer": ors_optimal_fused / ors_optimal_observer},
     "controller_c_core": {"available": bool, "reason": why not or None},
     "peak_utilisation": {allocator: {"mean", "max"} over the run of max_i |λ_i|/(μ_i n'_i)},
     "calibration_matvec_us": median time of one (8x5)@(5,) numpy product on this machine}

The measurements are a fixed sequence recorded once from the ideal plant following a Ch. 5
shaped trajectory (straight acceleration, then a steering command), so that every allocator
times the same states (straight and curve modes). Each timed call is one
``rovertrac.controller.Controller.step`` (ORS tracking + τ∥ + traction hook). The sequence is
run several times from the same initial state (deterministic, identical work); ``median`` and
``p99`` are over the per-sample minimum across passes, which removes time stolen by other
processes; the first pass alone is reported as ``*_single_pass``. ``*_matrix`` is the same
step with ``TractionConfig.structured=False`` (the thesis optimum on the matrix problem of
rovertrac.distribution instead of rovertrac.distribution_fast; same torques to rounding),
timed in the same run so that the ratio survives the machine's speed swings. The steps run
the controller's C core (rovertrac.ccontrol) where it applies (pinv and optimal, structured);
``*_python`` is the same step on the Python reference (``ControllerConfig.compiled=False``),
and ``controller_c_core`` says whether the core was used. Pin to one core:
``taskset -c 0 python tools/bench_traction.py``.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

# this checkout, or the one tools/bench_ratios.py --tree measures
sys.path.insert(0, os.environ.get("ROVERTRAC_BENCH_TREE") or os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rovertrac.controller import Controller, ControllerConfig  # noqa: E402
from rovertrac.params import builtin  # noqa: E402
from rovertrac.traction_hook import TractionConfig, traction_initial_state, traction_step  # noqa: E402
from rovertrac.trajectory import build_trajectory, thesis_qhat0  # noqa: E402


def _record_measurements(p, traj, n):
    from sil.plants.ideal import IdealPlant

    q0 = thesis_qhat0(p).copy()
    plant = IdealPlant(p, dt=1e-3, n_inputs=7, qhat0=q0, eta0=np.array([0.5, 0.0]))
    ctrl = Controller(p, ControllerConfig(tracking="ors", distribution="pinv", n_inputs=7), traj)
    st = ctrl.initial_state(plant.sensors())
    meas, taus = [], []
    for _ in range(n):
        m = plant.sensors()
        st, o = ctrl.step(st, m)
        meas.append(m)
        taus.append(np.array(o.record["tau_par"]))
        plant.step(o.tau_wheels, o.tau_steer)
    return meas, taus


def _stats(runs):
    """median/p99 of the per-sample minimum over repeated passes (the main figures), and of the
    first pass alone (``*_single_pass``, includes contention by other processes) [µs]."""
    a = np.min(np.asarray(runs), axis=0) * 1e6
    b = np.asarray(runs[0]) * 1e6
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "median_single_pass": float(np.median(b)), "p99_single_pass": float(np.percentile(b, 99))}


def recorded_sequence(n: int):
    """(parameters, trajectory, measurements, τ∥) of the fixed ``n``-step sequence every variant
    times (the module docstring)."""
    p = builtin("thesis-ch5")
    t_end = n * 1e-3 + 1.0
    traj = build_trajectory(p, [{"kind": "const_accel", "duration_s": t_end, "accel_mps2": 0.3}],
                            [{"kind": "trapezoid", "t_start_s": 0.4 * n * 1e-3, "rise_s": 0.2, "hold_s": 0.3,
                              "fall_s": 0.2, "angle_rad": 0.2}], t_end_s=t_end, qhat0=thesis_qhat0(p), dt_s=0.01)
    meas, taus = _record_measurements(p, traj, n)
    return p, traj, meas, taus


def run(quick: bool = False) -> dict:
    n = 400 if quick else 3000
    p, traj, meas, taus = recorded_sequence(n)
    variants = {  # (allocator, observer, structured, compiled)
        "ors_pinv": ("pinv", False, True, True),
        "ors_optimal": ("optimal", False, True, True),
        "ors_optimal_observer": ("optimal", True, True, True),
        "ors_pinv_python": ("pinv", False, True, False),
        "ors_optimal_python": ("optimal", False, True, False),
        "ors_optimal_observer_python": ("optimal", True, True, False),
        "ors_optimal_observer_matrix": ("optimal", True, False, True),
        "ors_ratio_nlp": ("ratio-nlp", False, True, True),
        "ors_minimax": ("minimax", False, True, True),
        # the wheel-level fused estimator (rovertrac.force_sensing) on the C core (sensor_estimates of _ccontrol.c)
        "ors_optimal_fused": ("optimal", False, True, True, "fused"),
    }
    slow = {"ors_ratio_nlp", "ors_minimax"}
    reps_fast = 3 if quick else 5
    reps_slow = 1 if quick else 2  # the NLP/LP variants take milliseconds per step
    ctrl_us, hook_us, peaks, core = {}, {}, {}, None
    for name, (alloc, obs, structured, compiled, *est) in variants.items():
        est = est[0] if est else "attitude"
        reps = reps_slow if name in slow else reps_fast
        ctrl = Controller(p, ControllerConfig(tracking="ors", distribution=alloc, observer=obs, n_inputs=7,
                                              traction_options={"structured": structured}, compiled=compiled,
                                              estimator=est), traj)
        if name == "ors_optimal_observer":
            core = {"available": ctrl.compiled, "reason": ctrl.compiled_reason}
        runs, pk = [], []
        for r in range(reps):  # identical deterministic passes; per-sample minimum removes CPU contention
            st = ctrl.initial_state(meas[0])
            ts = []
            for k in range(n):
                t0 = time.perf_counter()
                st, o = ctrl.step(st, meas[k])
                ts.append(time.perf_counter() - t0)
                if r == 0:
                    pk.append(o.record["traction"]["peak_ratio"])
            runs.append(ts)
        ctrl_us[name] = _stats(runs)
        if not compiled:  # the traction hook alone is the same code on both paths
            continue
        if structured and est == "attitude":
            peaks[alloc + ("+observer" if obs else "")] = {"mean": float(np.mean(pk)), "max": float(np.max(pk))}
        cfg = TractionConfig.from_params(p, allocator=alloc, observer=obs, structured=structured, estimator_form=est)
        runs = []
        for r in range(reps):
            tst = traction_initial_state(p, cfg)
            ts = []
            for k in range(n):
                t0 = time.perf_counter()
                _, _, tst = traction_step(p, cfg, tst, meas[k], taus[k], 1e-3)
                ts.append(time.perf_counter() - t0)
            runs.append(ts)
        hook_us[name] = _stats(runs)
    a, b = np.ones((8, 5)), np.ones(5)
    cal = []
    for _ in range(2000):
        t0 = time.perf_counter()
        a @ b
        cal.append(time.perf_counter() - t0)
    return {
        "controller_step_us": ctrl_us,
        "traction_step_us": hook_us,
        "allocator_cost_ratio": {
            "ratio_nlp_over_optimal": ctrl_us["ors_ratio_nlp"]["median"] / ctrl_us["ors_optimal"]["median"],
            "minimax_over_optimal": ctrl_us["ors_minimax"]["median"] / ctrl_us["ors_optimal"]["median"],
            "structured_over_matrix": (ctrl_us["ors_optimal_observer"]["median"]
                                       / ctrl_us["ors_optimal_observer_matrix"]["median"]),
            "compiled_over_python": (ctrl_us["ors_optimal_observer"]["median"]
                                     / ctrl_us["ors_optimal_observer_python"]["median"]),
            # the cost aim: <= 1.5
            "fused_over_observer": ctrl_us["ors_optimal_fused"]["median"] / ctrl_us["ors_optimal_observer"]["median"],
        },
        "controller_c_core": core,
        "peak_utilisation": peaks,
        "calibration_matvec_us": float(np.median(cal) * 1e6),
    }


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=2, sort_keys=True))
