"""The 10-coordinate traction model Q2 (thesis §5.4, (5.61)-(5.63)).

Only the non-tractive holonomic constraint (Ackermann, row 1 of Â (3.33)) is integrated, so
every tractive constraint force stays visible:

* ``q = [xb yb θ ψs ψ1 ψ2 ψ3 ψ4 ψp δp]`` (10,) on Q2 (indices ``Q2_*`` below),
* eight tractive constraints ``A(q) q̇ = 0`` with ``A = E Â(ιQ(q)) J``, ``E = [O8x1 I8]``
  (3.4), rows = [lateral FL, lateral centre, longitudinal FL FR CL CR RL RR],
* quasi-velocities ``η = [ψ̇p, δ̇p]`` (2,) with ``q̇ = N(q) η`` (5.63).

The multipliers λ (8,) of this model are the ground forces [N] on the wheels along the
constraint directions: λ[0] the lateral force of the front axle (wheel-FL lateral axis),
λ[1] that of the centre axle, λ[2:] the longitudinal force of each wheel, FL FR CL CR RL RR.
Since Â₁ J = 0 (the Ackermann row annihilates J), λ equals the last 8 multipliers λ̂[1:] of
the 11-coordinate model (3.2).

Inputs are the 7 torques of Remark 5.8, ``τ7 = [τs τ1 τ2 τ3 τ4 τp τδp]``
(:func:`rovertrac.model.full.input_matrix`).

Pure functions of (parameters, state); arrays are returned new.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rovertrac.measurement import Measurement
from rovertrac.model.full import ackermann, constraint_matrix, input_matrix
from rovertrac.model.kinematics import drive_column
from rovertrac.model.reduction import Coordinates, ReducedModel, readonly, reduced_terms
from rovertrac.params import RoverParams

__all__ = [
    "NQ2",
    "Q2_X", "Q2_Y", "Q2_TH", "Q2_PSI_S", "Q2_PSI_1", "Q2_PSI_2", "Q2_PSI_3", "Q2_PSI_4", "Q2_PSI_P", "Q2_DELTA_P",
    "E2_MATRIX",
    "inclusion",
    "inclusion_jacobian",
    "inclusion_jacobian_dot",
    "constraint_matrix_q2",
    "constraint_dot_times_qdot",
    "null_basis",
    "null_basis_dot",
    "Q2_COORDINATES",
    "Q2Dynamics",
    "q2_dynamics",
    "q2_state_from_measurement",
]

NQ2 = 10
Q2_X, Q2_Y, Q2_TH, Q2_PSI_S, Q2_PSI_1, Q2_PSI_2, Q2_PSI_3, Q2_PSI_4, Q2_PSI_P, Q2_DELTA_P = range(NQ2)

# E = [O8x1 I8x8] (§5.4): drop the Ackermann row of Â.
E2_MATRIX = np.hstack([np.zeros((8, 1)), np.eye(8)])
E2_MATRIX.setflags(write=False)

# q̂ index of each Q2 coordinate (J is the identity on these, (5.62)).
_QHAT_OF_Q2 = np.array([0, 1, 2, 3, 5, 6, 7, 8, 9, 10])


def inclusion(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """ιQ(q) (5.61): q̂ (11,) from q (10,), δs = fA(δp)."""
    q = np.asarray(q, dtype=float)
    fa, _, _ = ackermann(p, float(q[Q2_DELTA_P]))
    qh = np.empty(11)
    qh[_QHAT_OF_Q2] = q  # (5.61)
    qh[4] = fa
    return qh


def inclusion_jacobian(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """J = ∂ιQ/∂q (11x10) (5.62)."""
    _, dfa, _ = ackermann(p, float(q[Q2_DELTA_P]))
    J = np.zeros((11, NQ2))
    J[_QHAT_OF_Q2, np.arange(NQ2)] = 1.0  # (5.62)
    J[4, Q2_DELTA_P] = dfa  # J5,10 = dfA/dδp (5.62)
    return J


def inclusion_jacobian_dot(p: RoverParams, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """J̇ = Σ_j ∂J/∂q_j q̇_j (3.5), 11x10: only J5,10 = fA'(δp) varies."""
    _, _, d2fa = ackermann(p, float(q[Q2_DELTA_P]))
    Jd = np.zeros((11, NQ2))
    Jd[4, Q2_DELTA_P] = d2fa * float(q_dot[Q2_DELTA_P])
    return Jd


