"""The structured thesis optimum (rovertrac.distribution_fast) equals the matrix reference
(rovertrac.distribution.allocate_optimal) to rounding, with the same decisions, and the traction
hook gives the same record on either path."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from rovertrac import distribution as di
from rovertrac.distribution_fast import allocate_optimal_fast, tau_a_of_delta
from rovertrac.measurement import Measurement
from rovertrac.params import builtin
from rovertrac.traction_hook import TractionConfig, allocation_problem, traction_initial_state, traction_step

from test_distribution import _state

P5 = builtin("thesis-ch5")
CFG = TractionConfig.from_params(P5)
EST = CFG.estimator
CURVE_AT_ZERO = di.AllocationOptions(steer_threshold=0.0)  # the curve stage even at δ = 0 (Ql = 0)


def _both(q2, eta, tau_par, varpi, opt, g_body=None):
    """(reference τ⊥ = W τa (7,), reference Decision, fast Δ (6,), fast τa, fast Decision, problem)."""
    P = allocation_problem(P5, CFG, q2, eta, tau_par, varpi, g_body)
    x, dr = di.allocate(P, "optimal", opt)
    s = EST.kinematics(float(q2[2]), float(q2[9]), float(eta[0]), float(eta[1]))
    out = allocate_optimal_fast(EST.force_parts(s, np.asarray(tau_par).tolist(), varpi, g_body), CFG.f_diag, CFG._ups,
                                CFG.upsilon, s.dp, s.ds, opt)
    assert out is not None  # the structural check holds on this model
    d, ta, df = out
    return P.W @ x, dr, np.asarray(d), np.asarray(ta), df, P


def _same_decision(dr, df):
    assert (dr.mode, dr.fallback, dr.killed, dr.ranks, dr.iterations) == \
        (df.mode, df.fallback, df.killed, df.ranks, df.iterations)
    if math.isnan(dr.cost):
        assert math.isnan(df.cost)
    else:
        assert df.cost == pytest.approx(dr.cost, rel=1e-9, abs=1e-9)


@given(seed=st.integers(0, 10**6), kind=st.sampled_from(["straight", "curve", "curve-at-zero", "tiny", "steep"]),
       varpi=st.sampled_from([0.0, 70.0, -40.0]), ln=st.sampled_from(["printed", "physical"]),
       tilt=st.sampled_from([None, (0.0, -0.17), (0.17, 0.0), (-0.1, 0.3)]))
@settings(max_examples=300, deadline=None)
def test_fast_equals_reference(seed, kind, varpi, ln, tilt):
    """Same τ⊥ to 1e-9 relative (of the largest τ∥), the same mode, kills, fallback, ranks,
    iterations, and cost; τa in the reference basis the same; for both Ln forms of the cost
    (AllocationOptions.optimal_ln) and with the slope terms (roll, pitch [rad])."""
    import dataclasses

    from rovertrac.estimation import gravity_in_body

    rng = np.random.default_rng(seed)
    delta = {"straight": 0.0, "curve-at-zero": 0.0, "tiny": 1e-4}.get(kind)
    scale = {"tiny": 1e-4, "steep": 3.0}.get(kind, 1.0)
    _, q2, eta, tau_par = _state(rng, delta=delta, accel_scale=scale)
    opt = CURVE_AT_ZERO if kind == "curve-at-zero" else CFG.options
    opt = dataclasses.replace(opt, optimal_ln=ln)
    gb = None if tilt is None else gravity_in_body(P5.inertia.gu, *tilt)
    wx, dr, d, ta, df, P = _both(q2, eta, tau_par, varpi, opt, gb)
    _same_decision(dr, df)
    tol = 1e-9 * (1.0 + np.max(np.abs(tau_par)))
    np.testing.assert_allclose(np.r_[d, 0.0], wx, rtol=0, atol=tol)
    np.testing.assert_allclose(P.W @ ta, wx, rtol=0, atol=tol)


def test_fast_equals_reference_sweep():
    """3,000 states x 2 modes, every branch visited (straight with 0-4 kills, curve with kills,
    lateral fighting, over-constrained and rank-deficient kill sets): no decision differs and
    the largest τ⊥ difference is rounding."""
    seen, worst = Counter(), 0.0
    for seed in range(3000):
        rng = np.random.default_rng(seed)
        kind = seed % 5
        delta = (0.0, None, None, 1e-4, None)[kind]
        scale = (1.0, 1.0, 0.01, 1.0, 3.0)[kind]
        _, q2, eta, tau_par = _state(rng, delta=delta, accel_scale=scale)
        varpi = 70.0 if seed % 7 == 0 else 0.0
        for opt in (CFG.options, CURVE_AT_ZERO):
            wx, dr, d, _, df, _ = _both(q2, eta, tau_par, varpi, opt)
            _same_decision(dr, df)
            worst = max(worst, float(np.max(np.abs(np.r_[d, 0.0] - wx))) / (1.0 + np.max(np.abs(tau_par))))
            seen[(df.mode, df.fallback, min(len(df.killed), 1))] += 1
    assert worst < 1e-12
    for branch in [("straight", None, 0), ("straight", None, 1), ("curve", None, 0), ("curve", None, 1),
                   ("curve", "lateral-fighting", 0), ("curve", "over-constrained", 1),
                   ("curve", "kill-rank-deficient", 1)]:
        assert seen[branch] > 0, (branch, seen)


def test_dependent_kill_set_is_rank_deficient_on_both_paths():
    """A curve state whose kill set {FR, CR, RR} is exactly dependent in ker Q'l (A Aᵀ singular
    to rounding): with the former pivot-ratio threshold 1e-7 rounding let the structured path
    accept it; at KILL_PIVOT_RTOL both paths fall back."""
    rng = np.random.default_rng(391)
    _, q2, eta, tau_par = _state(rng)
    wx, dr, d, _, df, P = _both(q2, eta, tau_par, 0.0, CFG.options)
    assert dr.fallback == df.fallback == "kill-rank-deficient"
    assert set(dr.killed) == {"FR", "CR", "RR"}
    plw, Qlw, _ = di._lateral_pq(P)
    Qlw[2] *= math.sqrt(P.upsilon)
    Qln = np.linalg.svd(Qlw)[2][1:].T
    A = P.Dl[2:][[1, 3, 5]] @ Qln
    ev = np.linalg.eigvalsh(A @ A.T)
    assert ev[0] < 1e-12 * ev[-1]
    assert np.all(wx == 0.0) and np.all(d == 0.0)


def test_structural_check_rejects_other_models():
    """Parts whose moment rows are not parallel to Br2's wheel row (a model where ∂n/∂τa ≠ 0)
    are refused (None), so the caller uses the matrices."""
    rng = np.random.default_rng(4)
    _, q2, eta, tau_par = _state(rng)
    s = EST.kinematics(float(q2[2]), float(q2[9]), float(eta[0]), float(eta[1]))
    fp = EST.force_parts(s, tau_par.tolist())
    assert allocate_optimal_fast(fp, CFG.f_diag, CFG._ups, CFG.upsilon, s.dp, s.ds, CFG.options) is not None
    bad = fp._replace(r2=(1e-6, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert allocate_optimal_fast(bad, CFG.f_diag, CFG._ups, CFG.upsilon, s.dp, s.ds, CFG.options) is None
    r1 = list(fp.r1)
    r1[2] += 1e-6
    bad = fp._replace(r1=tuple(r1))
    assert allocate_optimal_fast(bad, CFG.f_diag, CFG._ups, CFG.upsilon, s.dp, s.ds, CFG.options) is None


def test_forces_at_and_tau_a_match_the_assembled_matrices():
    """forces_at(Δ) = z0 + D Wᵀ Δ and τa = Wᵀ Δ with the W of assemble (Δ in ker Br2)."""
    rng = np.random.default_rng(8)
    for _ in range(50):
        _, q2, eta, tau_par = _state(rng)
        s = EST.kinematics(float(q2[2]), float(q2[9]), float(eta[0]), float(eta[1]))
        fp = EST.force_parts(s, tau_par.tolist(), float(rng.uniform(-50, 50)))
        z0, _, _, D = EST.assemble(fp)
        ta = rng.normal(0.0, 10.0, 5)
        delta = D[:6] @ ta
        np.testing.assert_allclose(EST.forces_at(fp, delta.tolist()), z0 + D @ ta, rtol=0, atol=1e-10)
        np.testing.assert_allclose(tau_a_of_delta(fp, delta.tolist()), ta, rtol=0, atol=1e-12)


def _meas(rng, t, steer):
    return Measurement(t=t, base_xy=rng.uniform(-5, 5, 2), yaw=float(rng.uniform(-np.pi, np.pi)),
                       base_vel_xy=np.zeros(2), yaw_rate=0.0, wheel_angle=rng.uniform(-3, 3, 6), wheel_rate=np.full(6, rng.uniform(0.5, 6.0)),
                       steer_angle=np.array([steer, 0.9 * steer]), steer_rate=np.array([rng.uniform(-0.3, 0.3), 0.0]))


@pytest.mark.parametrize("allocator", ["pinv", "optimal"])
@pytest.mark.parametrize("observer", [False, True])
def test_hook_record_is_the_same_on_both_paths(allocator, observer):
    """traction_step with structured=True (default) and False: the same record to rounding and
    the same decisions over a sequence of straight and curve states."""
    fast = TractionConfig.from_params(P5, allocator=allocator, observer=observer)
    ref = TractionConfig.from_params(P5, allocator=allocator, observer=observer, structured=False)
    assert fast.structured and not ref.structured
    rng = np.random.default_rng(21)
    sa, sb = traction_initial_state(P5, fast), traction_initial_state(P5, ref)
    for k in range(120):
        steer = 0.0 if k % 3 == 0 else float(rng.uniform(-0.5, 0.5))
        m = _meas(rng, 1e-3 * k, steer)
        tau = rng.normal(0.0, 20.0, 7)
        e_dot, v = rng.normal(0, 0.1, 2), rng.normal(0, 0.3, 2)
        ta, ra, sa = traction_step(P5, fast, sa, m, tau, 1e-3, e_dot=e_dot, v=v)
        tb, rb, sb = traction_step(P5, ref, sb, m, tau, 1e-3, e_dot=e_dot, v=v)
        scale = 1.0 + np.max(np.abs(tau))
        np.testing.assert_allclose(ta, tb, rtol=0, atol=1e-9 * scale)
        for key in ("tau7", "tau_null", "lambda_hat", "lambda_wheels", "n_hat", "h", "d_hat"):
            np.testing.assert_allclose(ra[key], rb[key], rtol=1e-9, atol=1e-9 * scale, err_msg=key)
        np.testing.assert_allclose(ra["ratios"], rb["ratios"], rtol=1e-9, atol=1e-12)
        assert ra["peak_ratio"] == pytest.approx(rb["peak_ratio"], rel=1e-9, abs=1e-12)
        for key in ("mode", "killed", "fallback", "ranks"):
            assert ra[key] == rb[key], key
        assert ra["varpi_hat"] == rb["varpi_hat"] and ra["pd_guard"] == rb["pd_guard"]
        assert set(ra) == set(rb)


def test_hook_falls_back_to_the_matrices_when_the_structure_fails(monkeypatch):
    """If the structural check fails the hook solves the assembled matrix problem of the same
    parts (here: parts with an artificial ∂m2/∂τ, so ∂n/∂τa ≠ 0)."""
    from rovertrac.estimation import TractionEstimator

    orig = TractionEstimator.force_parts

    def skewed(self, s, tau, varpi=0.0, g_body=None):
        fp = orig(self, s, tau, varpi, g_body)
        return fp._replace(r2=(0.05, -0.02, 0.0, 0.01, 0.0, 0.03))

    monkeypatch.setattr(TractionEstimator, "force_parts", skewed)
    cfg = TractionConfig.from_params(P5, allocator="optimal")
    rng = np.random.default_rng(2)
    m = _meas(rng, 0.0, 0.3)
    tau = rng.normal(0.0, 20.0, 7)
    t7, rec, _ = traction_step(P5, cfg, traction_initial_state(P5, cfg), m, tau, 1e-3)
    est = cfg.estimator
    s = est.kinematics(m.yaw, float(m.steer_angle[0]), float(m.wheel_rate[0]), float(m.steer_rate[0]))
    z0, h, K, D = est.assemble(skewed(est, s, tau.tolist()))
    assert np.max(np.abs(D[15:])) > 1e-3  # the skew reaches ∂n/∂τa
    P = di.AllocationProblem(tau_par=z0[:7], W=D[:7], lam0=z0[7:15], Dl=D[7:15], n0=z0[15:21], Dn=D[15:21], h=h, K=K,
                             f_diag=cfg.f_array, delta_p=s.dp, delta_s=s.ds, ups_t=cfg.ups_t, upsilon=cfg.upsilon)
    x, dec = di.allocate(P, "optimal", cfg.options)
    np.testing.assert_allclose(t7, z0[:7] + D[:7] @ x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rec["n_hat_thesis"], z0[15:21] + D[15:21] @ x, rtol=0, atol=1e-12)
    assert rec["mode"] == dec.mode and rec["fallback"] == dec.fallback


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_non_finite_torques_give_the_reference_fallbacks():
    """A NaN or inf in τ∥ (a diverging tracking law): both paths reach the same decision and
    return τa = 0."""
    for seed in range(60):
        rng = np.random.default_rng(seed)
        _, q2, eta, tau_par = _state(rng, delta=0.0 if seed % 2 else None)
        tau_par = tau_par.copy()
        tau_par[seed % 7] = np.nan if seed % 3 else np.inf
        wx, dr, d, ta, df, _ = _both(q2, eta, tau_par, 0.0, CFG.options)
        assert (dr.mode, dr.fallback, dr.killed, dr.ranks) == (df.mode, df.fallback, df.killed, df.ranks)
        assert np.all(wx == 0.0) and np.all(d == 0.0) and np.all(ta == 0.0)
