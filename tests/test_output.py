"""Look-ahead output (3.46), decoupling matrix (3.47), drift w (3.20)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rovertrac.model import output as out, tracking as tr
from rovertrac.params import builtin

P4 = builtin("thesis-ch4")


def _state(seed):
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-3, 3, 4), rng.uniform(-0.6, 0.6, 1)])
    return q, rng.uniform(-3, 3, 2), rng.uniform(-2, 2, 2)


@given(seed=st.integers(0, 10**6))
@settings(max_examples=50, deadline=None)
def test_det_F_is_l_Rw_and_F_is_dh_dq_N(seed):
    for p in (P4, builtin("thesis-ch5")):
        q, _, _ = _state(seed)
        F = out.decoupling_matrix(p, q)
        assert np.linalg.det(F) == pytest.approx(p.geometry.l * p.geometry.Rw, rel=1e-12)  # (3.47)
        np.testing.assert_allclose(F, out.output_jacobian(p, q) @ tr.null_basis(p, q), atol=1e-12)  # (3.21)


@pytest.mark.parametrize("seed", range(10))
def test_output_jacobian_by_finite_differences(seed):
    q, _, _ = _state(seed)
    h = 1e-6
    for j in range(7):
        e = np.zeros(7)
        e[j] = h
        fd = (out.look_ahead(P4, q + e) - out.look_ahead(P4, q - e)) / (2 * h)
        np.testing.assert_allclose(out.output_jacobian(P4, q)[:, j], fd, atol=1e-8)


@pytest.mark.parametrize("seed", range(10))
def test_ydd_equals_F_etadot_plus_w(seed):
    """Along q̇ = N η, η̇ given: ÿ by central differences of y(t) equals F η̇ + w (3.22)."""
    q0, eta0, etad = _state(seed)

    def flow(t, n=400):
        # integrate q̇ = N η with η = η0 + η̇ t (RK4), small t
        q, dt = q0.copy(), t / n
        f = lambda s, x: tr.null_basis(P4, x) @ (eta0 + etad * s)
        s = 0.0
        for _ in range(n):
            k1 = f(s, q); k2 = f(s + dt / 2, q + dt / 2 * k1); k3 = f(s + dt / 2, q + dt / 2 * k2); k4 = f(s + dt, q + dt * k3)
            q = q + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            s += dt
        return q

    h = 1e-3
    ym, y0, yp = out.look_ahead(P4, flow(-h)), out.look_ahead(P4, q0), out.look_ahead(P4, flow(h))
    ydd = (yp - 2 * y0 + ym) / h**2
    pred = out.decoupling_matrix(P4, q0) @ etad + out.drift_w(P4, q0, eta0)
    np.testing.assert_allclose(ydd, pred, atol=1e-4 * (1 + np.abs(pred).max()))
    yd = (yp - ym) / (2 * h)
    np.testing.assert_allclose(yd, out.decoupling_matrix(P4, q0) @ eta0, atol=1e-5 * (1 + np.abs(yd).max()))


@pytest.mark.parametrize("seed", range(5))
def test_F_dot_by_finite_differences(seed):
    q, eta, _ = _state(seed)
    h = 1e-6
    qd = tr.null_basis(P4, q) @ eta
    fd = (out.decoupling_matrix(P4, q + h * qd) - out.decoupling_matrix(P4, q - h * qd)) / (2 * h)
    np.testing.assert_allclose(out.decoupling_matrix_dot(P4, q, eta), fd, atol=1e-7)


def test_output_at_thesis_initial_configuration():
    """q̂d(0) = [−L−l, −c, 0…] puts y_d(0) at the origin (§4.5)."""
    g = P4.geometry
    q = np.array([-g.L - g.l, -g.c, 0, 0, 0, 0, 0])
    np.testing.assert_allclose(out.look_ahead(P4, q), [0.0, 0.0], atol=1e-15)
