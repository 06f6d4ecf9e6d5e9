"""The 7-coordinate tracking model Q1 (thesis §3.2, §3.4, (3.41)-(3.45)).

All holonomic constraints are integrated (Ackermann (3.34) and the wheel-angle relations
(3.41)), leaving

* ``q = [xb yb ψs ψ1 ψ2 ψp δp]`` (7,) on Q1 (indices ``Q_*`` below),
* five nonholonomic constraints ``A(q) q̇ = 0`` with ``A = E Â(ιQ(q)) J`` (3.4), (3.44),
* quasi-velocities ``η = [ψ̇p, δ̇p]`` (2,) with ``q̇ = N(q) η`` (3.45).

The reduced dynamics (3.8) are ``Mr η̇ + Cr η = Br τ`` (planar: gr = 0). They are gathered
by :func:`q1_dynamics` in a frozen :class:`Q1Dynamics`.

The yaw of Q1 is ``θ = Rw/(2c) (ψ2 − ψ1)`` (3.41). :func:`q1_state_from_measurement`
builds q so that this holds with the *measured* yaw by default (see its docstring).

Pure functions of (parameters, state); arrays are returned new.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rovertrac.measurement import Measurement
from rovertrac.model.full import ackermann, ackermann_terms, constraint_matrix, input_matrix
from rovertrac.model.kinematics import drive_column, drive_speed, fr_spin_ratio, spins_at_yaw, yaw_of_spins
from rovertrac.model.reduction import Coordinates, ReducedModel, reduced_terms
from rovertrac.params import RoverParams

__all__ = [
    "NQ",
    "Q_X", "Q_Y", "Q_PSI_S", "Q_PSI_1", "Q_PSI_2", "Q_PSI_P", "Q_DELTA_P", "Q_NAMES",
    "E_MATRIX",
    "theta_of",
    "q1_velocity",
    "inclusion",
    "inclusion_jacobian",
    "inclusion_jacobian_rows",
    "inclusion_jacobian_dot",
    "constraint_matrix_hat_dot",
    "constraint_matrix_q1",
    "constraint_matrix_q1_dot",
    "null_basis",
    "null_basis_rows",
    "null_basis_dot",
    "null_basis_hat",
    "null_basis_hat_dot",
    "Q1_COORDINATES",
    "Q1Dynamics",
    "q1_dynamics",
    "q1_state_from_measurement",
]

NQ = 7
Q_X, Q_Y, Q_PSI_S, Q_PSI_1, Q_PSI_2, Q_PSI_P, Q_DELTA_P = range(NQ)
Q_NAMES = ("xb", "yb", "psi_s", "psi_1", "psi_2", "psi_p", "delta_p")  # q in this order (ψs = FR wheel spin)

# (3.44): E = [O5x1 I5x5 O5x3] keeps rows 2..6 of Â (lateral FL, lateral centre, long FL FR CL).
E_MATRIX = np.hstack([np.zeros((5, 1)), np.eye(5), np.zeros((5, 3))])
E_MATRIX.setflags(write=False)


def theta_of(p: RoverParams, q: np.ndarray) -> float:
    """Yaw θ [rad] on Q1: ``Rw/(2c) (ψ2 − ψ1)`` (3.41)."""
    g = p.geometry
    return yaw_of_spins(g.Rw / (2.0 * g.c), q[Q_PSI_1], q[Q_PSI_2])


def inclusion(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """ιQ(q) (3.42): q̂ (11,) from q (7,)."""
    q = np.asarray(q, dtype=float)
    fa, _, _ = ackermann(p, q[Q_DELTA_P])
    return np.array([q[0], q[1], theta_of(p, q), q[2], fa, q[3], q[4], q[3], q[4], q[5], q[6]])  # (3.42)


_J_ONES = ((0, 0), (1, 1), (3, 2), (5, 3), (6, 4), (7, 3), (8, 4), (9, 5), (10, 6))  # the unit entries of J (3.43)


def inclusion_jacobian(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """J = ∂ιQ/∂q (11x7) (3.43)."""
    g = p.geometry
    _, dfa, _ = ackermann(p, float(q[Q_DELTA_P]))
    J = np.zeros((11, NQ))
    for r, col in _J_ONES:
        J[r, col] = 1.0  # (3.43)
    J[2, 3] = -g.Rw / (2.0 * g.c)  # J3,4 (3.43)
    J[2, 4] = g.Rw / (2.0 * g.c)  # J3,5 = -J3,4 (3.43)
    J[4, 6] = dfa  # J5,7 = dfA/dδp (3.43)
    return J


def inclusion_jacobian_rows(p: RoverParams, q_rows: np.ndarray) -> np.ndarray:
    """J (3.43) of each row of ``q_rows`` (n, 7), stacked (n, 11, 7): the same values as
    :func:`inclusion_jacobian` row by row, bit for bit (fA' from the same scalar
    :func:`ackermann_terms`, :func:`_ackermann_columns`)."""
    g = p.geometry
    J = np.zeros((len(q_rows), 11, NQ))
    for r, col in _J_ONES:
        J[:, r, col] = 1.0  # (3.43)
    J[:, 2, 3] = -g.Rw / (2.0 * g.c)  # J3,4 (3.43)
    J[:, 2, 4] = g.Rw / (2.0 * g.c)  # J3,5 = -J3,4 (3.43)
    J[:, 4, 6] = _ackermann_columns(p, np.asarray(q_rows, float)[:, Q_DELTA_P])[3]  # J5,7 = dfA/dδp
    return J


def _ackermann_columns(p: RoverParams, dp: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sin δp, cos δp, fA, fA') of each δp of the 1-D ``dp`` (3.34): ``math``'s sin and cos and the
    scalar :func:`ackermann_terms`, as the one-row paths compute them (numpy's own sin and cos may
    differ from libm's in the last bit)."""
    k = 2.0 * p.geometry.c / p.geometry.L
    sp, cp = _sin_cos(dp)
    fa_dfa = np.array([ackermann_terms(k, s, c)[:2] for s, c in zip(sp.tolist(), cp.tolist())], float).reshape(-1, 2)
    return sp, cp, fa_dfa[:, 0], fa_dfa[:, 1]


