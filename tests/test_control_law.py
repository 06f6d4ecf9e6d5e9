"""Tracking laws: optimal manifold (4.20)-(4.26), switching law (4.27)-(4.46), PID (Table 5.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg
from hypothesis import given, settings
from hypothesis import strategies as st

from rovertrac.params import builtin
from rovertrac.control_law import (
    LawState,
    TrackingLaw,
    det_BLf12,
    lqr_hamiltonian_matrix,
    optimal_manifold_gains,
    solve_optimal_manifold,
)

P4 = builtin("thesis-ch4")


# ---- optimal manifold ----------------------------------------------------------------------


def test_gains_match_thesis_table_4_1():
    # §4.5.1 prints [0.14 1.19 1.55] and det(BLf12) = 1.54e12 for Kv = Ke = I, tf = 10 s; the
    # printed digits are truncated (thesis-errata item 7), so the bounds are 0.005 / 1 %.
    K = optimal_manifold_gains((1.0, 1.0), (1.0, 1.0), 10.0)
    assert K.shape == (2, 6)
    for blk, want in zip(range(3), (0.139, 1.196, 1.553)):
        G = K[:, 2 * blk : 2 * blk + 2]
        assert abs(G[0, 0] - want) < 0.005 and abs(G[1, 1] - want) < 0.005
        assert G[0, 1] == pytest.approx(0.0, abs=1e-12) and G[1, 0] == pytest.approx(0.0, abs=1e-12)
    assert det_BLf12((1.0, 1.0), (1.0, 1.0), 10.0) == pytest.approx(1.547e12, rel=0.01)


def test_AL_is_the_appendix_B_element_list():
    kv, ke = (2.0, 3.0), (5.0, 7.0)
    AL = lqr_hamiltonian_matrix(kv, ke)
    want = np.zeros((12, 12))
    for i, j in ((1, 3), (2, 4), (3, 5), (4, 6)):
        want[i - 1, j - 1] = 1.0
    want[4, 10], want[5, 11] = -1 / kv[0], -1 / kv[1]
    want[8, 2], want[9, 3] = -ke[0], -ke[1]
    for i, j in ((9, 7), (10, 8), (11, 9), (12, 10)):
        want[i - 1, j - 1] = -1.0
    np.testing.assert_array_equal(AL, want)


def test_AL_is_hamiltonian():
    # the state/co-state matrix of an LQR satisfies J A_L symmetric, J = [[0, I], [-I, 0]]
    AL = lqr_hamiltonian_matrix((1.3, 0.7), (2.0, 0.4))
    J = np.block([[np.zeros((6, 6)), np.eye(6)], [-np.eye(6), np.zeros((6, 6))]])
    np.testing.assert_allclose(J @ AL, (J @ AL).T, atol=1e-14)


@pytest.mark.parametrize("kv,ke,tf", [((1.0, 1.0), (1.0, 1.0), 10.0), ((0.5, 2.0), (3.0, 1.0), 6.0)])
def test_open_loop_optimum_meets_split_boundary_values(kv, ke, tf):
    sol = solve_optimal_manifold(kv, ke, tf)
    ye0 = np.array([0.0, 0.0, 0.3, -0.5, 0.1, 0.2])
    ye, v = sol.open_loop(ye0, np.array([0.0, tf]))
    np.testing.assert_allclose(ye[0], ye0, atol=1e-12)
    assert np.abs(ye[1]).max() < 1e-8  # y_e*(tf) = 0
    # the constant PID (4.23) equals the optimal control at t = 0 for every initial state
    np.testing.assert_allclose(v[0], -sol.gains @ ye0, atol=1e-10)
    # integrating the state/co-state ODE (not the matrix exponential) lands on 0 as well
    x0 = np.concatenate([ye0, sol.costate0(ye0)])
    r = scipy.integrate.solve_ivp(lambda t, x: sol.AL @ x, (0, tf), x0, rtol=1e-11, atol=1e-13)
    assert np.abs(r.y[:6, -1]).max() < 1e-6


def test_gains_agree_with_an_independent_bvp_solution():
    # Solve the Euler-Lagrange two-point BVP (4.18)-(4.19) with collocation (no matrix
    # exponential): p(0) must give the same v_eq(0) = -K y_e(0) for each basis y_e(0).
    kv, ke, tf = (1.0, 1.0), (1.0, 1.0), 10.0
    K = optimal_manifold_gains(kv, ke, tf)
    AL = lqr_hamiltonian_matrix(kv, ke)
    t = np.linspace(0, tf, 401)
    for col in (0, 2, 4):
        ye0 = np.zeros(6)
        ye0[col] = 1.0

        def bc(xa, xb, ye0=ye0):
            return np.concatenate([xa[:6] - ye0, xb[:6]])

        r = scipy.integrate.solve_bvp(lambda t, x: AL @ x, bc, t, np.zeros((12, t.size)), tol=1e-9, max_nodes=20000)
        assert r.success
        v0 = -r.y[10:12, 0] / np.array(kv)  # (4.19)
        np.testing.assert_allclose(v0, -K @ ye0, atol=1e-5)


def test_optimal_cost_is_minimal_among_admissible_controls():
    # Any other control that also meets y_e(tf) = 0 costs more in (4.16): perturb v* by
    # smooth bumps projected onto the null space of the (linear) end-state map.
    tf = 10.0
    sol = solve_optimal_manifold((1.0, 1.0), (1.0, 1.0), tf)
    ye0 = np.array([0.0, 0.0, 0.0, 0.5, 0.0, 0.0])
    n = 1001
    th = np.linspace(0, tf, 2 * n - 1)  # inputs on the half-step grid (RK4 needs midpoints)
    t = th[::2]
    dt = t[1] - t[0]
    ye_opt, v_opt = sol.open_loop(ye0, th)
    ye_opt = ye_opt[::2]
    A = sol.AL[:6, :6]
    B = np.zeros((6, 2))
    B[4:6] = np.eye(2)

    def simulate(v, x0):
        x, xs = x0.copy(), [x0]
        for k in range(n - 1):
            va, vm, vb = v[2 * k], v[2 * k + 1], v[2 * k + 2]
            k1 = A @ x + B @ va
            k2 = A @ (x + dt / 2 * k1) + B @ vm
            k3 = A @ (x + dt / 2 * k2) + B @ vm
            k4 = A @ (x + dt * k3) + B @ vb
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            xs.append(x)
        return np.array(xs)

    def cost(ye, v):
        v = v[::2]
        return scipy.integrate.simpson(0.5 * (np.sum(v * v, axis=1) + np.sum(ye[:, 2:4] ** 2, axis=1)), x=t)

    ye_sim = simulate(v_opt, ye0)
    np.testing.assert_allclose(ye_sim, ye_opt, atol=1e-8)  # the open-loop optimum solves (4.15)
    bumps = []
    for k in range(8):
        for ch in range(2):
            dv = np.zeros((th.size, 2))
            dv[:, ch] = np.sin((k + 1) * np.pi * th / tf)
            bumps.append(dv)
    W = np.array([simulate(dv, np.zeros(6))[-1] for dv in bumps]).T  # (6, 16) end-state map
    rng = np.random.default_rng(0)
    J_opt = cost(ye_opt, v_opt)
    for _ in range(3):
        c = rng.normal(size=len(bumps))
        c -= np.linalg.pinv(W) @ (W @ c)
        dv = 0.05 * sum(ck * b for ck, b in zip(c, bumps))
        ye_p = simulate(v_opt + dv, ye0)
        assert np.abs(ye_p[-1]).max() < 1e-6
        assert cost(ye_p, v_opt + dv) > J_opt


def test_frozen_gains_are_hurwitz_and_converge_near_tf():
    # (4.25): e''' + Kd e'' + Kp e' + KI e = 0 per channel; with the Remark 4.4 start
    # (s(0) = 0) the output error of §4.5.1 ([0, 0.5] m) is below 1 % of e0 at tf.
    law = TrackingLaw.from_params(P4, "opid")
    KI, Kp, Kd = law.KI[0], law.Kp[0], law.Kd[0]
    assert np.all(np.roots([1.0, Kd, Kp, KI]).real < 0)
    ls = law.initial_state(np.array([0.0, 0.5]), np.zeros(2))
    A = np.array([[0, 1, 0], [0, 0, 1], [-KI, -Kp, -Kd]])
    x = scipy.linalg.expm(A * P4.control.tf) @ np.array([ls.int_e[1], 0.5, 0.0])
    assert abs(x[1]) < 0.01 * 0.5


def test_lyapunov_constant_is_scipys_solution():
    """The law's Lyapunov constant (written out so that the law imports no SciPy) is, bit for
    bit, scipy's Bartels-Stewart solution that it replaced, and solves its equation: the exact
    solution is I/(2√2) (A2cl = [[0, 1], [-1, -√2]], W = e2 e2ᵀ)."""
    from rovertrac import control_law as cl

    ref = scipy.linalg.solve_continuous_lyapunov(cl._A2CL, -cl._W_MODAL[1:, 1:])
    assert ref.tobytes() == cl._LYAP.tobytes()
    res = cl._A2CL @ cl._LYAP + cl._LYAP @ cl._A2CL.T + cl._W_MODAL[1:, 1:]
    assert np.abs(res).max() < 4 * np.finfo(float).eps  # round-off of O(1) products
    assert np.allclose(cl._LYAP, np.eye(2) / (2 * math.sqrt(2)), rtol=0, atol=1e-15)  # a few ulps of 0.35


# ---- laws ------------------------------------------------------------------------------------


def test_pid_gains_table_5_1():
    law = TrackingLaw.from_params(builtin("thesis-ch5"), "pid")
    g = law.gains
    np.testing.assert_array_equal(np.diag(g[:, 0:2]), [64, 64])
    np.testing.assert_array_equal(np.diag(g[:, 2:4]), [48, 48])
    np.testing.assert_array_equal(np.diag(g[:, 4:6]), [12, 12])
    # (s + 4)^3: a triple pole at -4 rad/s
    np.testing.assert_allclose(np.roots([1, 12, 48, 64]), -4.0, atol=1e-4)


def test_v_eq_is_the_pid_of_4_23_and_v_s_is_zero_without_switching():
    for kind in ("pid", "opid"):
        law = TrackingLaw.from_params(P4, kind, start_on_manifold=False)
        ls = LawState((0.2, -0.1), (0.05, 0.3))
        e, ed = np.array([0.3, -0.7]), np.array([0.1, 0.4])
        _, ve, vs = law.step(ls, e, ed, 0.01)
        ye = np.concatenate([ls.int_e, e, ed])
        np.testing.assert_allclose(ve, -law.gains @ ye, rtol=1e-14)
        np.testing.assert_array_equal(vs, 0.0)


def test_remark_4_4_start_on_manifold():
    law = TrackingLaw.from_params(P4, "ors")
    rng = np.random.default_rng(3)
    for _ in range(20):
        e0, ed0 = rng.normal(size=2), rng.normal(size=2)
        ls = law.initial_state(e0, ed0)
        np.testing.assert_allclose(law.sliding_variable(ls, e0, ed0), 0.0, atol=1e-12)
        _, ve, vs = law.step(ls, e0, ed0, 0.01)
        np.testing.assert_allclose(vs, 0.0, atol=1e-12)  # s = 0 -> no switching action
    pid = TrackingLaw.from_params(P4, "pid")
    assert pid.initial_state(np.ones(2), np.ones(2)) == LawState((0.0, 0.0), (0.0, 0.0))


def test_boundary_layer_is_continuous_and_saturates_at_beta():
    law = TrackingLaw.from_params(P4, "ors", start_on_manifold=False)
    kappa = law.kappa
    e, ed = np.zeros(2), np.zeros(2)  # v_eq = 0 when the integrals are 0 too
    beta = law.beta(np.zeros(2))
    c = P4.control
    k0 = c.eps1 / (1 - c.eps1)
    assert beta == pytest.approx(((math.sqrt(2) + c.eps1) * c.eps2 / (1 - c.eps1)) / (1 - math.sqrt(2) * k0) + c.beta0)
    s_grid = np.linspace(-3 * kappa, 3 * kappa, 6001)
    vs = []
    for s in s_grid:
        # s = ė when e and the integrals are zero; v_eq = -Kd ė though, so hold ė = 0 and
        # shift s through the double integral (KI ∫∫e) to keep v_eq = 0
        ls = LawState((0.0, 0.0), (s / law.KI[0], -s / law.KI[3]))
        _, ve, v = law.step(ls, e, ed, 0.01)
        np.testing.assert_allclose(ve, 0.0, atol=1e-15)
        vs.append(v)
    vs = np.array(vs)
    out = np.abs(s_grid) >= kappa
    np.testing.assert_allclose(np.abs(vs[out]), beta, rtol=1e-14)
    assert np.all(np.sign(vs[:, 0]) == -np.sign(s_grid))
    inside = ~out
    np.testing.assert_allclose(vs[inside, 0], -beta * s_grid[inside] / kappa, rtol=1e-12)
    np.testing.assert_allclose(vs[inside, 1], beta * s_grid[inside] / kappa, rtol=1e-12)
    assert np.abs(np.diff(vs[:, 0])).max() < 1.01 * beta / kappa * (s_grid[1] - s_grid[0])  # Lipschitz


def test_beta_grows_with_v_eq_as_in_4_27():
    law = TrackingLaw.from_params(P4, "ors")
    b = [law.beta(np.array([x, 0.0])) for x in (0.0, 1.0, 2.0)]
    c = P4.control
    slope = (math.sqrt(2) + c.eps1 + 1) / (1 - c.eps1) / (1 - math.sqrt(2) * c.eps1 / (1 - c.eps1))
    np.testing.assert_allclose(np.diff(b), slope, rtol=1e-12)
    assert law.beta(np.array([3.0, 4.0])) == pytest.approx(law.beta(np.array([5.0, 0.0])))


def test_integrals_are_exact_for_a_held_error():
    law = TrackingLaw.from_params(P4, "opid", start_on_manifold=False)
    ls = law.initial_state(np.zeros(2), np.zeros(2))
    e = np.array([0.4, -1.0])
    dt, n = 0.01, 250
    for _ in range(n):
        ls, _, _ = law.step(ls, e, np.zeros(2), dt)
    T = n * dt
    np.testing.assert_allclose(ls.int_e, e * T, rtol=1e-12)
    np.testing.assert_allclose(ls.int2_e, e * T * T / 2, rtol=1e-12)


def test_unknown_kind_and_bad_eps_are_rejected():
    with pytest.raises(ValueError, match="kind"):
        TrackingLaw.from_params(P4, "lqg")
    with pytest.raises(ValueError, match="eps1"):
        TrackingLaw(kind="ors", KI=np.eye(2), Kp=np.eye(2), Kd=np.eye(2), eps1=0.45, eps2=1.0, beta0=1e-4, kappa=0.5)


# ---- robustness: ORS vs OPID on an uncertain double integrator (4.13) ------------------------


def _simulate(law, Lam, sigma, T=40.0, dt=2e-3, e0=(0.0, 0.5)):
    """ë = Λ⁻¹(v + σ_e(t)) (4.13), semi-implicit Euler; returns times, e, s."""
    Lam_inv = np.linalg.inv(Lam)
    e = np.array(e0, dtype=float)
    ed = np.zeros(2)
    ls = law.initial_state(e, ed)
    n = int(round(T / dt))
    es, ss = np.empty((n, 2)), np.empty((n, 2))
    for k in range(n):
        ss[k] = law.sliding_variable(ls, e, ed)
        es[k] = e
        ls, ve, vs = law.step(ls, e, ed, dt)
        edd = Lam_inv @ (ve + vs + sigma(k * dt))
        ed = ed + dt * edd
        e = e + dt * ed
    return np.arange(n) * dt, es, ss


@settings(max_examples=6, deadline=None, derandomize=True)
@given(
    d=st.lists(st.floats(-1.0, 1.0), min_size=4, max_size=4),
    w=st.lists(st.floats(0.2, 2.0), min_size=2, max_size=2),
    ph=st.lists(st.floats(0.0, 6.28), min_size=2, max_size=2),
)
def test_ors_rejects_matched_disturbance_and_opid_does_not_as_well(d, w, ph):
    c = P4.control
    D = np.reshape(d, (2, 2))
    n = np.linalg.norm(D)
    Delta = D / n * 0.9 * c.eps1 if n > 1e-9 else np.zeros((2, 2))  # ‖Δ‖_F < ε1 (Assumption 4.2)
    Lam = np.eye(2) + Delta
    amp = 0.9 * c.eps2 / math.sqrt(2)  # ‖σ_e‖ < ε2 (Assumption 4.5)

    def sigma(t):
        return amp * np.array([math.sin(w[0] * t + ph[0]), math.cos(w[1] * t + ph[1])])

    ors = TrackingLaw.from_params(P4, "ors")
    opid = TrackingLaw.from_params(P4, "opid")
    t, e_ors, s_ors = _simulate(ors, Lam, sigma)
    _, e_opid, _ = _simulate(opid, Lam, sigma)
    # Theorem 4.1 with (4.39): starting on s = 0 (Remark 4.4) the motion stays in |s_i| <= κ
    assert np.abs(s_ors).max() <= ors.kappa
    late = t > 2 * c.tf
    err_ors = np.abs(e_ors[late]).max()
    err_opid = np.abs(e_opid[late]).max()
    assert err_ors < 0.25 * err_opid
    # started off the manifold (no Remark 4.4 term, s(0) = ė + K_d e(0) ≈ 2.3 κ), the switching
    # law reaches the boundary layer in finite time and stays inside (Theorem 4.1, (4.40))
    off = TrackingLaw.from_params(P4, "ors", start_on_manifold=False)
    t, _, s_off = _simulate(off, Lam, sigma, T=15.0, e0=(0.8, -0.4))
    assert np.abs(s_off[0]).max() > 2 * off.kappa
    inside = np.all(np.abs(s_off) <= off.kappa * (1 + 1e-9), axis=1)
    k_reach = int(np.argmax(inside))
    assert inside[k_reach] and t[k_reach] < 2.0
    assert np.all(inside[k_reach:])


def test_nominal_closed_loop_through_step_converges_by_tf():
    # ë = v_eq (3.24) with e = y - y_d driven by TrackingLaw.step itself (sign conventions and
    # the integral update end to end): the §4.5.1 error [0, 0.5] m is below 1 % of e0 at tf
    # with the Remark 4.4 start, as the matrix-exponential solution of (4.25) predicts.
    law = TrackingLaw.from_params(P4, "opid")
    t, e, _ = _simulate(law, np.eye(2), lambda t: np.zeros(2), T=P4.control.tf, dt=1e-3)
    assert np.abs(e[-1]).max() < 0.01 * 0.5
    # without the Remark 4.4 term the slow mode (≈ -K_I) is excited: e(tf) is several % of e0
    plain = TrackingLaw.from_params(P4, "opid", start_on_manifold=False)
    _, e2, _ = _simulate(plain, np.eye(2), lambda t: np.zeros(2), T=P4.control.tf, dt=1e-3)
    assert np.abs(e2[-1]).max() > 0.03 * 0.5
