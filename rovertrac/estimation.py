"""Tractive and normal force estimates on the traction model Q2 (thesis §5.3, §5.4, §6.2-6.3).

* tractive forces ``λ = V + D τ`` (5.13)-(5.14), optionally with a known-direction
  disturbance force ``J_dᵀ ϖ`` (6.11);
* normal forces ``n = k + Φ λ + Π τ`` (5.15), derived from (5.64)-(5.69) (the printed (5.70)
  has typos, thesis-errata item 3; see :func:`normal_force_terms`);
* ``Ln`` (5.73), the required wrench ``h`` (5.23)/(6.12) and ``K`` (5.24), ``Υl``, ``Υt`` (5.76);
* beyond the thesis, the slope terms (:func:`gravity_in_body`, :func:`gravity_generalized_force`,
  ``TractionEstimator.force_parts(..., g_body=...)``): the measured attitude puts the gravity
  components along the body axes into (5.14) and the quasi-static balance (5.15).

Slope-aware form (estimator ``"attitude"``; the thesis' flat ground is ``"thesis-flat"``).
The planar model of Q2 lives in the ground plane; gravity seen in body axes is
``g_b = gu (sin β, −sin φ cos β, −cos φ cos β)`` for roll φ, pitch β (ZYX, REP-103; β > 0 nose
down). Its in-plane part, rotated by the yaw θ into the plane's axes, ``g_w = R(θ) (g_bx, g_by)``,
is a conservative force on every body: with the potential ``V = −Σ m_i g_w · r_i`` the
generalized force on q̂ (3.32) is::

    Q_g = [mt g_wx, mt g_wy, m13 g_wx + m23 g_wy, 0, ..., 0]            (S1)

(mt, m13, m23 the entries of M̂ (Appendix A): ∂(Σ m_i r_i)/∂θ = (m13, m23); the wheel centres
do not move with ψ or δ). Q_g enters (5.13) as the extra generalized force of (6.11):
``λ = V + D τ + G Jᵀ Q_g`` (S2). The normal part ``g_n = gu cos φ cos β`` replaces gu in every
weight of (5.64)-(5.69), whose right-hand sides are linear in the weights, so
``k_slope = (g_n / gu) k`` (S3); the load transfer of the slope then comes through the torques
π τ and the lateral forces Rw φ λ of (5.65)-(5.66), which now carry the gravity components.
A chassis centre of mass ``zcm`` above the axle plane (``params.geometry.zcm``; 0 in the
thesis) adds the moments of its d'Alembert force ``mr (g_b − a) = −(mr/mt) F_b`` (F_b the
body-axis ground force of the planar rows): ``m1 += zcm (mr/mt) F_bx``, ``m2 += zcm (mr/mt) F_by``
(S4). tests/test_estimation_slope.py checks (S1)-(S4) by the potential energy's finite
difference, the 10x10 matrix reference and whole-body static balance at 0-20 deg.

Orders (thesis, inside rovertrac only):

* λ (8,) = [front lateral, centre lateral, long FL FR CL CR RL RR] [N];
* n (6,) = [N1 N2 N3 N4 Np Ns] = [CL CR RL RR FL FR] (5.72) [N];
* τ7 = [τs τ1 τ2 τ3 τ4 τp τδp] = [FR CL CR RL RR FL steer_FL] [N m].

:func:`lambda_to_wheels` and :func:`normal_to_wheels` map them to the SIL's FL..RR order.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from rovertrac.model.full import ackermann
from rovertrac.model.kinematics import StateKernel, StateScalars
from rovertrac.model.traction import Q2Dynamics
from rovertrac.params import RoverParams
from rovertrac.wheels import LAMBDA_LONG_OF_WHEEL, LN_MATRIX, LN_THESIS, N_OF_WHEEL  # noqa: F401 (re-exported)

__all__ = [
    "LN_MATRIX",
    "LN_THESIS",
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
    "gravity_in_body",
    "gravity_generalized_force",
    "ScalarKinematics",
    "ForceParts",
    "TractionEstimator",
]

# The index maps N_OF_WHEEL, LAMBDA_LONG_OF_WHEEL and the ratio maps LN_MATRIX / LN_THESIS (5.73)
# live beside the other wheel maps in rovertrac.wheels.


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

    Departs from the printed (5.70) where thesis-errata item 3 says so: the 4th entry of the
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
    typo of the print fixed (thesis-errata item 3: the print has −π2ᵀ, −π4ᵀ).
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
    main body frame") is the inverse transpose of that velocity Jacobian, rotated into the
    body frame: Fb = Rᵀ(θ) F, M_com = Mo − xcmt Fb_y + ycmt Fb_x. Settled by
    tests/test_estimation.py::test_h_equals_K_lambda (h = K λ exactly) and
    ::test_K_columns_are_wheel_wrenches.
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


def gravity_in_body(gu: float, roll: float, pitch: float) -> tuple[float, float, float]:
    """Gravity (3,) [m/s²] in body axes for the attitude roll φ, pitch β [rad] (ZYX, REP-103):
    gu (sin β, −sin φ cos β, −cos φ cos β) (the module docstring's g_b)."""
    cb = math.cos(pitch)
    return gu * math.sin(pitch), -gu * math.sin(roll) * cb, -gu * math.cos(roll) * cb


def gravity_generalized_force(p: RoverParams, theta: float, g_body) -> np.ndarray:
    """Q_g (11,) on q̂ (3.32) of the in-plane gravity g_body[:2] [m/s²] at yaw θ (S1)."""
    from rovertrac.model.full import _mass_terms

    mt, rx, ry, _ = _mass_terms(p)
    st, ct = math.sin(theta), math.cos(theta)
    gx, gy = float(g_body[0]), float(g_body[1])
    gwx, gwy = ct * gx - st * gy, st * gx + ct * gy
    m13, m23 = -rx * st - ry * ct, rx * ct - ry * st  # Appendix A
    Q = np.zeros(11)
    Q[:3] = (mt * gwx, mt * gwy, m13 * gwx + m23 * gwy)  # (S1)
    return Q


# ---- fast path ------------------------------------------------------------------------------



ScalarKinematics = StateScalars  # the state kernel's result (rovertrac.model.kinematics)


class ForceParts(NamedTuple):
    """The force terms at one state and τ∥ as plain floats (:meth:`TractionEstimator.force_parts`).

    tau (7,) τ∥ [N m] (τ7 order); lam0 (8,) λ(τ∥) [N] (5.14); n0 (6,) n(τ∥) [N] ((5.72) order)
    (5.15); h (3,) (5.23) [N, N, N m]; K (3 rows of 8) (5.24);
    uh (6,) unit wheel row of Br2 (ker Br2 = uh⊥ on the wheel torques, the steering torque
    fixed); v (6,) the Householder vector whose reflector's columns 1..5 are W (5.74);
    gF, gC (6,) ∂λ_front,lat/∂τ and ∂λ_centre,lat/∂τ [1/m] (the longitudinal ones are 1/Rw);
    r1, r2 (6,) ∂m1/∂τ, ∂m2/∂τ of the moments (5.65)-(5.66) (n = k − Ψ⁻¹[:, 1:3] [m1, m2]);
    iR : 1/Rw [1/m]. Wheel vectors in τ7 wheel order [FR CL CR RL RR FL].
    """

    tau: list
    lam0: list
    n0: list
    h: tuple
    K: tuple
    uh: tuple
    v: list
    gF: tuple
    gC: tuple
    r1: tuple
    r2: tuple
    iR: float


_tuple_new = tuple.__new__


class TractionEstimator:
    """Scalar-math evaluation of (5.13)-(5.24) and (6.9) on Q2 for the control loop.

    Same numbers as the matrix reference (:func:`rovertrac.model.traction.q2_dynamics`,
    :func:`tractive_force_terms`, :func:`normal_force_terms`, :func:`required_wrench`) to
    rounding (tests/test_estimation.py::test_fast_path_equals_reference), using the structure
    of the model instead of 10x10 algebra:

    * the wheel-spin rows of (3.6) read Jwy ψ̈_i = τ_i − Rw λ_long,i, so λ_long follows from
      the reduced acceleration q̂̈ = Ṅ̂ η + N̂ Mr⁻¹ (Br τ − Cr η) (5.18), (5.20);
    * the planar rows (Assumption 5.4) give the body-lateral force and the moment about the
      body origin, from which the two lateral λ follow (the body-x row then holds
      identically: A has full row rank and the system is consistent);
    * ker Br2 has the closed-form orthonormal basis of a Householder reflector (Br2's second
      row is e_δp, its first row the wheel-spin column of N̂);
    * in ker(Br2) the wheel accelerations do not change, so ∂λ_long/∂τa = W/Rw and the lateral
      rows follow from the fixed wrench: ∂λ/∂τa and ∂n/∂τa are one 14x6 matrix times W.

    Only θ, δp and η enter (positions and wheel angles do not). Built once per parameter set.
    """

    __slots__ = ("p", "nfm", "_kernel", "_c", "_Pi12", "_nPi12", "_k", "_P1", "_P2", "_kl", "_I6c", "_G0")

    def __init__(self, p: RoverParams) -> None:
        kernel = StateKernel(p)
        xc, yc = com_position(p)
        nfm = normal_force_model(p)
        object.__setattr__(self, "p", p)
        object.__setattr__(self, "nfm", nfm)
        object.__setattr__(self, "_kernel", kernel)
        # (L, L0, c, Rw, l, k, r, mt, rx, ry, m33, Jwz, Jwy) of the kernel, then the CoM (xc, yc) [m]
        object.__setattr__(self, "_c", (*kernel.const, xc, yc))
        Pi12 = np.array(nfm.Psi_inv[:, 1:3])
        Pi12.setflags(write=False)
        object.__setattr__(self, "_Pi12", Pi12)
        object.__setattr__(self, "_k", nfm.k)
        object.__setattr__(self, "_P1", tuple(float(x) for x in nfm.Psi_inv[:, 1]))
        object.__setattr__(self, "_P2", tuple(float(x) for x in nfm.Psi_inv[:, 2]))
        object.__setattr__(self, "_kl", tuple(float(x) for x in nfm.k))
        # per-parameter constants of forces(), built once: −Ψ⁻¹[:, 1:3], I6[:, 1:] (the reflector
        # minus its first column) and the constant wheel-spin rows of G (λ_long = (τ − ...)/Rw)
        nPi12 = -Pi12
        I6c = np.eye(6)[:, 1:].copy()
        iR = 1.0 / p.geometry.Rw
        G0 = np.zeros((14, 6))
        for row, col in ((2, 5), (3, 0), (4, 1), (5, 2), (6, 3), (7, 4)):  # λ FL FR CL CR RL RR ← τ7 column
            G0[row, col] = iR
        for a in (nPi12, I6c, G0):
            a.setflags(write=False)
        object.__setattr__(self, "_nPi12", nPi12)
        object.__setattr__(self, "_I6c", I6c)
        object.__setattr__(self, "_G0", G0)

    def __setattr__(self, name, value):  # immutable
        raise AttributeError("TractionEstimator is immutable")

    @classmethod
    def from_params(cls, p: RoverParams) -> "TractionEstimator":
        return cls(p)

    def kinematics(self, th: float, dp: float, e0: float, e1: float) -> ScalarKinematics:
        """All state-only scalars at θ, δp [rad], η = (ψ̇p, δ̇p) [rad/s] (the state kernel)."""
        return self._kernel(th, dp, e0, e1)

    @staticmethod
    def reduced_matrices(s: ScalarKinematics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(Mr (2, 2), Cr η (2,), Br (2, 7)) of (3.8) on Q2 as arrays."""
        return s.Mr(), s.Cr_eta(), s.Br(7)

    def gravity_terms(self, s: ScalarKinematics, g_body) -> tuple[float, float, float, float]:
        """(Q_x, Q_y, Q_θ) of (S1) [N, N, N m] and g_n/gu (S3) for g_body (3,) [m/s²] at the state's θ."""
        mt, gu = self._c[7], self.p.inertia.gu
        gx, gy, gz = g_body
        gwx, gwy = s.ct * gx - s.st * gy, s.st * gx + s.ct * gy
        return mt * gwx, mt * gwy, s.m13 * gwx + s.m23 * gwy, -gz / gu  # (S1), (S3)

    def mu(self, s: ScalarKinematics, tau, varpi: float = 0.0, g_body=None) -> tuple[float, float]:
        """μ = η̇ = Mr⁻¹ (Br τ − Cr η + Nᵀ Jdᵀ ϖ + Nᵀ Q_g) (5.20), (6.12), (S1); τ (7,) array or list;
        g_body (3,) [m/s²] gravity in body axes (None: the thesis' flat ground)."""
        L0, r = self._c[1], self._c[6]
        t = tau.tolist() if isinstance(tau, np.ndarray) else tau
        b0 = s.n41 * t[0] + s.n_left * (t[1] + t[3]) + s.n_right * (t[2] + t[4]) + t[5] - s.Cr0 - varpi * L0 * r * s.sp
        if g_body is not None:  # Nᵀ Q_g: N̂'s ψ̇p column is (a cθ, a sθ, θ̇/ψ̇p) on (xb, yb, θ); δ̇p moves no mass
            qx, qy, qt, _ = self.gravity_terms(s, g_body)
            b0 += s.a * (s.ct * qx + s.st * qy) + s.thp * qt
        b1 = t[6] - s.Cr1
        det = s.Mr00 * s.Mr11 - s.Mr01 * s.Mr01
        return (s.Mr11 * b0 - s.Mr01 * b1) / det, (-s.Mr01 * b0 + s.Mr00 * b1) / det

    def pd(self, s: ScalarKinematics) -> tuple[float, float]:
        """Pd (6.9) = F Mr⁻¹ Nᵀ Jᵀ Ĵdᵀ for the rear lateral force (4.45): Nᵀ Jd = [−L0 (Rw/L) sδp, 0]."""
        L0, r = self._c[1], self._c[6]
        g0 = -L0 * r * s.sp
        det = s.Mr00 * s.Mr11 - s.Mr01 * s.Mr01
        z0, z1 = s.Mr11 * g0 / det, -s.Mr01 * g0 / det
        return s.F00 * z0 + s.F01 * z1, s.F10 * z0 + s.F11 * z1

    def forces(self, s: ScalarKinematics, tau: np.ndarray, varpi: float = 0.0, g_body=None):
        """(lam0 (8,), h (3,), K (3, 8), n0 (6,), W (7, 5), Dl (8, 5), Dn (6, 5)) at τ∥ = ``tau``."""
        z0, h, K, D = self.stacked_forces(s, tau, varpi, g_body)
        return z0[7:15], h, K, z0[15:21], D[:7], D[7:15], D[15:21]

    def stacked_forces(self, s: ScalarKinematics, tau, varpi: float = 0.0, g_body=None):
        """:meth:`forces` stacked for the hot path: (z0 (21,), h (3,), K (3, 8), D (21, 5)) with
        z0 = [τ∥ (7); λ0 (8); n0 (6)] and D = [W (7, 5); Dl (8, 5); Dn (6, 5)], so that one
        product D τa gives W τa, ∂λ τa and ∂n τa. ``tau`` (7,) array or list [N m]."""
        return self.assemble(self.force_parts(s, tau, varpi, g_body))

    def force_parts(self, s: ScalarKinematics, tau, varpi: float = 0.0, g_body=None) -> "ForceParts":
        """The scalars of (5.14), (5.15), (5.23), (5.24) and of ker Br2 at τ∥ = ``tau`` as plain
        floats (:class:`ForceParts`), without building matrices; :meth:`assemble` turns them
        into the arrays of :meth:`stacked_forces`. ``tau`` (7,) array, tuple or list [N m] (a
        list is used as given, not copied: the hot path hands in a fresh list of floats).
        ``g_body`` (3,) [m/s²]: gravity in body axes from the measured attitude (the slope terms
        (S1)-(S4) of the module docstring); None = the thesis' flat ground."""
        L, L0, c, Rw, l, k, r, mt, rx, ry, m33, Jwz, Jwy, xc, yc = self._c
        st, ct, sp, cp, ss, cs = s.st, s.ct, s.sp, s.cp, s.ss, s.cs
        t = tau if type(tau) is list else (tau.tolist() if isinstance(tau, np.ndarray) else [float(x) for x in tau])
        mu0, mu1 = self.mu(s, t, varpi, g_body)
        if g_body is not None:  # (S1)-(S4)
            gqx, gqy, gqt, kscale = self.gravity_terms(s, g_body)
            zr = self.p.geometry.zcm * self.p.inertia.mr / mt
        else:
            gqx = gqy = gqt = 0.0
            kscale, zr = 1.0, 0.0
        # q̂̈ = Ṅ̂ η + N̂ μ (5.18)
        xdd = s.nu_x + s.a * ct * mu0
        ydd = s.nu_y + s.a * st * mu0
        thdd = s.nu_th + s.thp * mu0
        iR = 1.0 / Rw
        # Jwy ψ̈ = τ − Rw λ_long (wheel rows of (3.6)); FL FR CL CR RL RR
        lFL = (t[5] - Jwy * mu0) * iR
        lFR = (t[0] - Jwy * (s.nu_s + s.n41 * mu0)) * iR
        p1 = Jwy * (s.nu_1 + s.n_left * mu0)
        p2 = Jwy * (s.nu_2 + s.n_right * mu0)
        lCL, lCR, lRL, lRR = (t[1] - p1) * iR, (t[2] - p2) * iR, (t[3] - p1) * iR, (t[4] - p2) * iR
        fdx, fdy, fdm = -varpi * st, varpi * ct, -varpi * L0  # Ĵdᵀ ϖ (4.45)
        Fx = mt * xdd + s.m13 * thdd + s.cq_x - fdx - gqx  # planar rows (Assumption 5.4), (6.11)/(6.12), (S2)
        Fy = mt * ydd + s.m23 * thdd + s.cq_y - fdy - gqy
        Mo = s.m13 * xdd + s.m23 * ydd + m33 * thdd + Jwz * (s.nu_ds + s.dfa * mu1 + mu1) - fdm - gqt
        Fbx, Fby = ct * Fx + st * Fy, -st * Fx + ct * Fy
        aFL, aFR = L * sp - c * cp, L * ss + c * cs  # θ column of Â rows 4-5 (3.33)
        den = L * cp + c * sp
        lF = (Mo - aFL * lFL - aFR * lFR - c * (-lCL + lCR - lRL + lRR)) / den
        lC = Fby - cp * lF - sp * lFL - ss * lFR
        h = (Fbx, Fby, Mo - xc * Fby + yc * Fbx)  # (5.23), (6.12)
        K = ((-sp, 0.0, cp, cs, 1.0, 1.0, 1.0, 1.0),
             (cp, 1.0, sp, ss, 0.0, 0.0, 0.0, 0.0),
             ((L - xc) * cp + (c - yc) * sp, -xc, (L - xc) * sp - (c - yc) * cp, (L - xc) * ss + (c + yc) * cs,
              -(c - yc), c + yc, -(c - yc), c + yc))  # (5.24)
        m1 = -Rw * sp * lF + cs * t[0] + t[1] + t[2] + t[3] + t[4] + cp * t[5]  # (5.65) moments
        m2 = Rw * (cp * lF + lC) + ss * t[0] + sp * t[5] + Rw * varpi  # (5.66), §6.3
        lam0 = [lF, lC, lFL, lFR, lCL, lCR, lRL, lRR]  # (5.14), (6.11)
        k_, a_, b_ = self._kl, self._P1, self._P2  # (5.15) n0 = k − Ψ⁻¹[:, 1] m1 − Ψ⁻¹[:, 2] m2
        if g_body is not None:
            m1 += zr * Fbx  # (S4)
            m2 += zr * Fby
            k_ = [kscale * x for x in k_]  # (S3)
        n0 = [k_[0] - (a_[0] * m1 + b_[0] * m2), k_[1] - (a_[1] * m1 + b_[1] * m2), k_[2] - (a_[2] * m1 + b_[2] * m2),
              k_[3] - (a_[3] * m1 + b_[3] * m2), k_[4] - (a_[4] * m1 + b_[4] * m2), k_[5] - (a_[5] * m1 + b_[5] * m2)]
        # W (5.74): Householder reflector of u ∝ Br2 row 0 (wheel part); rows τ7 order
        n41, w1, w2 = s.n41, s.n_left, s.n_right
        nu_ = math.sqrt(n41 * n41 + w1 * w1 + w2 * w2 + w1 * w1 + w2 * w2 + 1.0)
        uh = (n41 / nu_, w1 / nu_, w2 / nu_, w1 / nu_, w2 / nu_, 1.0 / nu_)
        v = list(uh)
        v[0] += 1.0 if v[0] >= 0.0 else -1.0
        # ∂λ/∂τ and ∂(m1, m2)/∂τ on the wheel torques, τ7 columns [τs τ1 τ2 τ3 τ4 τp] = [FR CL CR RL RR FL]:
        # long rows = 1/Rw, lateral from the fixed wrench
        ciRd = c * iR / den
        gF = (-(aFR * iR) / den, ciRd, -ciRd, ciRd, -ciRd, -(aFL * iR) / den)
        gC = (-cp * gF[0] - ss * iR, -cp * gF[1], -cp * gF[2], -cp * gF[3], -cp * gF[4], -cp * gF[5] - sp * iR)
        Rsp = -Rw * sp
        r1 = (Rsp * gF[0] + cs, Rsp * gF[1] + 1.0, Rsp * gF[2] + 1.0, Rsp * gF[3] + 1.0, Rsp * gF[4] + 1.0,
              Rsp * gF[5] + cp)
        r2 = (Rw * (cp * gF[0] + gC[0]) + ss, Rw * (cp * gF[1] + gC[1]), Rw * (cp * gF[2] + gC[2]),
              Rw * (cp * gF[3] + gC[3]), Rw * (cp * gF[4] + gC[4]), Rw * (cp * gF[5] + gC[5]) + sp)
        return _tuple_new(ForceParts, (t, lam0, n0, h, K, uh, v, gF, gC, r1, r2, iR))

    def forces_at(self, fp: "ForceParts", d) -> list[float]:
        """[τ (7); λ (8); n (6)] (21 floats) at τ∥ + Δ from the force parts, Δ (6,) [N m] a
        wheel-torque change in ker Br2 (τ7 wheel order [FR CL CR RL RR FL]): ∂λ_long/∂τ = 1/Rw,
        the lateral rows gF, gC, and n = n0 − Ψ⁻¹[:, 1] (r1·Δ) − Ψ⁻¹[:, 2] (r2·Δ) (5.15)
        (= n0 to rounding: ∂n/∂τa = 0 on this rover). What :meth:`assemble`'s D gives for
        D Wᵀ Δ (tests/test_distribution_fast.py)."""
        iR = fp.iR
        t, lam0 = fp.tau, fp.lam0
        gF, gC, r1, r2 = fp.gF, fp.gC, fp.r1, fp.r2
        d0, d1, d2, d3, d4, d5 = d
        m1 = r1[0] * d0 + r1[1] * d1 + r1[2] * d2 + r1[3] * d3 + r1[4] * d4 + r1[5] * d5
        m2 = r2[0] * d0 + r2[1] * d1 + r2[2] * d2 + r2[3] * d3 + r2[4] * d4 + r2[5] * d5
        return [t[0] + d0, t[1] + d1, t[2] + d2, t[3] + d3, t[4] + d4, t[5] + d5, t[6],
                lam0[0] + (gF[0] * d0 + gF[1] * d1 + gF[2] * d2 + gF[3] * d3 + gF[4] * d4 + gF[5] * d5),
                lam0[1] + (gC[0] * d0 + gC[1] * d1 + gC[2] * d2 + gC[3] * d3 + gC[4] * d4 + gC[5] * d5),
                lam0[2] + d5 * iR, lam0[3] + d0 * iR, lam0[4] + d1 * iR, lam0[5] + d2 * iR,  # FL FR CL CR
                lam0[6] + d3 * iR, lam0[7] + d4 * iR,  # RL RR
                *[n - (a * m1 + b * m2) for n, a, b in zip(fp.n0, self._P1, self._P2)]]

    def assemble(self, fp: "ForceParts"):
        """(z0 (21,), h (3,), K (3, 8), D (21, 5)) of :meth:`stacked_forces` from the parts."""
        z0 = np.fromiter([*fp.tau, *fp.lam0, *fp.n0], float, 21)
        vv = np.array(fp.v)
        D = np.zeros((21, 5))  # [W; Dl; Dn], W's row 6 (the steering torque) stays 0
        W6 = D[:6]
        np.subtract(self._I6c, (2.0 / float(vv @ vv)) * (vv[:, None] * vv[1:]), out=W6)  # (I − 2 v vᵀ/vᵀv)[:, 1:]
        # ∂λ/∂τa and ∂n/∂τa as G (14x6) @ W6
        G = self._G0.copy()
        G[:2] = (fp.gF, fp.gC)
        G[8:] = self._nPi12 @ np.array((fp.r1, fp.r2))
        np.matmul(G, W6, out=D[7:])
        return z0, np.array(fp.h), np.array(fp.K), D
