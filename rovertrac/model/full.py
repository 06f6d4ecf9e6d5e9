"""The 11-coordinate planar model of the rover (thesis §3.4, Appendix A).

Coordinates (3.32): ``q̂ = [xb yb θ ψs δs ψ1 ψ2 ψ3 ψ4 ψp δp]`` (indices in
:mod:`rovertrac.wheels`). ``xb, yb`` [m] locate the body origin (middle of the centre axle)
in the world, ``θ`` [rad] is the yaw, ``ψ`` [rad] are wheel spin angles and ``δ`` [rad] the
front steering angles, positive to port (counter-clockwise seen from above).

Everything here is a pure function of (parameters, state) returning new numpy arrays.
"""

from __future__ import annotations

import math

import numpy as np

from rovertrac.params import RoverParams

NQ_HAT = 11
N_CONSTRAINTS = 9


def ackermann_terms(k: float, sp: float, cp: float) -> tuple[float, float, float]:
    """(fA, fA', fA'') of the Ackermann map (3.34) at sin δp = ``sp``, cos δp = ``cp``, k = 2c/L.

    fA = atan2(sin δp, cos δp + k sin δp), equal to the printed
    atan(tan δp / (1 + 2c tan δp / L)) where that is defined and continuous beyond it;
    fA' = 1/D with D = 1 + k sin 2δp + k² sin² δp (= N̂5,2 of (3.36)); fA'' = −D'/D².
    """
    fa = math.atan2(sp, cp + k * sp)  # (3.34)
    D = 1.0 + k * (2.0 * sp * cp) + k * k * sp * sp
    dD = 2.0 * k * (cp * cp - sp * sp) + k * k * (2.0 * sp * cp)
    return fa, 1.0 / D, -dD / (D * D)


def ackermann(p: RoverParams, delta_p: float) -> tuple[float, float, float]:
    """Ackermann map δs = fA(δp) (3.34) and its first two derivatives (:func:`ackermann_terms`).

    Returns
    -------
    (fA, dfA/dδp, d²fA/dδp²)
    """
    return ackermann_terms(2.0 * p.geometry.c / p.geometry.L, math.sin(delta_p), math.cos(delta_p))


def _mass_terms(p: RoverParams) -> tuple[float, float, float, float]:
    g, m = p.geometry, p.inertia
    mt = m.mr + 6.0 * m.mw
    rx = 2.0 * m.mw * (g.L - g.L0) + m.mr * g.xcm  # first moment of mass along body x
    ry = m.mr * g.ycm  # first moment along body y
    # Appendix A, M̂3,3 with the lost parenthesis restored (thesis-errata item 1)
    m33 = 6.0 * (m.mw * g.c**2 + m.Jwz) + 2.0 * m.mw * (g.L**2 + g.L0**2) + m.mr * (g.xcm**2 + g.ycm**2) + m.Jr
    return mt, rx, ry, m33


def mass_matrix(p: RoverParams, theta: float) -> np.ndarray:
    """M̂(θ), 11x11 (Appendix A)."""
    mt, rx, ry, m33 = _mass_terms(p)
    s, c = math.sin(theta), math.cos(theta)
    M = np.zeros((NQ_HAT, NQ_HAT))
    M[0, 0] = M[1, 1] = mt
    M[0, 2] = M[2, 0] = -rx * s - ry * c  # (2(L0-L)mw - xcm mr) sinθ - ycm mr cosθ
    M[1, 2] = M[2, 1] = rx * c - ry * s  # 2mw(L-L0) cosθ + mr(xcm cosθ - ycm sinθ)
    M[2, 2] = m33
    Jwz, Jwy = p.inertia.Jwz, p.inertia.Jwy
    for j in (4, 10):  # δs, δp
        M[2, j] = M[j, 2] = Jwz
        M[j, j] = Jwz
    for j in (3, 5, 6, 7, 8, 9):  # ψs, ψ1..ψ4, ψp
        M[j, j] = Jwy
    return M


