"""Torque distribution in ker(Br2) (thesis §5.2-5.3): null space, optimum, projection, comparators."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rovertrac import distribution as di
from rovertrac.estimation import LN_MATRIX
from rovertrac.model import tracking as q1m
from rovertrac.params import builtin
from rovertrac.traction_hook import TractionConfig, allocation_problem

P5 = builtin("thesis-ch5")
CFG = TractionConfig.from_params(P5)
OPT = CFG.options


def _state(rng, delta=None, accel_scale=1.0):
    """A forward-motion state (Assumption 3.8) and a τ∥ = Br⁺ u_f (the pinv solution (5.8)).

    q1 on Q1 (so that Br1 is defined), q2 the same point on Q2; δp in ±0.6 rad or given;
    ψ̇p ∈ [0.1, 8] rad/s; u_f scaled so that wheel torques are up to ~accel_scale * 60 N m.
    """
    d = rng.uniform(-0.6, 0.6) if delta is None else delta
    q1 = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-3, 3, 4), [d]])
    eta = np.array([rng.uniform(0.1, 8.0), rng.uniform(-0.3, 0.3)])
    th = q1m.theta_of(P5, q1)
    q2 = np.array([q1[0], q1[1], th, q1[2], q1[3], q1[4], q1[3], q1[4], q1[5], q1[6]])
    Mr, Cr_eta, Br = _reduced(q2, eta)
    uf = np.array([rng.uniform(-1.0, 3.0) * 40.0 * accel_scale, rng.uniform(-5.0, 5.0)])
    tau_par = Br.T @ np.linalg.solve(Br @ Br.T, uf + Cr_eta * rng.uniform(0, 1))
    return q1, q2, eta, tau_par


def _reduced(q2, eta):
    est = CFG.estimator
    return est.reduced_matrices(est.kinematics(q2[2], q2[9], eta[0], eta[1]))


def _problem(q2, eta, tau_par, varpi=0.0):
    return allocation_problem(P5, CFG, q2, eta, tau_par, varpi)


ALL = ("pinv", "optimal", "ratio-nlp", "minimax", "bounded")


@pytest.mark.parametrize("method", ALL)
@given(seed=st.integers(0, 10**6), straight=st.booleans())
@settings(max_examples=25, deadline=None)
def test_null_space_every_allocator(method, seed, straight):
    """Br1(τ − τ∥) = 0 and Br2(τ − τ∥) = 0 to 1e-9 relative, for both modes (Prop. 6.1)."""
    rng = np.random.default_rng(seed)
    q1, q2, eta, tau_par = _state(rng, delta=0.0 if straight else None)
    P = _problem(q2, eta, tau_par)
    opt = di.AllocationOptions(tau_max=1e6) if method == "bounded" else OPT
    x, dec = di.allocate(P, method, opt)
    if method not in ("pinv", "ratio-nlp", "minimax"):
        assert dec.mode == ("straight" if straight else "curve") or abs(q2[9]) < OPT.steer_threshold
    dtau = P.W @ x
    Br1 = q1m.q1_dynamics(P5, q1, eta, 7).Br
    Br2 = _reduced(q2, eta)[2]
    tau = tau_par + dtau
    for Br in (Br1, Br2):
        assert np.max(np.abs(Br @ (tau - tau_par))) <= 1e-9 * (np.max(np.abs(Br)) * np.max(np.abs(tau)) + 1e-12)
    assert np.all(np.isfinite(tau))


def test_W_spans_printed_5_74_up_to_sign():
    """(5.74) with β = L cδ cfA + 2c sδ cfA + L sδ sfA spans ker(Br2) once each τs entry gets a
    minus sign (the print shows +L/β: Br2's first row is [N4,1 cδ w2 cδ w2 1 0] with
    N4,1 = β/L, so τs = −(coefficient)/N4,1)."""
    from rovertrac.model.full import ackermann

    g = P5.geometry
    L, c = g.L, g.c
    for d in (-0.5, -0.1, 0.0, 0.2, 0.6):
        fa = ackermann(P5, d)[0]
        beta = L * math.cos(d) * math.cos(fa) + 2 * c * math.sin(d) * math.cos(fa) + L * math.sin(d) * math.sin(fa)
        cols = np.zeros((7, 5))
        coef = [L, L * math.cos(d) + 2 * c * math.sin(d), L * math.cos(d), L * math.cos(d) + 2 * c * math.sin(d),
                L * math.cos(d)]
        for j, (cf, row) in enumerate(zip(coef, (5, 4, 3, 2, 1))):
            cols[0, j] = -cf / beta  # printed without the minus
            cols[row, j] = 1.0
        q2 = np.zeros(10)
        q2[9] = d
        Br = _reduced(q2, np.zeros(2))[2]
        assert np.max(np.abs(Br @ cols)) <= 1e-12
        printed = cols.copy()
        printed[0] *= -1.0
        assert np.max(np.abs(Br @ printed)) > 0.1  # the literal print is not in the kernel
        W = di.null_space_basis(Br)
        # same span: projecting the printed-with-sign columns onto span(W) changes nothing
        np.testing.assert_allclose(W @ (W.T @ cols), cols, atol=1e-12)


def _straight_accel_state(a_forward: float):
    """At rest-like straight motion (δ = 0, θ = 0), τ∥ for a forward acceleration a [m/s²]."""
    q2 = np.zeros(10)
    eta = np.array([2.0, 0.0])
    Mr, Cr_eta, Br = _reduced(q2, eta)
    # μ for ẍ = a: ψ̈p = a / Rw (straight line, q̂̈ = N̂ μ)
    mu = np.array([a_forward / P5.geometry.Rw, 0.0])
    uf = Mr @ mu + Cr_eta
    tau_par = Br.T @ np.linalg.solve(Br @ Br.T, uf)
    return q2, eta, tau_par


def test_straight_rear_wheels_get_more_force():
    """Table 5.2: rear wheels carry more load (266.6 vs 190.4 N at rest, more when
    accelerating), so the optimum gives them more tractive force than the front (§5.6)."""
    q2, eta, tau_par = _straight_accel_state(0.5)
    P = _problem(q2, eta, tau_par)
    x, dec = di.allocate_optimal(P, OPT)
    assert dec.mode == "straight" and dec.fallback is None and dec.killed == ()
    lam = P.lam(x)
    n = LN_MATRIX[2:] @ P.normal(x)  # normal force under each longitudinal λ, FL..RR
    assert n[4] > n[2] > n[0]  # rear > centre > front loads
    assert lam[6] > lam[4] > lam[2] and lam[7] > lam[5] > lam[3]
    lam_p = P.lam(np.zeros(P.dim))
    np.testing.assert_allclose(lam_p[2:], lam_p[2], rtol=1e-9)  # pinv: uniform split
    assert lam[6] > lam_p[6] and lam[2] < lam_p[2]
    # at high acceleration the optimum lowers the peak utilisation (§5.6, "saved ... at 24 s")
    q2, eta, tau_par = _straight_accel_state(0.9)
    P = _problem(q2, eta, tau_par)
    x, _ = di.allocate_optimal(P, OPT)
    assert di.peak_utilisation(P, x) < di.peak_utilisation(P, np.zeros(P.dim))


@given(seed=st.integers(0, 10**6), scale=st.sampled_from([1e-4, 0.01, 0.3, 1.0, 2.0]))
@settings(max_examples=80, deadline=None)
def test_straight_projection_and_cost(seed, scale):
    """After the fighting projection no longitudinal force contributes less than ε unless it is
    killed (then exactly zero) (5.34)-(5.41); rf(optimum) ≤ rf(pinv) (5.27)."""
    rng = np.random.default_rng(seed)
    _, q2, eta, tau_par = _state(rng, delta=0.0, accel_scale=scale)
    P = _problem(q2, eta, tau_par)
    x, dec = di.allocate_optimal(P, OPT)
    assert dec.mode == "straight"
    lam = P.lam(x)
    c = (P.h @ P.K[:, 2:]) * lam[2:]
    killed = [di.WHEELS.index(w) for w in dec.killed]
    if dec.fallback is None:
        for i in range(6):
            if i in killed:
                assert abs(lam[2 + i]) <= 1e-9 * (1 + np.max(np.abs(lam)))
            else:
                assert c[i] >= OPT.eps_fight * (1 - 1e-9)
    else:
        assert dec.fallback in ("over-constrained", "kill-rank-deficient") and np.all(x == 0)
    # the optimum (5.33) has rf ≤ rf(pinv); the projected sub-optimum need not (Remark 5.4; with
    # no force killed it is the optimum itself)
    xi = np.full(6, 1.0 if P.h[0] >= 0 else -1.0)
    pf, Qf = di._straight_terms(P, xi)
    x_star = -np.linalg.lstsq(Qf, pf, rcond=None)[0]
    r0 = di.straight_cost(P, np.zeros(P.dim))
    assert di.straight_cost(P, x_star) <= r0 * (1 + 1e-12) + 1e-9
    if dec.fallback is None and not killed:
        np.testing.assert_allclose(x, x_star, atol=1e-9 * (1 + np.max(np.abs(x_star))))


def test_tiny_acceleration_falls_back_to_pinv():
    """§5.6: at very small accelerations all contributions are below ε and τa = 0 (Remark 5.5)."""
    q2, eta, tau_par = _straight_accel_state(1e-5)
    P = _problem(q2, eta, tau_par)
    x, dec = di.allocate_optimal(P, OPT)
    assert dec.fallback == "over-constrained" and np.all(x == 0.0)


def _stage_costs(P, ln_rows, xi_l):
    """The two stated costs of the curve optimum, built here from the thesis' definitions:
    J1(τa) = ‖Λ^½ (Γ n − Υ λ − κ)‖² (5.46)-(5.51) with Γ = [Υl f Ln; O], Υ = [Ξl Υl; −Υt Υl],
    κ = [0; 0; h3], Λ = diag(1, 1, υ); and, for a sign vector ξ (6,), J2(τa) = ‖f_f n'_f − Ξfl λ_f‖²
    (5.58), n'_f the normal force under each longitudinal λ."""
    from rovertrac.estimation import N_OF_WHEEL

    cp, sp, ss = math.cos(P.delta_p), math.sin(P.delta_p), math.sin(P.delta_s)
    Ul = np.zeros((2, 8))
    Ul[0, 0], Ul[0, 2], Ul[0, 3], Ul[1, 1] = cp, sp, ss, 1.0  # (5.76)
    f = P.f_diag
    lam_w = np.array([1.0, 1.0, P.upsilon])

    def r1(x):
        lam, n = P.lam(x), P.normal(x)
        top = Ul @ (f * (ln_rows @ n)) - xi_l * (Ul @ lam)
        return np.array([top[0], top[1], P.ups_t @ (Ul @ lam) - P.h[2]])

    def J1(x):
        r = r1(x)
        return float(r @ (lam_w * r))

    def J2(x, xi):
        lam, n = P.lam(x), P.normal(x)
        return float(np.sum((f[2:] * n[N_OF_WHEEL] - xi * lam[2:]) ** 2))

    return J1, J2, r1, lam_w


