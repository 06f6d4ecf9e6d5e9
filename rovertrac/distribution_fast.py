"""The thesis optimum (§5.3) on this rover's structure, in plain floats, for the control loop.

:func:`rovertrac.distribution.allocate_optimal` is the reference: it works on the matrices of
:class:`~rovertrac.distribution.AllocationProblem` (W, Dλ, Dn as 7x5, 8x5, 6x5 arrays, an SVD
of Ql, Cholesky solves). This module computes the same τa from the scalar force terms of
:meth:`rovertrac.estimation.TractionEstimator.force_parts`, using three facts of the model
that make every matrix step a closed form:

1. **Work in Δ = W τa**, the wheel-torque change (6,), τ7 wheel order [FR CL CR RL RR FL]
   (the steering torque never changes). ker Br2 on the wheel torques is û⊥, û the unit
   wheel row of Br2, and W W ᵀ = Π_u = I − û ûᵀ. Every step of the thesis optimum (min-norm
   least squares, orthogonal projections) is invariant to the basis of ker Br2, so it can be
   done in Δ and mapped back by τa = Wᵀ Δ at the end.
2. **∂λ_long/∂τ = I/Rw and ∂n/∂τ·Δ = 0.** The wheel-spin rows give λ_long = (τ − Jwy ψ̈)/Rw
   and ψ̈ does not change in ker Br2; the moments m1, m2 that set n (5.65)-(5.66) depend on
   τ only along û (∂m2/∂τ vanishes; tests/test_distribution.py::test_qf_is_isotropic). So Qf Δ = −Ξ Δ/Rw:
   the least squares (5.33), (5.60) are projections, x* = Rw Π (Ξ pf).
   This is checked at every call (‖Π_u ∂m1/∂τ‖ ≤ 1e-9 (1 + ‖∂m1/∂τ‖), Σ|∂m2/∂τ| ≤ 1e-9, ``_DN_RTOL``); if it fails the
   caller must use the reference (the function returns None).
3. **Ql has rank ≤ 1** (§5.3.2 says full rank; tests/test_distribution.py::test_ql_has_rank_one):
   in ker Br2 the body-lateral force and the moment are fixed, so the front axle's lateral
   force Υl,0 λ changes by exactly minus the centre one, ∂(Υl,0 λ)/∂τ = −gC (the estimator
   defines λ_C that way). With Dn = 0, Ql Δ = a (b·Δ), a = (ξl, −ξl, √υ (Υt,1 − Υt,0)),
   b = Π_u gC; its one singular value is ‖a‖‖b‖ and (5.53) is τl = −b (a·pl)/(‖a‖²‖b‖²),
   with ker Q'l = b⊥.

The wheel-fighting projection (5.37)-(5.41) keeps the reference's arithmetic: the same kill
order, the k×k Gram matrix A Aᵀ = E_S Π E_Sᵀ/Rw² (closed form), its Cholesky pivots and the
same rank test (pivot ratio ``KILL_PIVOT_RTOL``), the same iteration limit. The results equal the reference's
to rounding (tests/test_distribution_fast.py, random states in both modes and with the
fallbacks); the decisions are the same except where a threshold is met within rounding.
"""

from __future__ import annotations

import math

import numpy as np

from rovertrac.distribution import KILL_PIVOT_RTOL, AllocationOptions, Decision
from rovertrac.estimation import ForceParts
from rovertrac.wheels import LN_MATRIX, LN_THESIS, N_OF_WHEEL, TAU7_OF_WHEEL, WHEELS

__all__ = ["allocate_optimal_fast", "tau_a_of_delta"]

