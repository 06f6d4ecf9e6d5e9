"""Q2 traction model (5.61)-(5.63): identities, finite differences, link to Q̂ and Q1 (Prop. 6.1)."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rovertrac.model import full, tracking as q1m, traction as q2m
from rovertrac.params import builtin

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model_helpers import directional_derivative, over_params_and_seeds, random_state  # noqa: E402

PARAMS = [builtin("thesis-ch5"), builtin("thesis-ch5-case2"), builtin("thesis-ch4")]


def _state(seed: int, dmax: float = 0.6):
    return random_state(seed, [(-5, 5, 2), (-np.pi, np.pi, 1), (-3, 3, 6), (-dmax, dmax, 1)], eta_max=4)


@over_params_and_seeds(PARAMS, max_examples=30)
def test_constraints_and_basis(p, seed):
    q, eta = _state(seed)
    A = q2m.constraint_matrix_q2(p, q)
    N = q2m.null_basis(p, q)
    assert np.linalg.matrix_rank(A) == 8  # eight independent tractive constraints
    assert np.max(np.abs(A @ N)) <= 1e-12  # A N = 0 (5.63)
    # the Ackermann row annihilates J: the non-tractive constraint is integrated (5.61)
    Ah = full.constraint_matrix(p, q2m.inclusion(p, q))
    J = q2m.inclusion_jacobian(p, q)
    assert np.max(np.abs(Ah[0] @ J)) <= 1e-12
    # J is the Jacobian of ι
    v = np.random.default_rng(seed).normal(size=10)
    np.testing.assert_allclose(directional_derivative(lambda x: q2m.inclusion(p, x), q, v), J @ v, atol=1e-8)


@over_params_and_seeds(PARAMS, max_examples=30)
def test_time_derivatives_by_finite_differences(p, seed):
    q, eta = _state(seed)
    d = q2m.q2_dynamics(p, q, eta)
    qd = d.q_dot
    np.testing.assert_array_equal(d.A, q2m.constraint_matrix_q2(p, q))  # E = [O8x1 I8]
    Ad = directional_derivative(lambda x: q2m.constraint_matrix_q2(p, x), q, qd)
    np.testing.assert_allclose(d.A_dot_qdot, Ad @ qd, atol=1e-7)  # Ȧ q̇ (5.12)
    np.testing.assert_allclose(d.N_dot, directional_derivative(lambda x: q2m.null_basis(p, x), q, qd), atol=1e-7)  # Ṅ (3.7)
    np.testing.assert_allclose(d.J_dot, directional_derivative(lambda x: q2m.inclusion_jacobian(p, x), q, qd), atol=1e-7)


@pytest.mark.parametrize("p", PARAMS, ids=lambda p: p.name)
def test_mass_matrix_symmetric_positive_and_coriolis_skew(p):
    """M = Jᵀ M̂ J is SPD and Ṁ − 2C is skew along q̇ (q̇ᵀ(Ṁ − 2C)q̇ = 0: energy balance)."""
    for seed in range(20):
        q, eta = _state(seed)
        d = q2m.q2_dynamics(p, q, eta)
        assert np.allclose(d.M, d.M.T) and np.min(np.linalg.eigvalsh(d.M)) > 0
        Mdot = directional_derivative(lambda x: q2m.q2_dynamics(p, x, eta).M, q, d.q_dot)
        assert abs(d.q_dot @ (Mdot - 2 * d.C) @ d.q_dot) <= 1e-6 * (1 + abs(d.q_dot @ d.M @ d.q_dot))


@over_params_and_seeds(PARAMS[:2], max_examples=30)
def test_reduced_dynamics_equal_q1(p, seed):
    """On a state satisfying the holonomic constraints (3.41), Q1 and Q2 give the same η
    dynamics: Mr, Cr η, and Br (7 inputs) coincide (one physical system, same η)."""
    rng = np.random.default_rng(seed)
    q1 = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-3, 3, 4), rng.uniform(-0.6, 0.6, 1)])
    eta = rng.uniform(-4, 4, 2)
    th = q1m.theta_of(p, q1)
    q2 = np.array([q1[0], q1[1], th, q1[2], q1[3], q1[4], q1[3], q1[4], q1[5], q1[6]])
    d1 = q1m.q1_dynamics(p, q1, eta, 7)
    d2 = q2m.q2_dynamics(p, q2, eta)
    np.testing.assert_allclose(d2.Mr, d1.Mr, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(d2.Cr_eta, d1.Cr_eta, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(d2.Br, d1.Br, rtol=1e-12, atol=1e-14)


@pytest.mark.parametrize("p", PARAMS[:2], ids=lambda p: p.name)
@given(seed=st.integers(0, 10**6), d0=st.sampled_from([0.0, 1e-9, 0.3]))
@settings(max_examples=40, deadline=None)
def test_prop_6_1_kernel_inclusion(p, seed, d0):
    """Prop. 6.1: ker(Br2) ⊆ ker(Br1): every W column (basis of ker Br2) is annihilated by Br1."""
    from rovertrac.distribution import null_space_basis

    rng = np.random.default_rng(seed)
    q1 = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-3, 3, 4), [d0 if d0 else rng.uniform(-0.6, 0.6)]])
    th = q1m.theta_of(p, q1)
    q2 = np.array([q1[0], q1[1], th, q1[2], q1[3], q1[4], q1[3], q1[4], q1[5], q1[6]])
    Br1 = q1m.q1_dynamics(p, q1, np.zeros(2), 7).Br
    Br2 = q2m.q2_dynamics(p, q2, np.zeros(2)).Br
    W = null_space_basis(Br2)
    assert W.shape == (7, 5)
    np.testing.assert_allclose(W.T @ W, np.eye(5), atol=1e-12)
    assert np.max(np.abs(Br2 @ W)) <= 1e-12
    assert np.max(np.abs(Br1 @ W)) <= 1e-12 * np.max(np.abs(Br1))


def test_lambda_equals_full_model_multipliers():
    """Q2's λ (5.13) equals the last 8 multipliers λ̂ of the 11-coordinate system (3.2)
    solved directly (the Ackermann force drops out since Â₁ J = 0)."""
    from rovertrac.estimation import tractive_forces

    p = builtin("thesis-ch5")
    rng = np.random.default_rng(7)
    for seed in range(10):
        q, eta = _state(seed)
        tau = rng.uniform(-40, 40, 7)
        d = q2m.q2_dynamics(p, q, eta)
        qh, qhd = d.qhat, d.qhat_dot
        Mh = full.mass_matrix(p, qh[2])
        Ah = full.constraint_matrix(p, qh)
        Ahd = q1m.constraint_matrix_hat_dot(p, qh, qhd)
        rhs = full.input_matrix(7) @ tau - full.coriolis_matrix(p, qh[2], qhd) @ qhd
        # [M̂ −Âᵀ; Â 0][q̂̈; λ̂] = [rhs; −Ȧ̂ q̂̇]
        KKT = np.block([[Mh, -Ah.T], [Ah, np.zeros((9, 9))]])
        sol = np.linalg.solve(KKT, np.concatenate([rhs, -Ahd @ qhd]))
        lam_hat = sol[11:]
        lam = tractive_forces(d, tau)
        np.testing.assert_allclose(lam, lam_hat[1:], rtol=1e-9, atol=1e-9 * np.max(np.abs(lam_hat)))


def test_state_from_measurement_round_trip():
    from rovertrac.measurement import Measurement

    rng = np.random.default_rng(4)
    qh, qhd = rng.normal(size=11), rng.normal(size=11)
    q, eta = q2m.q2_state_from_measurement(Measurement.from_qhat(0.0, qh, qhd))
    np.testing.assert_array_equal(q, qh[[0, 1, 2, 3, 5, 6, 7, 8, 9, 10]])  # δs dropped (5.61)
    np.testing.assert_array_equal(eta, qhd[[9, 10]])  # η = [ψ̇p, δ̇p]
