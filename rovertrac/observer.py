"""Disturbance observer of Ch. 6 (thesis (6.2)-(6.12), §6.3).

The output error obeys ë = v + d (6.2). An auxiliary, unperturbed double integrator driven
by ho (6.3) runs beside the loop; ho = Ko (ė − ė2) (6.4) makes ë2 follow ë, so
d̂ = ho − v (6.5) estimates d with the lag 1/Ko (the neglected term Ko⁻¹ ḣo of (6.7)).

The lumped d (2,) is lifted to the magnitude ϖ of one disturbance force of known direction
(Assumption 6.2; here the rear-axle lateral force of (4.45)) by the pseudo-inverse of
Pd = F Mr⁻¹ Nᵀ Jᵀ Ĵdᵀ (6.9)-(6.10), with the singular-value guard of Remark 6.2: when the
only singular value ‖Pd‖ is below a tolerance (on a straight line Pd → 0: the front and
centre lateral constraints absorb a rear lateral force and the output cannot see it),
ϖ̂ = 0.

Observer state is immutable: :class:`ObserverState` in, new state out.

Gain: the thesis uses Ko = 10 I (§6.3, "The observer gain in (6.4) is also defined as
Ko = 10 I2x2"); ``params.control.Ko`` defaults to it. With forward-Euler integration the
discrete observer is stable for Ko·dt < 2 and its error decays as (1 − Ko dt)^k: 5% after
3/Ko = 0.3 s, well inside the thesis' slowly varying disturbances; a larger Ko shortens the
lag but passes more measurement noise of ė into d̂ (d̂ ≈ ë filtered at Ko rad/s).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

__all__ = ["ObserverState", "observer_initial_state", "observer_step", "observer_step_filtered",
           "observer_step_filtered_scalar", "disturbance_gain", "disturbance_magnitude"]


class ObserverState(NamedTuple):
    """Immutable observer state (plain floats, nothing to alias).

    e2_dot : (ė2_x, ė2_y) of the auxiliary double integrator (6.3) [m/s];
    started : False until the first sample; u_filt : the input after the same lag as ho
    (only :func:`observer_step_filtered`) [m/s²].
    """

    e2_dot: tuple = (0.0, 0.0)
    started: bool = False
    u_filt: tuple = (0.0, 0.0)


def observer_initial_state() -> ObserverState:
    """Not yet started: the first :func:`observer_step` sets ė2 so that d̂ = 0 (d(0) = 0 assumed)."""
    return ObserverState((0.0, 0.0), False, (0.0, 0.0))


def observer_step(state: ObserverState, e_dot: np.ndarray, v: np.ndarray, Ko: float | np.ndarray,
                  dt: float) -> tuple[np.ndarray, np.ndarray, ObserverState]:
    """One sample of (6.3)-(6.5).

    Parameters
    ----------
    state : current observer state.
    e_dot : (2,) [m/s] output error rate ė (or the output rate ẏ, with ``v`` the full input u).
    v : (2,) [m/s²] the applied output-space input of (6.2).
    Ko : scalar or (2,) [1/s] diagonal observer gain (6.4).
    dt : [s] sample time (forward Euler of (6.3)).

    Returns
    -------
    (d_hat (2,) [m/s²], ho (2,) [m/s²], new state)
    """
    e0, e1 = float(e_dot[0]), float(e_dot[1])
    v0, v1 = float(v[0]), float(v[1])
    k0, k1 = (float(Ko), float(Ko)) if np.ndim(Ko) == 0 else (float(Ko[0]), float(Ko[1]))
    if state.started:
        z0, z1 = state.e2_dot
    else:  # start with ho = v, i.e. d̂ = 0
        z0, z1 = e0 - v0 / k0, e1 - v1 / k1
    h0, h1 = k0 * (e0 - z0), k1 * (e1 - z1)  # (6.4)
    d_hat = np.array([h0 - v0, h1 - v1])  # (6.5)
    return d_hat, np.array([h0, h1]), ObserverState((z0 + dt * h0, z1 + dt * h1), True, state.u_filt)  # (6.3): ë2 = ho


def observer_step_filtered(state: ObserverState, y_dot, u, Ko: float, dt: float) -> tuple[np.ndarray, ObserverState]:
    """The observer of Fig. 6.1 on the output itself, with the input lagged like ho.

    Works on (ė, v) of (6.2) or on the output (ẏ, u) (ÿ = u + d, the same d).
    ho = Ko (ẋ − ẋ2), ẍ2 = ho (6.3)-(6.4) make ho the first-order lag (bandwidth Ko) of ẍ;
    subtracting the *same* lag of the input gives d̂ = lag(d) exactly. Departure from (6.5)
    (d̂ = ho − v): its neglected Ko⁻¹ ḣo (proof of Prop. 6.2) is ≈ v̇/Ko for ë, and ≈ ÿ̇/Ko on
    the output (ÿ rotates with the heading in a turn)
    (tests/test_observer.py::test_output_form_needs_the_lagged_input,
    ::test_thesis_form_lags_a_changing_input). Discretely, with ẋ_{k+1} = ẋ_k + dt·input_k
    (a zero-order hold), ho and the lagged input obey the same recursion, so d̂ = 0 exactly
    on the nominal model.

    Parameters: y_dot (2,) [m/s] ė or ẏ; u (2,) [m/s²] v or u; Ko [1/s]; dt [s].
    Returns (d̂ (2,) [m/s²], new state).
    """
    d0, d1, new = observer_step_filtered_scalar(state, float(y_dot[0]), float(y_dot[1]), float(u[0]), float(u[1]),
                                                float(Ko), dt)
    return np.array([d0, d1]), new


def observer_step_filtered_scalar(state: ObserverState, y0: float, y1: float, u0: float, u1: float, Ko: float,
                                  dt: float) -> tuple[float, float, ObserverState]:
    """:func:`observer_step_filtered` on plain floats (the control loop's hot path):
    (d̂x, d̂y [m/s²], new state) from ẏ (or ė) = (y0, y1) [m/s] and u (or v) = (u0, u1) [m/s²]."""
    if state.started:
        (z0, z1), (f0, f1) = state.e2_dot, state.u_filt
    else:  # start at d̂ = 0
        z0, z1, f0, f1 = y0 - u0 / Ko, y1 - u1 / Ko, u0, u1
    h0, h1 = Ko * (y0 - z0), Ko * (y1 - z1)  # (6.4)
    a = dt * Ko
    new = ObserverState((z0 + dt * h0, z1 + dt * h1), True, (f0 + a * (u0 - f0), f1 + a * (u1 - f1)))  # (6.3), input lag
    return h0 - f0, h1 - f1, new


def disturbance_gain(F: np.ndarray, Mr: np.ndarray, N: np.ndarray, jd_q: np.ndarray) -> np.ndarray:
    """Pd (2,) [m/s² per N] of (6.9): Pd = F Mr⁻¹ Nᵀ Jd, ``jd_q`` = Jᵀ Ĵdᵀ (10,) on Q2.

    On Q1 the thesis writes Nᵀ Jᵀ Jdᵀ with Q1's N, J; on Q2 the product (J N)ᵀ Ĵdᵀ is the
    same (J1 N1 = N2, Prop. 6.1's proof), and Mr is the same reduced mass matrix.
    """
    return F @ np.linalg.solve(Mr, N.T @ jd_q)  # (6.9)


def disturbance_magnitude(Pd: np.ndarray, d_hat: np.ndarray, sv_tol: float) -> tuple[float, bool]:
    """ϖ̂ = Pdᵀ (Pd Pdᵀ)⁺ d̂ (6.10) with the SVD guard (Remark 6.2).

    Pd is 2x1, its one singular value is ‖Pd‖; below ``sv_tol`` it is dropped and ϖ̂ = 0.
    Returns (ϖ̂ [N], whether the guard was active).
    """
    p0, p1 = float(Pd[0]), float(Pd[1])
    s = math.sqrt(p0 * p0 + p1 * p1)  # ‖Pd‖, written out as in the C core (rovertrac/_ccontrol.c)
    if not (s > sv_tol):
        return 0.0, True
    return (p0 * float(d_hat[0]) + p1 * float(d_hat[1])) / (s * s), False  # (6.10)
