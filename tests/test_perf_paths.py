"""The hot-path shortcuts give the results of the paths they replace, bit for bit.

* :meth:`rovertrac.linearize.FastLinearizer.from_state` on a kernel result equals
  :meth:`~rovertrac.linearize.FastLinearizer.raw` on random states;
* the estimator's own kinematics equal the state kernel's (rovertrac.model.kinematics);
* ``traction_step(..., kin=...)`` equals ``traction_step`` computing its own kinematics;
* a controller step that hands its kernel result to the traction hook equals the step whose
  hook computes its own (to rounding: Cr η row 1, see above).
"""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac.controller import Controller, ControllerConfig
from rovertrac.estimation import TractionEstimator
from rovertrac.linearize import FastLinearizer
from rovertrac.measurement import Measurement
from rovertrac.model.kinematics import StateKernel
from rovertrac.params import builtin
from rovertrac.traction_hook import TractionConfig, traction_initial_state, traction_step
from rovertrac.trajectory import build_trajectory, thesis_qhat0

P5 = builtin("thesis-ch5")


def _states(seed, n):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (rng.uniform(-np.pi, np.pi), rng.uniform(-0.6, 0.6), rng.uniform(-8, 8), rng.uniform(-1, 1),
               rng.uniform(-3, 3), rng.uniform(-3, 3))


@pytest.mark.parametrize("name", ["thesis-ch5", "thesis-ch4"])
@pytest.mark.parametrize("n_inputs", [7, 8])
def test_from_state_equals_raw(name, n_inputs):
    """The linearizer on a kernel result computed elsewhere (the controller's) equals its own."""
    p = builtin(name)
    lin, kern = FastLinearizer(p, n_inputs), StateKernel(p)
    for th, dp, e0, e1, u0, u1 in _states(n_inputs, 300):
        assert lin.raw(th, dp, e0, e1, u0, u1) == lin.from_state(kern(th, dp, e0, e1), u0, u1)


@pytest.mark.parametrize("allocator", ["pinv", "optimal", "minimax"])
def test_traction_step_with_given_kinematics(allocator):
    cfg = TractionConfig.from_params(P5, allocator=allocator, observer=True)
    rng = np.random.default_rng(3)
    for k in range(20):
        q = np.zeros(11)
        q[:3] = rng.uniform(-3, 3, 3)
        q[10] = 0.0 if k % 3 == 0 else rng.uniform(-0.5, 0.5)
        qd = np.zeros(11)
        qd[9], qd[10] = rng.uniform(0.5, 6.0), rng.uniform(-0.3, 0.3)
        m = Measurement.from_qhat(0.0, q, qd)
        tp = rng.uniform(-30, 30, 7)
        kin = cfg.estimator.kinematics(m.yaw, float(m.steer_angle[0]), float(m.wheel_rate[0]), float(m.steer_rate[0]))
        ts0 = traction_initial_state(P5, cfg)
        t1, r1, s1 = traction_step(P5, cfg, ts0, m, tp, 1e-3, e_dot=(0.1, -0.2), v=(0.3, 0.05))
        t2, r2, s2 = traction_step(P5, cfg, ts0, m, tp, 1e-3, e_dot=(0.1, -0.2), v=(0.3, 0.05), kin=kin)
        np.testing.assert_array_equal(t1, t2)
        for key in ("tau7", "lambda_hat", "n_hat", "ratios", "d_hat"):
            np.testing.assert_array_equal(r1[key], r2[key])
        assert s1 == s2


@pytest.mark.parametrize("distribution,observer", [("pinv", False), ("optimal", True)])
def test_controller_shared_kinematics_same_torques(distribution, observer):
    from sil.plants.ideal import IdealPlant

    t_end = 1.5
    traj = build_trajectory(P5, [{"kind": "const_accel", "duration_s": t_end, "accel_mps2": 0.3}],
                            [{"kind": "trapezoid", "t_start_s": 0.3, "rise_s": 0.2, "hold_s": 0.2, "fall_s": 0.2,
                              "angle_rad": 0.2}], t_end_s=t_end, qhat0=thesis_qhat0(P5), dt_s=0.01)
    # the Python step (compiled=False): the C core always shares (tests/test_ccontrol.py)
    cfg = ControllerConfig(tracking="ors", distribution=distribution, observer=observer, n_inputs=7, compiled=False)
    shared = Controller(P5, cfg, traj)
    twice = Controller(P5, cfg, traj)
    assert shared._share
    object.__setattr__(twice, "_share", False)  # the hook computes its own kinematics
    plant = IdealPlant(P5, dt=1e-3, n_inputs=7, qhat0=thesis_qhat0(P5).copy(), eta0=np.array([0.5, 0.0]))
    m = plant.sensors()
    sa, sb = shared.initial_state(m), twice.initial_state(m)
    for _ in range(800):
        m = plant.sensors()
        sa, oa = shared.step(sa, m)
        sb, ob = twice.step(sb, m)
        np.testing.assert_array_equal(oa.record["tau_par"], ob.record["tau_par"])
        np.testing.assert_allclose(oa.record["tau"], ob.record["tau"], rtol=1e-12, atol=1e-11)
        np.testing.assert_allclose(oa.tau_wheels, ob.tau_wheels, rtol=1e-12, atol=1e-11)
        plant.step(oa.tau_wheels, oa.tau_steer)