def mass_matrix_dtheta(p: RoverParams, theta: float) -> np.ndarray:
    """∂M̂/∂θ, 11x11."""
    _, rx, ry, _ = _mass_terms(p)
    s, c = math.sin(theta), math.cos(theta)
    dM = np.zeros((NQ_HAT, NQ_HAT))
    dM[0, 2] = dM[2, 0] = -rx * c + ry * s
    dM[1, 2] = dM[2, 1] = -rx * s - ry * c
    return dM


def coriolis_matrix(p: RoverParams, theta: float, qhat_dot: np.ndarray) -> np.ndarray:
    """Ĉ(θ, dq̂), 11x11, so that the Coriolis/centrifugal force is Ĉ dq̂ (Appendix A).

    Ĉ = (∂M̂/∂θ) θ̇ − [O₂ₓ₁₁; ½ dq̂ᵀ ∂M̂/∂θ; O₈ₓ₁₁]. The printed sign of the second term is
    "+"; Lagrange's equations give "−" (thesis-errata item 2). Settled by the energy test
    (zero torque conserves kinetic energy) in tests/test_model_full.py.
    """
    qd = np.asarray(qhat_dot, dtype=float)
    dM = mass_matrix_dtheta(p, theta)
    C = dM * qd[2]
    C[2, :] -= 0.5 * (qd @ dM)
    return C


def constraint_matrix(p: RoverParams, qhat: np.ndarray) -> np.ndarray:
    """Â(q̂), 9x11 (3.33). Rows: Ackermann; lateral FL; lateral centre; longitudinal FL FR CL CR RL RR."""
    g = p.geometry
    L, c, Rw = g.L, g.c, g.Rw  # L0 enters no row: the rear wheels have only longitudinal constraints, independent of their x
    th, ds, dp = qhat[2], qhat[4], qhat[10]
    _, dfa, _ = ackermann(p, dp)
    A = np.zeros((N_CONSTRAINTS, NQ_HAT))
    A[0, 4] = 1.0
    A[0, 10] = -dfa
    A[1, :3] = (-math.sin(dp + th), math.cos(dp + th), L * math.cos(dp) + c * math.sin(dp))
    A[2, :3] = (-math.sin(th), math.cos(th), 0.0)
    A[3, :3] = (math.cos(dp + th), math.sin(dp + th), L * math.sin(dp) - c * math.cos(dp))
    A[3, 9] = -Rw
    A[4, :3] = (math.cos(ds + th), math.sin(ds + th), L * math.sin(ds) + c * math.cos(ds))
    A[4, 3] = -Rw
    ct, st = math.cos(th), math.sin(th)
    for row, (y, col) in enumerate(((c, 5), (-c, 6), (c, 7), (-c, 8)), start=5):
        # body x velocity at lateral offset y: vx - θ̇ y
        A[row, :3] = (ct, st, -y)
        A[row, col] = -Rw
    return A


def input_matrix(n_inputs: int = 7) -> np.ndarray:
    """B̂ (11 x s). ``8``: (3.35), torques on q̂[3:]; ``7``: Remark 5.8, τ7 = [τs τ1 τ2 τ3 τ4 τp τδp]."""
    if n_inputs == 8:
        B = np.zeros((NQ_HAT, 8))
        B[3:, :] = np.eye(8)  # (3.35)
        return B
    if n_inputs == 7:
        from rovertrac.wheels import TAU7_QHAT

        B = np.zeros((NQ_HAT, 7))
        B[TAU7_QHAT, np.arange(7)] = 1.0
        return B
    raise ValueError(f"n_inputs must be 7 or 8, got {n_inputs}")


def kinetic_energy(p: RoverParams, qhat: np.ndarray, qhat_dot: np.ndarray) -> float:
    """½ dq̂ᵀ M̂ dq̂ [J]."""
    qd = np.asarray(qhat_dot, dtype=float)
    return 0.5 * float(qd @ mass_matrix(p, qhat[2]) @ qd)
