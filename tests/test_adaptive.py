"""Adaptive allocation (rovertrac.adaptive): faults on the plants, fault-tolerant distribution in
the reduced null space, per-wheel friction estimates, the friction-aware optimum, the detector."""

from __future__ import annotations

import math
import os
import types

import numpy as np
import pytest

from rovertrac import adaptive as ad
from rovertrac import distribution as di
from rovertrac.model import tracking as q1m
from rovertrac.params import builtin
from rovertrac.traction_hook import TractionConfig, allocation_problem
from rovertrac.wheels import LN_MATRIX, TAU7_OF_WHEEL, WHEELS
from sil.scenario import ScenarioError, load_scenario

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
P5 = builtin("thesis-ch5")
CFG = TractionConfig.from_params(P5)
OPT = CFG.options
ACFG = ad.AdaptConfig.from_params(P5, 0.01, faults="known")
ALL = ("pinv", "optimal", "ratio-nlp", "minimax", "bounded")


def _state(rng, delta):
    """A forward-motion state and τ∥ = Br⁺ u_f (as tests/test_distribution.py)."""
    q1 = np.concatenate([rng.uniform(-5, 5, 2), rng.uniform(-3, 3, 4), [delta]])
    eta = np.array([rng.uniform(0.5, 6.0), rng.uniform(-0.2, 0.2)])
    th = q1m.theta_of(P5, q1)
    q2 = np.array([q1[0], q1[1], th, q1[2], q1[3], q1[4], q1[3], q1[4], q1[5], q1[6]])
    est = CFG.estimator
    s = est.kinematics(q2[2], q2[9], eta[0], eta[1])
    _, Cr_eta, Br = est.reduced_matrices(s)
    uf = np.array([rng.uniform(0.2, 2.0) * 40.0, rng.uniform(-3.0, 3.0)])
    tau_par = Br.T @ np.linalg.solve(Br @ Br.T, uf + Cr_eta)
    return q1, q2, eta, tau_par, Br


# ---- fault-tolerant distribution -----------------------------------------------------------

@pytest.mark.parametrize("method", ALL)
@pytest.mark.parametrize("delta", [0.0, 0.15])
def test_removed_wheel_is_zero_and_tracking_untouched(method, delta):
    """A dead wheel's τ7 row is exactly 0 after the reduced allocation, and the torque change
    stays in ker Br2 and ker Br1 (Prop. 6.1) to 1e-9, for every wheel and allocator."""
    rng = np.random.default_rng(7)
    opt = di.AllocationOptions(tau_max=1e6) if method == "bounded" else OPT
    for w in range(6):
        q1, q2, eta, tau_par, Br2 = _state(rng, delta)
        P = allocation_problem(P5, CFG, q2, eta, tau_par)
        ta, dec, status = ad.allocate_tolerant(P, method, opt, (w,), {})
        tau = P.tau(ta)
        assert status == "ok"
        assert abs(tau[TAU7_OF_WHEEL[w]]) <= 1e-9 * np.max(np.abs(tau))
        Br1 = q1m.q1_dynamics(P5, q1, eta, 7).Br
        for Br in (Br1, Br2):
            assert np.max(np.abs(Br @ (tau - tau_par))) <= 1e-9


@pytest.mark.parametrize("delta", [0.0, 0.15])
def test_friction_aware_step_takes_the_guard_only_against_a_fighting_wheel(delta):
    """With per-wheel friction in use (split μ: port 0.3, the nominal 0.6) the adaptive step
    equals the optimum on the rescaled problem, except where the straight stage leaves a wheel
    pushing against the demand h1 above the largest utilisation of τa = 0: there it is τa = 0
    (``peak-guard``). Either way the step stays in ker Br1 and ker Br2 (Prop. 6.1)."""
    from rovertrac.measurement import Measurement

    rng = np.random.default_rng(11)
    cfg = ad.AdaptConfig.from_params(P5, 0.01, friction="true", mu_true=(0.3, 0.6) * 3)
    for k in range(40):
        q1, q2, eta, tau_par, Br2 = _state(rng, delta)
        if k % 4 == 0:  # demands near zero, where the projection may keep a fighting pair
            tau_par = tau_par * 1e-3
        P = allocation_problem(P5, CFG, q2, eta, tau_par)
        meas = Measurement(t=1.0, base_xy=np.zeros(2), yaw=0.0, base_vel_xy=np.zeros(2), yaw_rate=0.0,
                           wheel_angle=np.zeros(6), wheel_rate=np.zeros(6), steer_angle=np.array([delta, 0.0]),
                           steer_rate=np.zeros(2))
        ta, dec, _, extra = ad.adapt_step(cfg, ad.adapt_initial_state(), P, "optimal", OPT, meas)
        Pu = P._replace(f_diag=ad.friction_diag(P.f_diag, cfg.mu_nominal, cfg.mu_true))
        x, dx = di.allocate(Pu, "optimal", OPT)
        u, u0 = di.utilisation(Pu, x, OPT.n_floor), di.peak_utilisation(Pu, np.zeros(P.dim), OPT.n_floor)
        lam = Pu.lam(x)
        fights = dx.mode == "straight" and dx.fallback is None and any(
            lam[2 + i] * P.h[0] < 0 and u[2 + i] > u0 * (1 + 1e-9) + 1e-12 for i in range(6))
        assert (dec.fallback == "peak-guard") == fights
        assert np.array_equal(ta, np.zeros(P.dim) if fights else x)
        Br1 = q1m.q1_dynamics(P5, q1, eta, 7).Br
        for Br in (Br1, Br2):
            assert np.max(np.abs(Br @ (P.tau(ta) - tau_par))) <= 1e-9


