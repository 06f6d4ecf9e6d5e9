"""Tractive and normal force estimates on the traction model Q2 (thesis §5.3, §5.4, §6.2-6.3).

* tractive forces ``λ = V + D τ`` (5.13)-(5.14), optionally with a known-direction
  disturbance force ``J_dᵀ ϖ`` (6.11);
* normal forces ``n = k + Φ λ + Π τ`` (5.15), derived from (5.64)-(5.69) (the printed (5.70)
  has typos, READING-NOTES item 3; see :func:`normal_force_terms`);
* ``Ln`` (5.73), the required wrench ``h`` (5.23)/(6.12) and ``K`` (5.24), ``Υl``, ``Υt`` (5.76).

Orders (thesis, inside rovertrac only):

* λ (8,) = [front lateral, centre lateral, long FL FR CL CR RL RR] [N];
* n (6,) = [N1 N2 N3 N4 Np Ns] = [CL CR RL RR FL FR] (5.72) [N];
* τ7 = [τs τ1 τ2 τ3 τ4 τp τδp] = [FR CL CR RL RR FL steer_FL] [N m].

:func:`lambda_to_wheels` and :func:`normal_to_wheels` map them to the SIL's FL..RR order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rovertrac.model.full import ackermann
from rovertrac.model.traction import Q2Dynamics
from rovertrac.params import RoverParams
from rovertrac.wheels import TAU7_OF_WHEEL as _TAU7_OF_WHEEL, TAU7_QHAT as _TAU7_QHAT

__all__ = [
    "LN_MATRIX",
    "N_OF_WHEEL",
    "LAMBDA_LONG_OF_WHEEL",
    "tractive_force_terms",
    "tractive_forces",
    "disturbance_direction_q2",
    "NormalForceModel",
    "normal_force_model",
    "normal_force_terms",
    "normal_forces",
    "normal_force_residuals",
    "com_position",
    "com_wrench_map",
    "required_wrench",
    "contribution_matrix",
    "upsilon_l",
    "upsilon_t",
    "lambda_to_wheels",
    "normal_to_wheels",
    "tractive_ratios",
    "ReducedTerms",
    "TractionEstimator",
]

# Index of each SIL wheel (FL FR CL CR RL RR) in the thesis normal-force vector n (5.72).
N_OF_WHEEL = np.array([4, 5, 0, 1, 2, 3])
# Index of each SIL wheel's longitudinal force in λ.
LAMBDA_LONG_OF_WHEEL = np.array([2, 3, 4, 5, 6, 7])

# (5.73): n' = Ln n (8x6), n in (5.72) order, n' aligned with λ. Lateral entries take the axle
# mean (Assumption 5.8).
LN_MATRIX = np.zeros((8, 6))
LN_MATRIX[0, 4] = LN_MATRIX[0, 5] = 0.5  # front lateral: (Np + Ns)/2
LN_MATRIX[1, 0] = LN_MATRIX[1, 1] = 0.5  # centre lateral: (N1 + N2)/2
LN_MATRIX[2 + np.arange(6), N_OF_WHEEL] = 1.0  # longitudinal FL FR CL CR RL RR
LN_MATRIX.setflags(write=False)


def tractive_force_terms(dyn: Q2Dynamics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """V (8,), D (8, 7) of (5.14) and the map G (8, 10) of a generalized force to λ.

    λ = −(A M⁻¹ Aᵀ)⁻¹ (A M⁻¹ (−C q̇ + B τ + f) + Ȧ q̇) (5.13), (6.11) = V + D τ + G f
    for an extra generalized force f (10,) on Q2.
    """
    MiAt = np.linalg.solve(dyn.M, dyn.A.T)  # M⁻¹ Aᵀ (10x8)
    S = dyn.A @ MiAt  # A M⁻¹ Aᵀ (8x8), symmetric positive definite
    G = -np.linalg.solve(S, MiAt.T)  # −(A M⁻¹ Aᵀ)⁻¹ A M⁻¹ (M symmetric)
    V = G @ (-(dyn.C @ dyn.q_dot)) - np.linalg.solve(S, dyn.A_dot_qdot)  # (5.14)
    D = G @ dyn.B  # (5.14)
    return V, D, G


def tractive_forces(dyn: Q2Dynamics, tau7: np.ndarray, gen_force: np.ndarray | None = None) -> np.ndarray:
    """λ (8,) [N] (5.13); with ``gen_force`` (10,) an extra generalized force (6.11)."""
    V, D, G = tractive_force_terms(dyn)
    lam = V + D @ np.asarray(tau7, float)
    if gen_force is not None:
        lam = lam + G @ np.asarray(gen_force, float)  # (6.11)
    return lam


def disturbance_direction_q2(p: RoverParams, dyn: Q2Dynamics) -> np.ndarray:
    """Jᵀ Ĵdᵀ (10,): generalized force on Q2 of a unit rear-axle lateral force (4.45), §6.3.

    Ĵd = [−sin θ, cos θ, −L0, O1x8] (4.45): a force along the body's +y axis acting at the
    rear axle (x = −L0). ϖ > 0 pushes the rear to port.
    """
    th = float(dyn.q[2])
    Jd_hat = np.zeros(11)
    Jd_hat[:3] = (-math.sin(th), math.cos(th), -p.geometry.L0)  # (4.45)
    return dyn.J.T @ Jd_hat  # Jd = Jᵀ Ĵd (§6.3)


@dataclass(frozen=True)
class NormalForceModel:
    """Constant part of the quasi-static normal-force model (5.64)-(5.71).

    ``Psi_inv`` (6, 6) is Ψ⁻¹ of (5.71); ``b0`` (6,) the right-hand side of
    (5.64), (5.65), (5.66), (5.69) at λ = 0, τ = 0, so that ``k = Ψ⁻¹ b0``; ``Rw`` [m].
    """

    Psi: np.ndarray
    Psi_inv: np.ndarray
    b0: np.ndarray
    k: np.ndarray
    Rw: float


def normal_force_model(p: RoverParams) -> NormalForceModel:
    """Build Ψ (5.71) and k from (5.64)-(5.69), column order n = [N1 N2 N3 N4 Np Ns] (5.72).

    Departs from the printed (5.70) where READING-NOTES item 3 says so: the 4th entry of the
    right-hand side is (−1/kf − L/(L0 kr) + (L+L0)/(L0 kc)) ww, from the first equation of
    (5.69); entries 2, 3 use the main body's xcm, ycm with mr gu, as in (5.65)-(5.66).
    Settled by tests/test_estimation.py::test_normal_forces_satisfy_equilibrium and the static
    loads test.
    """
    g, m, s = p.geometry, p.inertia, p.suspension
    L, L0, c = g.L, g.L0, g.c
    kf, kc, kr = s.kf, s.kc, s.kr
    ww, mg = m.ww, m.mr * m.gu
    Psi = np.array([
        [1.0, 1.0, 1.0, 1.0, 1.0, 1.0],  # (5.64)
        [L0, L0, 0.0, 0.0, L + L0, L + L0],  # (5.65)
        [2 * c, 0.0, 2 * c, 0.0, 2 * c, 0.0],  # (5.66)
        [0.0, (L + L0) / (L0 * kc), 0.0, -L / (L0 * kr), 0.0, -1.0 / kf],  # (5.69) first
        [-1.0 / kc, 1.0 / kc, 1.0 / kr, -1.0 / kr, 0.0, 0.0],  # (5.69) second
        [0.0, (L + L0) / (L0 * kc), 1.0 / kr, -(L + L0) / (L0 * kr), -1.0 / kf, 0.0],  # (5.69) third
    ])  # (5.71)
    b0 = np.array([
        mg + 6.0 * ww,  # (5.64)
        (g.xcm + L0) * mg + 2.0 * ww * (2.0 * L0 + L),  # (5.65) at λ = 0, τ = 0
        (g.ycm + c) * mg + 6.0 * ww * c,  # (5.66) at λ = 0, τ = 0
        (-1.0 / kf - L / (L0 * kr) + (L + L0) / (L0 * kc)) * ww,  # (5.69) first; printed (5.70) flips 2 signs
        0.0,  # (5.69) second: coefficients sum to zero
        (-1.0 / kf + (L + L0) / (L0 * kc) + 1.0 / kr - (L + L0) / (L0 * kr)) * ww,  # (5.69) third
    ])
    Psi_inv = np.linalg.inv(Psi)
    k = Psi_inv @ b0  # (5.70), k
    for a in (Psi, Psi_inv, b0, k):
        a.setflags(write=False)
    return NormalForceModel(Psi=Psi, Psi_inv=Psi_inv, b0=b0, k=k, Rw=g.Rw)


def _phi_pi(delta_p: float, delta_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """φ1, φ2 (8,) and π1, π2 (7,) of (5.65)-(5.66), in λ and τ7 order."""
    sp, cp = math.sin(delta_p), math.cos(delta_p)
    phi1 = np.zeros(8)
    phi1[0] = -sp
    phi2 = np.zeros(8)
    phi2[0], phi2[1] = cp, 1.0
    pi1 = np.array([math.cos(delta_s), 1.0, 1.0, 1.0, 1.0, cp, 0.0])
    pi2 = np.array([math.sin(delta_s), 0.0, 0.0, 0.0, 0.0, sp, 0.0])
    return phi1, phi2, pi1, pi2


def normal_force_terms(nfm: NormalForceModel, p: RoverParams, delta_p: float,
                       rear_lateral: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """k (6,), Φ (6, 8), Π (6, 7) of (5.15) at the steering angle δp [rad].

    Φ = Ψ⁻¹ [O; −Rw φ1ᵀ; −Rw φ2ᵀ; O3x8], Π = Ψ⁻¹ [O; −π1ᵀ; −π2ᵀ; O3x7] (5.70) with the row
    typo of the print fixed (READING-NOTES item 3: the print has −π2ᵀ, −π4ᵀ).
    ``rear_lateral`` ϖ [N] (§6.3): the observed rear lateral force adds −Rw ϖ to the third
    right-hand side entry (the roll moment of a ground-level lateral force).
    """
    ds, _, _ = ackermann(p, delta_p)
    phi1, phi2, pi1, pi2 = _phi_pi(delta_p, ds)
    Pi_inv = nfm.Psi_inv
    Phi = -nfm.Rw * (np.outer(Pi_inv[:, 1], phi1) + np.outer(Pi_inv[:, 2], phi2))  # (5.70) Φ
    Pi = -(np.outer(Pi_inv[:, 1], pi1) + np.outer(Pi_inv[:, 2], pi2))  # (5.70) Π, rows fixed
    k = nfm.k if rear_lateral == 0.0 else nfm.k - nfm.Rw * rear_lateral * Pi_inv[:, 2]  # §6.3
    return np.array(k), Phi, Pi


def normal_forces(nfm: NormalForceModel, p: RoverParams, delta_p: float, lam: np.ndarray, tau7: np.ndarray,
                  rear_lateral: float = 0.0) -> np.ndarray:
    """n (6,) [N] = k + Φ λ + Π τ (5.15), order [N1 N2 N3 N4 Np Ns] (5.72)."""
    k, Phi, Pi = normal_force_terms(nfm, p, delta_p, rear_lateral)
    return k + Phi @ np.asarray(lam, float) + Pi @ np.asarray(tau7, float)  # (5.15)


def normal_force_residuals(p: RoverParams, delta_p: float, n: np.ndarray, lam: np.ndarray, tau7: np.ndarray,
                           rear_lateral: float = 0.0) -> np.ndarray:
    """Residuals (6,) of (5.64), (5.65), (5.66) and the three of (5.69), written as printed.

    Independent of :func:`normal_force_model` (no Ψ): each equation is evaluated term by term.
    """
    g, m, s = p.geometry, p.inertia, p.suspension
    L, L0, c, Rw = g.L, g.L0, g.c, g.Rw
    kf, kc, kr = s.kf, s.kc, s.kr
    ww, mg = m.ww, m.mr * m.gu
    N1, N2, N3, N4, Np, Ns = np.asarray(n, float)
    ds, _, _ = ackermann(p, delta_p)
    phi1, phi2, pi1, pi2 = _phi_pi(delta_p, ds)
    lam, tau7 = np.asarray(lam, float), np.asarray(tau7, float)
    r = np.empty(6)
    r[0] = N1 + N2 + N3 + N4 + Np + Ns - mg - 6 * ww  # (5.64)
    r[1] = ((N1 + N2) * L0 + (Np + Ns) * (L0 + L) - (g.xcm + L0) * mg - 2 * ww * (2 * L0 + L)
            + Rw * phi1 @ lam + pi1 @ tau7)  # (5.65)
    r[2] = (N1 + N3 + Np) * 2 * c - (g.ycm + c) * mg - 6 * ww * c + Rw * phi2 @ lam + pi2 @ tau7 + Rw * rear_lateral  # (5.66), §6.3
    r[3] = -(Ns - ww) / kf - L / (L0 * kr) * (N4 - ww) + (L + L0) / (L0 * kc) * (N2 - ww)  # (5.69)
    r[4] = -(N1 - ww) / kc + (N2 - ww) / kc + (N3 - ww) / kr - (N4 - ww) / kr  # (5.69)
    r[5] = -(Np - ww) / kf + (L + L0) / (L0 * kc) * (N2 - ww) + (N3 - ww) / kr - (L + L0) / (L0 * kr) * (N4 - ww)  # (5.69)
    return r


def com_position(p: RoverParams) -> tuple[float, float]:
    """(xcmt, ycmt) [m]: the whole system's centre of mass in the body frame (5.75)."""
    g, m = p.geometry, p.inertia
    mt = m.mr + 6.0 * m.mw
    return (2.0 * m.mw * (g.L - g.L0) + m.mr * g.xcm) / mt, m.mr * g.ycm / mt


