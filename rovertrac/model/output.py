"""The look-ahead output of the tracking model (thesis (3.17)-(3.22), (3.46), (3.47)).

``y = h(q)`` (2,) [m] is the world position of a point ``l`` ahead of the port front wheel
centre along its rolling direction (3.46). On Q1, ``ẏ = F(q) η`` (3.21) with the square
decoupling matrix ``F`` (3.47), ``det F = l Rw``, and ``ÿ = F η̇ + w(q, η)`` (3.20), (3.22).

θ is taken from (3.41) (see :func:`rovertrac.model.tracking.theta_of`).
"""

from __future__ import annotations

import math

import numpy as np

from rovertrac.model.tracking import NQ, Q_DELTA_P, Q_PSI_1, Q_PSI_2, theta_of
from rovertrac.params import RoverParams

__all__ = ["look_ahead", "output_jacobian", "decoupling_matrix", "decoupling_matrix_dot", "drift_w"]


def look_ahead(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """y(q) (3.46), (2,) [m] world frame."""
    g = p.geometry
    th, dp = theta_of(p, q), float(q[Q_DELTA_P])
    return np.array([
        q[0] + g.L * math.cos(th) - g.c * math.sin(th) + g.l * math.cos(dp + th),  # (3.46)
        q[1] + g.L * math.sin(th) + g.c * math.cos(th) + g.l * math.sin(dp + th),
    ])


def output_jacobian(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """∂h/∂q (2x7) of (3.46), θ through (3.41)."""
    g = p.geometry
    th, dp = theta_of(p, q), float(q[Q_DELTA_P])
    a = th + dp
    dy_dth = np.array([-g.L * math.sin(th) - g.c * math.cos(th) - g.l * math.sin(a),
                       g.L * math.cos(th) - g.c * math.sin(th) + g.l * math.cos(a)])
    k = g.Rw / (2.0 * g.c)  # ∂θ/∂ψ2 = −∂θ/∂ψ1 (3.41)
    H = np.zeros((2, NQ))
    H[0, 0] = H[1, 1] = 1.0
    H[:, Q_PSI_1] = -k * dy_dth
    H[:, Q_PSI_2] = k * dy_dth
    H[:, Q_DELTA_P] = (-g.l * math.sin(a), g.l * math.cos(a))
    return H


def decoupling_matrix(p: RoverParams, q: np.ndarray) -> np.ndarray:
    """F (2x2) (3.47) = ∂h/∂q N (3.21); det F = l Rw."""
    g = p.geometry
    th, dp = theta_of(p, q), float(q[Q_DELTA_P])
    a, s = th + dp, math.sin(dp)
    r = g.Rw / g.L
    return np.array([
        [r * (g.L * math.cos(a) - g.l * math.sin(a) * s), -g.l * math.sin(a)],  # (3.47)
        [r * (g.L * math.sin(a) + g.l * math.cos(a) * s), g.l * math.cos(a)],
    ])


def decoupling_matrix_dot(p: RoverParams, q: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """Ḟ (2x2) along q̇ = N η: F depends on θ and δp only, θ̇ = (Rw/L) sin δp ψ̇p (3.45)."""
    g = p.geometry
    th, dp = theta_of(p, q), float(q[Q_DELTA_P])
    a, s, cd = th + dp, math.sin(dp), math.cos(dp)
    r = g.Rw / g.L
    dpd = float(eta[1])
    ad = r * s * float(eta[0]) + dpd  # θ̇ + δ̇p
    sa, ca = math.sin(a), math.cos(a)
    return np.array([
        [r * (-g.L * sa * ad - g.l * (ca * ad * s + sa * cd * dpd)), -g.l * ca * ad],
        [r * (g.L * ca * ad + g.l * (-sa * ad * s + ca * cd * dpd)), -g.l * sa * ad],
    ])


def drift_w(p: RoverParams, q: np.ndarray, eta: np.ndarray) -> np.ndarray:
    """w(q, η) (2,) [m/s²] of (3.20), so that ÿ = F η̇ + w (3.22); here w = Ḟ η."""
    return decoupling_matrix_dot(p, q, eta) @ np.asarray(eta, float)  # (3.20)

