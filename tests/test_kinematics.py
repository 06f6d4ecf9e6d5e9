"""The state kernel (rovertrac.model.kinematics) equals the matrix models on random states.

The oracle is independent of the kernel's closed forms: Mr, Cr η, Br from the restriction
(3.6)-(3.8) of M̂, Ĉ, B̂ (model/tracking.py on Q1, model/traction.py on Q2); N̂ spans ker Â
(3.33); the time derivatives (Ṅ̂ η, ẏ, Ḟ η, fA', fA'', ∂N̂4,1/∂δp) by central finite differences
along the motion q̂̇ = N̂ η.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovertrac.model import full, output as out, tracking as q1, traction as q2
from rovertrac.model.kinematics import StateKernel, StateScalars, fr_spin_ratio, fr_spin_ratio_at
from rovertrac.params import builtin

PARAMS = ["thesis-ch4", "thesis-ch5", "thesis-ch5-case2"]


def _states(seed, n=40):
    """(θ, δp, ψ̇p, δ̇p): yaw over the full circle, steering within ±0.7 rad."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield (float(rng.uniform(-math.pi, math.pi)), float(rng.uniform(-0.7, 0.7)), float(rng.uniform(-8, 8)),
               float(rng.uniform(-1.5, 1.5)))


def _q1(p, th, dp, rng):
    """Q1 coordinates with θ (3.41) = th."""
    g = p.geometry
    mean = rng.uniform(-3, 3)
    half = g.c / g.Rw * th
    return np.array([rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-3, 3), mean - half, mean + half,
                     rng.uniform(-3, 3), dp])


def _qhat(p, th, dp, rng):
    qh = rng.uniform(-3, 3, 11)
    qh[2], qh[10] = th, dp
    qh[4] = full.ackermann(p, dp)[0]
    return qh