@pytest.mark.parametrize("ln", ["printed", "physical"])
def test_curve_optimum_solves_its_stated_two_stage_cost(ln):
    """On random curve states (δp 0.05-0.4 rad) where the fighting projection kills nothing, the
    allocator's τa minimises the lateral cost J1 (5.51), and among J1's minimisers the
    longitudinal cost J2 (5.58)-(5.60): checked against an independent scipy SLSQP solve of
    min J2 s.t. J1's stationarity (J1 is a convex quadratic: its minimisers are exactly the
    stationary points). Replaces a check of the allocator's own pseudo-inverse."""
    from scipy.optimize import minimize

    from rovertrac.estimation import LN_MATRIX, LN_THESIS

    ln_rows = LN_THESIS if ln == "printed" else LN_MATRIX
    opt = di.AllocationOptions(optimal_ln=ln)
    rng = np.random.default_rng(42)
    checked = 0
    for _ in range(200):
        _, q2, eta, tau_par = _state(rng, delta=rng.uniform(0.05, 0.4) * rng.choice([-1.0, 1.0]))
        P = _problem(q2, eta, tau_par)
        x, dec = di.allocate_optimal(P, opt)
        if dec.mode != "curve" or dec.fallback is not None or dec.killed:
            continue
        xi_l = 1.0 if P.h[1] >= 0 else -1.0  # (5.47)
        J1, J2, r1, lam_w = _stage_costs(P, ln_rows, xi_l)
        # J1 = ‖a + B x‖²: its Gram matrix and gradient from three probes (exact for a quadratic)
        B = np.column_stack([np.sqrt(lam_w) * (r1(e) - r1(np.zeros(5))) for e in np.eye(5)])
        a = np.sqrt(lam_w) * r1(np.zeros(5))
        U, sv, Vt = np.linalg.svd(B)
        # the numerical rank (Ql has rank 1 exactly, test_ql_has_rank_one; the rest is rounding,
        # ~1e-14 relative, which an untruncated least squares would "use" with a 1e15 torque)
        rk = int(np.sum(sv > 1e-9 * sv[0]))
        tau_l = -Vt[:rk].T @ ((U[:, :rk].T @ a) / sv[:rk])  # one minimiser of J1 (the minimum-norm one)
        # Ξfl by the §5.3.2 rule at the lateral stage's result (the sign of each force's moment about the CoM)
        lam_l = P.lam(tau_l)
        cp, sp, ss = math.cos(P.delta_p), math.sin(P.delta_p), math.sin(P.delta_s)
        lb = np.array([cp * lam_l[0] + sp * lam_l[2] + ss * lam_l[3], lam_l[1]])
        hl = P.h - P.K @ np.array([cp * lb[0], lb[1], sp * lb[0], ss * lb[0], 0, 0, 0, 0])
        xi = np.array([(1.0 if arm * np.sign(hl[2] or 1.0) >= 0 else -1.0) if abs(arm) > 1e-9 else
                       (1.0 if hl[0] >= 0 else -1.0) for arm in P.K[2, 2:]])
        cons = {"type": "eq", "fun": lambda z: (Vt[:rk] @ z) + (U[:, :rk].T @ a) / sv[:rk],
                "jac": lambda z: Vt[:rk]}
        # from the feasible start τl (a minimiser of J1), else from 0: on some machines' BLAS
        # rounding SLSQP's equality subproblem (HFTI) reports rank deficiency from one start
        # (seen from 0 on one of these states, AMD EPYC, OpenBLAS 0.3.31), not from the other
        for z0 in (tau_l, np.zeros(5)):
            res = minimize(lambda z: J2(z, xi), z0, method="SLSQP", constraints=[cons],
                           options={"ftol": 1e-14, "maxiter": 500})
            if res.success:
                break
        assert res.success, res.message
        j1_min = J1(tau_l)
        assert J1(x) <= j1_min * (1 + 1e-9) + 1e-9  # stage 1 optimal
        assert J2(x, xi) <= J2(res.x, xi) * (1 + 1e-7) + 1e-7  # stage 2 optimal among stage 1's minimisers
        np.testing.assert_allclose(x, res.x, atol=1e-5 * (1 + np.max(np.abs(x))))  # J2 strictly convex there
        checked += 1
    assert checked >= 25  # 29 of the 200 seeded states kill nothing (the rest: the projection, tested above)