def test_two_removed_wheels_and_a_limit():
    """Two dead wheels and a torque limit on a third: rows 0, the limit held, null space kept."""
    rng = np.random.default_rng(3)
    q1, q2, eta, tau_par, Br2 = _state(rng, 0.0)
    P = allocation_problem(P5, CFG, q2, eta, tau_par)
    lim = 0.5 * float(np.max(np.abs(P.tau(di.allocate(P, "optimal", OPT)[0])[:6])))
    ta, dec, status = ad.allocate_tolerant(P, "optimal", OPT, (0, 3), {4: lim})
    tau = P.tau(ta)
    assert abs(tau[TAU7_OF_WHEEL[0]]) < 1e-9 and abs(tau[TAU7_OF_WHEEL[3]]) < 1e-9
    assert abs(tau[TAU7_OF_WHEEL[4]]) <= lim * (1 + 1e-9)
    assert np.max(np.abs(Br2 @ (tau - tau_par))) <= 1e-9


def test_bounded_keeps_a_torque_limited_wheel_within_its_limit():
    rng = np.random.default_rng(11)
    q1, q2, eta, tau_par, Br2 = _state(rng, 0.0)
    P = allocation_problem(P5, CFG, q2, eta, tau_par)
    opt = di.AllocationOptions(tau_max=1e6)
    free = P.tau(di.allocate(P, "bounded", opt)[0])
    lim = 0.3 * abs(free[TAU7_OF_WHEEL[2]])
    for o in (opt, OPT):  # per-wheel limits in the bounded allocator; without a motor limit: pinned
        ta, dec, status = ad.allocate_tolerant(P, "bounded", o, (), {2: lim})
        tau = P.tau(ta)
        assert abs(tau[TAU7_OF_WHEEL[2]]) <= lim * (1 + 1e-9)
        assert np.max(np.abs(Br2 @ (tau - tau_par))) <= 1e-9
        assert np.max(np.abs(tau[:6])) <= 3 * np.max(np.abs(free[:6]))  # no runaway elsewhere


def test_reduce_problem_reports_rank():
    """Fixing all six wheel rows asks more than ker Br2 (dim 5) can give: not ok."""
    rng = np.random.default_rng(5)
    _, q2, eta, tau_par, _ = _state(rng, 0.0)
    P = allocation_problem(P5, CFG, q2, eta, tau_par)
    _, _, _, ok = ad.reduce_problem(P, [int(i) for i in TAU7_OF_WHEEL], [0.0] * 6)
    assert not ok
    _, a0, Z, ok = ad.reduce_problem(P, [int(TAU7_OF_WHEEL[0])], [0.0])
    assert ok and Z.shape == (5, 4)
    assert np.allclose(Z.T @ Z, np.eye(4), atol=1e-12)


# ---- friction-aware optimum ----------------------------------------------------------------

def test_friction_diag_nominal_is_identity_and_scales_per_wheel():
    f = np.asarray(CFG.f_array)
    assert np.array_equal(ad.friction_diag(f, ACFG.mu_nominal, ACFG.mu_nominal), f)
    mu = (0.3, 0.6, 0.3, 0.6, 0.3, 0.6)
    g = ad.friction_diag(f, ACFG.mu_nominal, mu)
    assert np.allclose(g[2:], mu) and math.isclose(g[0], 1.2 * 0.75) and math.isclose(g[1], 1.2 * 0.75)