def com_wrench_map(p: RoverParams, theta: float) -> np.ndarray:
    """The 3x3 map from [Fx, Fy, Mo] (world force, moment about the body origin; the first
    three rows of (3.6), Assumption 5.4) to [Fx_body, Fy_body, M_com] (the "Jc" of (5.23)).

    Departure from the print: (5.75) prints Jc = Rz(θ)[[1 0 −xs−yc], [0 1 xc−ys], [0 0 1]] and
    uses "Jcᵀ" on a 10-vector, which has no consistent shape. The force/moment transform
    that matches the text ("required force and moment at the centre of mass, expressed in the
    main body frame") is the inverse transpose of that velocity Jacobian: [[Rᵀ, 0],
    [−(xc−... ) row, 1]]. Settled by tests/test_estimation.py::test_h_equals_K_lambda
    (h = K λ exactly) and ::test_K_columns_are_wheel_wrenches.
    """
    xc, yc = com_position(p)
    s, c = math.sin(theta), math.cos(theta)
    return np.array([[c, s, 0.0],
                     [-s, c, 0.0],
                     [xc * s + yc * c, -xc * c + yc * s, 1.0]])


def required_wrench(p: RoverParams, dyn: Q2Dynamics, tau_par7: np.ndarray,
                    dist_force: np.ndarray | None = None) -> np.ndarray:
    """h (3,) [N, N, N m] (5.23), with a disturbance generalized force (6.12).

    h = Jc (M (Ṅ η + N Mr⁻¹ (Br τ∥ + Nᵀ f_d − Cr η)) + C q̇ − f_d), only rows 0..2 enter
    (Jc has zero columns beyond the planar pose, (5.75)); ``dist_force`` f_d = Jdᵀ ϖ (10,).
    """
    rhs = dyn.Br @ np.asarray(tau_par7, float) - dyn.Cr_eta
    if dist_force is not None:
        rhs = rhs + dyn.N.T @ dist_force
    mu = np.linalg.solve(dyn.Mr, rhs)  # (5.20)
    qdd = dyn.N_dot @ dyn.eta + dyn.N @ mu  # (5.18)
    f = dyn.M[:3] @ qdd + dyn.C[:3] @ dyn.q_dot  # (5.23)
    if dist_force is not None:
        f = f - dist_force[:3]  # (6.12)
    return com_wrench_map(p, float(dyn.q[2])) @ f


