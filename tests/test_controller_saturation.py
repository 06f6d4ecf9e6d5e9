"""Wheel-motor saturation of the controller (ControllerConfig.wheel_torque_limit) and its anti-windup."""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac.controller import Controller, ControllerConfig
from rovertrac.params import builtin
from rovertrac.trajectory import build_trajectory, thesis_qhat0
from sil.plants.ideal import IdealPlant

P5 = builtin("thesis-ch5")


def _setup(limit, q_offset=(0.4, -0.3)):
    traj = build_trajectory(P5, [{"kind": "const_accel", "duration_s": 5.0, "accel_mps2": 0.2}], [],
                            t_end_s=5.0, qhat0=thesis_qhat0(P5), dt_s=0.01)
    q0 = thesis_qhat0(P5).copy()
    q0[:2] += q_offset  # a start error large enough for the PID to ask for large torques
    plant = IdealPlant(P5, dt=1e-3, n_inputs=7, qhat0=q0)
    ctrl = Controller(P5, ControllerConfig(tracking="pid", n_inputs=7, dt=0.01, wheel_torque_limit=limit), traj)
    return plant, ctrl


def test_no_limit_and_an_unreached_limit_give_identical_steps():
    """A limit above every torque asked for changes nothing (bit for bit), and nothing is saturated."""
    pa, ca = _setup(None)
    pb, cb = _setup(1e6)
    sa, sb = ca.initial_state(pa.sensors()), cb.initial_state(pb.sensors())
    for _ in range(20):
        sa, oa = ca.step(sa, pa.sensors())
        sb, ob = cb.step(sb, pb.sensors())
        np.testing.assert_array_equal(oa.tau_wheels, ob.tau_wheels)
        assert sa.law == sb.law and ob.record["saturated"] == 0.0
        for _ in range(10):
            pa.step(oa.tau_wheels, oa.tau_steer)
            pb.step(ob.tau_wheels, ob.tau_steer)


def test_saturation_clips_each_wheel_and_holds_the_integrals():
    """With a limit below the demand: |τ_wheel| <= limit, the demand is kept in the record, and the
    law's integrals are those of the previous step (conditional integration) exactly when clipping."""
    lim = 2.0
    plant, ctrl = _setup(lim)
    st = ctrl.initial_state(plant.sensors())
    n_sat = 0
    for _ in range(30):
        prev = st.law
        st, o = ctrl.step(st, plant.sensors())
        assert np.max(np.abs(o.tau_wheels)) <= lim
        demand = o.record["tau"]
        if o.record["saturated"]:
            n_sat += 1
            assert np.max(np.abs(demand[:6])) > lim
            assert st.law == prev
        else:
            assert st.law != prev
        for _ in range(10):
            plant.step(o.tau_wheels, o.tau_steer)
    assert n_sat > 0


def test_bad_limit_is_refused():
    with pytest.raises(ValueError, match="wheel_torque_limit"):
        ControllerConfig(wheel_torque_limit=0.0)
