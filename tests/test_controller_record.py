"""The controller's Record layout (rovertrac.controller.RecordLayout) and its values agree.

The layout is declared once as (name, labels) pairs; the step's buffer must hold each entry
where the layout says, and each entry must be the quantity its name says, recomputed here
from the matrix reference (rovertrac.model.*, rovertrac.linearize.linearize).
"""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac.controller import Controller, ControllerConfig, record_layout
from rovertrac.linearize import linearize
from rovertrac.model import output as out
from rovertrac.model.tracking import q1_state_from_measurement
from rovertrac.params import builtin
from rovertrac.trajectory import build_trajectory, thesis_qhat0
from rovertrac.wheels import TAU7_OF_WHEEL, TAU8_OF_WHEEL
from sil.plants.ideal import IdealPlant


@pytest.mark.parametrize("n_inputs", [7, 8])
def test_layout_is_contiguous_and_names_its_columns(n_inputs):
    lay = record_layout(n_inputs)
    o = 0
    for name, labels in lay.fields:
        assert lay.slices[name] == slice(o, o + len(labels))
        o += len(labels)
    assert o == lay.size == len(lay.columns)
    assert len(set(lay.columns)) == len(lay.columns) and len(set(lay.names)) == len(lay.names)
    assert lay.slices["tau"].stop - lay.slices["tau"].start == n_inputs
    assert "q.psi_s" in lay.columns and "tau_wheels.RR" in lay.columns


@pytest.mark.parametrize("n_inputs,pname,distribution,observer,limit",
                         [(8, "thesis-ch4", "pinv", False, None), (7, "thesis-ch5", "optimal", True, None),
                          (7, "thesis-ch5", "pinv", False, 2.0)])
def test_record_entries_are_what_their_names_say(n_inputs, pname, distribution, observer, limit):
    p = builtin(pname)
    t_end = 1.0
    traj = build_trajectory(p, [{"kind": "const_accel", "duration_s": t_end, "accel_mps2": 0.3}],
                            [{"kind": "trapezoid", "t_start_s": 0.2, "rise_s": 0.2, "hold_s": 0.2, "fall_s": 0.2,
                              "angle_rad": 0.2}], t_end_s=t_end, qhat0=thesis_qhat0(p), dt_s=0.01)
    cfg = ControllerConfig(tracking="ors", distribution=distribution, observer=observer, n_inputs=n_inputs,
                           wheel_torque_limit=limit)
    ctrl = Controller(p, cfg, traj)
    lay = ctrl.record_layout
    plant = IdealPlant(p, dt=1e-3, n_inputs=n_inputs, qhat0=thesis_qhat0(p).copy(), eta0=np.array([0.8, 0.05]))
    st = ctrl.initial_state(plant.sensors())
    wheel_of = TAU8_OF_WHEEL if n_inputs == 8 else TAU7_OF_WHEEL
    saturated = 0
    for _ in range(60):
        m = plant.sensors()
        st, o = ctrl.step(st, m)
        r = o.record
        base = r["q"].base
        assert base is not None and base.size == lay.size and not base.flags.writeable
        for name in lay.names:  # each entry is the view the layout declares
            assert r[name].base is base
            np.testing.assert_array_equal(r[name], base[lay.slices[name]])
        # the values, from the reference
        q, eta = q1_state_from_measurement(p, m)
        np.testing.assert_allclose(r["q"], q, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(r["eta"], eta)
        np.testing.assert_allclose(r["y"], out.look_ahead(p, q), atol=1e-12)
        np.testing.assert_allclose(r["y_dot"], out.decoupling_matrix(p, q) @ eta, atol=1e-12)
        yd, ydd, yddd = traj.sample(m.t)
        np.testing.assert_allclose(np.concatenate([r["y_d"], r["yd_dot"], r["yd_ddot"]]),
                                   np.concatenate([yd, ydd, yddd]), atol=1e-12)
        np.testing.assert_allclose(r["e"], r["y"] - r["y_d"], atol=1e-15)
        np.testing.assert_allclose(r["e_dot"], r["y_dot"] - r["yd_dot"], atol=1e-15)
        np.testing.assert_array_equal(r["v"], r["v_eq"] + r["v_s"])
        np.testing.assert_allclose(r["u"], r["yd_ddot"] + r["v"], atol=1e-15)
        lt = linearize(p, q, eta, r["u"], n_inputs)
        np.testing.assert_allclose(r["w"], lt.w, rtol=1e-10, atol=1e-10)
        np.testing.assert_allclose(r["mu"], lt.mu, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(r["u_f"], lt.u_f, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(r["tau_par"], lt.tau_par, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(r["tau"], r["tau_par"] + r["tau_null"], atol=1e-12)
        demand = r["tau"][list(wheel_of)]
        lim = np.inf if limit is None else limit
        np.testing.assert_array_equal(r["tau_wheels"], np.clip(demand, -lim, lim))
        saturated += int(r["saturated"])
        steer = [r["tau"][7], r["tau"][1]] if n_inputs == 8 else [r["tau"][6], 0.0]
        np.testing.assert_array_equal(r["tau_steer"], steer)
        assert o.tau_wheels is r["tau_wheels"] and o.tau_steer is r["tau_steer"]
        plant.step(o.tau_wheels, o.tau_steer)
    if limit is not None:
        assert saturated > 0  # the clip branch was exercised
