"""Q1 tracking model (3.41)-(3.45): identities, finite differences, reduced dynamics."""

from __future__ import annotations

import os
import sys

import numpy as np
import pytest

from rovertrac.measurement import Measurement
from rovertrac.model import full, tracking as tr
from rovertrac.params import builtin

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from model_helpers import directional_derivative, over_params_and_seeds, random_state  # noqa: E402

PARAMS = [builtin("thesis-ch4"), builtin("thesis-ch5")]


def _state(seed: int):
    return random_state(seed, [(-5, 5, 2), (-3, 3, 3), (-3, 3, 1), (-0.6, 0.6, 1)], eta_max=3)


@over_params_and_seeds(PARAMS, max_examples=40)
def test_null_space_identities(p, seed):
    q, _ = _state(seed)
    A = tr.constraint_matrix_q1(p, q)
    N = tr.null_basis(p, q)
    assert np.max(np.abs(A @ N)) <= 1e-12  # A N = 0 (3.4), (3.45)
    Ah = full.constraint_matrix(p, tr.inclusion(p, q))
    Nh = tr.null_basis_hat(p, q)
    assert np.max(np.abs(Ah @ Nh)) <= 1e-12  # Â N̂ = 0
    assert np.linalg.matrix_rank(A) == 5 and np.linalg.matrix_rank(Ah) == 9


def test_null_basis_hat_equals_printed_36():
    """J N equals the printed N̂ (3.36) on Q1 (θ from (3.41), δs = fA(δp))."""
    p = builtin("thesis-ch4")
    g = p.geometry
    L, c, Rw = g.L, g.c, g.Rw
    for seed in range(20):
        q, _ = _state(seed)
        th, dp = tr.theta_of(p, q), q[6]
        ds, dfa, _ = full.ackermann(p, dp)
        a = Rw / L * (L * np.cos(dp) + c * np.sin(dp))
        n41 = np.sin(dp) * (2 * c / L * np.cos(ds) + np.sin(ds)) + np.cos(dp) * np.cos(ds)
        n52 = L**2 / (2 * c**2 + L**2 - 2 * c**2 * np.cos(2 * dp) + 2 * c * L * np.sin(2 * dp))
        col = [a * np.cos(th), a * np.sin(th), Rw / L * np.sin(dp), n41, 0, np.cos(dp),
               2 * c / L * np.sin(dp) + np.cos(dp), np.cos(dp), 2 * c / L * np.sin(dp) + np.cos(dp), 1, 0]
        printed = np.zeros((11, 2))
        printed[:, 0] = col
        printed[4, 1] = n52
        printed[10, 1] = 1.0
        np.testing.assert_allclose(tr.null_basis_hat(p, q), printed, atol=1e-12)
        assert dfa == pytest.approx(n52, abs=1e-12)


def test_inclusion_satisfies_holonomic_constraints():
    p = builtin("thesis-ch5")
    q, _ = _state(3)
    qh = tr.inclusion(p, q)
    g = p.geometry
    assert qh[2] == pytest.approx(g.Rw / (2 * g.c) * (qh[6] - qh[5]))  # (3.37)
    assert qh[2] == pytest.approx(g.Rw / (2 * g.c) * (qh[8] - qh[7]))  # (3.38)
    assert qh[4] == pytest.approx(full.ackermann(p, qh[10])[0])  # (3.34)


@pytest.mark.parametrize("seed", range(8))
def test_jacobians_and_derivatives_by_finite_differences(seed):
    p = builtin("thesis-ch4")
    q, eta = _state(seed)
    rng = np.random.default_rng(seed + 100)
    qd = rng.normal(size=7)  # any direction, not only N η
    h = 1e-6
    # J = ∂ι/∂q
    for j in range(7):
        e = np.zeros(7)
        e[j] = 1
        np.testing.assert_allclose(tr.inclusion_jacobian(p, q)[:, j], directional_derivative(lambda x: tr.inclusion(p, x), q, e), atol=1e-8)
    np.testing.assert_allclose(tr.inclusion_jacobian_dot(p, q, qd), directional_derivative(lambda x: tr.inclusion_jacobian(p, x), q, qd), atol=1e-7)
    np.testing.assert_allclose(tr.null_basis_dot(p, q, qd), directional_derivative(lambda x: tr.null_basis(p, x), q, qd), atol=1e-7)
    np.testing.assert_allclose(tr.constraint_matrix_q1_dot(p, q, qd), directional_derivative(lambda x: tr.constraint_matrix_q1(p, x), q, qd), atol=1e-7)
    qh, qhd = tr.inclusion(p, q), rng.normal(size=11)
    np.testing.assert_allclose(tr.constraint_matrix_hat_dot(p, qh, qhd),
                               directional_derivative(lambda x: full.constraint_matrix(p, x), qh, qhd), atol=1e-7)
    np.testing.assert_allclose(tr.null_basis_hat_dot(p, q, qd), directional_derivative(lambda x: tr.null_basis_hat(p, x), q, qd), atol=1e-7)