# Everything below is in τ7 wheel order [FR CL CR RL RR FL], each sum over the six wheels written
# out term by term. The orders it hard-codes are checked here against the model's index maps:
_T = tuple(int(i) for i in TAU7_OF_WHEEL)  # τ7 index of wheel j (FL..RR)
assert _T == (5, 0, 1, 2, 3, 4)
# λ_long of τ7 wheel i is λ[2 + wheel], its normal force n[N_OF_WHEEL[wheel]] (Ln (5.73) rows 2..7),
# the lateral rows of Ln: the axle sum (physical, LN_MATRIX) or the axle mean (printed (5.73), LN_THESIS)
assert [2 + _T.index(i) for i in range(6)] == [3, 4, 5, 6, 7, 2]
assert [int(N_OF_WHEEL[_T.index(i)]) for i in range(6)] == [5, 0, 1, 2, 3, 4]
_LN_EXPECTED = np.zeros((8, 6))
_LN_EXPECTED[0, 4] = _LN_EXPECTED[0, 5] = _LN_EXPECTED[1, 0] = _LN_EXPECTED[1, 1] = 1.0
_LN_EXPECTED[2 + np.arange(6), N_OF_WHEEL] = 1.0
assert np.array_equal(LN_MATRIX, _LN_EXPECTED)
_LN_EXPECTED[0, 4] = _LN_EXPECTED[0, 5] = _LN_EXPECTED[1, 0] = _LN_EXPECTED[1, 1] = 0.5
assert np.array_equal(LN_THESIS, _LN_EXPECTED)
del _LN_EXPECTED
_LAT_LN = {"printed": 0.5, "physical": 1.0}  # the lateral entries of Ln per AllocationOptions.optimal_ln
# Structural check of fact 2 (∂m/∂τ dimensionless, entries O(1)): the part of ∂m1/∂τ in ker Br2,
# relative to 1 + ‖∂m1/∂τ‖, and Σ|∂m2/∂τ| accepted as rounding (measured ≤ 1e-15 on random
# states: ∂m1/∂τ ∥ û and ∂m2/∂τ = 0 up to rounding; 1e-9 leaves six orders of margin).
_DN_RTOL = 1e-9


def _dot(a, b) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] + a[4] * b[4] + a[5] * b[5]


def _proj(y, u):
    """(I − u uᵀ) y for a unit u."""
    d = y[0] * u[0] + y[1] * u[1] + y[2] * u[2] + y[3] * u[3] + y[4] * u[4] + y[5] * u[5]
    return (y[0] - d * u[0], y[1] - d * u[1], y[2] - d * u[2], y[3] - d * u[3], y[4] - d * u[4], y[5] - d * u[5])


def _proj2(y, u, b):
    """(I − u uᵀ − b bᵀ) y for orthonormal u, b."""
    d = y[0] * u[0] + y[1] * u[1] + y[2] * u[2] + y[3] * u[3] + y[4] * u[4] + y[5] * u[5]
    e = y[0] * b[0] + y[1] * b[1] + y[2] * b[2] + y[3] * b[3] + y[4] * b[4] + y[5] * b[5]
    return (y[0] - d * u[0] - e * b[0], y[1] - d * u[1] - e * b[1], y[2] - d * u[2] - e * b[2],
            y[3] - d * u[3] - e * b[3], y[4] - d * u[4] - e * b[4], y[5] - d * u[5] - e * b[5])


def tau_a_of_delta(fp: ForceParts, d) -> list[float]:
    """τa (5,) = Wᵀ Δ in the basis of :meth:`~rovertrac.estimation.TractionEstimator.assemble`
    (W = columns 1..5 of I − β v vᵀ, β = 2/vᵀv)."""
    v = fp.v
    c = 2.0 * _dot(v, d) / _dot(v, v)
    return [d[1] - c * v[1], d[2] - c * v[2], d[3] - c * v[3], d[4] - c * v[4], d[5] - c * v[5]]


