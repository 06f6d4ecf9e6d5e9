"""Slope terms (S1)-(S4) of rovertrac.estimation and the balances behind (5.14)-(5.15).

Every check here is independent of the estimator's own algebra: the potential energy's finite
difference for (S1), the 10x10 matrix reference with the generalized force of (6.11) for (S2),
and rigid-body statics / whole-body moment balance written from the wheel positions for (5.15),
(S3), (S4) - never Ψ or :func:`rovertrac.estimation.normal_force_residuals`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from rovertrac import estimation as es
from rovertrac.model import traction as q2m
from rovertrac.model.full import ackermann
from rovertrac.params import builtin

P5 = builtin("thesis-ch5")
DEG = math.pi / 180.0
# (roll, pitch) [deg]: level, straight inclines up and down (β < 0 nose up), cross-slopes, both
ATTITUDES = [(0, 0), (0, -5), (0, -10), (0, -20), (0, 10), (5, 0), (10, 0), (-20, 0), (10, -10), (-5, 20)]


def _potential(p, xb, yb, th, gw):
    """V = −Σ m_j g_w · r_j [J] of the in-plane gravity g_w (plane axes, fixed in the world),
    from the body positions (not M̂)."""
    g, m = p.geometry, p.inertia
    ct, st = math.cos(th), math.sin(th)
    pts = [(m.mr, (g.xcm, g.ycm))] + [(m.mw, tuple(xy)) for xy in g.wheel_xy()]
    V = 0.0
    for mass, (bx, by) in pts:
        r = np.array([xb + ct * bx - st * by, yb + st * bx + ct * by])
        V -= mass * gw @ r
    return V


@pytest.mark.parametrize("roll, pitch", ATTITUDES)
def test_gravity_force_is_the_potential_gradient(roll, pitch):
    """(S1): Q_g = −∂V/∂(xb, yb, θ), central differences (h = 1e-6; V is quadratic-free in xb, yb)."""
    gb = es.gravity_in_body(P5.inertia.gu, roll * DEG, pitch * DEG)
    assert np.linalg.norm(gb) == pytest.approx(P5.inertia.gu, rel=1e-14)
    rng = np.random.default_rng(abs(roll * 100 + pitch))
    for _ in range(5):
        xb, yb, th = rng.uniform(-5, 5), rng.uniform(-5, 5), rng.uniform(-math.pi, math.pi)
        Q = es.gravity_generalized_force(P5, th, gb)
        gw = np.array([math.cos(th) * gb[0] - math.sin(th) * gb[1], math.sin(th) * gb[0] + math.cos(th) * gb[1]])
        h = 1e-6
        fd = [-(_potential(P5, xb + h, yb, th, gw) - _potential(P5, xb - h, yb, th, gw)) / (2 * h),
              -(_potential(P5, xb, yb + h, th, gw) - _potential(P5, xb, yb - h, th, gw)) / (2 * h),
              -(_potential(P5, xb, yb, th + h, gw) - _potential(P5, xb, yb, th - h, gw)) / (2 * h)]
        np.testing.assert_allclose(Q[:3], fd, atol=1e-5 * (1 + np.max(np.abs(fd))))
        assert np.all(Q[3:] == 0.0)


@pytest.mark.parametrize("roll, pitch", ATTITUDES)
def test_fast_slope_terms_equal_the_matrix_reference(roll, pitch):
    """(S2), (S3): the scalar hot path with g_body == λ = V + D τ + G Jᵀ Q_g on the 10x10 model,
    h with the same generalized force, n = (g_n/gu) k + Φ λ + Π τ (zcm = 0)."""
    gb = es.gravity_in_body(P5.inertia.gu, roll * DEG, pitch * DEG)
    est = es.TractionEstimator.from_params(P5)
    nfm = es.normal_force_model(P5)
    rng = np.random.default_rng(abs(700 + roll - pitch))
    for _ in range(8):
        q = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-math.pi, math.pi, 1), rng.uniform(-3, 3, 6),
                            rng.uniform(-0.5, 0.5, 1)])
        eta = np.array([rng.uniform(0.0, 8.0), rng.uniform(-0.5, 0.5)])
        tau = rng.uniform(-40, 40, 7)
        d = q2m.q2_dynamics(P5, q, eta)
        fg = d.J.T @ es.gravity_generalized_force(P5, q[2], gb)
        lam = es.tractive_forces(d, tau, fg)  # (6.11) form
        h = es.required_wrench(P5, d, tau, fg)
        k, Phi, Pi = es.normal_force_terms(nfm, P5, q[9])
        n = (-gb[2] / P5.inertia.gu) * k + Phi @ lam + Pi @ tau
        s = est.kinematics(q[2], q[9], eta[0], eta[1])
        lam0, hf, _, n0, _, _, _ = est.forces(s, tau, 0.0, gb)
        scale = 1.0 + np.max(np.abs(lam))
        np.testing.assert_allclose(lam0, lam, atol=1e-10 * scale)
        np.testing.assert_allclose(hf, h, atol=1e-10 * (1 + np.max(np.abs(h))))
        np.testing.assert_allclose(n0, n, atol=1e-10 * scale)
        # level ground: the slope-aware form is the thesis' form, bit for bit
        if roll == 0 and pitch == 0:
            flat = est.forces(s, tau, 0.0, None)
            assert list(flat[0]) == list(lam0) and list(flat[3]) == list(n0)


def _wheel_forces_body(p, dp, lam, n_sil):
    """(6, 3) ground forces [Fx, Fy, Fz] in body axes per wheel FL..RR from λ (thesis order) and
    the normal forces in wheel order: long along each wheel's heading, FL lateral along its axle
    (the thesis' front lateral λ), the centre lateral split equally, FR and rear lateral 0."""
    ds = ackermann(p, dp)[0]
    head = np.array([dp, ds, 0, 0, 0, 0])
    lon = lam[es.LAMBDA_LONG_OF_WHEEL]
    F = np.zeros((6, 3))
    F[:, 0] = lon * np.cos(head)
    F[:, 1] = lon * np.sin(head)
    F[0, 0] += -math.sin(dp) * lam[0]
    F[0, 1] += math.cos(dp) * lam[0]
    F[2:4, 1] += 0.5 * lam[1]
    F[:, 2] = n_sil
    return F, head


def _balance(p, dp, lam, n_thesis, tau7, g_body, spinup=None):
    """Net force (3,) [N] and moment about the body origin at axle height (3,) [N m] on the
    whole rover: ground forces at the contact points (x_i, y_i, −Rw), gravity g_body on the
    chassis at (xcm, ycm, zcm) and on the wheels at their centres; ``spinup`` (6,) [N m] the
    wheels' Jwy ψ̈ (their angular-momentum rate about their axles), 0 at rest."""
    g, m = p.geometry, p.inertia
    n_sil = np.asarray(n_thesis)[es.N_OF_WHEEL]
    F, head = _wheel_forces_body(p, dp, lam, n_sil)
    xy = g.wheel_xy()
    pts = np.column_stack([xy, np.full(6, -g.Rw)])
    gb = np.asarray(g_body)
    force = F.sum(axis=0) + (m.mr + 6 * m.mw) * gb
    moment = np.cross(pts, F).sum(axis=0) + np.cross([g.xcm, g.ycm, g.zcm], m.mr * gb)
    moment += np.cross(np.column_stack([xy, np.zeros(6)]), m.mw * gb).sum(axis=0)
    if spinup is not None:  # d/dt of the wheels' spin angular momentum, along each axle (cos δ, sin δ)·(−sin, cos)
        axle = np.column_stack([-np.sin(head), np.cos(head), np.zeros(6)])
        moment -= (np.asarray(spinup)[:, None] * axle).sum(axis=0)
    return force, moment


@pytest.mark.parametrize("zcm", [0.0, 0.3])
@pytest.mark.parametrize("roll, pitch", ATTITUDES)
def test_static_balance_on_slopes(roll, pitch, zcm):
    """At rest on a slope, held by torques that keep η̇ = 0 plus any W τa: the slope-aware λ̂
    (S2) and n̂ (S3)-(S4) put the whole rover in static equilibrium (all six equations), at
    0, 5, 10, 20 deg inclines and cross-slopes, with the CoM at axle height and 0.3 m above it.
    The thesis-flat estimates violate it on any slope (their ΣN = m gu)."""
    p = P5.with_overrides({"geometry": {"zcm": zcm}})
    gb = es.gravity_in_body(p.inertia.gu, roll * DEG, pitch * DEG)
    est = es.TractionEstimator.from_params(p)
    rng = np.random.default_rng(3)
    W = p.inertia.mr * p.inertia.gu + 6 * p.inertia.mw * p.inertia.gu
    for dp in (0.0, 0.25, -0.4):
        th = rng.uniform(-math.pi, math.pi)
        s = est.kinematics(th, dp, 0.0, 0.0)
        _, Br = est.reduced_matrices(s)[1:]
        qx, qy, qt, _ = est.gravity_terms(s, gb)
        g0 = s.a * (s.ct * qx + s.st * qy) + s.thp * qt  # Nᵀ Q_g (ψ̇p row)
        tau_s = np.linalg.pinv(Br) @ np.array([-g0, 0.0])  # Br τ + Nᵀ Q_g = 0: η̇ = 0
        fp = est.force_parts(s, tau_s, 0.0, gb)
        assert abs(est.mu(s, tau_s, 0.0, gb)[0]) < 1e-12
        z0, _, _, D = est.assemble(fp)
        for _ in range(3):
            ta = rng.normal(0.0, 20.0, 5)
            z = z0 + D @ ta
            tau, lam, n = z[:7], z[7:15], z[15:21]
            force, moment = _balance(p, dp, lam, n, tau, gb)
            assert np.max(np.abs(force)) <= 1e-9 * W, (force, dp)
            assert np.max(np.abs(moment)) <= 1e-9 * W, (moment, dp)
        if roll or pitch:
            flat = est.force_parts(s, tau_s, 0.0, None)
            assert abs(sum(flat.n0) - W) < 1e-9 * W and abs(sum(flat.n0) + W * gb[2] / p.inertia.gu - W) > 1e-3 * W


@pytest.mark.parametrize("seed", range(6))
def test_normal_forces_balance_the_ideal_plant_in_a_turn(seed):
    """Π and Φ of (5.15) against whole-body balance on the ideal plant, moving and turning:
    with the plant's true multipliers λ (its lateral forces carry the centripetal load) and the
    applied torque, n = k + Φ λ + Π τ makes ΣN = weight and the roll and pitch moments about the
    axle-height axes equal the wheels' spin-up Jwy ψ̈ (the CoM at axle height: the d'Alembert
    forces have no moment there). The wheels' gyroscopic roll moment Jwy ψ̇ θ̇ is not in (5.15)
    (nor in this planar plant). Independent of Ψ and of normal_force_residuals."""
    from sil.plants.ideal import IdealPlant

    rng = np.random.default_rng(seed)
    dp = rng.uniform(0.1, 0.4) * (1 if seed % 2 else -1)
    q0 = np.zeros(11)
    q0[10] = dp
    plant = IdealPlant(P5, dt=1e-3, n_inputs=7, eta0=np.array([rng.uniform(3.0, 10.0), 0.0]))
    plant.reset(q0)
    tw = rng.normal(0.0, 15.0, 6)
    tw[:] += 10.0
    plant.step(tw, np.zeros(2))
    F = plant.hold_truth(1)  # forces of that step: at the start state, with tw
    # rebuild λ (thesis Q2 order) from the truth of the step: [front lat, centre lat, long FL..RR]
    fw = F.force_wheel
    lam = np.concatenate([[fw[0, 1], fw[2, 1] + fw[3, 1]], fw[:, 0]])
    tau7 = np.zeros(7)
    from rovertrac.wheels import TAU7_OF_WHEEL

    tau7[TAU7_OF_WHEEL] = tw
    nfm = es.normal_force_model(P5)
    k, Phi, Pi = es.normal_force_terms(nfm, P5, dp)
    n = k + Phi @ lam + Pi @ tau7
    spin = tw - P5.geometry.Rw * fw[:, 0]  # Jwy ψ̈ = τ − Rw λ_long (wheel rows of (3.6))
    gb = (0.0, 0.0, -P5.inertia.gu)
    force, moment = _balance(P5, dp, lam, n, tau7, gb, spinup=spin)
    W = 840 * P5.inertia.gu
    assert abs(force[2]) <= 1e-9 * W
    assert abs(moment[0]) <= 1e-9 * W and abs(moment[1]) <= 1e-9 * W
    assert abs(lam[0]) + abs(lam[1]) > 5.0  # a real turn: lateral forces, hence a lateral load transfer