@pytest.mark.parametrize("seed", range(6))
def test_friction_aware_straight_optimum_matches_scipy(seed):
    """The straight-line optimum (5.27)-(5.33) with per-wheel μ_i (split μ) minimises
    ½ Σ_i (μ_i N_i(τa) − ξ λ_i(τa))², built here independently from λ = λ0 + Dλ τa and
    N = Ln (n0 + Dn τa), by scipy (BFGS); states where the fighting projection kills a force
    are skipped (then the optimum is the projected one)."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(100 + seed)
    _, q2, eta, tau_par, _ = _state(rng, 0.0)
    P = allocation_problem(P5, CFG, q2, eta, tau_par)
    mu = tuple(rng.uniform(0.15, 0.6, 6))
    Pu = P._replace(f_diag=ad.friction_diag(P.f_diag, ACFG.mu_nominal, mu))
    x, dec = di.allocate(Pu, "optimal", OPT)
    if dec.killed or dec.fallback:
        pytest.skip("the fighting projection acted at this state")
    xi = 1.0 if P.h[0] >= 0 else -1.0
    Ln = LN_MATRIX[2:]

    def cost(a):
        r = np.asarray(mu) * (Ln @ (P.n0 + P.Dn @ a)) - xi * (P.lam0[2:] + P.Dl[2:] @ a)
        return 0.5 * float(r @ r)

    ref = minimize(cost, np.zeros(5), method="BFGS", options={"gtol": 1e-12})
    assert cost(x) <= ref.fun * (1 + 1e-7) + 1e-9
    assert np.allclose(x, ref.x, atol=1e-4 * (1 + np.max(np.abs(ref.x))))
    # and it differs from the nominal optimum (the change lives in the null space only)
    x0, _ = di.allocate(P, "optimal", OPT)
    assert not np.allclose(x, x0)


@pytest.mark.parametrize("seed", range(4))
def test_friction_aware_minimax_and_bounded_use_each_wheels_mu(seed):
    """minimax with per-wheel μ reaches a peak utilisation, measured with that μ, no higher than
    the nominal minimax's torque reaches under the same μ (a feasible point of the same
    problem); bounded without active limits equals the friction-aware optimum."""
    rng = np.random.default_rng(200 + seed)
    _, q2, eta, tau_par, _ = _state(rng, 0.0 if seed % 2 == 0 else 0.12)
    P = allocation_problem(P5, CFG, q2, eta, tau_par)
    mu = tuple(rng.uniform(0.15, 0.6, 6))
    Pu = P._replace(f_diag=ad.friction_diag(P.f_diag, ACFG.mu_nominal, mu))
    x_u, _ = di.allocate(Pu, "minimax", OPT)
    x_n, _ = di.allocate(P, "minimax", OPT)
    assert di.peak_utilisation(Pu, x_u) <= di.peak_utilisation(Pu, x_n) * (1 + 1e-7)
    big = di.AllocationOptions(tau_max=1e6)
    assert np.allclose(di.allocate(Pu, "bounded", big)[0], di.allocate(Pu, "optimal", OPT)[0], atol=1e-12)


# ---- friction estimates and the detector ---------------------------------------------------

def test_friction_estimate_lower_bound_then_breakaway():
    cfg = ad.AdaptConfig.from_params(P5, 0.01, friction="estimated")
    st = ad.adapt_initial_state()
    no_slip = (0.0,) * 6
    st = ad.remember(st, [40.0] * 6, [200.0] * 6, [8.0] * 6)  # ρ = 0.2 on every wheel
    st, mu, conf = ad.friction_update(cfg, st, no_slip)
    assert mu == (0.6,) * 6 and all(math.isclose(c, 0.2 / 0.6) for c in conf)
    st = ad.remember(st, [64.0] + [40.0] * 5, [200.0] * 6, [8.0] * 6)  # FL carries ρ = 0.32
    slip = (0.1,) + (0.0,) * 5
    for k in range(cfg.slip_confirm):
        st, mu, conf = ad.friction_update(cfg, st, slip)
        if k < cfg.slip_confirm - 1:
            assert mu[0] == 0.6
    assert math.isclose(mu[0], 0.32) and conf[0] == 1.0 and mu[1] == 0.6


def test_a_breakaway_is_the_prior_of_its_track_only():
    """CL breaks away at ρ = 0.3: FL and RL (the port track: treads overlapping across the body)
    take 0.3 as their prior, with the confidence only of what they proved themselves; the
    starboard track keeps the nominal; without ``share_track`` only CL learns (the first
    method). FL then holding 0.4 without slip raises its own μ̂ to 0.4 (its proof wins), and a
    breakaway above the nominal is passed on capped at the nominal."""
    for share in (False, True):  # the shared state of the last pass is used below
        cfg = ad.AdaptConfig.from_params(P5, 0.01, friction="estimated", share_track=share)
        assert cfg.tracks()[0] == ((0, 2, 4) if share else (0,)) and cfg.tracks()[3] == ((1, 3, 5) if share else (3,))
        st = ad.remember(ad.adapt_initial_state(), [40.0] * 6, [200.0] * 6, [8.0] * 6)  # ρ = 0.2 held
        st, mu, conf = ad.friction_update(cfg, st, (0.0,) * 6)
        st = ad.remember(st, [40.0, 40.0, 60.0, 40.0, 40.0, 40.0], [200.0] * 6, [8.0] * 6)  # CL at 0.3
        for _ in range(cfg.slip_confirm):
            st, mu, conf = ad.friction_update(cfg, st, (0.0, 0.0, 0.1, 0.0, 0.0, 0.0))
        assert math.isclose(mu[2], 0.3) and conf[2] == 1.0
        assert mu[1] == mu[3] == mu[5] == 0.6
        if share:
            assert math.isclose(mu[0], 0.3) and math.isclose(mu[4], 0.3)
            assert math.isclose(conf[0], 0.2 / 0.3) and math.isclose(conf[4], 0.2 / 0.3)
        else:
            assert mu[0] == mu[4] == 0.6
    cfg = ad.AdaptConfig.from_params(P5, 0.01, friction="estimated")
    st = ad.remember(st, [80.0] + [40.0] * 5, [200.0] * 6, [8.0] * 6)  # FL holds 0.4
    st, mu, _ = ad.friction_update(cfg, st, (0.0,) * 6)
    assert math.isclose(mu[0], 0.4) and math.isclose(mu[4], 0.3)
    st = ad.remember(ad.adapt_initial_state(), [40.0, 40.0, 160.0, 40.0, 40.0, 40.0], [200.0] * 6, [8.0] * 6)
    for _ in range(cfg.slip_confirm):  # CL breaks away at 0.8, above the nominal
        st, mu, _ = ad.friction_update(cfg, st, (0.0, 0.0, 0.1, 0.0, 0.0, 0.0))
    assert math.isclose(mu[2], 0.8) and mu[0] == mu[4] == 0.6


def test_motor_residual_is_blind_to_slip_and_sees_dead_and_limited_motors():
    """With the delivered torque read (a current sensor) a healthy wheel gives r = 0 whatever
    it does on the ground: rolling, spinning up, skidding, airborne at 60 rad/s under a
    pitching chassis, or commanded above the motors' limit (the controller clips to it).
    A dead motor (reads 0) and a torque-limited one (reads its limit) are latched after
    ``det_confirm`` steps, rolling without slip."""
    cfg = ad.AdaptConfig.from_params(P5, 0.01, faults="detected", tau_limit=60.0)
    h, J = cfg.dt, cfg.Jwy
    tau = (8.0, 8.0, 30.0, -20.0, 49.5, 80.0)
    w0 = (5.0, 5.0, 10.0, 3.0, 60.0, 5.0)
    w1 = (5.0, 5.0 + 0.5, 10.0 + h * 20.0 / J, 3.0 - 0.3, 60.0 + h * 53.5 / J, 5.0)
    slip = (0.0, 0.0, 2.0, -0.4, 11.0, 0.0)  # rolling, rolling, spinning, braking skid, airborne, rolling
    meas = (8.0, 8.0, 30.0, -20.0, 49.5, 60.0)
    st = ad.remember(ad.adapt_initial_state()._replace(omega=w0), [0.0] * 6, [200.0] * 6, list(tau))
    for k in range(2 * cfg.det_confirm):
        st, res = ad.detector_update(cfg, st._replace(omega=w0), 1.0 + 0.01 * k, w1, slip, tau_meas=meas)
    assert max(res) <= 1e-12 and not any(math.isfinite(x) for x in st.det_t), res
    st = ad.remember(ad.adapt_initial_state()._replace(omega=(5.0,) * 6), [0.0] * 6, [200.0] * 6, [8.0] * 6)
    for k in range(cfg.det_confirm):
        st, res = ad.detector_update(cfg, st, 1.0 + 0.01 * k, (5.0,) * 6, (0.0,) * 6,
                                     tau_meas=(0.0, 8.0, 3.0, 8.0, 8.0, 8.0))  # FL dead, CL limited to 3 N m
        assert (k < cfg.det_confirm - 1) == (not math.isfinite(st.det_t[0]))
    assert res[0] == 8.0 and res[2] == 5.0 and math.isfinite(st.det_t[2])
    assert [math.isfinite(x) for x in st.det_t] == [True, False, True, False, False, False]


def test_wheel_dynamics_residual_sees_a_held_wheel_only():
    """A seized gearbox behind a motor that still draws its current: the reading equals the
    command (motor residual 0) but the wheel stands while the rover moves (slip −1 m/s, ω̇ = 0),
    which the spin balance forbids under a forward torque (the ground drags the rim forward):
    r = τ. A shallow skid (rim at 0.98 of the ground speed, as a driven wheel in soil near zero
    slip) is left out: there F can still resist; so is a wheel spun against the measured travel
    (a runaway torque spinning the chassis, the body velocity garbage)."""
    cfg = ad.AdaptConfig.from_params(P5, 0.01, faults="detected")
    st = ad.remember(ad.adapt_initial_state()._replace(omega=(0.0, 4.9) + (5.0,) * 4), [0.0] * 6, [200.0] * 6, [6.0] * 6)
    om = (0.0, 4.9) + (5.0,) * 4
    slip = (-1.0, -0.02 - 1e-3) + (0.0,) * 4
    for k in range(cfg.det_confirm):
        st, res = ad.detector_update(cfg, st._replace(omega=om), 1.0 + 0.01 * k, om, slip, tau_meas=(6.0,) * 6)
    assert math.isclose(res[0], 6.0) and res[1] == 0.0 and math.isfinite(st.det_t[0])
    assert not any(math.isfinite(x) for x in st.det_t[1:])
    st = ad.remember(ad.adapt_initial_state()._replace(omega=(480.0,) * 6), [0.0] * 6, [200.0] * 6, [5e5] * 6)
    for k in range(cfg.det_confirm):  # rim 96 m/s, the body "moving" backward at 16 m/s, ω̇ = 5500 rad/s²
        st, res = ad.detector_update(cfg, st._replace(omega=(480.0,) * 6), 1.0 + 0.01 * k, (535.0,) * 6, (112.0,) * 6,
                                     tau_meas=(5e5,) * 6)
    assert max(res) == 0.0 and not any(math.isfinite(x) for x in st.det_t)


def test_inertial_spin_takes_out_the_chassis_rate():
    """The wheel's inertial spin is the joint rate plus the chassis' rate about the axle (body y,
    turned by the steering for FL/FR): a chassis pitching at 2 rad/s with the joints reading
    −2 rad/s has wheels that do not turn in space."""
    from rovertrac.measurement import Measurement

    d = 0.3
    m = Measurement(t=0.0, base_xy=np.zeros(2), yaw=0.0, base_vel_xy=np.zeros(2), yaw_rate=0.0,
                    wheel_angle=np.zeros(6), wheel_rate=np.full(6, -2.0), steer_angle=np.array([d, 0.0]),
                    steer_rate=np.zeros(2), gyro=np.array([0.0, 2.0, 0.0]))
    w = ad.inertial_spin(m)
    assert all(abs(x) < 1e-15 for x in w[1:]) and math.isclose(w[0], -2.0 + 2.0 * math.cos(d))


def test_detector_flags_a_wheel_that_skids_under_a_forward_torque():
    cfg = ad.AdaptConfig.from_params(P5, 0.01, faults="detected")
    st = ad.remember(ad.adapt_initial_state()._replace(omega=(0.0,) + (5.0,) * 5), [20.0] * 6, [200.0] * 6, [6.0] * 6)
    slip = (-1.0,) + (0.0,) * 5  # FL at rest, the rover at 1 m/s
    omega = (0.0,) + (5.0,) * 5
    for k in range(cfg.det_confirm):
        st, res = ad.detector_update(cfg, st, 1.0 + 0.01 * k, omega, slip)
    assert math.isclose(res[0], 6.0) and math.isfinite(st.det_t[0])
    assert res[1:] == (0.0,) * 5 and not any(math.isfinite(x) for x in st.det_t[1:])
    # with a delivered-torque reading (a current sensor) a dead rolling wheel is seen as well
    st2 = ad.remember(ad.adapt_initial_state()._replace(omega=(5.0,) * 6), [20.0] * 6, [200.0] * 6, [6.0] * 6)
    for k in range(cfg.det_confirm):
        st2, res2 = ad.detector_update(cfg, st2, 1.0 + 0.01 * k, (5.0,) * 6, (0.0,) * 6, tau_meas=(0.0,) + (6.0,) * 5)
    assert math.isfinite(st2.det_t[0]) and not any(math.isfinite(x) for x in st2.det_t[1:])


def test_detector_is_quiet_on_healthy_slipping_wheels():
    """Healthy physics never trips it: a wheel spinning up under its torque (Jwy ω̇ = τ − Rw F,
    F ≥ 0), one hitting the ground hard while spinning (ω̇ ≪ 0: F large), one braking into a
    skid (τ < 0, F ≤ 0), whatever the normal load."""
    cfg = ad.AdaptConfig.from_params(P5, 0.01, faults="detected")
    J, h, Rw = cfg.Jwy, cfg.dt, cfg.Rw
    cases = [  # (τ, ω0, ω1, slip)
        (60.0, 10.0, 10.0 + h * (60.0 - Rw * 100.0) / J, 2.0),  # spin-up, F = 100 N
        (60.0, 20.0, 20.0 + h * (60.0 - Rw * 3700.0) / J, 3.0),  # impact of a spinning wheel, F = 3700 N
        (-30.0, 5.0, 5.0 + h * (-30.0 + Rw * 120.0) / J, -0.5),  # braking skid, F = -120 N
    ]
    for tau, w0, w1, slip in cases:
        st = ad.remember(ad.adapt_initial_state()._replace(omega=(w0,) * 6), [0.0] * 6, [200.0] * 6, [tau] * 6)
        for k in range(5):
            st, res = ad.detector_update(cfg, st._replace(omega=(w0,) * 6), 1.0 + 0.01 * k, (w1,) * 6, (slip,) * 6)
        assert max(res) <= 1e-9 and not any(math.isfinite(x) for x in st.det_t), (tau, res)


def test_drive_rate_of_a_locked_port_front_wheel_comes_from_the_body():
    """With FL known locked, ψ̇p (the thesis' drive coordinate, the FL spin) is the one that
    rows 1-2 of (3.36) give for the measured base velocity (the kernel's drive speed a)."""
    from rovertrac.model.kinematics import drive_speed

    g = P5.geometry
    cfg = ad.AdaptConfig.from_params(P5, 0.01, faults="known", known=(ad.WheelFault(0, "locked", 1.0),))
    th, dp, psi_dot = 0.4, 0.07, 3.2
    a, _ = drive_speed(g.Rw / g.L, g.L, g.c, math.sin(dp), math.cos(dp))
    m = types.SimpleNamespace(t=2.0, yaw=th, steer_angle=np.array([dp, 0.0]),
                              base_vel_xy=np.array([a * math.cos(th) * psi_dot, a * math.sin(th) * psi_dot]))
    assert math.isclose(ad.drive_rate(cfg, None, m, 0.0), psi_dot, rel_tol=1e-12)
    m.t = 0.5  # before the fault: the measured rate
    assert ad.drive_rate(cfg, None, m, 0.0) == 0.0


def test_wheel_slip_of_a_rolling_turning_rover_is_zero():
    """Rim speeds of a rigid body turning about a point on the centre axle line give zero slip."""
    cfg = ad.AdaptConfig.from_params(P5, 0.01)
    th, r, R = 0.3, 0.2, 4.0  # yaw, yaw rate, turn radius of the body origin (centre to port)
    v = r * R
    xy = np.array(cfg.wheel_xy)
    rates, steer = [], [0.0, 0.0]
    for i, (x, y) in enumerate(xy):
        d = math.atan2(x, R - y)  # heading of a wheel about the centre (0, R) in the body frame
        if i < 2:
            steer[i] = d
        speed = r * math.hypot(x, R - y)
        rates.append(speed * math.cos(0.0 if i < 2 else d) / cfg.Rw)
    m = types.SimpleNamespace(yaw=th, base_vel_xy=np.array([v * math.cos(th), v * math.sin(th)]), yaw_rate=r,
                              wheel_rate=np.array(rates), steer_angle=np.array(steer))
    s = ad.wheel_slip(cfg, m)
    assert max(abs(x) for x in s[:4]) < 1e-12  # front (steered) and centre wheels roll
    # the rear wheels skid-steer: the rim speed along their heading equals v_x at the wheel
    assert max(abs(x) for x in s[4:]) < 1e-12


# ---- scenarios and plants ------------------------------------------------------------------

def _load(tmp_path, text, *sets):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    return load_scenario(str(p), sets=sets)


IDEAL = """\
name: f
plant: ideal
trajectory:
  speed_segments:
    - {kind: const_accel, duration_s: 2.0, accel_mps2: 0.1}
controller: {tracking: pid, distribution: optimal}
sim: {duration_s: 2.0, dt_s: 0.002}
"""


@pytest.mark.parametrize("entry,key", [
    ("{wheel: XX, kind: dead, from_s: 1.0}", "disturbances.faults[0].wheel"),
    ("{wheel: FL, kind: broken, from_s: 1.0}", "disturbances.faults[0].kind"),
    ("{wheel: FL, kind: dead, from_s: -1.0}", "disturbances.faults[0].from_s"),
    ("{wheel: FL, kind: dead, from_s: .nan}", "disturbances.faults[0].from_s"),
    ("{wheel: FL, kind: torque_limit, from_s: 1.0}", "disturbances.faults[0]"),
    ("{wheel: FL, kind: locked, from_s: 1.0}", "disturbances.faults[0].kind"),  # ideal plant
])
def test_bad_fault_entries_name_the_key(tmp_path, entry, key):
    with pytest.raises(ScenarioError) as e:
        _load(tmp_path, IDEAL + f"disturbances:\n  faults: [{entry}]\n")
    msg = str(e.value)
    assert msg.startswith(key) and "\n" not in msg, msg


@pytest.fixture(scope="module")
def ideal_dead_run(tmp_path_factory):
    """Ideal plant, FL dead at 1 s, tolerance known, friction estimated: (scenario, result)."""
    from sil.run.loop import run

    sc = _load(tmp_path_factory.mktemp("dead"), IDEAL + "disturbances:\n  faults: [{wheel: FL, kind: dead, from_s: 1.0}]\n",
               "controller.faults=known", "controller.friction=estimated")
    out = str(tmp_path_factory.mktemp("dead_run"))
    return sc, run(sc, out, recording=True, progress=False), out


def test_ideal_plant_dead_wheel_known_run(ideal_dead_run):
    """On the ideal plant with FL dead at 1 s and tolerance known: the controller commands 0 on
    FL from the fault on, the others take over, the null-space residual (independent: Br1 on Q1
    from the recorded columns, sil.run.metrics) stays <= 1e-9, and the C core refuses the mode."""
    from sil.data.tables import read_timeseries
    from sil.scenario import adapters

    sc, res, out = ideal_dead_run
    c = read_timeseries(out)
    t = np.asarray(c["t"])
    after = t >= 1.0
    assert np.max(np.abs(np.asarray(c["cmd.tau_wheels.FL"])[after])) < 1e-9
    assert np.max(np.abs(np.asarray(c["cmd.tau_wheels.FL"])[~after])) > 0.1
    assert np.max(np.abs(np.asarray(c["cmd.tau_wheels.RL"])[after])) > 0.1
    assert res.summary["distribution"]["nullspace_residual_max"] <= 1e-9
    assert res.summary["adaptive"]["null_residual_max"] <= 1e-9
    assert res.summary["adaptive"]["faults"][0]["wheel"] == "FL"
    ctrl = adapters.build_controller(sc)
    assert not ctrl.compiled and "adaptive" in ctrl.compiled_reason
    assert os.path.getsize(os.path.join(out, "recording.rrd")) > 0  # with the fault in its event log
    from sil.view import figures

    made = figures.write_figures(out)
    assert any(p.endswith("friction_estimates.png") for p in made)


def test_adaptive_outputs_are_documented(ideal_dead_run):
    """docs/outputs.md's adaptive section against the run: every adaptive column and summary key
    written is documented, and every documented one is written (except the detector's event
    lists, which this run, without a detector, leaves empty)."""
    import json

    import test_docs_outputs as tdo
    import pyarrow.parquet as pq

    _, _, out = ideal_dead_run
    cols = {k for k in pq.read_schema(os.path.join(out, "timeseries.parquet")).names if any(k.startswith(f"ctrl.{p}") for p in
                                                 ("mu_hat", "mu_conf", "mu_used", "slip_meas", "ft_", "det_", "null_residual"))}
    keys = {k for k in tdo.leaves(json.load(open(os.path.join(out, "summary.json")))) if k.startswith("adaptive.")}
    pats = tdo.doc_patterns("## Adaptive allocation outputs")
    col_p = [p for p in pats if p.startswith("ctrl.")]
    key_p = [p for p in pats if p.startswith("adaptive.")]
    for names, ps in ((cols, col_p), (keys, key_p)):
        regs = [(p, tdo.pattern_regex(p)) for p in ps]
        assert not [n for n in names if not any(r.match(n) for _, r in regs)]
        stale = [p for p, r in regs if not any(r.match(n) for n in names)
                 and not p.startswith(("adaptive.detections", "adaptive.false_alarms", "adaptive.missed"))]
        assert not stale, stale


def test_nominal_friction_and_ignored_faults_build_todays_controller(tmp_path):
    from sil.scenario import adapters

    sc = _load(tmp_path, IDEAL)
    assert adapters.adapt_config(sc) is None
    assert adapters.build_controller(sc)._tcfg.adapt is None


def test_twin_locked_wheel_is_held_and_dead_wheel_rolls():
    """On the twin, FL locked holds its spin rate near 0 while the rover drives on."""
    from sil.plants.faults import FaultSchedule, PlantFault
    from sil.twin import Twin, TwinSettings

    tw = Twin(P5, TwinSettings(dt_s=0.002))
    fs = FaultSchedule([PlantFault(0, "locked", 0.2), PlantFault(1, "dead", 0.0)])
    tau = np.full(6, 8.0)
    for k in range(100):  # 0.5 s at 5 physics steps per hold
        tw.step_hold(fs.delivered(tw, tw.t, tau), np.zeros(2), 5)
        if k == 15:  # t = 0.15 s, before the lock
            w_before = tw.sensors().wheel_rate.copy()
    w = tw.sensors().wheel_rate
    assert abs(w[0]) < 1e-3 < w_before[0]
    assert w[1] > 0.1 and w[2] > 0.1
    assert [e["kind"] for e in fs.events()] == ["locked", "dead"]
    tw.reset()
    assert tw.model.dof_damping[tw._spin_v[0]] == tw._damping0[0]


def test_split_mu_estimated_learns_the_low_friction_and_keeps_the_null_space():
    """split-mu (port wheels on μ 0.3, the controller told 0.6) with μ̂, 1.5 s on the twin: the
    null-space residual (Br1 on Q1 from the columns, independent of the allocator) stays
    <= 1e-9, and a port wheel that broke away has μ̂ within 0.05 of the true 0.3 (the ratio
    λ̂/n̂ at breakaway; the estimator's force error enters one for one), while no starboard
    wheel's μ̂ falls below the nominal."""
    from sil.run.loop import run

    sc = load_scenario(os.path.join(ROOT, "scenarios", "split-mu.yaml"), variant="estimated",
                       sets=["sim.duration_s=1.5"])
    res = run(sc, None, recording=False, progress=False)
    assert res.status == "ok", res.reason
    assert res.summary["distribution"]["nullspace_residual_max"] <= 1e-9
    assert res.summary["adaptive"]["null_residual_max"] <= 1e-9
    mu = res.summary["adaptive"]["friction"]["mu_hat_final"]
    learned = [w for w in ("FL", "CL", "RL") if mu[w] < 0.6]
    assert learned, mu
    assert all(abs(mu[w] - 0.3) <= 0.05 for w in learned), mu
    assert all(mu[w] >= 0.6 for w in ("FR", "CR", "RR")), mu


def _fault_free_shipped():
    """(scenario file, variant) of every shipped scenario with the traction stage (7 inputs) and
    no plant fault, on rigid ground (soil scenarios: docs/results.md [AD4], their set-down on
    soil costs about 100 s per run here)."""
    import glob

    out = []
    for path in sorted(glob.glob(os.path.join(ROOT, "scenarios", "*.yaml"))):
        import yaml

        doc = yaml.safe_load(open(path, encoding="utf-8"))
        if "soil" in (doc.get("terrain") or {}) or "rig" in doc:
            continue
        for v in list(doc.get("variants") or {}) or [None]:
            try:
                sc = load_scenario(path, variant=v, sets=["controller.faults=detected"])
            except ScenarioError:  # 8 inputs (Ch. 4): no traction stage, the setting is refused
                continue
            if not sc.spec.disturbances.faults:
                out.append((os.path.basename(path), v))
    return out


@pytest.mark.slow
@pytest.mark.parametrize("contact", ["steered", "tread"])
def test_detector_quiet_past_the_friction_limit(contact):
    """accel-ramp ratio-nlp, whole (13 s), past the friction limit: the wheels spin, the rover
    leaves its path and the chassis tumbles (the first detector latched on all six wheels at
    10.76 s there). A slipping or airborne wheel is not a failed motor: no alarm, with either
    wheel contact (the default may change from ``steered`` to ``tread``)."""
    from sil.run.loop import run

    sc = load_scenario(os.path.join(ROOT, "scenarios", "accel-ramp.yaml"), variant="ratio-nlp",
                       sets=["controller.faults=detected", f"terrain.wheel_contact={contact}"])
    res = run(sc, None, recording=False, progress=False)
    assert res.summary["traction"]["slip_events"], "the run must pass the friction limit"
    assert res.summary["adaptive"]["false_alarms"] == [], res.summary["adaptive"]["false_alarms"]


@pytest.mark.slow
def test_detector_quiet_on_every_shipped_fault_free_scenario():
    """Every shipped fault-free 7-input scenario and variant on rigid ground, the first 1.5 s
    (the set-down, the truth filter filling, the start of each trajectory), with the detector
    on: no alarm. (Whole runs: docs/results.md [AD4].)"""
    from sil.run.loop import run

    cases = _fault_free_shipped()
    assert len(cases) >= 20, cases
    bad = {}
    for name, v in cases:
        sc = load_scenario(os.path.join(ROOT, "scenarios", name), variant=v,
                           sets=["controller.faults=detected", "sim.duration_s=1.5"])
        res = run(sc, None, recording=False, progress=False)
        fa = res.summary["adaptive"]["false_alarms"]
        if fa or res.status != "ok":
            bad[f"{name}:{v}"] = (res.status, fa)
    assert not bad, bad
