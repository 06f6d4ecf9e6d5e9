#!/usr/bin/env python3
"""Benchmark of one controller step (rovertrac.controller.Controller.step).

``run(quick) -> {"controller_step_us": {name: {"median", "p99", "min", "n"}}, "state_kernel_us": {...}}``
[µs per call; each sample is the mean over a batch of calls, "min" the fastest batch], for

* ``pid_pinv``, ``ors_pinv_one_state``: 7 inputs (Remark 5.8), Ch. 5 parameters; this includes the
  traction hook (rovertrac.traction_hook, estimates of λ, n, h) that runs for every 7-input step;
* ``pid_pinv_8in``, ``ors_pinv_8in``: 8 inputs (Ch. 4, Table 4.1), no traction hook: the
  tracking core alone (Q1 state, output, law, linearisation, pseudo-inverse, record).

The 7-input steps run the C core of the controller (rovertrac.ccontrol) where it is available;
``*_python`` is the same step on the Python reference (``ControllerConfig.compiled=False``),
timed in the same run. ``controller_c_core`` says whether the core was used (``available``)
and, if not, why (``reason``).

``state_kernel_us`` is the state kernel alone (rovertrac.model.kinematics.StateKernel, the
terms fA, N̂, Ṅ̂ η, Mr, Cr η, F, ẏ, w that every step evaluates once) at the ``ors_pinv_one_state`` state.

The measurement and the controller state are taken from a short closed-loop run on the
ideal plant, so the step sees a realistic moving state. Pin to one core for comparable
numbers: ``taskset -c 0 python tools/bench_core.py``.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from rovertrac.controller import Controller, ControllerConfig  # noqa: E402
from rovertrac.params import builtin  # noqa: E402
from rovertrac.trajectory import build_trajectory, thesis_qhat0  # noqa: E402
from sil.plants.ideal import IdealPlant  # noqa: E402


def _setup(pname: str, kind: str, n_inputs: int, compiled: bool = True):
    p = builtin(pname)
    traj = build_trajectory(p, [{"kind": "const_accel", "duration_s": 20.0, "accel_mps2": 0.18}],
                            [{"kind": "trapezoid", "t_start_s": 1.0, "rise_s": 1.0, "hold_s": 1.0, "fall_s": 1.0,
                              "angle_rad": 0.05}], t_end_s=20.0, qhat0=thesis_qhat0(p))
    q0 = thesis_qhat0(p).copy()
    q0[1] += 0.3
    plant = IdealPlant(p, dt=5e-3, n_inputs=n_inputs, qhat0=q0)
    ctrl = Controller(p, ControllerConfig(tracking=kind, n_inputs=n_inputs, dt=5e-3, compiled=compiled), traj)
    st = ctrl.initial_state(plant.sensors())
    for _ in range(400):  # 2 s of closed loop
        st, out = ctrl.step(st, plant.sensors())
        plant.step(out.tau_wheels, out.tau_steer)
    return ctrl, st, plant.sensors()


def _time(ctrl, st, meas, n: int, reps: int) -> dict:
    step = ctrl.step
    for _ in range(min(n, 200)):
        step(st, meas)
    samples = []
    clock = time.perf_counter_ns
    for _ in range(reps):
        t0 = clock()
        for _ in range(n):
            step(st, meas)
        samples.append((clock() - t0) / n / 1e3)
    a = np.array(samples)
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "min": float(a.min()), "n": n * reps}


def _time_kernel(ctrl, meas, n: int, reps: int) -> dict:
    kern = ctrl._lin.kernel
    args = (float(meas.yaw), meas.steer_angle.item(0), meas.wheel_rate.item(0), meas.steer_rate.item(0))

    class _Call:  # the _time protocol: step(state, meas)
        @staticmethod
        def step(_st, _m):
            return kern(*args)
    return _time(_Call, None, None, n, reps)


def run(quick: bool = False) -> dict:
    n, reps = (50, 40) if quick else (100, 400)
    cases = {
        "pid_pinv": ("thesis-ch5", "pid", 7, True),
        "ors_pinv_one_state": ("thesis-ch5", "ors", 7, True),
        "pid_pinv_python": ("thesis-ch5", "pid", 7, False),
        "ors_pinv_python_one_state": ("thesis-ch5", "ors", 7, False),
        "pid_pinv_8in": ("thesis-ch4", "pid", 8, True),
        "ors_pinv_8in": ("thesis-ch4", "ors", 8, True),
    }
    res, kern, core = {}, None, None
    for name, (pname, kind, ni, compiled) in cases.items():
        ctrl, st, meas = _setup(pname, kind, ni, compiled)
        res[name] = _time(ctrl, st, meas, n, reps)
        if name == "ors_pinv_one_state":
            kern = _time_kernel(ctrl, meas, n, reps)
            core = {"available": ctrl.compiled, "reason": ctrl.compiled_reason}
    return {"controller_step_us": res, "state_kernel_us": kern, "controller_c_core": core}


if __name__ == "__main__":
    print(json.dumps(run(quick="--quick" in sys.argv), indent=2, sort_keys=True))
