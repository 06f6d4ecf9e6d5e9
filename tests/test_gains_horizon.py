"""The optimal-manifold gains (4.24) for any horizon t_f: thesis values, an independent Riccati
ODE solution, and the limit t_f -> ∞ (the infinite-horizon LQR)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from rovertrac import control_law
from rovertrac.control_law import lqr_hamiltonian_matrix, optimal_manifold_gains, solve_optimal_manifold

A = np.zeros((6, 6))
A[0:2, 2:4] = np.eye(2)
A[2:4, 4:6] = np.eye(2)
B = np.zeros((6, 2))
B[4:6] = np.eye(2)

# a non-diagonal pair of weights: the channels are coupled
KV_C = np.array([[1.5, 0.4], [0.4, 0.8]])
KE_C = np.array([[2.0, -0.7], [-0.7, 3.0]])


def _riccati_ode_gains(Kv, Ke, tf):
    """Gains from the inverse Riccati ODE, integrated numerically (no exponential, no decoupling).

    The end point y_e(t_f) = 0 is P(t_f) = ∞; S = P⁻¹ then obeys, in τ = t_f - t,
    dS/dτ = B Kv⁻¹ B' - A S - S A' - S Q S with S(0) = 0, and K = Kv⁻¹ B' S(t_f)⁻¹.
    """
    Kv, Ke = np.atleast_2d(Kv), np.atleast_2d(Ke)
    if Kv.shape == (1, 2):
        Kv = np.diag(Kv[0])
    if Ke.shape == (1, 2):
        Ke = np.diag(Ke[0])
    W = B @ np.linalg.solve(Kv, B.T)
    Q = np.zeros((6, 6))
    Q[2:4, 2:4] = Ke

    def rhs(_t, s):
        S = s.reshape(6, 6)
        return (W - A @ S - S @ A.T - S @ Q @ S).ravel()

    r = scipy.integrate.solve_ivp(rhs, (0.0, tf), np.zeros(36), method="DOP853", rtol=1e-12, atol=1e-14)
    assert r.success
    S = r.y[:, -1].reshape(6, 6)
    return np.linalg.solve(Kv, B.T @ np.linalg.inv(0.5 * (S + S.T)))


def _are_gains(Kv, Ke):
    """Infinite-horizon LQR gains of the (e, ė) problem (scipy's algebraic Riccati solver)."""
    A2 = np.zeros((4, 4))
    A2[0:2, 2:4] = np.eye(2)
    B2 = np.zeros((4, 2))
    B2[2:4] = np.eye(2)
    Q2 = np.zeros((4, 4))
    Q2[0:2, 0:2] = Ke
    P2 = scipy.linalg.solve_continuous_are(A2, B2, Q2, Kv)
    K2 = np.linalg.solve(Kv, B2.T @ P2)
    return K2[:, 0:2], K2[:, 2:4]


def test_thesis_gains_at_10_s():
    # Thesis §4.5.1 / (4.24) with Kv = Ke = I, t_f = 10 s prints 0.14, 1.19, 1.55 for
    # 0.138973, 1.196069, 1.552854 (these six digits: the Riccati ODE below agrees to 1e-7).
    # Tolerance 1e-6: the sixth digit; the two exact formulas of control_law.py agree to ~1e-14 here.
    K = optimal_manifold_gains((1.0, 1.0), (1.0, 1.0), 10.0)
    for j, want in enumerate((0.138973, 1.196069, 1.552854)):
        G = K[:, 2 * j: 2 * j + 2]
        np.testing.assert_allclose(np.diag(G), [want, want], atol=1e-6)
        assert G[0, 1] == 0.0 and G[1, 0] == 0.0
    # the printed two decimals: K_I 0.139 appears rounded (0.14), K_p 1.196 and K_d 1.553 truncated
    assert round(K[0, 0], 2) == 0.14
    assert math.floor(K[0, 2] * 100) / 100 == 1.19 and math.floor(K[0, 4] * 100) / 100 == 1.55


@pytest.mark.parametrize("Kv, Ke", [((1.0, 1.0), (1.0, 1.0)), ((0.5, 2.0), (3.0, 1.0)), (KV_C, KE_C)],
                         ids=["identity", "diagonal", "coupled"])
@pytest.mark.parametrize("tf", [0.7, 3.0, 10.0, 25.0, 60.0, 120.0])
def test_gains_agree_with_the_riccati_ode(Kv, Ke, tf):
    K = optimal_manifold_gains(Kv, Ke, tf)
    K_ode = _riccati_ode_gains(Kv, Ke, tf)
    np.testing.assert_allclose(K, K_ode, rtol=1e-7, atol=1e-8 * np.abs(K_ode).max())


def test_tf_60_and_80_are_no_longer_garbage():
    # before: tf = 60 gave K_p 0.078, K_d 1.0; tf = 80 gave K_p 0, K_d 0.5
    for tf in (60.0, 80.0):
        K = optimal_manifold_gains((1.0, 1.0), (1.0, 1.0), tf)
        assert 1.0 < K[0, 2] < 1.03 and math.sqrt(2) < K[0, 4] < 1.44 and 0.0 < K[0, 0] < 0.02


def test_the_infinite_horizon_limit_is_the_lqr_of_e_and_e_dot():
    # Problem 4.1 weighs only e (4.16); ∫e is unobservable from the cost, so the full 6-state
    # problem has no stabilising Riccati solution (its Hamiltonian has eigenvalues at 0) and the
    # limit is K_I = 0 with the (e, ė) LQR gains. For Kv = Ke = I that is K_p = 1, K_d = √2.
    eig = np.linalg.eigvals(lqr_hamiltonian_matrix((1.0, 1.0), (1.0, 1.0)))
    assert np.min(np.abs(eig)) < 1e-6
    Kp_inf, Kd_inf = _are_gains(np.eye(2), np.eye(2))
    np.testing.assert_allclose(Kp_inf, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(Kd_inf, math.sqrt(2) * np.eye(2), atol=1e-12)
    for Kv, Ke in (((1.0, 1.0), (1.0, 1.0)), ((0.5, 2.0), (3.0, 1.0)), (KV_C, KE_C)):
        Kp_inf, Kd_inf = _are_gains(np.diag(Kv) if np.ndim(Kv) == 1 else Kv, np.diag(Ke) if np.ndim(Ke) == 1 else Ke)
        errs = []
        for tf in (1e2, 1e3, 1e4, 1e6, 1e12):
            K = optimal_manifold_gains(Kv, Ke, tf)
            err = max(np.abs(K[:, 0:2]).max(), np.abs(K[:, 2:4] - Kp_inf).max(), np.abs(K[:, 4:6] - Kd_inf).max())
            errs.append(err)
            assert err < 20.0 / tf  # the ∫e mode decays as 1/t_f
        assert all(b < a for a, b in zip(errs, errs[1:]))
        K = optimal_manifold_gains(Kv, Ke, 1e300)  # no overflow, no NaN: the limit itself
        np.testing.assert_allclose(K[:, 2:4], Kp_inf, atol=1e-10)
        np.testing.assert_allclose(K[:, 4:6], Kd_inf, atol=1e-10)


def test_closed_form_limit_of_the_docstring():
    M_half = scipy.linalg.sqrtm(KV_C)
    Mi = np.linalg.inv(M_half)
    M = Mi @ KE_C @ Mi
    Kp_inf, Kd_inf = _are_gains(KV_C, KE_C)
    np.testing.assert_allclose(Mi @ scipy.linalg.sqrtm(M) @ M_half, Kp_inf, atol=1e-10)
    np.testing.assert_allclose(math.sqrt(2) * Mi @ scipy.linalg.sqrtm(scipy.linalg.sqrtm(M)) @ M_half, Kd_inf, atol=1e-10)


def test_the_two_formulas_meet_continuously():
    T = control_law._T_DIRECT
    for t in (0.5 * T, T, 2.0 * T):
        np.testing.assert_allclose(control_law._unit_gains_direct(t), control_law._unit_gains_stable(t), rtol=1e-11)


@pytest.mark.parametrize("tf", [0.0, -1.0, float("inf"), float("nan"), 1e-200])
def test_bad_horizons_are_refused(tf):
    with pytest.raises(ValueError, match="^tf: "):
        optimal_manifold_gains((1.0, 1.0), (1.0, 1.0), tf)


def test_open_loop_solution_refuses_long_horizons():
    solve_optimal_manifold((1.0, 1.0), (1.0, 1.0), 10.0)
    with pytest.raises(ValueError, match="ill-conditioned"):
        solve_optimal_manifold((1.0, 1.0), (1.0, 1.0), 60.0)


def test_scenario_validation_takes_every_sound_horizon():
    from sil.scenario import ScenarioError, resolve

    base = {"plant": "ideal", "controller": {"tracking": "opid"}, "sim": {"duration_s": 1.0}}
    sc = resolve({**base, "rover": {"set": "thesis-ch4", "control": {"tf": 60.0}}})
    assert sc.params.control.tf == 60.0
    with pytest.raises(ScenarioError, match=r"^rover\.control\.tf: "):
        resolve({**base, "rover": {"set": "thesis-ch4", "control": {"tf": 1e-200}}})
    with pytest.raises(ScenarioError, match=r"^controller\.gains\.tf: "):
        resolve({**base, "controller": {"tracking": "ors", "gains": {"tf": 1e-200}}})