@pytest.mark.parametrize("pname", PARAMS)
def test_reduced_model_equals_the_matrix_restriction_on_q1_and_q2(pname):
    p = builtin(pname)
    kern = StateKernel(p)
    rng = np.random.default_rng(1)
    for th, dp, e0, e1 in _states(2):
        q = _q1(p, th, dp, rng)
        assert q1.theta_of(p, q) == pytest.approx(th, abs=1e-12)
        th_q = q1.theta_of(p, q)
        s = kern(th_q, dp, e0, e1)
        for n in (7, 8):
            d = q1.q1_dynamics(p, q, [e0, e1], n)
            np.testing.assert_allclose(s.Mr(), d.Mr, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(s.Cr_eta(), d.Cr_eta, rtol=1e-11, atol=1e-10)
            np.testing.assert_allclose(s.Br(n), d.Br, atol=1e-14)
        # Q2 at the same (θ, δp, η): θ a coordinate
        q2c = np.concatenate([q[:2], [th_q], rng.uniform(-3, 3, 6), [dp]])
        d2 = q2.q2_dynamics(p, q2c, [e0, e1])
        np.testing.assert_allclose(s.Mr(), d2.Mr, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(s.Cr_eta(), d2.Cr_eta, rtol=1e-11, atol=1e-10)
        np.testing.assert_allclose(s.Br(7), d2.Br, atol=1e-14)
        # output terms (3.46), (3.47), (3.20), (3.21)
        np.testing.assert_allclose(s.F(), out.decoupling_matrix(p, q), atol=1e-14)
        np.testing.assert_allclose(s.w(), out.drift_w(p, q, [e0, e1]), rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose([s.ydot_x, s.ydot_y], out.decoupling_matrix(p, q) @ [e0, e1], atol=1e-13)
        np.testing.assert_allclose(kern.look_ahead(s, q[0], q[1]), out.look_ahead(p, q), atol=1e-13)
        # the null basis: N̂ = J N on Q1 and Â N̂ = 0 (3.33)
        np.testing.assert_allclose(s.null_hat(), q1.null_basis_hat(p, q), atol=1e-14)
        A = full.constraint_matrix(p, _qhat(p, th_q, dp, rng))
        np.testing.assert_allclose(A @ s.null_hat(), 0.0, atol=1e-14)


def test_ackermann_against_the_printed_map_and_finite_differences():
    """fA = atan(tan δ / (1 + 2c tan δ / L)) (3.34) as printed, fA' and fA'' by central differences."""
    for pname in PARAMS:
        p = builtin(pname)
        kern, k = StateKernel(p), 2.0 * p.geometry.c / p.geometry.L
        for dp in np.linspace(-0.7, 0.7, 29):
            fa, dfa, d2fa = kern.ackermann(float(dp))
            t = math.tan(dp)
            assert fa == pytest.approx(math.atan(t / (1.0 + k * t)), abs=1e-14)
            h = 1e-5
            f = lambda x: kern.ackermann(x)[0]  # noqa: E731
            g = lambda x: kern.ackermann(x)[1]  # noqa: E731
            assert dfa == pytest.approx((f(dp + h) - f(dp - h)) / (2 * h), abs=1e-9)
            assert d2fa == pytest.approx((g(dp + h) - g(dp - h)) / (2 * h), abs=1e-8)
            assert full.ackermann(p, float(dp)) == (fa, dfa, d2fa)  # one formula for the matrix models too


def test_fr_spin_ratio_derivative_by_finite_differences():
    p = builtin("thesis-ch5")
    for dp in np.linspace(-0.7, 0.7, 29):
        n41, dn41 = fr_spin_ratio_at(p, float(dp))
        h = 1e-6
        num = (fr_spin_ratio_at(p, dp + h)[0] - fr_spin_ratio_at(p, dp - h)[0]) / (2 * h)
        assert dn41 == pytest.approx(num, abs=1e-8)
        # and N̂4,1 is the FR spin rate that keeps FR rolling: Â row 5 (3.33) on N̂'s first column
        k = 2.0 * p.geometry.c / p.geometry.L
        ds, dfa, _ = full.ackermann(p, float(dp))
        assert fr_spin_ratio(k, math.sin(dp), math.cos(dp), math.sin(ds), math.cos(ds), dfa) == (n41, dn41)


@pytest.mark.parametrize("pname", PARAMS)
def test_time_derivatives_by_finite_differences_along_the_motion(pname):
    """Ṅ̂ η (3.7), ẏ = F η (3.21) and w = Ḟ η (3.20) against central differences along
    θ̇ = (Rw/L) sin δp ψ̇p, δ̇p (η held: these terms are the derivative at fixed η)."""
    p = builtin(pname)
    kern = StateKernel(p)
    rng = np.random.default_rng(5)
    h = 1e-6
    for th, dp, e0, e1 in _states(7, 25):
        s = kern(th, dp, e0, e1)
        thd = s.thp * e0
        eta = np.array([e0, e1])
        sp_, sm_ = kern(th + h * thd, dp + h * e1, e0, e1), kern(th - h * thd, dp - h * e1, e0, e1)
        nd = (sp_.null_hat() - sm_.null_hat()) / (2 * h) @ eta
        np.testing.assert_allclose(s.null_hat_dot_eta(), nd, rtol=1e-6, atol=1e-6 * (1 + np.abs(nd).max()))
        Fd = (sp_.F() - sm_.F()) / (2 * h) @ eta
        np.testing.assert_allclose(s.w(), Fd, rtol=1e-6, atol=1e-7 * (1 + np.abs(Fd).max()))
        # ẏ: y along q̂̇ = N̂ η (positions move too)
        q = _q1(p, th, dp, rng)
        qd = q1.null_basis(p, q) @ eta
        yd = (out.look_ahead(p, q + h * qd) - out.look_ahead(p, q - h * qd)) / (2 * h)
        np.testing.assert_allclose([s.ydot_x, s.ydot_y], yd, rtol=1e-6, atol=1e-7 * (1 + np.abs(yd).max()))


def test_from_state_is_the_kernel_and_frozen():
    p = builtin("thesis-ch5")
    s = StateScalars.from_state(p, 0.3, -0.2, (2.0, 0.1))
    assert s == StateKernel(p)(0.3, -0.2, 2.0, 0.1)
    with pytest.raises(AttributeError):
        s.Mr00 = 1.0


@pytest.mark.parametrize("name", PARAMS)
def test_spins_at_yaw_keep_the_mean_and_give_the_yaw_by_3_41(name):
    """(3.41) solved for (ψ1, ψ2) and read back: the mean is kept and θ = Rw/(2c)(ψ2 − ψ1)."""
    from rovertrac.model.kinematics import spins_at_yaw, yaw_of_spins

    g = builtin(name).geometry
    rng = np.random.default_rng(7)
    for _ in range(200):
        p1, p2, th = rng.uniform(-50, 50), rng.uniform(-50, 50), rng.uniform(-3 * math.pi, 3 * math.pi)
        s1, s2 = spins_at_yaw(g.c / g.Rw, p1, p2, th)
        assert 0.5 * (s1 + s2) == pytest.approx(0.5 * (p1 + p2), abs=1e-12)
        assert yaw_of_spins(g.Rw / (2.0 * g.c), s1, s2) == pytest.approx(th, abs=1e-12)


@pytest.mark.parametrize("name", PARAMS)
def test_drive_speed_is_the_base_row_of_the_null_basis_and_its_derivative(name):
    """a(δp) = |[ẋb, ẏb]| / ψ̇p of the matrix null basis (3.45) and ∂a/∂δp by central differences."""
    from rovertrac.model.kinematics import drive_speed

    p = builtin(name)
    g = p.geometry
    rng = np.random.default_rng(8)
    for th, dp, _, _ in _states(9, 30):
        a, da = drive_speed(g.Rw / g.L, g.L, g.c, math.sin(dp), math.cos(dp))
        N = q1.null_basis(p, _q1(p, th, dp, rng))
        assert a * math.cos(th) == pytest.approx(N[0, 0], rel=1e-12, abs=1e-15)
        assert a * math.sin(th) == pytest.approx(N[1, 0], rel=1e-12, abs=1e-15)
        h = 1e-6
        ap = drive_speed(g.Rw / g.L, g.L, g.c, math.sin(dp + h), math.cos(dp + h))[0]
        am = drive_speed(g.Rw / g.L, g.L, g.c, math.sin(dp - h), math.cos(dp - h))[0]
        assert da == pytest.approx((ap - am) / (2 * h), rel=1e-6, abs=1e-9)
