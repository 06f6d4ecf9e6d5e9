"""Structural analysis (§3.4): closure rank, observability (Prop. 3.6), zero dynamics (3.56)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovertrac.analysis import (
    closure_rank,
    holonomic_covectors,
    nhat_from_constraints,
    observability_codistribution,
    simulate_zero_dynamics,
    straight_line_zero_dynamics_eigenvalues,
    summary,
    unobservable_directions_thesis,
    zero_dynamics_jacobian,
    zero_dynamics_rhs,
)
from rovertrac.model.full import ackermann, constraint_matrix
from rovertrac.model.output import look_ahead
from rovertrac.model.tracking import inclusion, null_basis, null_basis_hat, q1_dynamics
from rovertrac.params import builtin

P4 = builtin("thesis-ch4")
P5 = builtin("thesis-ch5")


def _random_qhat(rng, p, on_manifold=True):
    q = rng.uniform(-3.0, 3.0, size=11)
    q[10] = rng.uniform(-0.6, 0.6)
    if on_manifold:
        q[4] = ackermann(p, q[10])[0]
    return q


def _random_q(rng):
    q = rng.uniform(-3.0, 3.0, size=7)
    q[6] = rng.uniform(-0.6, 0.6)
    return q


# ---- closure --------------------------------------------------------------------------------


def test_nhat_spans_the_kernel_and_equals_3_36_on_Q1():
    rng = np.random.default_rng(0)
    for _ in range(10):
        q = _random_q(rng)
        qh = inclusion(P5, q)
        N = nhat_from_constraints(P5, qh)
        np.testing.assert_allclose(constraint_matrix(P5, qh) @ N, 0.0, atol=1e-13)
        np.testing.assert_allclose(N, null_basis_hat(P5, q), atol=1e-12)  # (3.36) = J N (3.45)


@pytest.mark.parametrize("p", [P4, P5], ids=["ch4", "ch5"])
def test_closure_rank_is_7_at_random_states(p):
    rng = np.random.default_rng(42)
    states = [_random_qhat(rng, p) for _ in range(2)] + [_random_qhat(rng, p, on_manifold=False)]
    q0 = _random_qhat(rng, p)
    q0[10] = q0[4] = 0.0  # straight steering: one more bracket level is needed
    states.append(q0)
    for qh in states:
        r = closure_rank(p, qh)
        assert r.rank == 7, (r.rank_by_depth, r.singular_values)
        s = r.singular_values
        assert s[6] > 1e-4 * s[0] and s[7] < 1e-8 * s[0]  # a clear gap around the tolerance
        # the annihilator is exactly the span of the 4 holonomic constraints (3.34), (3.37)-(3.41)
        W = holonomic_covectors(p, qh)
        np.testing.assert_allclose(W @ r.basis, 0.0, atol=1e-8)
        assert np.linalg.matrix_rank(W) == 4
    # 9 constraints − (11 − 7) holonomic ones = 5 completely nonholonomic (§3.4)
    assert constraint_matrix(p, states[0]).shape[0] - (11 - 7) == 5


def test_first_bracket_adds_one_direction():
    # depth 0 is D = im N̂ itself (rank 2); [X1, X2] is transverse to it (rank 3)
    r = closure_rank(P5, _random_qhat(np.random.default_rng(1), P5), max_depth=1)
    assert r.rank_by_depth == (2, 3)


# ---- observability ---------------------------------------------------------------------------


def test_psi_sum_psi_p_psi_s_are_unobservable_and_the_rest_observable():
    rng = np.random.default_rng(7)
    S = unobservable_directions_thesis()
    for _ in range(4):
        q = _random_q(rng)
        eta = np.array([rng.uniform(1.0, 20.0), rng.uniform(-0.5, 0.5)])
        for include_inputs in (True, False):
            o = observability_codistribution(P4, q, eta, include_inputs=include_inputs)
            assert o.rank == 6  # maximum dimension of S0 (Prop. 3.6)
            assert o.annihilates(S)
            # the kernel is exactly the thesis' S0⊥ (3.52): 9 − 6 = 3 directions
            assert o.kernel.shape[1] == 3
            P = S @ np.linalg.pinv(S)
            np.testing.assert_allclose(P @ o.kernel, o.kernel, atol=1e-6)


def test_at_rest_the_drift_codistribution_has_dimension_4():
    # Prop. 3.6: "when the system is stationary the dimension of S0 is 4" (drift Lie derivatives)
    rng = np.random.default_rng(8)
    q = _random_q(rng)
    o = observability_codistribution(P4, q, np.zeros(2), include_inputs=False)
    assert o.rank == 4
    assert o.annihilates(unobservable_directions_thesis())
    # with the input fields' Lie derivatives (L_g L_f y = F Mr⁻¹ Br) θ and δp are seen at rest too
    assert observability_codistribution(P4, q, np.zeros(2), include_inputs=True).rank == 6


def _simulate_q1(p, q0, eta0, tau_of_t, t_end, dt=0.01):
    """RK4 of q̇ = N η, Mr η̇ + Cr η = Br τ (3.8) with Ch. 4's 8 inputs; returns the output history."""

    def f(q, eta, t):
        d = q1_dynamics(p, q, eta, 8)
        return null_basis(p, q) @ eta, np.linalg.solve(d.Mr, d.Br @ tau_of_t(t) - d.Cr_eta)

    q, eta = np.array(q0, float), np.array(eta0, float)
    ys = [look_ahead(p, q)]
    for k in range(int(round(t_end / dt))):
        t = k * dt
        a1, b1 = f(q, eta, t)
        a2, b2 = f(q + dt / 2 * a1, eta + dt / 2 * b1, t + dt / 2)
        a3, b3 = f(q + dt / 2 * a2, eta + dt / 2 * b2, t + dt / 2)
        a4, b4 = f(q + dt * a3, eta + dt * b3, t + dt)
        q = q + dt / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        eta = eta + dt / 6 * (b1 + 2 * b2 + 2 * b3 + b4)
        ys.append(look_ahead(p, q))
    return np.array(ys)


