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