def _physical_peak(P, x):
    """max over the 8 tractive ratios with the physical normal force (Assumption 5.8): an axle's
    lateral λ against μ (N_L + N_R), a longitudinal λ against μ N of its wheel. Written out here,
    independent of LN_MATRIX."""
    lam, n = P.lam(x), P.normal(x)  # n: [N1 N2 N3 N4 Np Ns] = [CL CR RL RR FL FR]
    f = P.f_diag
    own = [n[4], n[5], n[0], n[1], n[2], n[3]]  # FL FR CL CR RL RR
    r = [lam[0] / (f[0] * max(n[4] + n[5], 1.0)), lam[1] / (f[1] * max(n[0] + n[1], 1.0))]
    r += [lam[2 + j] / (f[2 + j] * max(own[j], 1.0)) for j in range(6)]
    return max(abs(v) for v in r)


def test_minimax_has_the_lowest_physical_peak_on_curves():
    """minimax's physical peak ratio <= every other allocator's (both Ln forms of the optimum)
    on 150 random curve states (δp 0.05-0.4 rad), 1e-6 relative: the property minimax exists for,
    on the ratio the SIL measures. (With the printed (5.73) ratio it failed in 50 of 150.)"""
    rng = np.random.default_rng(150)
    others = [("pinv", OPT), ("optimal", OPT), ("optimal", di.AllocationOptions(optimal_ln="physical")),
              ("ratio-nlp", OPT), ("bounded", di.AllocationOptions(tau_max=20.0))]
    for _ in range(150):
        _, q2, eta, tau_par = _state(rng, delta=rng.uniform(0.05, 0.4) * rng.choice([-1.0, 1.0]))
        P = _problem(q2, eta, tau_par)
        x_m, dec = di.allocate_minimax(P, OPT)
        assert dec.fallback is None
        peak_m = _physical_peak(P, x_m)
        assert peak_m == pytest.approx(di.peak_utilisation(P, x_m), rel=1e-12)
        for method, opt in others:
            x, d = di.allocate(P, method, opt)
            if method == "bounded" and d.fallback == "saturated":
                continue  # not in the null space, another problem
            assert peak_m <= _physical_peak(P, x) * (1 + 1e-6), (method, peak_m, _physical_peak(P, x))


