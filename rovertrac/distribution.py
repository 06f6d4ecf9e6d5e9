"""Torque distribution in the null space of the traction model's input matrix (thesis §5.2-5.3).

Every allocator returns τ = τ∥ + W τa (5.5)-(5.8), where τ∥ comes from the tracking law and
the columns of W (7x5, orthonormal) span ker(Br2) (5.74). Since ker(Br2) ⊆ ker(Br1)
(Prop. 6.1), τa never changes the motion, only the internal (tractive and normal) forces.

At one state every force is affine in τa (:class:`AllocationProblem`):
``λ(τa) = λ0 + Dλ τa`` (5.14) and ``n(τa) = n0 + Dn τa`` (5.15).

Allocators (``method``):

* ``"pinv"``     τa = 0 (right pseudo-inverse, (5.7)).
* ``"optimal"``  the thesis: straight line (5.27)-(5.33) with the sign specifier (5.28) and the
  wheel-fighting projection (5.34)-(5.41) repeated as in Fig. 5.2; on a curve the lateral
  stage (5.42)-(5.53) (SVD rank handling) then the longitudinal stage (5.54)-(5.60) and the
  fighting projection with the fallbacks of Remark 5.7.
* ``"ratio-nlp"`` ½ Σ (λ_i / (μ_i n'_i))² minimised over τa by scipy.optimize (BFGS).
* ``"minimax"``  the smallest peak utilisation max_i |λ_i| / (μ_i n'_i): a generalized
  fractional program, solved exactly by the Dinkelbach-type method of Crouzeix, Ferland &
  Schaible (1985), one small LP (scipy.optimize.linprog, HiGHS) per iteration.
* ``"bounded"``  the thesis optimum with |τ_wheel| ≤ τ_max (the future work of Remark 5.11):
  the unbounded result when it is within the limits, else the bounded least-squares of the
  last optimisation stage, else the least-peak null-space torque, else saturation.

Each call returns ``(tau_a (5,), Decision)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rovertrac.wheels import LN_MATRIX, LN_THESIS, WHEELS


class _LazyLapack:
    """``scipy.linalg.lapack``, imported at its first use (a run whose allocation is in the C core
    never needs it, and SciPy's linalg is about a third of a second of start-up, issue 22); the
    first attribute read puts the module itself in this module's globals."""

    def __getattr__(self, name: str):
        from scipy.linalg import lapack as module

        globals()["lapack"] = module
        return getattr(module, name)


lapack = _LazyLapack()

__all__ = [
    "METHODS",
    "KILL_PIVOT_RTOL",
    "MODES",
    "AllocationOptions",
    "AllocationProblem",
    "build_problem",
    "Decision",
    "null_space_basis",
    "allocate",
    "allocate_pinv",
    "allocate_optimal",
    "allocate_ratio_nlp",
    "allocate_minimax",
    "allocate_bounded",
    "straight_cost",
    "ratio_cost",
    "peak_utilisation",
    "utilisation",
]

METHODS = ("pinv", "optimal", "ratio-nlp", "minimax", "bounded")
MODES = ("pinv", "straight", "curve")
# WHEELS (rovertrac.wheels) is the order of λf = λ[2:]
_LNF = np.array(LN_MATRIX[2:])  # n'_f = Lnf n: the normal force under each longitudinal λ
_LNF.setflags(write=False)
# (5.73) rows as floats (scalar math) for the thesis optimum's lateral stage (5.46): "printed" =
# the axle-mean form of the thesis, "physical" = N_L + N_R (Assumption 5.8; estimation.LN_MATRIX)
_LN_ROWS_OF = {"printed": tuple(tuple(float(x) for x in row) for row in LN_THESIS),
               "physical": tuple(tuple(float(x) for x in row) for row in LN_MATRIX)}
OPTIMAL_LN = tuple(_LN_ROWS_OF)
_ZEROS8 = (0.0,) * 8
# A kill set is rank-deficient when the Cholesky pivots of its Gram matrix A Aᵀ (5.37) have a
# ratio below this (condition number above ~1e10). Over 5,800 projections on random states the
# ratios fall in two groups: >= 1e-2 (independent kill sets) and <= 1e-7 (exactly dependent
# ones, nonzero by rounding only); 1e-5 sits three decades from each (a former 1e-7 let a
# dependent set through by rounding).
KILL_PIVOT_RTOL = 1e-5


@dataclass(frozen=True)
class AllocationOptions:
    """Thresholds of the allocators (all stated, none tuned to a test).

    steer_threshold : [rad] |δp| below which the straight-line optimisation is used (§5.3:
        "if the steering angle is zero ... a straight line"); 1e-3 rad keeps the lateral
        stage away from the near-singular Ql of tiny steering (§5.3.2).
    eps_fight : [N²] ε of §5.3.1: a longitudinal force whose contribution h·K_i λ_i is
        below ε is killed. 1 N² is e.g. a 0.1 N force against a 10 N requirement.
    svd_rtol : singular values of Λ^½ Ql below svd_rtol · σ_max are dropped (§5.3.2).
    svd_atol : [1/m] and any below this absolute floor (a zero Ql has rank 0).
    n_floor : [N] normal forces are floored here inside tractive ratios (a lifted wheel).
    tau_max : [N m] wheel-torque limit of ``bounded`` (inf: no limit).
    nlp_gtol : gradient tolerance of ``ratio-nlp`` (BFGS).
    minimax_tol : relative stop tolerance of the Dinkelbach iteration.
    optimal_ln : the lateral rows of Ln (5.73) in the thesis optimum's cost (5.46)-(5.50):
        "printed" (default, the cost as published: the axle's lateral λ against the axle's
        mean normal load, i.e. twice the physical ratio) or "physical" (λ against N_L + N_R,
        Assumption 5.8, the ratio every other allocator and the record use). The straight
        stage (5.27)-(5.33) has longitudinal rows only and is the same in both.
    """

    steer_threshold: float = 1e-3
    eps_fight: float = 1.0
    svd_rtol: float = 1e-6
    svd_atol: float = 1e-9
    n_floor: float = 1.0
    tau_max: float = math.inf
    nlp_gtol: float = 1e-10
    minimax_tol: float = 1e-9
    minimax_max_iter: int = 30
    optimal_ln: str = "printed"
    # beyond the thesis (rovertrac.adaptive): wheels (λf indices, FL..RR) whose torque a fault
    # fixes, left out of the fighting test (5.36) (their force cannot be killed); and per-wheel
    # limits of ``bounded`` in τ7 wheel-row order (6 values; empty: tau_max on every wheel)
    fixed_wheels: tuple = ()
    tau_max_rows: tuple = ()

    def __post_init__(self) -> None:
        if self.optimal_ln not in OPTIMAL_LN:
            raise ValueError(f"traction.optimal_ln: must be one of {', '.join(OPTIMAL_LN)}, got {self.optimal_ln!r}")
        for name in ("steer_threshold", "eps_fight", "svd_rtol", "svd_atol", "n_floor", "nlp_gtol", "minimax_tol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"traction.{name}: must be a finite number >= 0, got {v!r}")
        if not (self.tau_max > 0.0):
            raise ValueError(f"traction.tau_max: must be > 0, got {self.tau_max!r}")
        if self.tau_max_rows and (len(self.tau_max_rows) != 6 or not all(0.0 < x < math.inf for x in self.tau_max_rows)):
            raise ValueError(f"traction.tau_max_rows: needs 6 finite limits > 0, got {self.tau_max_rows!r}")


class Decision(NamedTuple):
    """What an allocator decided at one step (for the log and the tests).

    allocator : the method; mode : "straight" | "curve" | "pinv";
    killed : wheels whose longitudinal force the fighting projection killed (5.37); with a
        fallback, the set that made the projection give up;
    fallback : None, or why τa = 0 (or, for ``bounded``, a reduced solution) was used:
        "over-constrained" (Remark 5.5), "kill-rank-deficient", "lateral-fighting" (Remark 5.7),
        "bounds-active", "least-peak", "saturated", "not-converged", "non-finite", ...;
    ranks : e.g. {"Ql": 3, "Qf": 5}; iterations : projection or solver iterations;
    cost : the allocator's own cost at the result (rf, rfl, ½Σratio², peak).
    """

    allocator: str
    mode: str
    killed: tuple[str, ...] = ()
    fallback: str | None = None
    ranks: dict | None = None
    iterations: int = 0
    cost: float = float("nan")

    def as_dict(self) -> dict:
        return {"allocator": self.allocator, "mode": self.mode, "killed": list(self.killed), "fallback": self.fallback,
                "ranks": dict(self.ranks or {}), "iterations": self.iterations, "cost": self.cost}


def null_space_basis(Br: np.ndarray) -> np.ndarray:
    """W (s, s−b) with orthonormal columns spanning ker(Br) (5.6), from a complete QR of Brᵀ.

    The thesis' W (5.74) spans the same space (tests/test_distribution.py); an orthonormal
    basis makes every min-norm step below independent of the basis chosen.
    """
    Br = np.asarray(Br, float)
    b, s = Br.shape
    Q, _ = np.linalg.qr(Br.T, mode="complete")
    return Q[:, b:].copy()


class AllocationProblem(NamedTuple):
    """Everything the allocators need at one state; arrays in thesis orders, all affine in τa.

    tau_par : (7,) τ∥ [N m]; W : (7, 5) orthonormal basis of ker(Br2);
    lam0 : (8,) λ(τ∥) [N] (5.14); Dl : (8, 5) = D W = ∂λ/∂τa;
    n0 : (6,) n(τ∥) [N] ((5.72) order) (5.15); Dn : (6, 5) = (Φ D + Π) W = ∂n/∂τa;
    h : (3,) required wrench (5.23) [N, N, N m]; K : (3, 8) (5.24);
    f_diag : (8,) friction coefficients (f, (5.78)); delta_p, delta_s : [rad];
    ups_t : (2,) [m] Υt (5.76); upsilon : υ of (5.46).

    Build with :func:`build_problem` (from D, Φ, Π) or the estimator's fast path; the
    builders hand in freshly computed arrays, which the allocators never modify.
    """

    tau_par: np.ndarray
    W: np.ndarray
    lam0: np.ndarray
    Dl: np.ndarray
    n0: np.ndarray
    Dn: np.ndarray
    h: np.ndarray
    K: np.ndarray
    f_diag: np.ndarray
    delta_p: float
    delta_s: float
    ups_t: np.ndarray
    upsilon: float

    @property
    def dim(self) -> int:
        return self.W.shape[1]

    def lam(self, tau_a: np.ndarray) -> np.ndarray:
        """λ (8,) at τ = τ∥ + W τa."""
        return self.lam0 + self.Dl @ tau_a

    def normal(self, tau_a: np.ndarray) -> np.ndarray:
        """n (6,) at τ = τ∥ + W τa ((5.72) order)."""
        return self.n0 + self.Dn @ tau_a

    def tau(self, tau_a: np.ndarray) -> np.ndarray:
        return self.tau_par + self.W @ tau_a


def build_problem(tau_par, W, lam0, D, n0, Phi, Pi, h, K, f_diag, delta_p, delta_s, ups_t, upsilon) -> AllocationProblem:
    """An :class:`AllocationProblem` from the terms of (5.14)-(5.15); copies every array."""
    W = np.array(W, float)
    D = np.asarray(D, float)
    Dl = D @ W  # ∂λ/∂τa
    Dn = (np.asarray(Phi, float) @ D + np.asarray(Pi, float)) @ W  # ∂n/∂τa
    return AllocationProblem(tau_par=np.array(tau_par, float), W=W, lam0=np.array(lam0, float), Dl=Dl,
                             n0=np.array(n0, float), Dn=Dn, h=np.array(h, float), K=np.array(K, float),
                             f_diag=np.array(f_diag, float), delta_p=float(delta_p), delta_s=float(delta_s),
                             ups_t=np.array(ups_t, float), upsilon=float(upsilon))


def _sign(x: float) -> float:
    return 1.0 if x >= 0.0 else -1.0  # (5.28), (5.47): 0 counts as positive


# ---- costs ----------------------------------------------------------------------------------

def _straight_terms(P: AllocationProblem, xi) -> tuple[np.ndarray, np.ndarray]:
    """pf (6,), Qf (6, 5) of (5.31) for the sign vector ξ (6,) (diag Ξfl) or a scalar (Ξf = ±I)."""
    ff = P.f_diag[2:]
    if isinstance(xi, float):
        xr = xc = xi
    else:
        xr = np.asarray(xi, float)
        xc = xr[:, None]
    pf = ff * (_LNF @ P.n0) - xr * P.lam0[2:]  # (5.31) pf
    Qf = ff[:, None] * (_LNF @ P.Dn) - xc * P.Dl[2:]  # (5.31) Qf; Ln maps n onto λf
    return pf, Qf


def straight_cost(P: AllocationProblem, tau_a: np.ndarray) -> float:
    """rf (5.27) at τa with Ξf from h1 (5.28)."""
    xi = np.full(6, _sign(P.h[0]))
    pf, Qf = _straight_terms(P, xi)
    r = pf + Qf @ tau_a
    return 0.5 * float(r @ r)


def utilisation(P: AllocationProblem, tau_a: np.ndarray, n_floor: float = 1.0) -> np.ndarray:
    """|λ_i| / (μ_i n'_i) (8,), n' = Ln n (5.16) floored at ``n_floor`` [N]."""
    npr = np.maximum(LN_MATRIX @ P.normal(tau_a), n_floor)
    return np.abs(P.lam(tau_a)) / (P.f_diag * npr)


def peak_utilisation(P: AllocationProblem, tau_a: np.ndarray, n_floor: float = 1.0) -> float:
    """max_i |λ_i| / (μ_i n'_i)."""
    return float(np.max(utilisation(P, tau_a, n_floor)))


def ratio_cost(P: AllocationProblem, tau_a: np.ndarray, n_floor: float = 1.0) -> float:
    """½ Σ_i (λ_i / (μ_i n'_i))² (the cost §5.3 calls "seemingly proper", here ``ratio-nlp``)."""
    u = utilisation(P, tau_a, n_floor)
    return 0.5 * float(u @ u)


# ---- the thesis optimum -----------------------------------------------------------------------

def _spd_solve(G: np.ndarray, r: np.ndarray) -> np.ndarray | None:
    """x with G x = r for a symmetric positive definite G (LAPACK dposv: Cholesky); None if G
    is not numerically positive definite. Small systems: LAPACK directly, without the
    np.linalg wrapper overhead."""
    _, x, info = lapack.dposv(G, r)
    if info != 0 or not all(map(math.isfinite, x.tolist())):
        return None
    return x


def _svd_full(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(U, s, Vt) with full square U and Vt (LAPACK dgesdd), like np.linalg.svd(A)."""
    u, s, vt, info = lapack.dgesdd(A)  # defaults compute_uv=1, full_matrices=1 (positional: no keyword parsing)
    if info != 0:
        return np.linalg.svd(A)
    return u, s, vt


def _lstsq_min(Q: np.ndarray, p: np.ndarray) -> tuple[np.ndarray, int]:
    """argmin ‖p + Q x‖ and the rank of Q ((5.33), (5.60)).

    Normal equations (Qᵀ Q) x = −Qᵀ p: Q has full column rank (Assumption 5.5), and on this
    rover exactly so: Dn W = 0 and ∂λf/∂τa = W/Rw, so every singular value of Qf is 1/Rw
    (tests/test_distribution.py::test_qf_is_isotropic). A singular or non-finite solve falls
    back to the min-norm least squares (SVD) and its numerical rank.
    """
    x = _spd_solve(Q.T @ Q, -(Q.T @ p))
    if x is not None:
        return x, Q.shape[1]
    x, _, rank, _ = np.linalg.lstsq(Q, -p, rcond=None)
    return x, int(rank)


def _fighting_projection(P: AllocationProblem, h_c: np.ndarray, a0: np.ndarray | None, Z: np.ndarray | None,
                         x_opt: np.ndarray, eps: float, fixed: tuple = ()) -> tuple[np.ndarray | None, list[int], int, str | None]:
    """The repeated wheel-fighting projection (5.34)-(5.41), Fig. 5.2, in τa = a0 + Z x
    (``a0 = Z = None``: τa = x).

    Returns (x or None, killed indices into λf, iterations, fallback reason).
    A longitudinal force fights when its contribution c_i = h_c · K_i λ_i (5.36) is below ε.
    Each pass adds the new fighters to the killed set S and projects the optimum x*
    orthogonally onto {x : λf,S(x) = 0}, i.e. A x = b with A = Dfa W Z, b = −λf,S(a0) (5.37).
    (5.38)-(5.41) write that projection as τa∥ + Wn Wnᵀ (τa* − τa∥) with τa∥ = A⁺ b and Wn a
    basis of ker A; it equals x* − Aᵀ (A Aᵀ)⁻¹ (A x* − b), which is used here (one k×k solve,
    k = |S| ≤ 4). (The print's τan∥ = Wnᵀ (Wn Wnᵀ)⁻¹ (·) has a singular Wn Wnᵀ for a tall
    Wn; the orthogonal projection is (Wnᵀ Wn)⁻¹ Wnᵀ.) The spaces are nested, so projecting
    x* equals projecting the previous sub-optimum. The loop ends when no new force fights, or
    falls back (None) when S reaches dim x (Remark 5.5) or cannot be zeroed (A rank deficient).
    """
    n = x_opt.shape[0]
    h0, h1, h2 = h_c.tolist() if isinstance(h_c, np.ndarray) else h_c
    K0, K1, K2 = P.K.tolist()
    Kf = [h0 * a + h1 * b + h2 * c for a, b, c in zip(K0[2:], K1[2:], K2[2:])]  # h · K_i, longitudinal columns
    if Z is None:
        lamf0, Dz = P.lam0[2:], P.Dl[2:]
    else:
        lamf0, Dz = P.lam0[2:] + P.Dl[2:] @ a0, P.Dl[2:] @ Z
    killed: list[int] = []
    x = x_opt
    for it in range(1, 8):
        c = [k * l for k, l in zip(Kf, (lamf0 + Dz @ x).tolist())]  # (5.35)-(5.36)
        new = [i for i in range(6) if c[i] < eps and i not in killed and i not in fixed]
        if not new:
            return x, killed, it, None
        killed.extend(new)
        if len(killed) >= n:
            return None, sorted(killed), it, "over-constrained"  # Remark 5.5
        A = Dz.take(killed, axis=0)  # (5.37) Dfa W (in x)
        r = A @ x_opt + lamf0.take(killed)  # A x* − b
        c_fac, y, info = lapack.dposv(A @ A.T, r)  # Cholesky of A Aᵀ
        if info != 0:  # (info == 0: every pivot is positive and not NaN, LAPACK dpotrf)
            return None, sorted(killed), it, "kill-rank-deficient"
        d = [abs(v) for v in c_fac.diagonal().tolist()]
        if min(d) <= KILL_PIVOT_RTOL * max(d):  # pivot ratio: rank-deficient kill set
            return None, sorted(killed), it, "kill-rank-deficient"
        x = x_opt - A.T @ y  # (5.38)-(5.41)
    return None, sorted(killed), 8, "no-convergence"


def _straight(P: AllocationProblem, opt: AllocationOptions) -> tuple[np.ndarray, Decision, tuple]:
    pf, Qf = _straight_terms(P, _sign(float(P.h[0])))  # Ξf = sign(h1) I (5.28)
    x_opt, rank = _lstsq_min(Qf, pf)  # (5.33)
    ranks = {"Qf": rank}
    x, killed, it, fb = _fighting_projection(P, P.h, None, None, x_opt, opt.eps_fight, opt.fixed_wheels)
    names = tuple(WHEELS[i] for i in killed)
    if x is None:  # Remark 5.5: τa = 0
        return np.zeros(P.dim), Decision("optimal", "straight", names, fb, ranks, it, straight_cost(P, np.zeros(P.dim))), None
    stage = (None, None, pf, Qf, killed)  # τa = x
    r = pf + Qf @ x
    return x, Decision("optimal", "straight", names, None, ranks, it, 0.5 * float(r @ r)), stage


def _lateral_pq(P: AllocationProblem, ln: str = "printed") -> tuple[np.ndarray, np.ndarray, tuple[float, float, float]]:
    """pl (3,), Ql (3, 5) of (5.50) and (cos δp, sin δp, sin δs) of Υl (5.76).

    pl = Γ n0 − Υ λ0 − κ, Ql = Γ Dn − Υ Dλ as one (3, 14) matrix [Γ, −Υ] on [n; λ]."""
    sp, cp, ss = math.sin(P.delta_p), math.cos(P.delta_p), math.sin(P.delta_s)
    xi_l = _sign(float(P.h[1]))  # (5.47)
    f0, f1, f2, f3 = P.f_diag[:4].tolist()
    u0, u1 = P.ups_t.tolist()
    a, b, c, d = cp * f0, f1, sp * f2, ss * f3
    L0, L1, L2, L3 = _LN_ROWS_OF[ln][:4]
    # (5.46) Γ = [Υl f Ln; O] (Υl row 0 = [cδp 0 sδp sδs 0 0 0 0], row 1 = e_1, (5.76));
    # Υ = [Ξl Υl; −Υt Υl]; the row below carries −Υ
    T = np.array([[a * x + c * y + d * z for x, y, z in zip(L0, L2, L3)]
                  + [-(xi_l * cp), 0.0, -(xi_l * sp), -(xi_l * ss), 0.0, 0.0, 0.0, 0.0],
                  [b * x for x in L1] + [0.0, -xi_l, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
                  [0.0] * 6 + [u0 * cp, u1, u0 * sp, u0 * ss, 0.0, 0.0, 0.0, 0.0]])
    pl = T @ np.concatenate((P.n0, P.lam0))  # (5.50) pl
    pl[2] -= P.h[2]  # κ = [O; h3] (5.46)
    Ql = T @ np.concatenate((P.Dn, P.Dl))  # (5.50) Ql
    return pl, Ql, (cp, sp, ss)


def _lateral_terms(P: AllocationProblem, ln: str = "printed") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """pl (3,), Ql (3, 5) of (5.50) and Υl (2, 8) (5.76)."""
    pl, Ql, (cp, sp, ss) = _lateral_pq(P, ln)
    Ul = np.zeros((2, 8))
    Ul[0, 0], Ul[0, 2], Ul[0, 3], Ul[1, 1] = cp, sp, ss, 1.0  # (5.76)
    return pl, Ql, Ul


def _curve(P: AllocationProblem, opt: AllocationOptions) -> tuple[np.ndarray, Decision, tuple | None]:
    plw, Qlw, (cp, sp, ss) = _lateral_pq(P, opt.optimal_ln)  # fresh arrays: scaled in place by Λ^½ = diag(1, 1, √υ) (5.46)
    su = math.sqrt(P.upsilon)
    plw[2] *= su
    Qlw[2] *= su
    U, s, Vt = _svd_full(Qlw)
    sl = s.tolist()
    smax = sl[0] if sl else 0.0
    rtol, atol = opt.svd_rtol * smax, opt.svd_atol
    r = sum(1 for x in sl if x > rtol and x > atol)
    ranks = {"Ql": r}
    # (5.52)-(5.53): min-norm minimiser of (pl + Ql τa)ᵀ Λ (pl + Ql τa) after dropping the small
    # singular values. The print has "Ql τa = pl" and τl∥ = Q'ᵀ(Q'Q'ᵀ)⁻¹ pl; the stationarity
    # condition QlᵀΛ(pl + Ql τa) = 0 gives −pl (tests/test_distribution.py::test_lateral_stage_is_stationary).
    tau_l = -Vt[:r].T @ ((U[:, :r].T @ plw) / s[:r])  # (5.53) τ*l∥
    Qln = Vt[r:].T  # (5.53) Q'ln, basis of ker(Q'l)
    lam = P.lam(tau_l).tolist()
    lb0, lb1 = cp * lam[0] + sp * lam[2] + ss * lam[3], lam[1]  # (5.54) λlb = Υl λ
    h0, h1, h2 = P.h.tolist()
    sh1 = _sign(h1)
    if (sh1 * lb0 < 0.0 or sh1 * lb1 < 0.0) and abs(h1) > 0.0:
        # Remark 5.7: a lateral force fighting the required lateral force -> pinv
        return np.zeros(P.dim), Decision("optimal", "curve", (), "lateral-fighting", ranks, 0, float("nan")), None
    K0, K1, K2 = P.K.tolist()
    g0, g2, g3 = cp * lb0, sp * lb0, ss * lb0  # Υlᵀ λlb (entries 0..3; the rest are 0)
    hl = [hk - (Kk[0] * g0 + Kk[1] * lb1 + Kk[2] * g2 + Kk[3] * g3) for hk, Kk in ((h0, K0), (h1, K1), (h2, K2))]  # (5.55)
    # Ξfl (§5.3.2): by the sign of the moment each longitudinal force makes about the CoM
    # (port −1, starboard +1 for hl3 > 0 at small steering); forces without moment arm by hl1.
    s2, s0 = _sign(hl[2]), _sign(hl[0])
    xi = [(1.0 if arm * s2 >= 0.0 else -1.0) if abs(arm) > 1e-9 else s0 for arm in K2[2:]]
    ranks["Qfl_cols"] = Qln.shape[1]
    if Qln.shape[1] == 0:
        return tau_l, Decision("optimal", "curve", (), None, ranks, 0, float("nan")), None
    # (5.58): pfl, Qfl at τ∥ + W τl∥; "µΠ" in Qfl is ff Π (thesis-errata item 4).
    pf, Qf = _straight_terms(P, xi)
    pfl = pf + Qf @ tau_l  # (5.58) pfl
    Qfl = Qf @ Qln  # (5.58) Qfl
    x_opt, rk = _lstsq_min(Qfl, pfl)  # (5.60)
    ranks["Qfl"] = rk
    h_c = (hl[0], 0.0, hl[2])  # §5.3.2: the lateral requirement is left out of the contributions
    x, killed, it, fb = _fighting_projection(P, h_c, tau_l, Qln, x_opt, opt.eps_fight, opt.fixed_wheels)
    names = tuple(WHEELS[i] for i in killed)
    if x is None:
        return np.zeros(P.dim), Decision("optimal", "curve", names, fb, ranks, it, float("nan")), None  # Remark 5.7
    stage = (tau_l, Qln, pfl, Qfl, killed)
    res = pfl + Qfl @ x
    return tau_l + Qln @ x, Decision("optimal", "curve", names, None, ranks, it, 0.5 * float(res @ res)), stage


def mode_of(P: AllocationProblem, opt: AllocationOptions) -> str:
    """"straight" if |δp| < steer_threshold else "curve" (§5.3)."""
    return "straight" if abs(P.delta_p) < opt.steer_threshold else "curve"


def allocate_pinv(P: AllocationProblem, opt: AllocationOptions) -> tuple[np.ndarray, Decision]:
    """τa = 0 (5.7)."""
    return np.zeros(P.dim), Decision("pinv", "pinv")


def allocate_optimal(P: AllocationProblem, opt: AllocationOptions) -> tuple[np.ndarray, Decision]:
    """The thesis optimum: straight (5.27)-(5.41) or curve (5.42)-(5.60), by the steering angle."""
    if mode_of(P, opt) == "straight":
        x, d, _ = _straight(P, opt)
    else:
        x, d, _ = _curve(P, opt)
    return x, d


# ---- comparison allocators --------------------------------------------------------------------

def _ratio_parts(P: AllocationProblem):
    Lnn0 = LN_MATRIX @ P.n0
    LnDn = LN_MATRIX @ P.Dn
    return Lnn0, LnDn


def allocate_ratio_nlp(P: AllocationProblem, opt: AllocationOptions) -> tuple[np.ndarray, Decision]:
    """min over τa of ½ Σ (λ_i / (μ_i n'_i))², BFGS from τa = 0 with the analytic gradient."""
    from scipy.optimize import minimize

    Lnn0, LnDn = _ratio_parts(P)
    mu = P.f_diag

    def fun(x):
        lam = P.lam0 + P.Dl @ x
        npr = Lnn0 + LnDn @ x
        low = npr < opt.n_floor
        npr = np.where(low, opt.n_floor, npr)
        r = lam / (mu * npr)
        dr = P.Dl / (mu * npr)[:, None] - np.where(low, 0.0, r / npr)[:, None] * LnDn
        return 0.5 * float(r @ r), dr.T @ r

    res = minimize(fun, np.zeros(P.dim), jac=True, method="BFGS", options={"gtol": opt.nlp_gtol, "maxiter": 200})
    x = np.asarray(res.x, float)
    if not np.all(np.isfinite(x)):
        return np.zeros(P.dim), Decision("ratio-nlp", mode_of(P, opt), fallback="solver-failed")
    return x, Decision("ratio-nlp", mode_of(P, opt), fallback=None if res.success else "not-converged",
                       iterations=int(res.nit), cost=float(res.fun))


def allocate_minimax(P: AllocationProblem, opt: AllocationOptions) -> tuple[np.ndarray, Decision]:
    """min over τa of max_i |λ_i| / (μ_i n'_i), subject to n'_i ≥ n_floor.

    Dinkelbach-type iteration for min-max fractional programs (Crouzeix, Ferland & Schaible,
    J. Optim. Theory Appl. 47, 1985): with t_k the current peak, solve the LP
    min s s.t. (±λ_i(x) − t_k μ_i n'_i(x)) / (μ_i n'_i(x_k)) ≤ s, n'(x) ≥ n_floor; set
    t_{k+1} = peak(x_{k+1}). t_k decreases monotonically to the optimum; stop when the LP
    value s reaches 0 (within ``minimax_tol``). λ and n' are affine in τa, so each step is an
    exact LP.
    """
    from scipy.optimize import linprog

    Lnn0, LnDn = _ratio_parts(P)
    mu = P.f_diag
    x = np.zeros(P.dim)
    if np.any(Lnn0 < opt.n_floor):
        x0, _, ok = _feasible_normals(Lnn0, LnDn, opt.n_floor)
        if not ok:
            return np.zeros(P.dim), Decision("minimax", mode_of(P, opt), fallback="no-positive-normals")
        x = x0
    t = peak_utilisation(P, x, opt.n_floor)
    c = np.zeros(P.dim + 1)
    c[-1] = 1.0
    it = 0
    fb = None
    for it in range(1, opt.minimax_max_iter + 1):
        lam0, npr0 = P.lam0, Lnn0
        den = mu * np.maximum(Lnn0 + LnDn @ x, opt.n_floor)
        # rows: ( λ_i − t μ_i n'_i)/den − s ≤ 0 and (−λ_i − t μ_i n'_i)/den − s ≤ 0
        G = (t * mu)[:, None] * LnDn
        A1 = np.hstack([(P.Dl - G) / den[:, None], -np.ones((8, 1))])
        A2 = np.hstack([(-P.Dl - G) / den[:, None], -np.ones((8, 1))])
        b1 = (-lam0 + t * mu * npr0) / den
        b2 = (lam0 + t * mu * npr0) / den
        A3 = np.hstack([-LnDn, np.zeros((8, 1))])  # n' ≥ n_floor
        b3 = npr0 - opt.n_floor
        res = linprog(c, A_ub=np.vstack([A1, A2, A3]), b_ub=np.concatenate([b1, b2, b3]),
                      bounds=[(None, None)] * (P.dim + 1), method="highs")
        if res.status != 0:
            fb = f"lp-status-{res.status}"
            break
        x_new = np.asarray(res.x[:-1], float)
        t_new = peak_utilisation(P, x_new, opt.n_floor)
        if t_new < t:
            x, t_old, t = x_new, t, t_new
        else:
            break
        if res.fun > -opt.minimax_tol * max(t, 1e-12) or t_old - t <= opt.minimax_tol * max(t, 1e-12):
            break
    return x, Decision("minimax", mode_of(P, opt), fallback=fb, iterations=it, cost=t)


def _feasible_normals(Lnn0, LnDn, n_floor):
    """Some τa with n' ≥ n_floor (LP), for states where τ∥ alone lifts a wheel."""
    from scipy.optimize import linprog

    m = LnDn.shape[1]
    res = linprog(np.zeros(m), A_ub=-LnDn, b_ub=Lnn0 - n_floor, bounds=[(None, None)] * m, method="highs")
    return (np.asarray(res.x, float) if res.status == 0 else np.zeros(m)), res.status, res.status == 0


def allocate_bounded(P: AllocationProblem, opt: AllocationOptions) -> tuple[np.ndarray, Decision]:
    """The thesis optimum with |τ_wheel,i| ≤ τ_max (the steering torque is not redistributed).

    1. The unbounded optimum if it respects the limits (then identical to ``optimal``).
    2. Else the last optimisation stage's least squares (straight: (5.31) in the killed
       subspace; curve: (5.58) in the lateral-optimal subspace) with the limits as linear
       inequality constraints (SLSQP).
    3. Else the null-space torque of least peak |τ_wheel| (LP) if within τ_max.
    4. Else that torque clipped to ±τ_max (the tracking then departs from τ∥: fallback
       "saturated").
    Always |τ_wheel| ≤ τ_max.
    """
    tmax = np.array(opt.tau_max_rows, float) if opt.tau_max_rows else opt.tau_max  # per row (faults) or one limit
    wheel_rows = np.arange(6)  # τ7 entries 0..5 are wheel torques, 6 is the steering torque
    mode = mode_of(P, opt)
    x_u, dec_u, stage = (_straight(P, opt) if mode == "straight" else _curve(P, opt))
    tau_u = P.tau(x_u)
    if np.all(np.abs(tau_u[wheel_rows]) <= tmax):
        return x_u, Decision("bounded", mode, dec_u.killed, dec_u.fallback, dec_u.ranks, dec_u.iterations, dec_u.cost)
    Wr = P.W[wheel_rows]
    tp = P.tau_par[wheel_rows]
    if stage is not None:
        a0, Z, p, Q, killed = stage
        if Z is None:
            a0, Z = np.zeros(P.dim), np.eye(P.dim)
        A_z = Wr @ Z
        b_z = tp + Wr @ a0
        cons_rows = []
        if killed:
            # keep the killed forces at zero (equality constraints)
            Aeq = P.Dl[2:][killed] @ Z
            beq = -(P.lam0[2:][killed] + P.Dl[2:][killed] @ a0)
            cons_rows.append({"type": "eq", "fun": lambda x, A=Aeq, b=beq: A @ x - b, "jac": lambda x, A=Aeq: A})
        cons_rows.append({"type": "ineq", "fun": lambda x: tmax - (b_z + A_z @ x), "jac": lambda x: -A_z})
        cons_rows.append({"type": "ineq", "fun": lambda x: tmax + (b_z + A_z @ x), "jac": lambda x: A_z})
        x_s = _slsqp_lsq(p, Q, cons_rows, Z.shape[1])
        if x_s is not None:
            tau_a = a0 + Z @ x_s
            if np.all(np.abs(P.tau(tau_a)[wheel_rows]) <= tmax * (1 + 1e-9)):
                r = p + Q @ x_s
                return tau_a, Decision("bounded", mode, tuple(WHEELS[i] for i in killed), "bounds-active",
                                       dec_u.ranks, 0, 0.5 * float(r @ r))
    if opt.tau_max_rows:  # least peak of |τ_i| / limit_i: ≤ 1 within every wheel's own limit
        x_m, peak = _least_peak(Wr / tmax[:, None], tp / tmax)
        return x_m, Decision("bounded", mode, (), "least-peak" if peak <= 1.0 else "saturated", dec_u.ranks, 0,
                             float("nan"))
    x_m, peak = _least_peak(Wr, tp)
    if peak <= tmax:
        return x_m, Decision("bounded", mode, (), "least-peak", dec_u.ranks, 0, float("nan"))
    return x_m, Decision("bounded", mode, (), "saturated", dec_u.ranks, 0, float("nan"))


def _slsqp_lsq(p, Q, cons, m):
    """min ½‖p + Q x‖² under linear constraints by SLSQP, the cost scaled to O(1).

    SLSQP's line search may stop with status 8 at the optimum of a badly scaled problem; a
    result is accepted when it satisfies the constraints (1e-9) and does not cost more than
    the start x = 0 when that start is feasible.
    """
    from scipy.optimize import minimize

    scale = 1.0 / (1.0 + float(p @ p))
    res = minimize(lambda x: (0.5 * scale * float((p + Q @ x) @ (p + Q @ x)), scale * (Q.T @ (p + Q @ x))),
                   np.zeros(m), jac=True, method="SLSQP", constraints=cons, options={"ftol": 1e-14, "maxiter": 300})
    x = np.asarray(res.x, float)
    if not np.all(np.isfinite(x)):
        return None
    for c in cons:
        val = c["fun"](x)
        if c["type"] == "eq" and np.max(np.abs(val), initial=0.0) > 1e-9 * (1.0 + np.max(np.abs(c["jac"](x)))):
            return None
        if c["type"] == "ineq" and np.min(val, initial=0.0) < -1e-9:
            return None
    x0 = np.zeros(m)
    if all((np.min(c["fun"](x0), initial=0.0) >= 0.0 if c["type"] == "ineq" else np.max(np.abs(c["fun"](x0)), initial=0.0) == 0.0)
           for c in cons):
        if float((p + Q @ x) @ (p + Q @ x)) > float(p @ p):
            return None
    return x


def _least_peak(Wr, tp):
    """τa minimising max |τp + Wr τa| (LP); returns (τa, peak)."""
    from scipy.optimize import linprog

    m = Wr.shape[1]
    c = np.zeros(m + 1)
    c[-1] = 1.0
    one = np.ones((Wr.shape[0], 1))
    A = np.vstack([np.hstack([Wr, -one]), np.hstack([-Wr, -one])])
    b = np.concatenate([-tp, tp])
    res = linprog(c, A_ub=A, b_ub=b, bounds=[(None, None)] * (m + 1), method="highs")
    if res.status != 0:
        return np.zeros(m), float(np.max(np.abs(tp)))
    x = np.asarray(res.x[:-1], float)
    return x, float(np.max(np.abs(tp + Wr @ x)))


_DISPATCH = {"pinv": allocate_pinv, "optimal": allocate_optimal, "ratio-nlp": allocate_ratio_nlp,
             "minimax": allocate_minimax, "bounded": allocate_bounded}


def allocate(P: AllocationProblem, method: str, opt: AllocationOptions) -> tuple[np.ndarray, Decision]:
    """Run one allocator; returns (τa (5,), Decision). Non-finite results fall back to τa = 0."""
    try:
        fn = _DISPATCH[method]
    except KeyError:
        raise ValueError(f"traction.allocator: unknown {method!r} (known: {', '.join(METHODS)})") from None
    x, d = fn(P, opt)
    if not all(map(math.isfinite, x.tolist())):
        return np.zeros(P.dim), Decision(method, d.mode, d.killed, "non-finite", d.ranks, d.iterations)
    return x, d
