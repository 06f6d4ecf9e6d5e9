"""Disturbance observer (6.3)-(6.12): convergence to injected disturbances, SVD guard."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovertrac import observer as ob
from rovertrac.params import builtin
from rovertrac.traction_hook import TractionConfig, traction_initial_state, traction_step
from rovertrac.wheels import tau7_to_wheels

P5 = builtin("thesis-ch5")


def test_gain_is_the_printed_one():
    assert P5.control.Ko == 10.0  # §6.3: "Ko = 10 I2x2"


def test_observer_converges_on_a_perturbed_double_integrator():
    """ë = v + d (6.2) with a constant d and a PD law v: d̂ is within 5 % of d after 2 s,
    with the state passed in and returned (the old state is not modified)."""
    dt, Ko = 1e-3, P5.control.Ko
    d = np.array([0.3, -0.2])
    e, ed = np.array([0.1, -0.05]), np.zeros(2)
    st = ob.observer_initial_state()
    for k in range(2000):
        v = -4.0 * e - 4.0 * ed
        d_hat, _, st_new = ob.observer_step(st, ed, v, Ko, dt)
        assert st_new is not st and isinstance(st_new.e2_dot, tuple)  # immutable, new each step
        st = st_new
        # exact ZOH integration of ë = v + d over dt
        acc = v + d
        e = e + ed * dt + 0.5 * acc * dt * dt
        ed = ed + acc * dt
    assert np.all(np.abs(d_hat - d) <= 0.05 * np.abs(d))
    # and immediately after a start at rest the estimate is 0 (ė2 initialised so that ho = v)
    d0, _, _ = ob.observer_step(ob.observer_initial_state(), np.zeros(2), np.array([1.0, 2.0]), Ko, dt)
    np.testing.assert_allclose(d0, 0.0, atol=1e-15)


def _double_integrator(step, d, n=2000, dt=1e-3):
    e, ed = np.array([0.1, -0.05]), np.zeros(2)
    st = ob.observer_initial_state()
    hist = []
    for _ in range(n):
        v = -4.0 * e - 4.0 * ed
        d_hat, st = step(st, ed, v)
        hist.append(d_hat)
        acc = v + d  # exact ZOH integration of ë = v + d over dt
        e = e + ed * dt + 0.5 * acc * dt * dt
        ed = ed + acc * dt
    return np.array(hist)


def test_lagged_input_form_converges_and_is_exact_without_disturbance():
    Ko, dt = P5.control.Ko, 1e-3
    step = lambda st, ed, v: ob.observer_step_filtered(st, ed, v, Ko, dt)
    d = np.array([0.3, -0.2])
    h = _double_integrator(step, d)
    assert np.all(np.abs(h[-1] - d) <= 0.05 * np.abs(d))
    h0 = _double_integrator(step, np.zeros(2))
    assert np.max(np.abs(h0)) <= 1e-12  # exact on the nominal model (zero-order hold)


def test_thesis_form_lags_a_changing_input():
    """(6.5) literally: with d = 0 and a PD transient, d̂ = ho − v is off by ≈ v̇/Ko (the term
    Prop. 6.2 neglects); the lagged-input form is exact."""
    Ko, dt = P5.control.Ko, 1e-3
    lit = lambda st, ed, v: ob.observer_step(st, ed, v, Ko, dt)[::2]
    h = _double_integrator(lit, np.zeros(2))
    assert np.max(np.abs(h)) > 0.01  # v̇ ~ 0.4 m/s³ at the start / Ko = 10


def test_svd_guard():
    """Remark 6.2: below the singular-value floor ϖ̂ = 0; above it the pseudo-inverse (6.10)."""
    assert ob.disturbance_magnitude(np.zeros(2), np.array([1.0, 1.0]), 1e-5) == (0.0, True)
    Pd = np.array([3e-3, -4e-3])
    w, guard = ob.disturbance_magnitude(Pd, 70.0 * Pd, 1e-5)
    assert not guard and w == pytest.approx(70.0, rel=1e-12)


def _plant(p, delta0, rear_N, qhat0=None, eta0=(4.0, 0.0)):
    from sil.plants.ideal import IdealPlant, IdealUncertainty

    q0 = np.zeros(11) if qhat0 is None else np.array(qhat0, float)
    q0[10] = delta0 if qhat0 is None else q0[10]
    return IdealPlant(p, dt=1e-3, n_inputs=7, uncertainty=IdealUncertainty(rear_lateral=bool(rear_N)), qhat0=q0,
                      eta0=np.array(eta0, float))


def _run_plant(delta0: float, n_steps: int, rear_N: float, observer: bool = True):
    """Ideal plant with the rear lateral friction of (4.45) (magnitude ``rear_N``), the steering
    held near δ0 by a PD torque, a constant drive torque, pinv allocation; the traction stage
    (no e_dot/v passed) sees exactly the model data plus the injected force.
    Returns the parameters and a list of (measurement, record, true λ̂[1:] at that sample)."""
    p = P5.with_overrides({"uncertainty": {"rear_lateral_N": rear_N}})
    plant = _plant(p, delta0, rear_N)
    cfg = TractionConfig.from_params(p, allocator="pinv", observer=observer)
    ts = traction_initial_state(p, cfg)
    out = []
    for k in range(n_steps):
        m = plant.sensors()
        dp, ddp = float(m.steer_angle[0]), float(m.steer_rate[0])
        tau_par = np.array([4.0, 4.0, 4.0, 4.0, 4.0, 4.0, -20.0 * (dp - delta0) - 5.0 * ddp])
        tau7, rec, ts = traction_step(p, cfg, ts, m, tau_par, plant.dt)
        tw, tsp = tau7_to_wheels(tau7)
        plant.step(tw, np.array([tsp, 0.0]))
        out.append((m, rec))
    return p, plant, out


def _true_lambda(p, rear_N, m, tau7):
    """The plant's multipliers λ̂[1:] at the sampled state with τ7 held (a fresh plant there)."""
    clone = _plant(p, 0.0, rear_N, qhat0=m.qhat(), eta0=(m.wheel_rate[0], m.steer_rate[0]))
    tw, tsp = tau7_to_wheels(tau7)
    clone._tau8 = clone._tau8_from(tw, np.array([tsp, 0.0]))  # hold τ without stepping
    return clone.multipliers()[1:]