def constraint_matrix_q2(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """A(q) = E Â(ιQ(q)) J(q) (8x10) (3.4) with E = [O8x1 I8]."""
    return constraint_matrix(p, inclusion(p, q))[1:] @ inclusion_jacobian(p, q)  # (3.4)


def constraint_dot_times_qdot(p: RoverParams, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """Ȧ q̇ (8,) of (5.12)-(5.13), Ȧ = Σ_j ∂A/∂q_j q̇_j.

    Ȧ = E (dÂ/dt J + Â J̇); the second term vanishes because only the Ackermann row of Â
    has a δs column, and E drops it. Written out row by row from (3.33).
    """
    g = p.geometry
    L, c = g.L, g.c
    th, dp = float(q[Q2_TH]), float(q[Q2_DELTA_P])
    xd, yd, thd, dpd = float(q_dot[0]), float(q_dot[1]), float(q_dot[2]), float(q_dot[Q2_DELTA_P])
    ds, dfa, _ = ackermann(p, dp)
    dsd = dfa * dpd
    a, ad = dp + th, dpd + thd
    b, bd = ds + th, dsd + thd
    sa, ca, sb, cb, st, ct = math.sin(a), math.cos(a), math.sin(b), math.cos(b), math.sin(th), math.cos(th)
    out = np.empty(8)
    out[0] = (-ca * xd - sa * yd) * ad + (-L * math.sin(dp) + c * math.cos(dp)) * dpd * thd  # lateral FL
    out[1] = (-ct * xd - st * yd) * thd  # lateral centre
    out[2] = (-sa * xd + ca * yd) * ad + (L * math.cos(dp) + c * math.sin(dp)) * dpd * thd  # long FL
    out[3] = (-sb * xd + cb * yd) * bd + (L * math.cos(ds) - c * math.sin(ds)) * dsd * thd  # long FR
    out[4:] = (-st * xd + ct * yd) * thd  # long CL CR RL RR
    return out


def null_basis(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """N(q) (10x2) (5.63): q̇ = N η, η = [ψ̇p, δ̇p]."""
    g = p.geometry
    dp = float(q[Q2_DELTA_P])
    (vx, vy, n41, c1, c2), _ = drive_column(p, float(q[Q2_TH]), dp)
    N = np.zeros((NQ2, 2))
    N[0, 0], N[1, 0] = vx, vy  # (5.63)
    N[2, 0] = g.Rw / g.L * math.sin(dp)  # θ̇ per ψ̇p
    N[3, 0] = n41
    N[4, 0] = N[6, 0] = c1
    N[5, 0] = N[7, 0] = c2
    N[8, 0] = 1.0
    N[9, 1] = 1.0
    return N


def null_basis_dot(p: RoverParams, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """Ṅ = Σ_j ∂N/∂q_j q̇_j (3.7), 10x2. N depends on θ and δp."""
    g = p.geometry
    dp, dpd = float(q[Q2_DELTA_P]), float(q_dot[Q2_DELTA_P])
    (_, (dvx, dvy, dn41, dc1, dc2)) = drive_column(p, float(q[Q2_TH]), dp, float(q_dot[Q2_TH]), dpd)
    Nd = np.zeros((NQ2, 2))
    Nd[0, 0], Nd[1, 0] = dvx, dvy
    Nd[2, 0] = g.Rw / g.L * math.cos(dp) * dpd
    Nd[3, 0] = dn41
    Nd[4, 0] = Nd[6, 0] = dc1
    Nd[5, 0] = Nd[7, 0] = dc2
    return Nd


@dataclass(frozen=True)
class Q2Dynamics(ReducedModel):
    """Every term of the Q2 model (3.6)-(3.8) at one state (read-only arrays).

    The fields of :class:`~rovertrac.model.reduction.ReducedModel` with n = 10 coordinates:
    J, J_dot (11, 10) (5.62); A (8, 10), E = [O8x1 I8]; N, N_dot (10, 2) (5.63), (3.7);
    B (10, 7) (Remark 5.8), Br (2, 7); and A_dot_qdot : (8,) Ȧ q̇ (5.12).
    """

    A_dot_qdot: np.ndarray


def q2_dynamics(p: RoverParams, q: np.ndarray, eta: np.ndarray) -> Q2Dynamics:
    """The Q2 model (3.6), (3.8) at (q, η), by the matrix definitions of §3.2.

    Parameters
    ----------
    p : parameters; q : (10,) coordinates; eta : (2,) [ψ̇p, δ̇p] [rad/s].
    """
    terms = reduced_terms(p, Q2_COORDINATES, q, eta, input_matrix(7))
    return Q2Dynamics(A_dot_qdot=readonly(constraint_dot_times_qdot(p, terms["q"], terms["q_dot"])), **terms)


# Q2 for the restriction: E = [O8x1 I8] keeps rows 1..8 of Â.
Q2_COORDINATES = Coordinates(NQ2, inclusion, inclusion_jacobian, inclusion_jacobian_dot, null_basis, null_basis_dot,
                             slice(1, 9))


def q2_state_from_measurement(meas: Measurement) -> tuple[np.ndarray, np.ndarray]:
    """(q (10,), η (2,)) of Q2 from a :class:`~rovertrac.measurement.Measurement`.

    θ is the measured yaw (a coordinate of Q2); η = [ψ̇p, δ̇p] the measured port-front wheel
    and steering rates. The starboard steering angle is not used (δs = fA(δp), (5.61)).
    """
    w = meas.wheel_angle  # FL FR CL CR RL RR
    q = np.array([meas.base_xy[0], meas.base_xy[1], meas.yaw, w[1], w[2], w[3], w[4], w[5], w[0], meas.steer_angle[0]])
    eta = np.array([meas.wheel_rate[0], meas.steer_rate[0]])
    return q, eta