def contribution_matrix(p: RoverParams, dyn: Q2Dynamics) -> np.ndarray:
    """K (3, 8) = Jc Aᵀ (5.24): column i is the body-frame wrench at the CoM of a unit λ_i."""
    return com_wrench_map(p, float(dyn.q[2])) @ dyn.A[:, :3].T  # (5.24)


def upsilon_l(delta_p: float, delta_s: float) -> np.ndarray:
    """Υl (2, 8) (5.76): body-lateral force at the front and centre axles from λ."""
    U = np.zeros((2, 8))
    U[0, 0], U[0, 2], U[0, 3] = math.cos(delta_p), math.sin(delta_p), math.sin(delta_s)  # (5.76)
    U[1, 1] = 1.0
    return U


def upsilon_t(p: RoverParams) -> np.ndarray:
    """Υt (2,) [m] (5.76): yaw moment about the CoM of the two body-lateral axle forces.

    The print has 8 entries ``[(L−xcmt) −xcmt (L−xcmt) (L−xcmt) 0 0 0 0]``; Υt maps R^k, k = 2
    ((5.44)), so only the first two (front axle at x = L, centre at x = 0) are used.
    """
    xc, _ = com_position(p)
    return np.array([p.geometry.L - xc, -xc])  # (5.76)


def lambda_to_wheels(lam: np.ndarray) -> np.ndarray:
    """(6, 2) [long, lat] [N] per wheel FL..RR from λ (8,).

    Each axle's lateral force is split equally between its two wheels (Assumption 5.8); the
    rear wheels carry no modelled lateral force (they skid-steer, §3.4). The front lateral
    force is along FL's lateral axis (an approximation for FR, whose axle is at δs).
    """
    lam = np.asarray(lam, float)
    out = np.zeros((6, 2))
    out[:, 0] = lam[LAMBDA_LONG_OF_WHEEL]
    out[0:2, 1] = 0.5 * lam[0]
    out[2:4, 1] = 0.5 * lam[1]
    return out