@pytest.mark.parametrize("delta0", [0.25, -0.3])
def test_observer_finds_the_rear_lateral_force_on_the_ideal_plant(delta0):
    """§6.3: a constant 70 N lateral friction on the rear wheels (direction Ĵd (4.45), force
    −ϖr sgn(θ̇) as the plant applies it): ϖ̂ is within 5 % after 2 s, and λ̂ corrected by
    (6.11) then matches the plant's constraint forces (the uncorrected one is off by the
    whole disturbance)."""
    p, plant, out = _run_plant(delta0, 2000, 70.0)
    m, rec = out[-1]
    varpi_true = -70.0 * math.copysign(1.0, float(m.yaw_rate))
    assert rec["pd_guard"] is False
    assert abs(rec["varpi_hat"] - varpi_true) <= 0.05 * 70.0
    lam_true = _true_lambda(p, 70.0, m, rec["tau7"])
    cfg0 = TractionConfig.from_params(p, allocator="pinv", observer=False)
    _, rec0, _ = traction_step(p, cfg0, traction_initial_state(p, cfg0), m, rec["tau_par7"], 1e-3)
    err_obs = np.max(np.abs(rec["lambda_hat"] - lam_true))
    err_no = np.max(np.abs(rec0["lambda_hat"] - lam_true))
    assert err_no > 10.0  # the lateral forces carry the unmodelled 70 N
    assert err_obs <= 0.05 * err_no


def test_output_form_needs_the_lagged_input():
    """On the output (ẏ, u) the literal d̂ = ho − u (6.5) is biased in a turn by the lag on ÿ;
    subtracting the lagged u removes it (rovertrac.observer.observer_step_filtered)."""
    p = P5.with_overrides({"uncertainty": {"rear_lateral_N": 70.0}})
    plant = _plant(p, 0.25, 70.0)
    cfg = TractionConfig.from_params(p, allocator="pinv", observer=False)
    est = cfg.estimator
    s_lit, s_lag = ob.observer_initial_state(), ob.observer_initial_state()
    for k in range(2000):
        m = plant.sensors()
        e0, e1 = float(m.wheel_rate[0]), float(m.steer_rate[0])
        tau = np.array([4.0, 4.0, 4.0, 4.0, 4.0, 4.0, -20.0 * (float(m.steer_angle[0]) - 0.25) - 5.0 * e1])
        s = est.kinematics(m.yaw, float(m.steer_angle[0]), e0, e1)
        mu = est.mu(s, tau)
        yd = np.array([s.F00 * e0 + s.F01 * e1, s.F10 * e0 + s.F11 * e1])
        u = np.array([s.w_x + s.F00 * mu[0] + s.F01 * mu[1], s.w_y + s.F10 * mu[0] + s.F11 * mu[1]])
        d_lit, _, s_lit = ob.observer_step(s_lit, yd, u, p.control.Ko, 1e-3)
        d_lag, s_lag = ob.observer_step_filtered(s_lag, yd, u, p.control.Ko, 1e-3)
        tw, tsp = tau7_to_wheels(tau)
        plant.step(tw, np.array([tsp, 0.0]))
    Pd = est.pd(s)
    w_lit, _ = ob.disturbance_magnitude(Pd, d_lit, 1e-5)
    w_lag, _ = ob.disturbance_magnitude(Pd, d_lag, 1e-5)
    assert abs(w_lag + 70.0) <= 0.05 * 70.0
    assert abs(w_lit + 70.0) > 0.2 * 70.0


def test_guard_on_a_straight_line():
    """δp = 0: Pd = 0 (the front and centre lateral constraints absorb a rear lateral force;
    the output cannot see it), the guard is active and ϖ̂ = 0 (Remark 6.2)."""
    _, _, out = _run_plant(0.0, 50, 70.0)
    assert all(r["pd_guard"] and r["varpi_hat"] == 0.0 for _, r in out)
