"""Linearising chain u → μ (3.23) → u_f (3.12) → τ∥ (5.8)."""

from __future__ import annotations

import numpy as np
import pytest

from rovertrac.linearize import FastLinearizer, linearize, right_pinv
from rovertrac.model import output as out, tracking as tr
from rovertrac.params import builtin


def _state(seed):
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-3, 3, 4), rng.uniform(-0.6, 0.6, 1)])
    return q, rng.uniform(-40, 40, 1).tolist() + rng.uniform(-2, 2, 1).tolist(), rng.uniform(-3, 3, 2)


@pytest.mark.parametrize("n_inputs", [7, 8])
@pytest.mark.parametrize("pname", ["thesis-ch4", "thesis-ch5"])
def test_linearising_feedback_gives_ydd_equal_u(n_inputs, pname):
    """Applying τ∥ to the nominal reduced dynamics (3.8) yields ÿ = F η̇ + w = u (3.24)."""
    p = builtin(pname)
    for seed in range(20):
        q, eta, u = _state(seed)
        lin = linearize(p, q, eta, u, n_inputs)
        d = tr.q1_dynamics(p, q, eta, n_inputs)
        eta_dot = np.linalg.solve(d.Mr, d.Br @ lin.tau_par - d.Cr_eta)  # (3.8)
        ydd = out.decoupling_matrix(p, q) @ eta_dot + out.drift_w(p, q, eta)  # (3.22)
        np.testing.assert_allclose(ydd, u, atol=1e-9)
        np.testing.assert_allclose(d.Br @ lin.tau_par, lin.u_f, atol=1e-9)  # τ∥ solves (3.12)
        np.testing.assert_allclose(eta_dot, lin.mu, atol=1e-9)


def test_right_pinv_is_minimum_norm_right_inverse():
    p = builtin("thesis-ch5")
    q, eta, _ = _state(1)
    Br = tr.q1_dynamics(p, q, eta, 7).Br
    P = right_pinv(Br)
    np.testing.assert_allclose(Br @ P, np.eye(2), atol=1e-12)
    np.testing.assert_allclose(P, np.linalg.pinv(Br), atol=1e-12)


@pytest.mark.parametrize("n_inputs", [7, 8])
@pytest.mark.parametrize("pname", ["thesis-ch4", "thesis-ch5-case2"])
def test_fast_linearizer_matches_reference(n_inputs, pname):
    p = builtin(pname)
    fast = FastLinearizer(p, n_inputs)
    for seed in range(30):
        q, eta, u = _state(seed)
        ref = linearize(p, q, eta, u, n_inputs)
        mu, uf, tau, F, w, Mr, Cr_eta, Br = fast(tr.theta_of(p, q), q[6], eta[0], eta[1], u[0], u[1])
        scale = 1 + np.abs(ref.tau_par).max()
        np.testing.assert_allclose(tau, ref.tau_par, atol=1e-10 * scale)
        np.testing.assert_allclose(mu, ref.mu, atol=1e-10 * (1 + np.abs(ref.mu).max()))
        np.testing.assert_allclose(uf, ref.u_f, atol=1e-10 * scale)
        np.testing.assert_allclose(F, ref.F, atol=1e-13)
        np.testing.assert_allclose(w, ref.w, atol=1e-11)
        np.testing.assert_allclose(Mr, ref.Mr, atol=1e-10)
        np.testing.assert_allclose(Cr_eta, ref.Cr_eta, atol=1e-9)
        np.testing.assert_allclose(Br, ref.Br, atol=1e-13)
    with pytest.raises(AttributeError):
        fast._L = 3.0
    with pytest.raises(ValueError):
        FastLinearizer(p, 6)