def normal_to_wheels(n: np.ndarray) -> np.ndarray:
    """n (6,) from thesis order [N1 N2 N3 N4 Np Ns] (5.72) to wheel order FL..RR."""
    return np.asarray(n, float)[N_OF_WHEEL].copy()


def tractive_ratios(lam: np.ndarray, n: np.ndarray, f_diag: np.ndarray, n_floor: float = 1e-6) -> np.ndarray:
    """λ_i / (μ_i n'_i) (8,) with n' = Ln n (5.16); n' is floored at ``n_floor`` [N]."""
    npr = np.maximum(LN_MATRIX @ np.asarray(n, float), n_floor)
    return np.asarray(lam, float) / (np.asarray(f_diag, float) * npr)


# ---- fast path ------------------------------------------------------------------------------

# q̂ index of the spin angle under each longitudinal λ (FL FR CL CR RL RR), (3.32).
_LONG_QHAT = np.array([9, 3, 5, 6, 7, 8])


@dataclass(frozen=True)
class ReducedTerms:
    """Scalar-built Q2 terms at one state (fast path), in q̂ coordinates.

    Nh : (11, 2) N̂ = J N (the basis of ker Â, (3.36)); nu : (11,) Ṅ̂ η; Mh : (11, 11) M̂(θ);
    c_top : (3,) (Ĉ q̂̇)[0:3]; Mr : (2, 2); Mr_inv : (2, 2); Br : (2, 7); Cr_eta : (2,);
    theta, delta_p, delta_s : [rad].
    """

    Nh: np.ndarray
    nu: np.ndarray
    Mh: np.ndarray
    c_top: np.ndarray
    Mr: np.ndarray
    Mr_inv: np.ndarray
    Br: np.ndarray
    Cr_eta: np.ndarray
    theta: float
    delta_p: float
    delta_s: float