def _cholesky_solve(G, r):
    """Lower Cholesky of the small SPD G (list of rows) as LAPACK dpotrf decides (a pivot that is
    not > 0, or NaN, fails), the pivot-ratio test, and G⁻¹ r. Returns y or None (rank-deficient)."""
    m = len(r)
    if m == 1:
        g = G[0][0]
        return [r[0] / g] if g > 0.0 else None
    if m == 2:
        g00 = G[0][0]
        if not g00 > 0.0:
            return None
        l00 = math.sqrt(g00)
        l10 = G[1][0] / l00
        s1 = G[1][1] - l10 * l10
        if not s1 > 0.0:
            return None
        l11 = math.sqrt(s1)
        if min(l00, l11) <= KILL_PIVOT_RTOL * max(l00, l11):
            return None
        z0 = r[0] / l00
        z1 = (r[1] - l10 * z0) / l11
        y1 = z1 / l11
        return [(z0 - l10 * y1) / l00, y1]
    L = [[0.0] * m for _ in range(m)]
    for j in range(m):
        Lj = L[j]
        s = G[j][j]
        for q in range(j):
            s -= Lj[q] * Lj[q]
        if not s > 0.0:
            return None
        Lj[j] = math.sqrt(s)
        for i in range(j + 1, m):
            Li = L[i]
            t = G[i][j]
            for q in range(j):
                t -= Li[q] * Lj[q]
            Li[j] = t / Lj[j]
    dg = [L[j][j] for j in range(m)]
    if min(dg) <= KILL_PIVOT_RTOL * max(dg):
        return None
    y = [0.0] * m
    for i in range(m):  # L z = r
        t = r[i]
        for q in range(i):
            t -= L[i][q] * y[q]
        y[i] = t / L[i][i]
    for i in reversed(range(m)):  # Lᵀ y = z
        t = y[i]
        for q in range(i + 1, m):
            t -= L[q][i] * y[q]
        y[i] = t / L[i][i]
    return y


def _fight(kf, base, d_opt, uh, bh, iR, eps, n):
    """(5.34)-(5.41), Fig. 5.2, as :func:`rovertrac.distribution._fighting_projection`, in Δ.

    λ_long,i(δ) = base_i + δ_i/Rw (τ7 wheel order); c_i = kf_i λ_long,i (5.36); kills are
    recorded as wheel indices (FL..RR) in the reference's order; the killed set S is projected
    out with the Gram matrix G_ab = (Π e_a · e_b)/Rw² of A Aᵀ, Π = I − û ûᵀ (− b̂ b̂ᵀ);
    n = dim of the search space. Returns (δ or None, killed, iterations, fallback)."""
    killed: list[int] = []
    d = d_opt
    iR2 = iR * iR
    for it in range(1, 8):
        c = (kf[0] * (base[0] + d[0] * iR), kf[1] * (base[1] + d[1] * iR), kf[2] * (base[2] + d[2] * iR),
             kf[3] * (base[3] + d[3] * iR), kf[4] * (base[4] + d[4] * iR), kf[5] * (base[5] + d[5] * iR))  # (5.36)
        if c[0] >= eps and c[1] >= eps and c[2] >= eps and c[3] >= eps and c[4] >= eps and c[5] >= eps:
            return d, killed, it, None
        new = [j for j in range(6) if c[_T[j]] < eps and j not in killed]  # wheel order, as the reference
        if not new:
            return d, killed, it, None
        killed.extend(new)
        m = len(killed)
        if m >= n:
            return None, sorted(killed), it, "over-constrained"  # Remark 5.5
        e = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        if m == 1:  # the common cases written out: G = iR²(1 − û_i² − b̂_i²), G⁻¹ r
            i = _T[killed[0]]
            g = iR2 * (1.0 - uh[i] * uh[i] - (0.0 if bh is None else bh[i] * bh[i]))
            if not g > 0.0:
                return None, sorted(killed), it, "kill-rank-deficient"
            e[i] = (base[i] + d_opt[i] * iR) / g * iR
        elif m == 2:
            i, j = _T[killed[0]], _T[killed[1]]
            bi, bj = (0.0, 0.0) if bh is None else (bh[i], bh[j])
            y = _cholesky_solve(((iR2 * (1.0 - uh[i] * uh[i] - bi * bi), iR2 * (-uh[i] * uh[j] - bi * bj)),
                                 (iR2 * (-uh[j] * uh[i] - bj * bi), iR2 * (1.0 - uh[j] * uh[j] - bj * bj))),
                                (base[i] + d_opt[i] * iR, base[j] + d_opt[j] * iR))
            if y is None:
                return None, sorted(killed), it, "kill-rank-deficient"
            e[i], e[j] = y[0] * iR, y[1] * iR
        else:
            idx = [_T[j] for j in killed]
            if bh is None:
                G = [[iR2 * ((1.0 if a == b else 0.0) - uh[a] * uh[b]) for b in idx] for a in idx]
            else:
                G = [[iR2 * ((1.0 if a == b else 0.0) - uh[a] * uh[b] - bh[a] * bh[b]) for b in idx] for a in idx]
            y = _cholesky_solve(G, [base[i] + d_opt[i] * iR for i in idx])  # A x* − b = λ_long,S at the optimum
            if y is None:
                return None, sorted(killed), it, "kill-rank-deficient"
            for ya, i in zip(y, idx):
                e[i] = ya * iR
        pe = _proj(e, uh) if bh is None else _proj2(e, uh, bh)
        d = (d_opt[0] - pe[0], d_opt[1] - pe[1], d_opt[2] - pe[2], d_opt[3] - pe[3], d_opt[4] - pe[4],
             d_opt[5] - pe[5])  # (5.38)-(5.41): x* − Aᵀ (A Aᵀ)⁻¹ (A x* − b)
    return None, sorted(killed), 8, "no-convergence"