def test_unobservable_states_are_indistinguishable_by_simulation():
    # indistinguishability, the definition: shifting x0 along S0⊥ leaves the output history
    # unchanged for the same input; shifting an observable coordinate (δp) does not
    q0 = np.array([0.3, -0.2, 1.0, -2.0, 2.5, 0.7, 0.15])
    eta0 = np.array([3.0, 0.05])

    def tau(t):
        return np.array([2.0, 0.5 * math.sin(t), 3.0, 1.0, -1.0, 2.0, 1.5, -0.3 * math.cos(2 * t)])

    y_ref = _simulate_q1(P4, q0, eta0, tau, 2.0)
    S = unobservable_directions_thesis()
    for j in range(3):
        dq = 0.4 * S[:7, j]
        y = _simulate_q1(P4, q0 + dq, eta0, tau, 2.0)
        np.testing.assert_allclose(y, y_ref, atol=1e-9)
    dq = np.zeros(7)
    dq[6] = 0.05
    y_obs = _simulate_q1(P4, q0 + dq, eta0, tau, 2.0)
    assert np.abs(y_obs - y_ref).max() > 1e-3


# ---- zero dynamics ---------------------------------------------------------------------------


@pytest.mark.parametrize("p", [P4, P5], ids=["ch4", "ch5"])
def test_zero_dynamics_stable_forward_unstable_backward(p):
    for heading in (0.0, 1.1, -2.5):
        for v in (0.5, 2.0, 10.0):
            fwd = straight_line_zero_dynamics_eigenvalues(p, v, heading)
            bwd = straight_line_zero_dynamics_eigenvalues(p, -v, heading)
            assert np.all(fwd.real < 0)
            assert np.any(bwd.real > 0)
            # the error dynamics scales with speed (kinematic system: time ∝ distance)
            np.testing.assert_allclose(np.sort(fwd.real) / v, np.sort(straight_line_zero_dynamics_eigenvalues(p, 1.0, heading).real), rtol=1e-5)


def test_zero_dynamics_desired_point_is_an_equilibrium_and_rhs_matches_the_kinematics():
    # at z = z_d the zero dynamics reproduces the desired θ̇, δ̇p (no error grows from zero)
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = _random_q(rng)
        eta = np.array([rng.uniform(1, 10), rng.uniform(-0.3, 0.3)])
        from rovertrac.model.output import decoupling_matrix
        from rovertrac.model.tracking import theta_of

        yd = decoupling_matrix(P5, q) @ eta
        zd = np.array([theta_of(P5, q), q[6]])
        zdot = zero_dynamics_rhs(P5, zd, yd)
        qd = null_basis(P5, q) @ eta
        thd = P5.geometry.Rw / (2 * P5.geometry.c) * (qd[4] - qd[3])
        np.testing.assert_allclose(zdot, [thd, eta[1]], atol=1e-12)
        A = zero_dynamics_jacobian(P5, zd, yd)
        assert A.shape == (2, 2)


def test_backward_motion_turns_the_rover_around_fig_3_2():
    # Fig. 3.2: held on a backward straight line, a small perturbation grows until the body has
    # turned around and moves forward (θ_e → ±π); forward the same perturbation dies out.

    def back(t):
        return np.array([-1.0, 0.0])

    def fwd(t):
        return np.array([1.0, 0.0])

    _, Zb = simulate_zero_dynamics(P4, np.array([0.01, 0.0]), back, 30.0, 0.02)
    _, Zf = simulate_zero_dynamics(P4, np.array([0.01, 0.0]), fwd, 30.0, 0.02)
    assert abs(Zf[-1, 0]) < 1e-6 and abs(Zf[-1, 1]) < 1e-6
    assert abs(abs(Zb[-1, 0]) - math.pi) < 0.05
    # steering straight again (δp ∈ T¹: the free zero dynamics may wind it through a full turn)
    assert abs(math.remainder(Zb[-1, 1], 2 * math.pi)) < 0.05


def test_straight_line_eigenvalues_have_the_closed_form_on_a_changed_rover():
    # Derivation (straight line along x at speed v, φ = θ + δp): the look-ahead point gives
    # φ̇ = -(v/l) sin φ and θ̇ = (v/L) cos φ sin(φ - θ); linearised, eig = {-v/l, -v/L}.
    p = P5.with_overrides({"geometry": {"l": 0.5, "L": 1.4, "c": 0.7}})
    for v in (0.7, -0.7, 3.0):
        eig = np.sort(straight_line_zero_dynamics_eigenvalues(p, v).real)
        np.testing.assert_allclose(eig, np.sort([-v / 0.5, -v / 1.4]), rtol=1e-6)


def test_summary_on_a_changed_parameter_set():
    p = P5.with_overrides({"geometry": {"c": 0.7, "Rw": 0.25, "l": 0.8}})
    s = summary(p, n_states=2, seed=5)
    assert s["closure_ranks"] == [7, 7] and s["nonholonomic_constraints"] == [5, 5]
    assert s["observability_ranks"] == [6, 6] and s["thesis_directions_unobservable"]
    assert s["observability_rank_at_rest_drift"] == 4
    assert max(s["zero_dynamics_eig_forward"]) < 0 < max(s["zero_dynamics_eig_backward"])