@dataclass(frozen=True)
class TractionEstimator:
    """Closed-form evaluation of (5.13)-(5.24) on Q2 for the control loop.

    Same numbers as the reference path (:func:`rovertrac.model.traction.q2_dynamics`,
    :func:`tractive_force_terms`, :func:`normal_force_terms`, :func:`required_wrench`) to
    rounding (tests/test_estimation.py::test_fast_path_equals_reference), using the structure of
    the model instead of 10x10 algebra:

    * the wheel-spin rows of (3.6) read Jwy ψ̈_i = τ_i − Rw λ_long,i, so λ_long follows from
      the reduced acceleration q̂̈ = Ṅ̂ η + N̂ Mr⁻¹ (Br τ − Cr η) (5.18), (5.20);
    * the planar rows (Assumption 5.4) give the body-lateral force and the moment about the
      body origin, from which the two lateral λ follow (the body-x row is then satisfied
      identically: A has full row rank and the system is consistent);
    * ker Br2 has the closed-form orthonormal basis of a Householder reflector (Br2's second
      row is e_δp, its first row is the wheel-spin column of N̂).

    Built once per parameter set (:meth:`from_params`).
    """

    p: RoverParams
    nfm: NormalForceModel
    M0: np.ndarray
    rx: float
    ry: float
    xc: float
    yc: float

    @classmethod
    def from_params(cls, p: RoverParams) -> "TractionEstimator":
        from rovertrac.model.full import _mass_terms, mass_matrix

        _, rx, ry, _ = _mass_terms(p)
        M0 = mass_matrix(p, 0.0)
        M0.setflags(write=False)
        xc, yc = com_position(p)
        return cls(p=p, nfm=normal_force_model(p), M0=M0, rx=rx, ry=ry, xc=xc, yc=yc)

    def reduced(self, q: np.ndarray, eta: np.ndarray) -> ReducedTerms:
        """N̂, Ṅ̂ η, M̂, Mr, Br, Cr η at the Q2 state (q (10,), η (2,))."""
        g = self.p.geometry
        L, c, Rw = g.L, g.c, g.Rw
        th, dp = float(q[2]), float(q[9])
        e0, e1 = float(eta[0]), float(eta[1])
        ds, dfa, d2fa = ackermann(self.p, dp)
        sp, cp, ss, cs = math.sin(dp), math.cos(dp), math.sin(ds), math.cos(ds)
        st, ct = math.sin(th), math.cos(th)
        k = 2.0 * c / L
        r = Rw / L
        a = r * (L * cp + c * sp)
        da = r * (-L * sp + c * cp)
        n41 = sp * (k * cs + ss) + cp * cs  # (5.63)
        dn41 = cp * (k * cs + ss) + sp * (-k * ss + cs) * dfa - sp * cs - cp * ss * dfa
        w2 = k * sp + cp
        dw2 = k * cp - sp
        thd = r * sp * e0
        Nh = np.zeros((11, 2))
        Nh[:, 0] = (a * ct, a * st, r * sp, n41, 0.0, cp, w2, cp, w2, 1.0, 0.0)  # (3.36) = J N
        Nh[4, 1] = dfa
        Nh[10, 1] = 1.0
        nu = np.array([(da * e1 * ct - a * st * thd) * e0, (da * e1 * st + a * ct * thd) * e0, r * cp * e1 * e0,
                       dn41 * e1 * e0, d2fa * e1 * e1, -sp * e1 * e0, dw2 * e1 * e0, -sp * e1 * e0, dw2 * e1 * e0,
                       0.0, 0.0])  # Ṅ̂ η (3.7)
        Mh = self.M0.copy()
        Mh[0, 2] = Mh[2, 0] = -self.rx * st - self.ry * ct  # Appendix A
        Mh[1, 2] = Mh[2, 1] = self.rx * ct - self.ry * st
        c_top = np.array([(-self.rx * ct + self.ry * st) * thd * thd, (-self.rx * st - self.ry * ct) * thd * thd, 0.0])
        MN = Mh @ Nh
        Mr = Nh.T @ MN  # (3.8)
        Cr_eta = Nh.T @ (Mh @ nu) + Nh[:3].T @ c_top  # (3.8): Nᵀ(M Ṅ η + C N η)
        Br = Nh[_TAU7_QHAT].T  # (3.8), Remark 5.8
        det = Mr[0, 0] * Mr[1, 1] - Mr[0, 1] * Mr[1, 0]
        Mr_inv = np.array([[Mr[1, 1], -Mr[0, 1]], [-Mr[1, 0], Mr[0, 0]]]) / det
        return ReducedTerms(Nh=Nh, nu=nu, Mh=Mh, c_top=c_top, Mr=Mr, Mr_inv=Mr_inv, Br=Br, Cr_eta=Cr_eta, theta=th,
                            delta_p=dp, delta_s=ds)

    def evaluate(self, rt: ReducedTerms, tau_par: np.ndarray, varpi: float = 0.0):
        """All allocation terms at τ∥ with an observed rear lateral force ϖ [N].

        Returns
        -------
        (lam0 (8,), D (8, 7), h (3,), K (3, 8), n0 (6,), W (7, 5), Dl (8, 5), Dn (6, 5))
        as in :class:`rovertrac.distribution.AllocationProblem`.
        """
        g = self.p.geometry
        L, L0, c, Rw = g.L, g.L0, g.c, g.Rw
        Jwy = self.p.inertia.Jwy
        th, dp, ds = rt.theta, rt.delta_p, rt.delta_s
        st, ct, sp, cp, ss, cs = math.sin(th), math.cos(th), math.sin(dp), math.cos(dp), math.sin(ds), math.cos(ds)
        Nh = rt.Nh
        # μ = Mr⁻¹ (Br τ − Cr η + Nᵀ f_d) (5.20), (6.12); columns [constant, τ7]
        Bext = np.empty((2, 8))
        Bext[:, 0] = -rt.Cr_eta
        Bext[:, 1:] = rt.Br
        fd3 = None
        if varpi != 0.0:
            fd3 = varpi * np.array([-st, ct, -L0])  # Ĵdᵀ ϖ (4.45), §6.3
            Bext[:, 0] += Nh[:3].T @ fd3
        Qdd = Nh @ (rt.Mr_inv @ Bext)  # q̂̈ = Ṅ̂ η + N̂ μ (5.18), affine in τ
        Qdd[:, 0] += rt.nu
        Lam = np.empty((8, 8))
        Lam[2:] = (-Jwy / Rw) * Qdd[_LONG_QHAT]  # Jwy ψ̈ = τ − Rw λ_long (wheel-spin rows of (3.6))
        Lam[2 + np.arange(6), 1 + _TAU7_OF_WHEEL] += 1.0 / Rw
        Ftop = rt.Mh[:3] @ Qdd  # planar rows of M̂ q̂̈ + Ĉ q̂̇ (Assumption 5.4)
        Ftop[:, 0] += rt.c_top
        if fd3 is not None:
            Ftop[:, 0] -= fd3  # (6.11)/(6.12): the disturbance supplies part of the wrench
        Fby = -st * Ftop[0] + ct * Ftop[1]
        Mo = Ftop[2]
        arm_o = np.array([L * sp - c * cp, L * ss + c * cs, -c, c, -c, c])  # θ column of Â rows 4-9 (3.33)
        Lam[0] = (Mo - arm_o @ Lam[2:]) / (L * cp + c * sp)  # moment about the origin
        Lam[1] = Fby - cp * Lam[0] - (sp * Lam[2] + ss * Lam[3])  # body-lateral force
        D = Lam[:, 1:]
        lam0 = Lam[:, 0] + D @ tau_par  # (5.14), (6.11)
        F0 = Ftop[:, 0] + Ftop[:, 1:] @ tau_par
        xc, yc = self.xc, self.yc
        Fbx = ct * F0[0] + st * F0[1]
        Fby0 = -st * F0[0] + ct * F0[1]
        h = np.array([Fbx, Fby0, F0[2] - xc * Fby0 + yc * Fbx])  # (5.23), (6.12) with com_wrench_map
        # K (5.24): body-frame wrench at the CoM of each unit λ (direction dx, dy at point px, py)
        dx = np.array([-sp, 0.0, cp, cs, 1.0, 1.0, 1.0, 1.0])
        dy = np.array([cp, 1.0, sp, ss, 0.0, 0.0, 0.0, 0.0])
        px = np.array([L, 0.0, L, L, 0.0, 0.0, -L0, -L0])
        py = np.array([c, 0.0, c, -c, c, -c, c, -c])
        K = np.vstack([dx, dy, (px - xc) * dy - (py - yc) * dx])
        # normal forces (5.15): n = k − Ψ⁻¹e2 (Rw φ1ᵀλ + π1ᵀτ) − Ψ⁻¹e3 (Rw φ2ᵀλ + π2ᵀτ) (5.65)-(5.66)
        Pi_inv = self.nfm.Psi_inv
        pi1 = np.array([cs, 1.0, 1.0, 1.0, 1.0, cp, 0.0])
        pi2 = np.array([ss, 0.0, 0.0, 0.0, 0.0, sp, 0.0])
        m1 = Rw * (-sp * lam0[0]) + pi1 @ tau_par
        m2 = Rw * (cp * lam0[0] + lam0[1]) + pi2 @ tau_par + Rw * varpi  # §6.3: −Rw ϖ into k
        n0 = self.nfm.k - Pi_inv[:, 1] * m1 - Pi_inv[:, 2] * m2
        # W: orthonormal basis of ker Br2 (5.74) by a Householder reflector
        u = Nh[_TAU7_QHAT[:6], 0]
        u = u / math.sqrt(float(u @ u))
        v = u.copy()
        v[0] += 1.0 if u[0] >= 0.0 else -1.0
        H = np.eye(6) - (2.0 / float(v @ v)) * np.outer(v, v)  # H e1 = ∓u, other columns ⊥ u
        W = np.zeros((7, 5))
        W[:6] = H[:, 1:]
        Dl = D @ W
        Dn = -(np.outer(Pi_inv[:, 1], Rw * (-sp * Dl[0]) + pi1 @ W)
               + np.outer(Pi_inv[:, 2], Rw * (cp * Dl[0] + Dl[1]) + pi2 @ W))
        return lam0, D, h, K, n0, W, Dl, Dn