def test_ql_has_rank_one():
    """Derived, against §5.3.2's "Ql is full rank when the steering angle is non-zero": in
    ker(Br2) the body-lateral forces of the two axles keep their sum and total moment, so
    only one lateral combination moves, and n does not move at all (∂n/∂τa = 0): rank Ql = 1."""
    rng = np.random.default_rng(5)
    for _ in range(30):
        _, q2, eta, tau_par = _state(rng)
        if abs(q2[9]) < 0.05:
            continue
        P = _problem(q2, eta, tau_par)
        _, Ql, _ = di._lateral_terms(P)
        s = np.linalg.svd(Ql, compute_uv=False)
        assert s[1] <= 1e-12 * s[0] and s[0] > 1.0
        x, dec = di.allocate_optimal(P, OPT)
        assert dec.ranks["Ql"] == 1


def test_qf_is_isotropic():
    """Qf (5.31) = (ff Φ D + ff Π − Ξf Df) W has all singular values 1/Rw (Dn W = 0 and
    Df W = W/Rw): Assumption 5.5 holds exactly, and the normal equations are well conditioned."""
    rng = np.random.default_rng(11)
    for _ in range(20):
        _, q2, eta, tau_par = _state(rng)
        P = _problem(q2, eta, tau_par)
        for xi in (np.ones(6), -np.ones(6), np.array([1.0, -1, 1, -1, 1, -1])):
            _, Qf = di._straight_terms(P, xi)
            np.testing.assert_allclose(np.linalg.svd(Qf, compute_uv=False), 1.0 / P5.geometry.Rw, rtol=1e-10)


