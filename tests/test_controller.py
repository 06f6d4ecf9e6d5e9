"""Controller step: the record adds up, fast = reference, end-to-end ÿ = u, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rovertrac.controller import Controller, ControllerConfig, ControllerState
from rovertrac.model import output as out
from rovertrac.model.tracking import q1_state_from_measurement
from rovertrac.params import builtin
from rovertrac.trajectory import build_trajectory, thesis_qhat0
from sil.plants.ideal import IdealPlant

P4 = builtin("thesis-ch4")
P5 = builtin("thesis-ch5")


def _traj(p, t_end=20.0):
    return build_trajectory(p, [{"kind": "const_accel", "duration_s": t_end, "accel_mps2": 0.2}],
                            [{"kind": "trapezoid", "t_start_s": 2.0, "rise_s": 1.0, "hold_s": 1.0, "fall_s": 1.0,
                              "angle_rad": 0.1}], t_end_s=t_end, qhat0=thesis_qhat0(p), dt_s=0.01)


def _plant(p, n_inputs, seed=0):
    rng = np.random.default_rng(seed)
    q0 = thesis_qhat0(p).copy()
    q0[:2] += rng.uniform(-0.3, 0.3, 2)
    q0[10] = rng.uniform(-0.2, 0.2)
    return IdealPlant(p, dt=1e-3, n_inputs=n_inputs, qhat0=q0, eta0=rng.uniform(0.5, 3.0, 2) * [1, 0.1])


@pytest.mark.parametrize("n_inputs,p", [(8, P4), (7, P5)], ids=["ch4-8", "ch5-7"])
@pytest.mark.parametrize("kind", ["pid", "opid", "ors"])
def test_record_adds_up_and_end_to_end_ydd_equals_u(n_inputs, p, kind):
    """Applying out.tau_* to the nominal plant gives ÿ = F η̇ + w = u (3.24) to 1e-9: checks the
    whole chain including the wheel-order maps, and v = v_eq + v_s, u = ÿ_d + v, τ = τ∥ + Wτa."""
    traj = _traj(p)
    ctrl = Controller(p, ControllerConfig(tracking=kind, n_inputs=n_inputs), traj)
    plant = _plant(p, n_inputs)
    st = ctrl.initial_state(plant.sensors())
    for k in range(30):
        meas = plant.sensors()
        st, o = ctrl.step(st, meas)
        r = o.record
        np.testing.assert_array_equal(r["v"], r["v_eq"] + r["v_s"])  # (4.14), exactly
        np.testing.assert_allclose(r["u"], r["yd_ddot"] + r["v"], rtol=0, atol=1e-15)
        np.testing.assert_allclose(r["tau"], r["tau_par"] + r["tau_null"], rtol=0, atol=1e-12)
        np.testing.assert_allclose(r["e"], r["y"] - r["y_d"], atol=1e-15)
        if kind != "ors":
            assert np.all(r["v_s"] == 0.0)
        plant.step(o.tau_wheels, o.tau_steer)
        # ÿ at the start of the step under the held torque
        _, eta_dot, *_ = plant._accel(meas.t, meas.qhat(), meas.qhat_dot()[[9, 10]], plant._tau8)
        q, eta = q1_state_from_measurement(p, meas)
        ydd = out.decoupling_matrix(p, q) @ eta_dot + out.drift_w(p, q, eta)
        np.testing.assert_allclose(ydd, r["u"], atol=1e-9)
    if n_inputs == 7:
        assert o.tau_steer[1] == 0.0
        np.testing.assert_allclose(r["tau_null"], 0.0, atol=1e-9)  # pinv: no null-space torque


@pytest.mark.parametrize("n_inputs,p", [(8, P4), (7, P5)])
def test_fast_path_equals_matrix_reference(n_inputs, p):
    traj = _traj(p)
    plant = _plant(p, n_inputs, seed=3)
    for _ in range(50):
        plant.step(np.full(6, 5.0), [1.0, 0.5])
    meas = plant.sensors()
    outs = []
    for fast in (True, False):
        ctrl = Controller(p, ControllerConfig(tracking="ors", n_inputs=n_inputs, fast=fast), traj)
        st = ctrl.initial_state(meas)
        st = dataclasses.replace(st, law=dataclasses.replace(st.law, int_e=(0.01, -0.02), int2_e=(0.003, 0.001)))
        outs.append(ctrl.step(st, meas)[1])
    a, b = outs
    np.testing.assert_allclose(a.tau_wheels, b.tau_wheels, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(a.tau_steer, b.tau_steer, rtol=1e-10, atol=1e-10)
    for key in ("mu", "u_f", "w", "u"):
        np.testing.assert_allclose(a.record[key], b.record[key], rtol=1e-10, atol=1e-10)
    q, eta = q1_state_from_measurement(p, meas)
    np.testing.assert_allclose(a.record["y"], out.look_ahead(p, q), atol=1e-12)  # inline (3.46) = model
    np.testing.assert_allclose(a.record["y_dot"], out.decoupling_matrix(p, q) @ eta, atol=1e-12)
    np.testing.assert_allclose(a.record["q"], q, atol=1e-12)


def _first_output(p, kind: str, n_inputs: int):
    """The output of a controller's first step on a fresh plant."""
    ctrl = Controller(p, ControllerConfig(tracking=kind, n_inputs=n_inputs), _traj(p))
    plant = _plant(p, n_inputs)
    return ctrl.step(ctrl.initial_state(plant.sensors()), plant.sensors())[1]