def _sin_cos(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``math.sin`` and ``math.cos`` of each element of the 1-D ``x`` (those of the one-row paths)."""
    xs = x.tolist()
    return np.array([math.sin(v) for v in xs], float), np.array([math.cos(v) for v in xs], float)


def inclusion_jacobian_dot(p: RoverParams, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """J̇ = Σ_j ∂J/∂q_j q̇_j (3.5), 11x7. Only J5,7 = fA'(δp) varies."""
    _, _, d2fa = ackermann(p, float(q[Q_DELTA_P]))
    Jd = np.zeros((11, NQ))
    Jd[4, 6] = d2fa * float(q_dot[Q_DELTA_P])
    return Jd


def constraint_matrix_hat_dot(p: RoverParams, qhat: np.ndarray, qhat_dot: np.ndarray) -> np.ndarray:
    """d/dt Â(q̂) along q̂̇ (9x11), the time derivative of (3.33)."""
    g = p.geometry
    L, c = g.L, g.c
    th, ds, dp = qhat[2], qhat[4], qhat[10]
    thd, dsd, dpd = qhat_dot[2], qhat_dot[4], qhat_dot[10]
    _, _, d2fa = ackermann(p, dp)
    Ad = np.zeros((9, 11))
    Ad[0, 10] = -d2fa * dpd
    a, ad = dp + th, dpd + thd
    Ad[1, :3] = (-math.cos(a) * ad, -math.sin(a) * ad, (-L * math.sin(dp) + c * math.cos(dp)) * dpd)
    Ad[2, :2] = (-math.cos(th) * thd, -math.sin(th) * thd)
    Ad[3, :3] = (-math.sin(a) * ad, math.cos(a) * ad, (L * math.cos(dp) + c * math.sin(dp)) * dpd)
    b, bd = ds + th, dsd + thd
    Ad[4, :3] = (-math.sin(b) * bd, math.cos(b) * bd, (L * math.cos(ds) - c * math.sin(ds)) * dsd)
    for row in range(5, 9):
        Ad[row, :2] = (-math.sin(th) * thd, math.cos(th) * thd)
    return Ad


def constraint_matrix_q1(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """A(q) = E Â(ιQ(q)) J(q) (5x7) (3.4), (3.44)."""
    return E_MATRIX @ constraint_matrix(p, inclusion(p, q)) @ inclusion_jacobian(p, q)  # (3.4)


def constraint_matrix_q1_dot(p: RoverParams, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """Ȧ = E (d/dt Â · J + Â J̇) (5x7) along q̇."""
    J = inclusion_jacobian(p, q)
    qh, qhd = inclusion(p, q), J @ np.asarray(q_dot, float)
    return E_MATRIX @ (constraint_matrix_hat_dot(p, qh, qhd) @ J
                       + constraint_matrix(p, qh) @ inclusion_jacobian_dot(p, q, q_dot))


def null_basis(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """N(q) (7x2) (3.45): q̇ = N η, η = [ψ̇p, δ̇p]; θ from (3.41)."""
    (vx, vy, n41, c1, c2), _ = drive_column(p, theta_of(p, q), float(q[Q_DELTA_P]))
    N = np.zeros((NQ, 2))
    N[0:5, 0] = (vx, vy, n41, c1, c2)  # (3.45): ẋb, ẏb, ψ̇s, ψ̇1, ψ̇2 per ψ̇p
    N[5, 0] = 1.0
    N[6, 1] = 1.0
    return N


def null_basis_rows(p: RoverParams, q_rows: np.ndarray) -> np.ndarray:
    """N (3.45) of each row of ``q_rows`` (n, 7), stacked (n, 7, 2): the same values as
    :func:`null_basis` row by row, bit for bit (tests/test_model_tracking.py): the column of
    :func:`drive_column` from the same helpers, on whole columns (:func:`drive_speed`,
    :func:`fr_spin_ratio` and :func:`yaw_of_spins` are arithmetic only; the sines and fA as
    :func:`_ackermann_columns` gives them)."""
    q_rows = np.asarray(q_rows, float)
    g = p.geometry
    L, c = g.L, g.c
    k = 2.0 * c / L
    sp, cp, ds, dfa = _ackermann_columns(p, q_rows[:, Q_DELTA_P])
    th = yaw_of_spins(g.Rw / (2.0 * c), q_rows[:, Q_PSI_1], q_rows[:, Q_PSI_2])  # θ (3.41), as theta_of
    a = drive_speed(g.Rw / L, L, c, sp, cp)[0]  # (3.36)
    ss, cs = _sin_cos(ds)
    st, ct = _sin_cos(th)
    N = np.zeros((len(q_rows), NQ, 2))
    N[:, 0, 0] = a * ct  # (3.45): ẋb, ẏb, ψ̇s, ψ̇1, ψ̇2 per ψ̇p
    N[:, 1, 0] = a * st
    N[:, 2, 0] = fr_spin_ratio(k, sp, cp, ss, cs, dfa)[0]  # N̂4,1 (3.36)
    N[:, 3, 0] = cp
    N[:, 4, 0] = k * sp + cp  # 2c/L sin δp + cos δp, as drive_column
    N[:, 5, 0] = 1.0
    N[:, 6, 1] = 1.0
    return N


def q1_velocity(p: RoverParams, q, eta: np.ndarray) -> tuple[float, ...]:
    """q̇ = N(q) η (3.45) as seven floats, η = [ψ̇p, δ̇p]: the product with :func:`null_basis`
    without forming N (``q`` any sequence of the 7 coordinates)."""
    e0, e1 = eta.tolist()
    (vx, vy, n41, c1, c2), _ = drive_column(p, theta_of(p, q), q[Q_DELTA_P])
    return vx * e0, vy * e0, n41 * e0, c1 * e0, c2 * e0, e0, e1  # (3.45)


def null_basis_dot(p: RoverParams, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """Ṅ = Σ_j ∂N/∂q_j q̇_j (3.7), 7x2. N depends on θ (through ψ1, ψ2) and δp."""
    g = p.geometry
    thd = g.Rw / (2.0 * g.c) * (q_dot[Q_PSI_2] - q_dot[Q_PSI_1])  # (3.41)
    _, rates = drive_column(p, theta_of(p, q), float(q[Q_DELTA_P]), float(thd), float(q_dot[Q_DELTA_P]))
    Nd = np.zeros((NQ, 2))
    Nd[0:5, 0] = rates
    return Nd


def null_basis_hat(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """N̂ = J N (11x2): a basis of ker Â(ιQ(q)) (equals (3.36) on Q1)."""
    return inclusion_jacobian(p, q) @ null_basis(p, q)


def null_basis_hat_dot(p: RoverParams, q: np.ndarray, q_dot: np.ndarray) -> np.ndarray:
    """d/dt (J N) = J̇ N + J Ṅ (11x2)."""
    return (inclusion_jacobian_dot(p, q, q_dot) @ null_basis(p, q)
            + inclusion_jacobian(p, q) @ null_basis_dot(p, q, q_dot))


@dataclass(frozen=True)
class Q1Dynamics(ReducedModel):
    """Every term of the reduced model (3.6)-(3.8) of Q1 at one state (read-only arrays).

    The fields of :class:`~rovertrac.model.reduction.ReducedModel` with n = 7 coordinates:
    J, J_dot (11, 7) (3.43); A (5, 7) (3.4), (3.44); N, N_dot (7, 2) (3.45), (3.7);
    B (7, s), Br (2, s), s = ``n_inputs`` (8: (3.35), 7: Remark 5.8).
    """

    n_inputs: int


def q1_dynamics(p: RoverParams, q: np.ndarray, eta: np.ndarray, n_inputs: int = 7) -> Q1Dynamics:
    """The reduced model (3.8) of Q1 at (q, η), by the matrix definitions of §3.2.

    Parameters
    ----------
    p : parameters; q : (7,) coordinates; eta : (2,) [ψ̇p, δ̇p] [rad/s];
    n_inputs : 8 (Ch. 4, both steering torques, (3.35)) or 7 (Remark 5.8).
    """
    return Q1Dynamics(n_inputs=int(n_inputs), **reduced_terms(p, Q1_COORDINATES, q, eta, input_matrix(n_inputs)))


# Q1 for the restriction: E of (3.44) keeps rows 1..5 of Â.
Q1_COORDINATES = Coordinates(NQ, inclusion, inclusion_jacobian, inclusion_jacobian_dot, null_basis, null_basis_dot,
                             slice(1, 6))


def q1_state_from_measurement(p: RoverParams, meas: Measurement, theta_source: str = "yaw") -> tuple[np.ndarray, np.ndarray]:
    """(q (7,), η (2,)) of Q1 from a :class:`~rovertrac.measurement.Measurement`.

    ``η = [ψ̇p, δ̇p]`` are the measured port-front wheel and steering rates (§3.4).

    θ is not a coordinate of Q1; it follows from (3.41), ``θ = Rw/(2c)(ψ2 − ψ1)``.

    * ``theta_source="yaw"`` (default): ψ1, ψ2 are shifted symmetrically, keeping their
      measured mean (ψ1 + ψ2 is unobservable, Prop. 3.6, and enters no control term), so
      that (3.41) gives exactly the measured yaw. Without slip this equals the wheel-angle
      value (tests/test_model_tracking.py::test_measurement_theta_sources_agree_without_slip);
      with slip, wheel odometry drifts while the body yaw stays correct, and the output y
      (3.46) is about the real body.
    * ``theta_source="wheels"``: the thesis' Q1 as printed: q from the measured wheel
      angles, θ from (3.41).
    """
    w = meas.wheel_angle  # FL FR CL CR RL RR
    psi1, psi2 = float(w[2]), float(w[3])
    if theta_source == "yaw":
        g = p.geometry
        psi1, psi2 = spins_at_yaw(g.c / g.Rw, psi1, psi2, meas.yaw)  # (3.41)
    elif theta_source != "wheels":
        raise ValueError(f"theta_source must be 'yaw' or 'wheels', got {theta_source!r}")
    q = np.array([meas.base_xy[0], meas.base_xy[1], w[1], psi1, psi2, w[0], meas.steer_angle[0]])
    eta = np.array([meas.wheel_rate[0], meas.steer_rate[0]])
    return q, eta
