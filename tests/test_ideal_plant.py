"""Ideal plant: energy, DAE residual of λ̂, exact uncertainty inertia, no slip, actuation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovertrac.model import full
from rovertrac.params import builtin
from sil.plants.ideal import IdealPlant, IdealUncertainty, uncertain_terms

P4 = builtin("thesis-ch4")


@pytest.mark.parametrize("n_inputs", [7, 8])
def test_zero_torque_conserves_kinetic_energy(n_inputs):
    """τ = 0, no uncertainty: ½ q̂̇ᵀ M̂ q̂̇ is constant (settles the Ĉ sign, thesis-errata item 2)."""
    q0 = np.zeros(11)
    q0[10] = 0.3
    pl = IdealPlant(P4, dt=2e-3, n_inputs=n_inputs, qhat0=q0, eta0=[10.0, 0.4])
    E0 = pl.kinetic_energy()
    for _ in range(10000):  # 20 s
        pl.step(np.zeros(6), np.zeros(2))
    assert abs(pl.kinetic_energy() - E0) / E0 <= 1e-6
    assert abs(pl.qhat[2]) > 1.0  # it did turn: the test exercised the yaw coupling


def test_printed_coriolis_sign_would_not_conserve_energy():
    """The printed '+' in Ĉ (Appendix A) gives a nonzero power ηᵀ(Ṁr − 2Cr)η; '−' gives 0."""
    rng = np.random.default_rng(3)
    th, qd = 0.7, rng.normal(size=11)
    dM = full.mass_matrix_dtheta(P4, th)
    C_minus = full.coriolis_matrix(P4, th, qd)
    C_plus = dM * qd[2]
    C_plus[2, :] += 0.5 * (qd @ dM)
    Mdot = dM * qd[2]
    assert abs(qd @ (Mdot - 2 * C_minus) @ qd) < 1e-10
    assert abs(qd @ (Mdot - 2 * C_plus) @ qd) > 1e-3


@pytest.mark.parametrize("n_inputs", [7, 8])
@pytest.mark.parametrize("unc", [IdealUncertainty(), IdealUncertainty.all()], ids=["nominal", "uncertain"])
def test_lambda_satisfies_dae_residual(n_inputs, unc):
    rng = np.random.default_rng(n_inputs)
    for k in range(10):
        q0 = rng.uniform(-2, 2, 11)
        q0[10] = rng.uniform(-0.6, 0.6)
        pl = IdealPlant(P4, dt=1e-3, n_inputs=n_inputs, uncertainty=unc, qhat0=q0, eta0=rng.uniform(-5, 5, 2))
        for _ in range(3):
            pl.step(rng.normal(size=6) * 30, rng.normal(size=2) * 5)
        r = pl.dae_residual()
        assert np.max(np.abs(r)) <= 1e-9 * (1 + np.max(np.abs(pl.multipliers())))
        tr = pl.truth()
        assert tr.extra["lambda_hat"].shape == (9,)
        assert np.all(np.isnan(tr.force_wheel[:, 2]))


def test_wheel_forces_add_up_to_the_momentum_rate():
    """Σ ground forces (world) = rate of linear momentum (M̂ q̂̈ + Ĉ q̂̇)[0:2]; checks the
    reading of λ̂ as wheel forces and the centre split."""
    pl = IdealPlant(P4, dt=1e-3, n_inputs=8, qhat0=np.r_[np.zeros(10), 0.25], eta0=[5.0, 0.1])
    rng = np.random.default_rng(0)
    for _ in range(5):
        pl.step(rng.normal(size=6) * 40, rng.normal(size=2) * 5)
    tr = pl.truth()
    q = pl.qhat
    steer = [q[10], q[4], 0, 0, 0, 0]
    total = np.zeros(2)
    for i in range(6):
        a = q[2] + steer[i]
        fl, ft = tr.force_wheel[i, 0], tr.force_wheel[i, 1]
        total += fl * np.array([math.cos(a), math.sin(a)]) + ft * np.array([-math.sin(a), math.cos(a)])
    _, _, qdd, M, h, _ = pl._accel(pl.t, q, pl.eta, pl._tau8)
    np.testing.assert_allclose(total, (M @ qdd + h)[:2], rtol=1e-9, atol=1e-9)


def test_no_slip_by_construction():
    pl = IdealPlant(P4, dt=1e-3, n_inputs=7, uncertainty=IdealUncertainty.all(), qhat0=np.r_[np.zeros(10), 0.3],
                    eta0=[8.0, 0.2])
    for _ in range(200):
        pl.step(np.full(6, 20.0), np.array([3.0, 0.0]))
    s = pl.truth().slip_vel
    np.testing.assert_allclose(s[:4], 0.0, atol=1e-12)  # front and centre: no slip
    np.testing.assert_allclose(s[4:, 0], 0.0, atol=1e-12)  # rear: rolls, skids sideways
    assert np.allclose(s[4:, 1], -P4.geometry.L0 * pl.qhat_dot[2], atol=1e-12)


def test_seven_inputs_ignore_the_starboard_steering_torque():
    a = IdealPlant(P4, n_inputs=7, eta0=[3.0, 0.1])
    b = IdealPlant(P4, n_inputs=7, eta0=[3.0, 0.1])
    c = IdealPlant(P4, n_inputs=8, eta0=[3.0, 0.1])
    for _ in range(50):
        a.step(np.ones(6), [2.0, 0.0])
        b.step(np.ones(6), [2.0, 9.0])
        c.step(np.ones(6), [2.0, 9.0])
    np.testing.assert_array_equal(a.qhat, b.qhat)
    assert not np.allclose(a.qhat, c.qhat)
    assert a.qhat[4] == pytest.approx(full.ackermann(P4, a.qhat[10])[0], abs=1e-15)


def _world_points(p, qh, t):
    """Independent kinematics: world positions (3D) of the payload and the unbalanced mass."""
    u, g = p.uncertainty, p.geometry
    th = qh[2]
    R = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    rl = np.array([u.xl_amp * np.cos(u.w_payload * t), u.yl_amp * np.sin(u.w_payload * t)])
    ru = np.array([u.Ru * np.cos(qh[5]), g.c])
    pl = np.r_[qh[:2] + R @ rl, 0.0]
    pu = np.r_[qh[:2] + R @ ru, -u.Ru * np.sin(qh[5])]
    return pl, pu


def test_uncertainty_inertia_matches_independent_kinematics():
    """ΔM̂ q̂̈ + Δh = Σ m Jᵀ a + ṁ Jᵀ v (+ d/dt(Izl θ̇) on θ), with J and a by finite differences
    of world positions along q̂(s) = q̂ + q̂̇ s + ½ q̂̈ s² at time t + s."""
    p = P4
    u = p.uncertainty
    rng = np.random.default_rng(1)
    for _ in range(5):
        qh, qd, qdd, t = rng.uniform(-2, 2, 11), rng.normal(size=11), rng.normal(size=11), rng.uniform(0, 20)
        dM, dh, Q = uncertain_terms(p, IdealUncertainty(True, True, False), t, qh, qd)
        path = lambda s: qh + qd * s + 0.5 * qdd * s * s
        hs = 1e-4
        pts = [_world_points(p, path(s), t + s) for s in (-hs, 0.0, hs)]
        ml = u.ml
        mu = u.mu0 - u.mu_amp * np.cos(u.w_mu * t)
        mud = u.mu_amp * u.w_mu * np.sin(u.w_mu * t)
        expect = np.zeros(11)
        for k, (m, md) in enumerate(((ml, 0.0), (mu, mud))):
            a = (pts[2][k] - 2 * pts[1][k] + pts[0][k]) / hs**2
            v = (pts[2][k] - pts[0][k]) / (2 * hs)
            J = np.zeros((3, 11))
            for j in range(11):
                e = np.zeros(11)
                e[j] = 1e-6
                J[:, j] = (_world_points(p, qh + e, t)[k] - _world_points(p, qh - e, t)[k]) / 2e-6
            expect += m * J.T @ a + md * J.T @ v
        Iz = u.Izl0 - u.Izl_amp * np.cos(u.w_Izl * t)
        Izd = u.Izl_amp * u.w_Izl * np.sin(u.w_Izl * t)
        expect[2] += Iz * qdd[2] + Izd * qd[2]
        np.testing.assert_allclose(dM @ qdd + dh, expect, atol=2e-5 * (1 + np.abs(expect).max()))
        assert Q[5] == pytest.approx(mu * p.inertia.gu * u.Ru * np.cos(qh[5]))  # −Δĝ (4.44)


def _printed_442(u, c, t, th, psi):
    """ΔM̂ as printed in (4.42), Table 4.1 time laws, at time t, yaw θ and port-centre wheel angle ψ1."""
    xl, yl = u.xl_amp * np.cos(t / 3), u.yl_amp * np.sin(t / 3)
    Iz = u.Izl0 - u.Izl_amp * np.cos(t / 2)
    mu = u.mu0 - u.mu_amp * np.cos(5 * t)
    Ru, ml = u.Ru, u.ml
    pr = np.zeros((11, 11))
    pr[0, 0] = pr[1, 1] = ml + mu
    pr[0, 2] = pr[2, 0] = -ml * xl * np.sin(th) - (c * mu + ml * yl) * np.cos(th)
    pr[0, 5] = pr[5, 0] = -mu * Ru * np.sin(psi)
    pr[1, 2] = pr[2, 1] = ml * xl * np.cos(th) - (c * mu + ml * yl) * np.sin(th)
    pr[2, 2] = Iz + c**2 * mu + ml * (xl**2 + yl**2)
    pr[2, 5] = pr[5, 2] = c * mu * Ru * np.cos(th) * np.sin(psi)
    pr[5, 5] = mu * Ru**2
    return pr


def test_uncertainty_mass_matrix_equals_printed_442_where_it_is_unambiguous():
    """At θ = 0 and ψ1 = π/2 the documented departures from (4.42) vanish; all entries agree."""
    p = P4
    u, c = p.uncertainty, p.geometry.c
    t = 1.3
    qh = np.zeros(11)
    qh[5] = np.pi / 2
    dM, _, _ = uncertain_terms(p, IdealUncertainty(True, True, False), t, qh, np.zeros(11))
    np.testing.assert_allclose(dM, _printed_442(u, c, t, 0.0, np.pi / 2), atol=1e-12)


def test_rear_lateral_friction_sign():
    """(4.45) as printed: −ϖr sgn(θ̇) along Ĵd = [−sθ, cθ, −L0]. The rear axle slides with
    lateral velocity −L0 θ̇, so the printed force has positive power (it pushes); the
    dissipative option has negative power. Both have magnitude ϖr at the rear axle."""
    for dissipative, sign in ((False, 1.0), (True, -1.0)):
        unc = IdealUncertainty(rear_lateral=True, rear_lateral_dissipative=dissipative)
        pl = IdealPlant(P4, n_inputs=8, uncertainty=unc, qhat0=np.r_[np.zeros(10), 0.3], eta0=[5.0, 0.0])
        qd = pl.qhat_dot
        _, _, Q = uncertain_terms(P4, unc, 0.0, pl.qhat, qd)
        assert qd[2] > 0
        assert Q[2] == pytest.approx(sign * P4.geometry.L0 * P4.uncertainty.rear_lateral_N)
        power = Q @ qd
        assert power == pytest.approx(sign * P4.uncertainty.rear_lateral_N * P4.geometry.L0 * qd[2])
        tr = pl.truth()
        assert tr.force_wheel[4, 1] + tr.force_wheel[5, 1] == pytest.approx(-sign * P4.uncertainty.rear_lateral_N)


def test_sensors_are_perfect_and_reset_restores():
    q0 = np.r_[1.0, 2.0, 0.3, np.zeros(7), 0.2]
    pl = IdealPlant(P4, n_inputs=7, qhat0=q0, eta0=[2.0, 0.0])
    m = pl.sensors()
    np.testing.assert_allclose(m.qhat()[[0, 1, 2, 10]], q0[[0, 1, 2, 10]])
    np.testing.assert_allclose(m.qhat_dot(), pl.qhat_dot)
    for _ in range(10):
        pl.step(np.ones(6), [1.0, 0.0])
    pl.reset()
    assert pl.t == 0.0 and np.allclose(pl.qhat[[0, 1, 2, 10]], q0[[0, 1, 2, 10]])


def test_plant_accel_matches_the_full_model_terms():
    """The plant's closed-form Ĉ q̂̇ equals rovertrac.model.full's matrix, and η̇ solves the projection."""
    rng = np.random.default_rng(5)
    pl = IdealPlant(P4, n_inputs=8, qhat0=np.r_[rng.uniform(-1, 1, 10), 0.2], eta0=[4.0, -0.3])
    tau8 = rng.normal(size=8)
    qd, eta_dot, qdd, M, h, Q = pl._accel(0.0, pl.qhat, pl.eta, tau8)
    np.testing.assert_allclose(h, full.coriolis_matrix(P4, pl.qhat[2], qd) @ qd, atol=1e-12)
    np.testing.assert_allclose(M, full.mass_matrix(P4, pl.qhat[2]), atol=0)
    A = full.constraint_matrix(P4, pl.qhat)
    np.testing.assert_allclose(A @ qd, 0.0, atol=1e-12)


def test_printed_inertia_variant_is_442_with_lagrange_forces():
    """inertia_model="printed": ΔM̂ equals (4.42) at any state, and the force is Lagrange's
    d/dt(ΔM̂ q̂̇) − ½ ∂(q̂̇ᵀ ΔM̂ q̂̇)/∂q̂ (finite differences along a path)."""
    p = P4
    unc = IdealUncertainty(payload=True, unbalanced_wheel=True, inertia_model="printed")
    u, c = p.uncertainty, p.geometry.c
    rng = np.random.default_rng(4)
    for _ in range(4):
        qh, qd, qdd, t = rng.uniform(-2, 2, 11), rng.normal(size=11), rng.normal(size=11), rng.uniform(0, 20)
        dM, dh, _ = uncertain_terms(p, unc, t, qh, qd)
        th, psi = qh[2], qh[5]
        np.testing.assert_allclose(dM, _printed_442(u, c, t, th, psi), atol=1e-12)
        Mof = lambda q, s: uncertain_terms(p, unc, s, q, qd)[0]
        h = 1e-5
        path = lambda s: qh + qd * s + 0.5 * qdd * s * s
        dmom = (Mof(path(h), t + h) @ (qd + qdd * h) - Mof(path(-h), t - h) @ (qd - qdd * h)) / (2 * h)
        grad = np.array([(qd @ Mof(qh + e, t) @ qd - qd @ Mof(qh - e, t) @ qd) / (2 * h) for e in np.eye(11) * h])
        np.testing.assert_allclose(dM @ qdd + dh, dmom - 0.5 * grad, atol=1e-5 * (1 + np.abs(dmom).max()))
    with pytest.raises(ValueError, match="inertia_model"):
        IdealUncertainty(inertia_model="other")


class _Fresh(IdealPlant):
    """The ideal plant without its per-state memos: every term computed anew where it is used."""

    def _state_now(self):
        A = full.constraint_matrix(self.params, self._q)
        return self._terms(self.t, self._q, self._eta), A, A @ A.T

    def _now(self):
        terms, A, AAt = self._state_now()
        acc = self._accel(self.t, self._q, self._eta, self._tau8, terms)
        _, _, qdd, M, h, Q = acc
        return acc, A, np.linalg.solve(AAt, A @ (M @ qdd + h - Q))


def test_the_state_memos_change_no_number_and_see_a_state_set_from_outside():
    """A state's torque-free terms are computed once (its readouts and the step that starts from
    it share them): with every uncertainty on, the measurements, multipliers, DAE residual and
    states of 300 steps, each read before and after its torque changes, are those of the plant
    that computes everything anew, bit for bit; and a state written in place from outside (the
    same arrays) is read anew."""
    rng = np.random.default_rng(7)
    q0 = np.zeros(11)
    q0[10] = 0.2
    plants = [cls(P4, dt=5e-3, n_inputs=8, uncertainty=IdealUncertainty.all(), qhat0=q0, eta0=[4.0, 0.1])
              for cls in (IdealPlant, _Fresh)]

    def read(pl):
        m = pl.sensors()
        return [m.base_xy, m.base_vel_xy, m.accel, m.gyro, m.wheel_rate, m.suspension, pl.multipliers(),
                pl.dae_residual(), pl.qhat, pl.eta]

    for _ in range(300):
        tw, ts = rng.normal(0.0, 20.0, 6), rng.normal(0.0, 5.0, 2)
        got = []
        for pl in plants:
            a = read(pl)
            pl.step(tw, ts)
            got.append(a + read(pl))
        for x, y in zip(*got):
            np.testing.assert_array_equal(x, y)
    memo, fresh = plants
    for arr, k, f in (("_eta", 0, 1.01), ("_q", 2, 1.1)):  # in place: the same arrays, another state
        before = memo.multipliers()
        for pl in plants:
            getattr(pl, arr)[k] *= f
        assert not np.array_equal(memo.multipliers(), before), arr
        np.testing.assert_array_equal(memo.multipliers(), fresh.multipliers())
        np.testing.assert_array_equal(memo.sensors().accel, fresh.sensors().accel)
        memo.step(np.ones(6), np.zeros(2))
        fresh.step(np.ones(6), np.zeros(2))
        np.testing.assert_array_equal(memo.qhat, fresh.qhat)
