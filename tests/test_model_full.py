"""11-coordinate model (Appendix A, (3.33)-(3.36)): M̂ from the kinetic energy, SPD, Ĉ sign,
Â N̂ = 0, Ackermann derivatives."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rovertrac.model import full
from rovertrac.params import builtin

PARAMS = [builtin(n) for n in ("thesis-ch4", "thesis-ch5", "thesis-ch5-case2")]


def _kinetic_energy_independent(p, qh, qd):
    """KE of body + six wheels from point-mass and rigid-body kinematics (not from M̂).

    Body: mass mr at body point (xcm, ycm), yaw inertia Jr about its CoM. Wheels: mass mw at
    each wheel centre; spin inertia Jwy about the axle; yaw inertia Jwz about the vertical,
    with yaw rate θ̇ (+ δ̇ for the steered front wheels).
    """
    g, m = p.geometry, p.inertia
    th, thd = qh[2], qd[2]
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    S = np.array([[0.0, -1.0], [1.0, 0.0]])
    v0 = qd[:2]

    def point_speed2(r):
        v = v0 + thd * R @ S @ np.asarray(r)
        return float(v @ v)

    T = 0.5 * m.mr * point_speed2([g.xcm, g.ycm]) + 0.5 * m.Jr * thd**2
    spin = {"FL": qd[9], "FR": qd[3], "CL": qd[5], "CR": qd[6], "RL": qd[7], "RR": qd[8]}
    yaw = {"FL": thd + qd[10], "FR": thd + qd[4]}
    for name, r in zip(("FL", "FR", "CL", "CR", "RL", "RR"), g.wheel_xy()):
        T += 0.5 * m.mw * point_speed2(r) + 0.5 * m.Jwy * spin[name] ** 2 + 0.5 * m.Jwz * yaw.get(name, thd) ** 2
    return T


@pytest.mark.parametrize("p", PARAMS, ids=lambda p: p.name)
def test_mass_matrix_is_the_hessian_of_the_kinetic_energy(p):
    rng = np.random.default_rng(0)
    for _ in range(5):
        qh = rng.uniform(-3, 3, 11)
        # T is quadratic in q̂̇: the Hessian is exact by polarisation, H_ij = T(ei+ej) − T(ei) − T(ej)
        H = np.zeros((11, 11))
        E = np.eye(11)
        Ti = [_kinetic_energy_independent(p, qh, E[i]) for i in range(11)]
        for i in range(11):
            for j in range(11):
                H[i, j] = _kinetic_energy_independent(p, qh, E[i] + E[j]) - Ti[i] - Ti[j]
            H[i, i] = 2 * Ti[i]
        np.testing.assert_allclose(full.mass_matrix(p, qh[2]), H, atol=1e-9)
        qd = rng.normal(size=11)
        assert full.kinetic_energy(p, qh, qd) == pytest.approx(_kinetic_energy_independent(p, qh, qd), rel=1e-12)


@given(th=st.floats(-10, 10))
@settings(max_examples=50, deadline=None)
def test_mass_matrix_symmetric_positive_definite(th):
    for p in PARAMS:
        M = full.mass_matrix(p, th)
        np.testing.assert_array_equal(M, M.T)
        assert np.linalg.eigvalsh(M).min() > 0


def test_dM_dtheta_by_finite_differences():
    p = PARAMS[0]
    for th in np.linspace(-3, 3, 7):
        h = 1e-6
        fd = (full.mass_matrix(p, th + h) - full.mass_matrix(p, th - h)) / (2 * h)
        np.testing.assert_allclose(full.mass_matrix_dtheta(p, th), fd, atol=1e-6)


def test_coriolis_is_lagrange():
    """Ĉ q̂̇ = Ṁ q̂̇ − ½ ∂(q̂̇ᵀ M̂ q̂̇)/∂q̂ (Lagrange; thesis-errata item 2: minus sign)."""
    p = PARAMS[1]
    rng = np.random.default_rng(2)
    for _ in range(5):
        qh, qd = rng.uniform(-3, 3, 11), rng.normal(size=11)
        dM = full.mass_matrix_dtheta(p, qh[2])
        lag = dM @ qd * qd[2]
        lag[2] -= 0.5 * qd @ dM @ qd
        np.testing.assert_allclose(full.coriolis_matrix(p, qh[2], qd) @ qd, lag, atol=1e-10)


@given(seed=st.integers(0, 10**6))
@settings(max_examples=50, deadline=None)
def test_printed_null_basis_annihilates_the_constraints(seed):
    """Â (3.33) N̂ (3.36) = 0 at random q̂ with δs = fA(δp) (≤ 1e-12)."""
    rng = np.random.default_rng(seed)
    for p in PARAMS:
        g = p.geometry
        L, c, Rw = g.L, g.c, g.Rw
        qh = rng.uniform(-3, 3, 11)
        dp = rng.uniform(-0.7, 0.7)
        qh[10] = dp
        ds, dfa, _ = full.ackermann(p, dp)
        qh[4] = ds
        th = qh[2]
        a = Rw / L * (L * np.cos(dp) + c * np.sin(dp))
        n41 = np.sin(dp) * (2 * c / L * np.cos(ds) + np.sin(ds)) + np.cos(dp) * np.cos(ds)
        N = np.zeros((11, 2))
        N[:, 0] = [a * np.cos(th), a * np.sin(th), Rw / L * np.sin(dp), n41, 0, np.cos(dp),
                   2 * c / L * np.sin(dp) + np.cos(dp), np.cos(dp), 2 * c / L * np.sin(dp) + np.cos(dp), 1, 0]
        N[4, 1], N[10, 1] = dfa, 1.0
        A = full.constraint_matrix(p, qh)
        assert np.max(np.abs(A @ N)) <= 1e-12
        assert np.linalg.matrix_rank(A) == 9


def test_ackermann_derivatives_and_printed_form():
    p = PARAMS[0]
    g = p.geometry
    # |δp| < atan(L / 2c) = π/4 here: beyond it, to starboard, the printed atan form switches
    # branch (1 + 2c tan δp / L < 0) while full.ackermann stays continuous (atan2).
    for dp in np.linspace(-0.7, 1.2, 13):
        fa, dfa, d2fa = full.ackermann(p, dp)
        assert fa == pytest.approx(np.arctan(np.tan(dp) / (1 + 2 * g.c * np.tan(dp) / g.L)), abs=1e-12)  # (3.34)
        h = 1e-5
        assert dfa == pytest.approx((full.ackermann(p, dp + h)[0] - full.ackermann(p, dp - h)[0]) / (2 * h), abs=1e-8)
        assert d2fa == pytest.approx((full.ackermann(p, dp + h)[1] - full.ackermann(p, dp - h)[1]) / (2 * h), abs=1e-7)
        # Ackermann condition: the front axles' normals meet on the centre axle line (turning centre)
        if abs(dp) > 1e-3:
            # port wheel at (L, c) turning about (0, R): tan δp = L / (R − c), starboard tan δs = L / (R + c)
            R = g.L / np.tan(dp) + g.c
            assert np.tan(fa) == pytest.approx(g.L / (R + g.c), rel=1e-9)


def test_input_matrices():
    B8, B7 = full.input_matrix(8), full.input_matrix(7)
    np.testing.assert_array_equal(B8[3:], np.eye(8))  # (3.35)
    np.testing.assert_array_equal(B7, B8[:, [0, 2, 3, 4, 5, 6, 7]])  # Remark 5.8: no τδs
    with pytest.raises(ValueError):
        full.input_matrix(6)
