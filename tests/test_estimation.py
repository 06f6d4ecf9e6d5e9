"""Tractive forces (5.13)-(5.14), normal forces (5.15) from (5.64)-(5.69), h (5.23), K (5.24)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rovertrac import estimation as es
from rovertrac.model import traction as q2m
from rovertrac.params import builtin

P5 = builtin("thesis-ch5")
P5b = builtin("thesis-ch5-case2")


def _state(seed: int, dmax: float = 0.6):
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-np.pi, np.pi, 1), rng.uniform(-3, 3, 6),
                        rng.uniform(-dmax, dmax, 1)])
    eta = np.array([rng.uniform(0.0, 8.0), rng.uniform(-0.5, 0.5)])  # forward motion (Assumption 3.8)
    tau = rng.uniform(-40, 40, 7)
    return q, eta, tau


@pytest.mark.parametrize("p, loads", [(P5, (190.4, 228.48, 266.56)), (P5b, (152.30912, 228.48, 304.65088))],
                         ids=["table5.2", "table5.3"])
def test_static_loads(p, loads):
    """At rest (λ = 0, τ = 0) n = k: front/centre/rear per wheel. from (5.64)-(5.69) (thesis-errata item 3):
    190.4 / 228.5 / 266.6 N (Table 5.2) and ≈152.3 / 228.5 / 304.7 N (Table 5.3). The values
    below are the exact moment balance (e.g. 228.48 = 0.2 * 840 * 1.632 * 5/6 ...); tolerance
    1e-9 relative: pure arithmetic."""
    nfm = es.normal_force_model(p)
    n = es.normal_to_wheels(nfm.k)  # FL FR CL CR RL RR
    np.testing.assert_allclose(n, np.repeat(loads, 2), rtol=1e-9)
    assert n.sum() == pytest.approx(p.inertia.m_total * p.inertia.gu, rel=1e-12)
    # and through the estimator at rest
    est = es.TractionEstimator.from_params(p)
    lam0, _, _, n0, *_ = est.forces(est.kinematics(0.0, 0.0, 0.0, 0.0), np.zeros(7))
    np.testing.assert_allclose(lam0, 0.0, atol=1e-12)
    np.testing.assert_allclose(es.normal_to_wheels(n0), np.repeat(loads, 2), rtol=1e-9)


@pytest.mark.parametrize("p", [P5, P5b], ids=lambda p: p.name)
@given(seed=st.integers(0, 10**6), varpi=st.sampled_from([0.0, 70.0, -140.0]))
@settings(max_examples=50, deadline=None)
def test_normal_forces_satisfy_equilibrium(p, seed, varpi):
    """n = k + Φλ + Πτ satisfies (5.64)-(5.66) and the three compatibility equations (5.69),
    each evaluated term by term as printed (no Ψ), to 1e-9 relative to the weight."""
    q, eta, tau = _state(seed)
    d = q2m.q2_dynamics(p, q, eta)
    lam = es.tractive_forces(d, tau)
    nfm = es.normal_force_model(p)
    n = es.normal_forces(nfm, p, q[9], lam, tau, rear_lateral=varpi)
    r = es.normal_force_residuals(p, q[9], n, lam, tau, rear_lateral=varpi)
    W = p.inertia.m_total * p.inertia.gu
    assert np.max(np.abs(r[:3])) <= 1e-9 * W * 2.0  # forces and moments [N], [N m]
    kmin = min(p.suspension.kf, p.suspension.kc, p.suspension.kr)
    assert np.max(np.abs(r[3:])) <= 1e-9 * W / kmin  # deflections [m]


def test_normal_force_model_agrees_with_plane_fit():
    """Independent derivation of (5.67)-(5.69): spring deflections Δi = (Ni − ww)/ki lie on a
    plane z = a + b x + c y over the wheel positions; with the three equilibria this gives n."""
    p = P5
    g, s, m = p.geometry, p.suspension, p.inertia
    xy = g.wheel_xy()  # FL FR CL CR RL RR
    k6 = s.stiffness6()
    ww, mg = m.ww, m.mr * m.gu
    # unknowns (a, b, c): N_i = ww + k_i (a + b x_i + c y_i)
    X = np.column_stack([np.ones(6), xy[:, 0], xy[:, 1]]) * k6[:, None]
    # the springs carry the body weight: Σ(Ni − ww) = mg, Σ(Ni − ww) xi = mg xcm, Σ(Ni − ww) yi = mg ycm
    A = np.vstack([X.sum(0), (X * xy[:, 0:1]).sum(0), (X * xy[:, 1:2]).sum(0)])
    b = np.array([mg, mg * g.xcm, mg * g.ycm])
    abc = np.linalg.solve(A, b)
    n_fit = ww + X @ abc
    np.testing.assert_allclose(es.normal_to_wheels(es.normal_force_model(p).k), n_fit, rtol=1e-10)


@given(seed=st.integers(0, 10**6), varpi=st.sampled_from([0.0, 55.0]))
@settings(max_examples=40, deadline=None)
def test_fast_path_equals_reference(seed, varpi):
    """TractionEstimator (scalar closed forms, the hot path) == the matrix reference path."""
    p = P5
    q, eta, tau = _state(seed)
    d = q2m.q2_dynamics(p, q, eta)
    V, D, G = es.tractive_force_terms(d)
    fd = es.disturbance_direction_q2(p, d) * varpi
    lam = V + D @ tau + G @ fd
    h = es.required_wrench(p, d, tau, fd)
    K = es.contribution_matrix(p, d)
    nfm = es.normal_force_model(p)
    k, Phi, Pi = es.normal_force_terms(nfm, p, q[9], varpi)
    n = k + Phi @ lam + Pi @ tau
    est = es.TractionEstimator.from_params(p)
    s = est.kinematics(q[2], q[9], eta[0], eta[1])
    lam0, hf, Kf, n0, W, Dl, Dn = est.forces(s, tau, varpi)
    Mr, Cr_eta, Br = est.reduced_matrices(s)
    scale = 1.0 + np.max(np.abs(lam))
    np.testing.assert_allclose(lam0, lam, atol=1e-10 * scale)
    np.testing.assert_allclose(Cr_eta, d.Cr_eta, atol=1e-10 * (1 + np.max(np.abs(d.Cr_eta))))
    np.testing.assert_allclose(W.T @ W, np.eye(5), atol=1e-12)
    assert np.max(np.abs(Br @ W)) <= 1e-12
    np.testing.assert_allclose(hf, h, atol=1e-10 * (1 + np.max(np.abs(h))))
    np.testing.assert_allclose(Kf, K, atol=1e-12)
    np.testing.assert_allclose(n0, n, atol=1e-10 * scale)
    np.testing.assert_allclose(Mr, d.Mr, atol=1e-12)
    np.testing.assert_allclose(Br, d.Br, atol=1e-14)
    # observer terms: μ (5.20) and Pd (6.9) against the matrix path
    mu = np.linalg.solve(d.Mr, d.Br @ tau - d.Cr_eta + d.N.T @ fd)
    np.testing.assert_allclose(est.mu(s, tau, varpi), mu, atol=1e-10 * (1 + np.max(np.abs(mu))))
    from rovertrac.model.output import decoupling_matrix
    from rovertrac.observer import disturbance_gain

    half = p.geometry.c / p.geometry.Rw * q[2]
    F = decoupling_matrix(p, np.array([q[0], q[1], q[3], -half, half, q[8], q[9]]))
    Pd = disturbance_gain(F, d.Mr, d.N, es.disturbance_direction_q2(p, d))
    np.testing.assert_allclose(est.pd(s), Pd, atol=1e-14)
    np.testing.assert_allclose(Dl, D @ W, atol=1e-12)
    np.testing.assert_allclose(Dn, (Phi @ D + Pi) @ W, atol=1e-12)


@given(seed=st.integers(0, 10**6))
@settings(max_examples=40, deadline=None)
def test_lambda_makes_constraints_hold(seed):
    """With λ of (5.13), q̈ = M⁻¹(−C q̇ + B τ + Aᵀ λ) satisfies A q̈ + Ȧ q̇ = 0 (5.11)."""
    p = P5
    q, eta, tau = _state(seed)
    d = q2m.q2_dynamics(p, q, eta)
    lam = es.tractive_forces(d, tau)
    qdd = np.linalg.solve(d.M, -d.C @ d.q_dot + d.B @ tau + d.A.T @ lam)
    res = d.A @ qdd + d.A_dot_qdot
    assert np.max(np.abs(res)) <= 1e-10 * (1 + np.max(np.abs(d.A_dot_qdot)) + np.max(np.abs(qdd)))


@given(seed=st.integers(0, 10**6), varpi=st.sampled_from([0.0, 70.0]))
@settings(max_examples=40, deadline=None)
def test_h_equals_K_lambda(seed, varpi):
    """The required wrench (5.23)/(6.12) is the wrench of the tractive forces: h = K λ(τ∥).
    Settles the force transform used for "Jc" (see estimation.com_wrench_map)."""
    p = P5
    q, eta, tau = _state(seed)
    d = q2m.q2_dynamics(p, q, eta)
    fd = es.disturbance_direction_q2(p, d) * varpi
    lam = es.tractive_forces(d, tau, fd)
    h = es.required_wrench(p, d, tau, fd)
    K = es.contribution_matrix(p, d)
    np.testing.assert_allclose(h, K @ lam, atol=1e-9 * (1 + np.max(np.abs(h))))


def test_K_columns_are_wheel_wrenches():
    """At δ = 0, a unit longitudinal force on FL (x = L, y = c) gives [1, 0, −(c − ycmt)] at
    the CoM; a unit front lateral force gives [0, 1, L − xcmt] (cf. Υt (5.76))."""
    p = P5
    q = np.zeros(10)
    q[2] = 0.7  # body frame: independent of the yaw
    d = q2m.q2_dynamics(p, q, np.zeros(2))
    K = es.contribution_matrix(p, d)
    xc, yc = es.com_position(p)
    assert xc == pytest.approx((2 * 40 * 0.5 + 600 * 0.05) / 840)
    np.testing.assert_allclose(K[:, 2], [1.0, 0.0, -(p.geometry.c - yc)], atol=1e-12)
    np.testing.assert_allclose(K[:, 3], [1.0, 0.0, p.geometry.c + yc], atol=1e-12)
    np.testing.assert_allclose(K[:, 0], [0.0, 1.0, p.geometry.L - xc], atol=1e-12)
    np.testing.assert_allclose(K[:, 1], [0.0, 1.0, -xc], atol=1e-12)
    np.testing.assert_allclose(K[2, :2], es.upsilon_t(p), atol=1e-12)


def test_null_space_torques_do_not_move_the_normal_forces():
    """Derived, not in the thesis: in ker(Br2) the wrench is fixed, and the pitch/roll moments of
    (5.65)-(5.66) from torques and lateral forces cancel (Δτ_i = Rw Δλ_long,i), so ∂n/∂τa = 0."""
    est = es.TractionEstimator.from_params(P5)
    for seed in range(30):
        q, eta, tau = _state(seed)
        _, _, K, _, W, Dl, Dn = est.forces(est.kinematics(q[2], q[9], eta[0], eta[1]), tau)
        assert np.max(np.abs(Dn)) <= 1e-12
        assert np.max(np.abs(K @ Dl)) <= 1e-11  # and the wrench is fixed


def test_wheel_maps():
    lam = np.arange(8.0)
    lw = es.lambda_to_wheels(lam)
    np.testing.assert_array_equal(lw[:, 0], [2, 3, 4, 5, 6, 7])
    np.testing.assert_array_equal(lw[:, 1], [0, 0, 0.5, 0.5, 0, 0])
    n = np.array([1.0, 2, 3, 4, 5, 6])  # N1 N2 N3 N4 Np Ns = CL CR RL RR FL FR
    np.testing.assert_array_equal(es.normal_to_wheels(n), [5, 6, 1, 2, 3, 4])
    np.testing.assert_array_equal(es.LN_THESIS @ n, [5.5, 1.5, 5, 6, 1, 2, 3, 4])  # (5.73) printed: axle means
    np.testing.assert_array_equal(es.LN_MATRIX @ n, [11, 3, 5, 6, 1, 2, 3, 4])  # physical: N_L + N_R