@given(seed=st.integers(0, 10**6), tmax=st.sampled_from([5.0, 15.0, 30.0]))
@settings(max_examples=60, deadline=None)
def test_bounded_respects_limits(seed, tmax):
    rng = np.random.default_rng(seed)
    q1, q2, eta, tau_par = _state(rng, delta=0.0 if seed % 2 else None)
    P = _problem(q2, eta, tau_par)
    opt = di.AllocationOptions(tau_max=tmax)
    x, dec = di.allocate_bounded(P, opt)
    tau = P.tau(x)
    if dec.fallback == "saturated":
        tau[:6] = np.clip(tau[:6], -tmax, tmax)  # what the hook applies
    else:
        assert np.max(np.abs(P.W @ x - (tau - tau_par))) <= 1e-12
    assert np.max(np.abs(tau[:6])) <= tmax * (1 + 1e-9)


@given(seed=st.integers(0, 10**6))
@settings(max_examples=40, deadline=None)
def test_bounded_equals_optimum_when_inactive(seed):
    rng = np.random.default_rng(seed)
    _, q2, eta, tau_par = _state(rng, delta=0.0 if seed % 2 else None)
    P = _problem(q2, eta, tau_par)
    x_u, d_u = di.allocate_optimal(P, OPT)
    big = 10.0 * (1.0 + np.max(np.abs(P.tau(x_u)[:6])))
    x_b, d_b = di.allocate_bounded(P, di.AllocationOptions(tau_max=big))
    np.testing.assert_array_equal(x_b, x_u)
    assert d_b.killed == d_u.killed and d_b.fallback == d_u.fallback