def test_wheel_order_of_the_output():
    o = _first_output(P4, "pid", 8)
    tau8 = o.record["tau"]  # [τs τδs τ1 τ2 τ3 τ4 τp τδp]
    np.testing.assert_array_equal(o.tau_wheels, tau8[[6, 0, 2, 3, 4, 5]])  # FL FR CL CR RL RR
    np.testing.assert_array_equal(o.tau_steer, tau8[[7, 1]])  # FL, FR
    with pytest.raises(ValueError):
        o.record["tau"][0] = 1.0  # read-only views


def test_ors_starts_on_the_manifold_and_is_deterministic():
    p = P4
    traj = _traj(p)

    def run():
        ctrl = Controller(p, ControllerConfig(tracking="ors", n_inputs=8), traj)
        plant = _plant(p, 8, seed=9)
        st = ctrl.initial_state(plant.sensors())
        m = plant.sensors()
        r0 = ctrl.step(st, m)[1].record
        s0 = ctrl.law.sliding_variable(st.law, r0["e"], r0["e_dot"])
        taus = []
        for _ in range(40):
            st, o = ctrl.step(st, plant.sensors())
            plant.step(o.tau_wheels, o.tau_steer)
            taus.append(o.tau_wheels)
        return s0, np.array(taus), st

    s0, t1, st = run()
    np.testing.assert_allclose(s0, 0.0, atol=1e-12)  # Remark 4.4
    _, t2, _ = run()
    np.testing.assert_array_equal(t1, t2)
    assert isinstance(st, ControllerState) and st.k == 40
    with pytest.raises(dataclasses.FrozenInstanceError):
        st.k = 0


def test_traction_hook_is_called_for_seven_inputs():
    o = _first_output(P5, "pid", 7)
    assert "traction" in o.record and "lambda_hat" in o.record["traction"]
    assert "traction" not in _first_output(P4, "pid", 8).record


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="tracking"):
        ControllerConfig(tracking="lqr")
    with pytest.raises(ValueError, match="n_inputs"):
        ControllerConfig(n_inputs=6)
    with pytest.raises(ValueError, match="dt"):
        ControllerConfig(dt=0.0)
    with pytest.raises(ValueError, match="n_inputs=8"):
        ControllerConfig(n_inputs=8, distribution="optimal")
    with pytest.raises(ValueError, match="theta_source"):
        ControllerConfig(theta_source="gps")


@pytest.mark.parametrize("dist", ["pinv", "optimal", "minimax"])
def test_estimator_option_attitude_vs_thesis_flat(dist):
    """controller.estimator: on level ground (roll_pitch = 0, zcm = 0) "attitude" and
    "thesis-flat" give the same torques and estimates bit for bit; nose up 10° the attitude
    form's normal estimates sum to m gu cos 10°, and at the same torque its λ̂_long are larger:
    the slope holds the rover back, the wheels spin up less, and less of each torque goes into
    the wheel's own inertia (λ = (τ − Jwy ψ̈)/Rw): more than 0 and far less than the 238 N pull."""
    import math

    p = P5
    plant = _plant(p, 7)
    m0 = plant.sensors()
    outs = {}
    for est in ("attitude", "thesis-flat"):
        ctrl = Controller(p, ControllerConfig(tracking="pid", n_inputs=7, distribution=dist, estimator=est), _traj(p))
        st = ctrl.initial_state(m0)
        outs[est] = [ctrl.step(st, m)[1] for m in (m0, dataclasses.replace(m0, roll_pitch=(0.0, -math.radians(10))))]
    a, f = outs["attitude"], outs["thesis-flat"]
    np.testing.assert_array_equal(a[0].tau_wheels, f[0].tau_wheels)
    np.testing.assert_array_equal(a[0].record["traction"]["lambda_hat"], f[0].record["traction"]["lambda_hat"])
    np.testing.assert_array_equal(f[1].record["traction"]["n_hat"], f[0].record["traction"]["n_hat"])  # flat ignores the tilt
    W = (p.inertia.mr + 6 * p.inertia.mw) * p.inertia.gu
    assert a[1].record["traction"]["n_hat"].sum() == pytest.approx(W * math.cos(math.radians(10)), rel=1e-12)
    if dist == "pinv":  # same torque: the ground must also hold the slope's pull (up to the wheels' spin-up)
        tr = a[1].record["traction"]
        d = tr["lambda_hat"][2:].sum() - f[1].record["traction"]["lambda_hat"][2:].sum()
        assert 5.0 < d < 0.25 * W * math.sin(math.radians(10))
    with pytest.raises(ValueError, match="estimator"):
        ControllerConfig(estimator="flat")
