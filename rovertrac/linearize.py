"""Input-output linearisation of the tracking model Q1 (thesis (3.12), (3.23), (5.8)).

The chain of one control step::

    u (2,) [m/s²]  ──(3.23)──▶  μ = F⁻¹ (u − w)        (2,) [rad/s²]  desired η̇
                   ──(3.12)──▶  u_f = Cr η + Mr μ      (2,) [N m]     required Br τ
                   ──(5.8)───▶  τ∥ = Brᵀ (Br Brᵀ)⁻¹ u_f (s,) [N m]    minimum-norm torque

with s = 8 (Ch. 4, (3.35)) or s = 7 (Remark 5.8). τ∥ is the particular solution of (5.8)
with τa = 0; a distribution adds W τa in ker Br.

Two implementations give the same numbers:

* :func:`linearize` builds the matrices of :mod:`rovertrac.model.tracking` (the reference);
* :class:`FastLinearizer` takes the 2x2 reduced quantities from the state kernel
  (:mod:`rovertrac.model.kinematics`) and solves with scalar math (the controller's path).
  tests/test_linearize.py compares the two.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rovertrac.model.kinematics import StateKernel, StateScalars
from rovertrac.model.output import decoupling_matrix, drift_w
from rovertrac.model.tracking import q1_dynamics
from rovertrac.params import RoverParams

__all__ = ["LinearizationTerms", "linearize", "right_pinv", "FastLinearizer"]


@dataclass(frozen=True)
class LinearizationTerms:
    """Intermediate terms of one linearisation (see module docstring).

    Attributes
    ----------
    mu : (2,) [rad/s²] (3.23); u_f : (2,) [N m] (3.12); tau_par : (s,) [N m] thesis order (5.8).
    F : (2, 2) (3.47); w : (2,) [m/s²] (3.20); Mr : (2, 2) [kg m²]; Cr_eta : (2,) [N m];
    Br : (2, s); Br_pinv : (s, 2) right pseudo-inverse of Br.
    """

    mu: np.ndarray
    u_f: np.ndarray
    tau_par: np.ndarray
    F: np.ndarray
    w: np.ndarray
    Mr: np.ndarray
    Cr_eta: np.ndarray
    Br: np.ndarray
    Br_pinv: np.ndarray


def right_pinv(Br: np.ndarray) -> np.ndarray:
    """Brᵀ (Br Brᵀ)⁻¹ (s x 2), the minimum-norm right inverse used in (5.8)."""
    Br = np.asarray(Br, float)
    return Br.T @ np.linalg.inv(Br @ Br.T)  # (5.8)


def linearize(p: RoverParams, q: np.ndarray, eta: np.ndarray, u: np.ndarray, n_inputs: int = 7) -> LinearizationTerms:
    """Reference chain u → μ → u_f → τ∥ at the Q1 state (q, η) (matrix implementation)."""
    d = q1_dynamics(p, q, eta, n_inputs)
    F = decoupling_matrix(p, q)
    w = drift_w(p, q, eta)
    mu = np.linalg.solve(F, np.asarray(u, float) - w)  # (3.23)
    u_f = d.Cr_eta + d.Mr @ mu  # (3.12)
    Bp = right_pinv(d.Br)
    tau = Bp @ u_f  # (5.8), τa = 0
    return LinearizationTerms(mu=mu, u_f=u_f, tau_par=tau, F=F, w=w, Mr=np.array(d.Mr), Cr_eta=np.array(d.Cr_eta),
                              Br=np.array(d.Br), Br_pinv=Bp)


class FastLinearizer:
    """The chain of :func:`linearize` on the state kernel (scalar math; same results to rounding).

    The state terms F, w (3.47), (3.20), Mr, Cr η (3.8) and the Br row entries come from
    :class:`rovertrac.model.kinematics.StateScalars`. Br Brᵀ is diagonal because the two rows
    of Br have disjoint supports (wheel spins; steering), so the pseudo-inverse (5.8) is a row
    scaling. Immutable; holds the kernel of its parameter set (``kernel``).
    """

    __slots__ = ("kernel", "_n")

    def __init__(self, p: RoverParams, n_inputs: int = 7) -> None:
        if n_inputs not in (7, 8):
            raise ValueError(f"n_inputs must be 7 or 8, got {n_inputs}")
        object.__setattr__(self, "kernel", StateKernel(p))
        object.__setattr__(self, "_n", int(n_inputs))

    def __setattr__(self, name, value):  # immutable
        raise AttributeError("FastLinearizer is immutable")

    @property
    def n_inputs(self) -> int:
        return self._n

    def __call__(self, th: float, dp: float, eta0: float, eta1: float, u0: float, u1: float):
        """Return (μ (2,), u_f (2,), τ∥ (s,), F, w, Mr, Cr_eta, Br) as numpy arrays.

        Parameters are scalars: θ [rad] (3.41), δp [rad], η = [ψ̇p, δ̇p] [rad/s], u [m/s²].
        """
        s = self.kernel(th, dp, eta0, eta1)
        mu0, mu1, uf0, uf1, tau = self.from_state(s, u0, u1)
        return (np.array([mu0, mu1]), np.array([uf0, uf1]), np.array(tau), s.F(), s.w(), s.Mr(), s.Cr_eta(),
                s.Br(self._n))

    def raw(self, th: float, dp: float, eta0: float, eta1: float, u0: float, u1: float) -> tuple:
        """(μ0, μ1, u_f0, u_f1, τ∥) as floats (τ∥ a list of s floats, thesis order) at the state."""
        return self.from_state(self.kernel(th, dp, eta0, eta1), u0, u1)

    def from_state(self, s: StateScalars, u0: float, u1: float) -> tuple:
        """u → μ (3.23) → u_f (3.12) → τ∥ (5.8) at the kernel's state ``s``: (μ0, μ1, u_f0, u_f1, τ∥)."""
        F00, F01, F10, F11 = s.F00, s.F01, s.F10, s.F11
        det = F00 * F11 - F01 * F10
        r0, r1 = u0 - s.w_x, u1 - s.w_y
        mu0 = (F11 * r0 - F01 * r1) / det  # μ = F⁻¹ (u − w) (3.23)
        mu1 = (-F10 * r0 + F00 * r1) / det
        uf0 = s.Cr0 + s.Mr00 * mu0 + s.Mr01 * mu1  # u_f = Cr η + Mr μ (3.12)
        uf1 = s.Cr1 + s.Mr01 * mu0 + s.Mr11 * mu1
        # τ∥ = Brᵀ (Br Brᵀ)⁻¹ u_f (5.8), Br Brᵀ = diag(g0, g1)
        n41, nl, nr, dfa = s.n41, s.n_left, s.n_right, s.dfa
        a0 = uf0 / (n41 * n41 + 2.0 * nl * nl + 2.0 * nr * nr + 1.0)
        if self._n == 8:  # τ8 = [τs τδs τ1 τ2 τ3 τ4 τp τδp] (3.35)
            a1 = uf1 / (dfa * dfa + 1.0)
            tau = [n41 * a0, dfa * a1, nl * a0, nr * a0, nl * a0, nr * a0, a0, a1]
        else:  # τ7 = [τs τ1 τ2 τ3 τ4 τp τδp] (Remark 5.8): the steering row of Br is e_δp
            tau = [n41 * a0, nl * a0, nr * a0, nl * a0, nr * a0, a0, uf1]
        return mu0, mu1, uf0, uf1, tau