def test_bounded_active_limit_still_in_null_space():
    """With an active limit the bounded solution stays in ker(Br2) and below τ_max."""
    q2, eta, tau_par = _straight_accel_state(0.9)
    P = _problem(q2, eta, tau_par)
    x_u, _ = di.allocate_optimal(P, OPT)
    peak_u = np.max(np.abs(P.tau(x_u)[:6]))
    tmax = 0.5 * (peak_u + np.max(np.abs(tau_par[:6])))  # between pinv and the optimum
    x, dec = di.allocate_bounded(P, di.AllocationOptions(tau_max=tmax))
    assert dec.fallback == "bounds-active"
    assert np.max(np.abs(P.tau(x)[:6])) <= tmax * (1 + 1e-9)
    assert di.straight_cost(P, x) <= di.straight_cost(P, np.zeros(P.dim)) + 1e-9
    # no worse than the best feasible point on the segment pinv → unbounded optimum
    s_lim = min(1.0, min((tmax - np.sign(d) * t) / abs(d) for t, d in zip(tau_par[:6], (P.W @ x_u)[:6]) if abs(d) > 0))
    assert di.straight_cost(P, x) <= di.straight_cost(P, s_lim * x_u) * (1 + 1e-9)


@given(seed=st.integers(0, 10**6), straight=st.booleans())
@settings(max_examples=30, deadline=None)
def test_minimax_has_the_lowest_peak(seed, straight):
    rng = np.random.default_rng(seed)
    _, q2, eta, tau_par = _state(rng, delta=0.0 if straight else None)
    P = _problem(q2, eta, tau_par)
    x_m, dec = di.allocate_minimax(P, OPT)
    assert dec.fallback is None
    peak_m = di.peak_utilisation(P, x_m)
    for method in ("pinv", "optimal", "ratio-nlp", "bounded"):
        opt = di.AllocationOptions(tau_max=20.0) if method == "bounded" else OPT
        x, d = di.allocate(P, method, opt)
        if method == "bounded" and d.fallback == "saturated":
            continue  # not in the null space, another problem
        assert peak_m <= di.peak_utilisation(P, x) * (1 + 1e-7) + 1e-12


@given(seed=st.integers(0, 10**6))
@settings(max_examples=20, deadline=None)
def test_ratio_nlp_is_a_minimum(seed):
    """ratio-nlp reaches a stationary point no worse than pinv and the thesis optimum."""
    rng = np.random.default_rng(seed)
    _, q2, eta, tau_par = _state(rng)
    P = _problem(q2, eta, tau_par)
    x, dec = di.allocate_ratio_nlp(P, OPT)
    f = di.ratio_cost(P, x)
    assert f <= di.ratio_cost(P, np.zeros(P.dim)) + 1e-12
    assert f <= di.ratio_cost(P, di.allocate_optimal(P, OPT)[0]) + 1e-12