@pytest.mark.parametrize("n_inputs", [7, 8])
def test_reduced_dynamics_structure(n_inputs):
    p = builtin("thesis-ch5")
    for seed in range(10):
        q, eta = _state(seed)
        d = tr.q1_dynamics(p, q, eta, n_inputs)
        assert d.Br.shape == (2, n_inputs)
        np.testing.assert_array_equal(d.A, tr.constraint_matrix_q1(p, q))  # the rows E keeps (3.44)
        np.testing.assert_array_equal(d.N, tr.null_basis(p, q))
        np.testing.assert_allclose(d.Mr, d.Mr.T, atol=1e-12)
        assert np.all(np.linalg.eigvalsh(d.Mr) > 0)
        np.testing.assert_allclose(d.M, d.M.T, atol=1e-12)
        # Passivity of the reduced model: d/dt Mr = Cr + Crᵀ (skew-symmetry of Ṁr − 2Cr, projected on η)
        Mr_dot = directional_derivative(lambda x: tr.q1_dynamics(p, x, eta, n_inputs).Mr, q, d.q_dot)
        assert float(eta @ (Mr_dot - 2 * d.Cr) @ eta) == pytest.approx(0.0, abs=1e-6 * (1 + abs(eta @ Mr_dot @ eta)))
        assert np.linalg.matrix_rank(d.Br) == 2
        with pytest.raises(ValueError):
            d.Mr[0, 0] = 1.0


def test_reduced_model_matches_energy_rate():
    """With Br τ as the only force, d/dt(½ ηᵀ Mr η) = ηᵀ Br τ (power balance, constraints do no work)."""
    p = builtin("thesis-ch4")
    rng = np.random.default_rng(7)
    q, eta = _state(11)
    tau = rng.normal(size=8) * 20
    d = tr.q1_dynamics(p, q, eta, 8)
    eta_dot = np.linalg.solve(d.Mr, d.Br @ tau - d.Cr_eta)  # (3.8)
    h = 1e-6

    def ke(s):
        qq, ee = q + s * d.q_dot, eta + s * eta_dot
        return full.kinetic_energy(p, tr.inclusion(p, qq), tr.null_basis_hat(p, qq) @ ee)

    assert (ke(h) - ke(-h)) / (2 * h) == pytest.approx(float(eta @ d.Br @ tau), rel=1e-6)


def test_measurement_theta_sources_agree_without_slip():
    p = builtin("thesis-ch5")
    q, eta = _state(5)
    qh, qhd = tr.inclusion(p, q), tr.null_basis_hat(p, q) @ eta
    meas = Measurement.from_qhat(0.0, qh, qhd)
    for src in ("yaw", "wheels"):
        q2, eta2 = tr.q1_state_from_measurement(p, meas, theta_source=src)
        np.testing.assert_allclose(q2, q, atol=1e-12)
        np.testing.assert_allclose(eta2, eta, atol=0)
    # With a yaw that disagrees with the wheels, "yaw" reproduces it and keeps ψ1 + ψ2.
    qh2 = qh.copy()
    qh2[2] += 0.3
    meas2 = Measurement.from_qhat(0.0, qh2, qhd)
    q3, _ = tr.q1_state_from_measurement(p, meas2)
    assert tr.theta_of(p, q3) == pytest.approx(qh2[2], abs=1e-12)
    assert q3[3] + q3[4] == pytest.approx(q[3] + q[4], abs=1e-12)
    with pytest.raises(ValueError):
        tr.q1_state_from_measurement(p, meas2, theta_source="gyro")


def test_q1_velocity_is_the_null_basis_times_eta():
    """q1_velocity (the trajectory's RK4) equals N(q) η (3.45) with N formed, on random states."""
    from rovertrac.model.tracking import null_basis, q1_velocity

    p = builtin("thesis-ch5")
    rng = np.random.default_rng(11)
    for _ in range(200):
        q = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-20, 20, 4), rng.uniform(-0.7, 0.7, 1)])
        eta = rng.uniform(-8, 8, 2)
        np.testing.assert_allclose(q1_velocity(p, q.tolist(), eta), null_basis(p, q) @ eta, rtol=1e-14, atol=1e-14)


def test_stacked_rows_equal_the_matrices_row_by_row():
    """null_basis_rows / inclusion_jacobian_rows equal null_basis / inclusion_jacobian of each row, bit for bit."""
    rng = np.random.default_rng(12)
    for p in PARAMS:
        q = np.concatenate([rng.uniform(-5, 5, (300, 2)), rng.uniform(-20, 20, (300, 4)),
                            rng.uniform(-0.7, 0.7, (300, 1))], axis=1)
        assert np.array_equal(tr.null_basis_rows(p, q), np.stack([tr.null_basis(p, r) for r in q]))
        assert np.array_equal(tr.inclusion_jacobian_rows(p, q), np.stack([tr.inclusion_jacobian(p, r) for r in q]))
    assert tr.null_basis_rows(p, np.zeros((0, 7))).shape == (0, 7, 2)