def _zero(mode, killed, fb, ranks, it, cost):
    return (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), [0.0] * 5, Decision("optimal", mode, killed, fb, ranks, it, cost)


def allocate_optimal_fast(fp: ForceParts, f_diag, ups_t, upsilon: float, delta_p: float, delta_s: float,
                          opt: AllocationOptions):
    """The thesis optimum from the force parts: (Δ (6,) τ7 wheel order [N m], τa (5,), Decision),
    or None when the structure of the module docstring does not hold at this state (then use
    :func:`rovertrac.distribution.allocate_optimal` on the assembled problem).

    f_diag (8,) friction f (5.78) (floats); ups_t (2,) Υt [m] (5.76); upsilon υ (5.46);
    δp, δs [rad]. Non-finite results give τa = 0 with fallback "non-finite", like
    :func:`rovertrac.distribution.allocate`.
    """
    uh, iR = fp.uh, fp.iR
    g = fp.r1  # fact 2: ∂m1/∂τ ∥ û (the residual itself: ‖g‖² − (û·g)² cancels) and ∂m2/∂τ = 0
    e = _proj(g, uh)
    r2 = fp.r2
    if not (math.sqrt(_dot(e, e)) <= _DN_RTOL * (1.0 + math.sqrt(_dot(g, g)))
            and abs(r2[0]) + abs(r2[1]) + abs(r2[2]) + abs(r2[3]) + abs(r2[4]) + abs(r2[5]) <= _DN_RTOL):
        return None
    lam0, n0, h = fp.lam0, fp.n0, fp.h
    h0, h1, h2 = h
    K0, K1, K2 = fp.K
    fd = f_diag
    Rw = 1.0 / iR
    lt = (lam0[3], lam0[4], lam0[5], lam0[6], lam0[7], lam0[2])  # λ_long at τ∥
    nt = (fd[3] * n0[5], fd[4] * n0[0], fd[5] * n0[1], fd[6] * n0[2], fd[7] * n0[3], fd[2] * n0[4])  # μ n' under each
    eps = opt.eps_fight
    if abs(delta_p) < opt.steer_threshold:  # straight (5.27)-(5.41)
        mode = "straight"
        xi = 1.0 if h0 >= 0.0 else -1.0  # Ξf = sign(h1) I (5.28)
        pf = (nt[0] - xi * lt[0], nt[1] - xi * lt[1], nt[2] - xi * lt[2], nt[3] - xi * lt[3], nt[4] - xi * lt[4],
              nt[5] - xi * lt[5])  # (5.31)
        c = xi * Rw
        d_opt = _proj((c * pf[0], c * pf[1], c * pf[2], c * pf[3], c * pf[4], c * pf[5]), uh)  # (5.33), Qf Δ = −ξ Δ/Rw
        kf = (h0 * K0[3] + h1 * K1[3] + h2 * K2[3], h0 * K0[4] + h1 * K1[4] + h2 * K2[4],
              h0 * K0[5] + h1 * K1[5] + h2 * K2[5], h0 * K0[6] + h1 * K1[6] + h2 * K2[6],
              h0 * K0[7] + h1 * K1[7] + h2 * K2[7], h0 * K0[2] + h1 * K1[2] + h2 * K2[2])  # h · K_i
        d, killed, it, fb = _fight(kf, lt, d_opt, uh, None, iR, eps, 5)
        names = tuple([WHEELS[j] for j in killed])
        ranks = {"Qf": 5}
        if d is None:  # Remark 5.5: τa = 0
            return _zero(mode, names, fb, ranks, it, 0.5 * _dot(pf, pf))
        c = xi * iR
        res = (pf[0] - c * d[0], pf[1] - c * d[1], pf[2] - c * d[2], pf[3] - c * d[3], pf[4] - c * d[4],
               pf[5] - c * d[5])
        dec = Decision("optimal", mode, names, None, ranks, it, 0.5 * _dot(res, res))
    else:  # curve (5.42)-(5.60)
        mode = "curve"
        sp, cp, ss = math.sin(delta_p), math.cos(delta_p), math.sin(delta_s)
        xi_l = 1.0 if h1 >= 0.0 else -1.0  # (5.47)
        u0, u1 = ups_t
        lat0 = cp * lam0[0] + sp * lam0[2] + ss * lam0[3]  # Υl,0 λ (5.76)
        lw = _LAT_LN[opt.optimal_ln]  # Ln lateral entries (5.73)
        pl0 = cp * fd[0] * (lw * (n0[4] + n0[5])) + sp * fd[2] * n0[4] + ss * fd[3] * n0[5] - xi_l * lat0  # (5.50)
        pl1 = fd[1] * (lw * (n0[0] + n0[1])) - xi_l * lam0[1]
        pl2 = u0 * lat0 + u1 * lam0[1] - h2  # κ = [O; h3] (5.46)
        su = math.sqrt(upsilon)  # Λ^½ = diag(1, 1, √υ)
        a2 = su * (u1 - u0)  # Λ^½ Ql Δ = (ξl, −ξl, a2) (b·Δ)
        b = _proj(fp.gC, uh)
        aa, bb = 2.0 + a2 * a2, _dot(b, b)
        sig = math.sqrt(aa) * math.sqrt(bb)  # the one singular value of Λ^½ Ql
        rank = 1 if (sig > opt.svd_rtol * sig and sig > opt.svd_atol) else 0
        ranks = {"Ql": rank}
        if rank == 1:
            coef = -(xi_l * pl0 - xi_l * pl1 + a2 * su * pl2) / (aa * bb)  # (5.53) τ*l∥ = −Q'l⁺ pl
            d_l = (coef * b[0], coef * b[1], coef * b[2], coef * b[3], coef * b[4], coef * b[5])
            bn = math.sqrt(bb)
            bh = (b[0] / bn, b[1] / bn, b[2] / bn, b[3] / bn, b[4] / bn, b[5] / bn)
        else:
            d_l, bh = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0), None
        lam_lF = lam0[0] + _dot(fp.gF, d_l)
        lam_lC = lam0[1] + _dot(fp.gC, d_l)
        ll = (lt[0] + d_l[0] * iR, lt[1] + d_l[1] * iR, lt[2] + d_l[2] * iR, lt[3] + d_l[3] * iR,
              lt[4] + d_l[4] * iR, lt[5] + d_l[5] * iR)  # λ_long at τl∥
        lb0, lb1 = cp * lam_lF + sp * ll[5] + ss * ll[0], lam_lC  # (5.54) λlb = Υl λ (FL, FR long)
        if (xi_l * lb0 < 0.0 or xi_l * lb1 < 0.0) and abs(h1) > 0.0:  # Remark 5.7 -> pinv
            return _zero(mode, (), "lateral-fighting", ranks, 0, float("nan"))
        g0, g2, g3 = cp * lb0, sp * lb0, ss * lb0  # Υlᵀ λlb
        hl0 = h0 - (K0[0] * g0 + K0[1] * lb1 + K0[2] * g2 + K0[3] * g3)  # (5.55)
        hl2 = h2 - (K2[0] * g0 + K2[1] * lb1 + K2[2] * g2 + K2[3] * g3)
        s2, s0 = (1.0 if hl2 >= 0.0 else -1.0), (1.0 if hl0 >= 0.0 else -1.0)
        # Ξfl: by the sign of each longitudinal force's moment arm about the CoM, else by hl1
        xi = tuple([(1.0 if arm * s2 >= 0.0 else -1.0) if abs(arm) > 1e-9 else s0
                    for arm in (K2[3], K2[4], K2[5], K2[6], K2[7], K2[2])])
        ranks["Qfl_cols"] = 5 - rank
        pfl = (nt[0] - xi[0] * ll[0], nt[1] - xi[1] * ll[1], nt[2] - xi[2] * ll[2], nt[3] - xi[3] * ll[3],
               nt[4] - xi[4] * ll[4], nt[5] - xi[5] * ll[5])  # (5.58) pf + Qf τl∥
        g = (Rw * xi[0] * pfl[0], Rw * xi[1] * pfl[1], Rw * xi[2] * pfl[2], Rw * xi[3] * pfl[3], Rw * xi[4] * pfl[4],
             Rw * xi[5] * pfl[5])
        d_opt = _proj(g, uh) if bh is None else _proj2(g, uh, bh)  # (5.60) in ker Q'l
        ranks["Qfl"] = 5 - rank
        kf = (hl0 * K0[3] + hl2 * K2[3], hl0 * K0[4] + hl2 * K2[4], hl0 * K0[5] + hl2 * K2[5],
              hl0 * K0[6] + hl2 * K2[6], hl0 * K0[7] + hl2 * K2[7], hl0 * K0[2] + hl2 * K2[2])  # h_c = (hl1, 0, hl3)
        dd, killed, it, fb = _fight(kf, ll, d_opt, uh, bh, iR, eps, 5 - rank)
        names = tuple([WHEELS[j] for j in killed])
        if dd is None:  # Remark 5.7
            return _zero(mode, names, fb, ranks, it, float("nan"))
        res = (pfl[0] - xi[0] * dd[0] * iR, pfl[1] - xi[1] * dd[1] * iR, pfl[2] - xi[2] * dd[2] * iR,
               pfl[3] - xi[3] * dd[3] * iR, pfl[4] - xi[4] * dd[4] * iR, pfl[5] - xi[5] * dd[5] * iR)
        d = (d_l[0] + dd[0], d_l[1] + dd[1], d_l[2] + dd[2], d_l[3] + dd[3], d_l[4] + dd[4], d_l[5] + dd[5])
        dec = Decision("optimal", mode, names, None, ranks, it, 0.5 * _dot(res, res))
    ta = tau_a_of_delta(fp, d)
    if not math.isfinite(ta[0] + ta[1] + ta[2] + ta[3] + ta[4]):  # (inf/NaN anywhere make the sum so)
        return _zero(mode, dec.killed, "non-finite", dec.ranks, dec.iterations, float("nan"))
    return d, ta, dec