@pytest.mark.slow
def test_no_nan_over_10000_states():
    """No NaN/inf over 10,000 random states, with δ = 0, tiny δ, tiny accelerations, a
    singular Ql (δ = 0 in curve mode by threshold 0) and τ∥ = 0: the thesis optimum in both
    modes on all; bounded (often infeasible at τ_max = 10 N m: SLSQP, LP) on every 10th,
    ratio-nlp and minimax on every 100th (they take milliseconds)."""
    rng = np.random.default_rng(12345)
    opt_curve0 = di.AllocationOptions(steer_threshold=0.0)  # forces the curve stage at δ = 0: Ql = 0
    opt_b = di.AllocationOptions(tau_max=10.0)
    for i in range(10_000):
        kind = i % 5
        delta = (0.0, 1e-9, None, 1e-4, None)[kind]
        scale = (1.0, 1e-6, 1.0, 1e-3, 0.0)[kind]
        _, q2, eta, tau_par = _state(rng, delta=delta, accel_scale=scale)
        if kind == 4:
            tau_par = np.zeros(7)
            eta = np.zeros(2)
        P = _problem(q2, eta, tau_par, varpi=70.0 if i % 7 == 0 else 0.0)
        methods = [("optimal", OPT), ("optimal", opt_curve0)]
        if i % 10 == 0:
            methods.append(("bounded", opt_b))
        if i % 100 == 0:
            methods += [("ratio-nlp", OPT), ("minimax", OPT)]
        for m, o in methods:
            x, dec = di.allocate(P, m, o)
            assert np.all(np.isfinite(x)) and dec.fallback != "non-finite", (i, m, dec)
            assert np.all(np.isfinite(P.lam(x))) and np.all(np.isfinite(P.normal(x)))


@given(seed=st.integers(0, 10**6), straight=st.booleans())
@settings(max_examples=30, deadline=None)
def test_reference_problem_gives_the_same_torques(seed, straight):
    """The matrix reference path (q2_dynamics, (5.14), (5.15), (5.23), QR basis W) and the
    scalar hot path give the same τ⊥ = W τa for the thesis optimum (W differs by an orthogonal
    change of basis, to which every step is invariant), and the same minimax peak (its LP
    optimum need not be unique)."""
    from rovertrac import estimation as es
    from rovertrac.model import traction as q2m

    rng = np.random.default_rng(seed)
    _, q2, eta, tau_par = _state(rng, delta=0.0 if straight else None)
    d = q2m.q2_dynamics(P5, q2, eta)
    V, D, _ = es.tractive_force_terms(d)
    lam0 = V + D @ tau_par
    nfm = es.normal_force_model(P5)
    k, Phi, Pi = es.normal_force_terms(nfm, P5, q2[9])
    n0 = k + Phi @ lam0 + Pi @ tau_par
    Pref = di.build_problem(tau_par, di.null_space_basis(d.Br), lam0, D, n0, Phi, Pi,
                            es.required_wrench(P5, d, tau_par), es.contribution_matrix(P5, d), CFG.f_array, q2[9],
                            __import__("rovertrac.model.full", fromlist=["ackermann"]).ackermann(P5, q2[9])[0],
                            es.upsilon_t(P5), P5.control.upsilon)
    Pfast = _problem(q2, eta, tau_par)
    xr, dr = di.allocate(Pref, "optimal", OPT)
    xf, dfst = di.allocate(Pfast, "optimal", OPT)
    assert dr.mode == dfst.mode and dr.fallback == dfst.fallback and dr.killed == dfst.killed
    np.testing.assert_allclose(Pref.W @ xr, Pfast.W @ xf, atol=1e-7 * (1 + np.max(np.abs(tau_par))))
    xr, _ = di.allocate(Pref, "minimax", OPT)
    xf, _ = di.allocate(Pfast, "minimax", OPT)
    assert di.peak_utilisation(Pref, xr) == pytest.approx(di.peak_utilisation(Pfast, xf), rel=1e-7)
