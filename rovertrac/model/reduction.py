"""Restriction of the 11-coordinate dynamics to a sub-manifold and to the constraint distribution (§3.2).

Given an inclusion map ι: Q → Q̂ with Jacobian J (and J̇), and a basis N of the admissible
velocities on Q (and Ṅ), the equations of motion (3.2) become (3.6) on Q and (3.8) on the
state space X ⊂ TQ. Both the tracking model Q1 (:mod:`rovertrac.model.tracking`) and the
traction model Q2 (:mod:`rovertrac.model.traction`) use this one implementation.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, NamedTuple

import numpy as np

from rovertrac.model.full import constraint_matrix, coriolis_matrix, mass_matrix
from rovertrac.params import RoverParams


def readonly(a: np.ndarray) -> np.ndarray:
    """A float copy of ``a`` that callers cannot mutate (model results are handed out read-only)."""
    a = np.array(a, dtype=float)
    a.setflags(write=False)
    return a


class Restricted(NamedTuple):
    M: np.ndarray  # (n, n) JᵀM̂J (3.6)
    C: np.ndarray  # (n, n) Jᵀ(M̂J̇ + ĈJ) (3.6)
    Mr: np.ndarray  # (k, k) NᵀMN (3.8)
    Cr: np.ndarray  # (k, k) Nᵀ(MṄ + CN) (3.8)
    B: np.ndarray  # (n, s) JᵀB̂ (3.6)
    Br: np.ndarray  # (k, s) NᵀB (3.8)


def restrict(p: RoverParams, qhat: np.ndarray, qhat_dot: np.ndarray, J: np.ndarray, J_dot: np.ndarray,
             N: np.ndarray, N_dot: np.ndarray, B_hat: np.ndarray) -> Restricted:
    """M, C, B on Q (3.6) and Mr, Cr, Br on X (3.8) from the 11-coordinate M̂, Ĉ, B̂.

    Parameters
    ----------
    qhat, qhat_dot : (11,) ι(q) and J q̇ (3.5); J, J_dot : (11, n); N, N_dot : (n, k);
    B_hat : (11, s) input matrix (:func:`rovertrac.model.full.input_matrix`).
    """
    Mh = mass_matrix(p, qhat[2])
    Ch = coriolis_matrix(p, qhat[2], qhat_dot)
    M = J.T @ Mh @ J  # (3.6)
    C = J.T @ (Mh @ J_dot + Ch @ J)  # (3.6)
    Mr = N.T @ M @ N  # (3.8)
    Cr = N.T @ (M @ N_dot + C @ N)  # (3.8)
    B = J.T @ B_hat  # (3.6)
    Br = N.T @ B  # (3.8)
    return Restricted(M, C, Mr, Cr, B, Br)


class Coordinates(NamedTuple):
    """A reduced model's coordinates q on Q ⊂ Q̂, as the restriction needs them (§3.2).

    ``inclusion(p, q)`` ι(q) (11,); ``jacobian(p, q)`` J (11, n); ``jacobian_dot(p, q, q̇)`` J̇;
    ``null_basis(p, q)`` N (n, 2); ``null_basis_dot(p, q, q̇)`` Ṅ; ``rows`` the rows of Â (3.33)
    that E keeps in A = E Â J (3.4) (the tractive constraints left on Q).
    """

    n: int
    inclusion: Callable[[RoverParams, np.ndarray], np.ndarray]
    jacobian: Callable[[RoverParams, np.ndarray], np.ndarray]
    jacobian_dot: Callable[[RoverParams, np.ndarray, np.ndarray], np.ndarray]
    null_basis: Callable[[RoverParams, np.ndarray], np.ndarray]
    null_basis_dot: Callable[[RoverParams, np.ndarray, np.ndarray], np.ndarray]
    rows: slice


@dataclass(frozen=True)
class ReducedModel:
    """Every term of a reduced model (3.5)-(3.8) at one state (read-only arrays); n coordinates.

    Attributes
    ----------
    q : (n,) coordinates; eta : (2,) quasi-velocities [ψ̇p, δ̇p] [rad/s]; q_dot : (n,) = N η.
    qhat, qhat_dot : (11,) the state on Q̂ via ι and J (3.5).
    J, J_dot : (11, n) the inclusion Jacobian and its time derivative.
    A : (r, n) = E Â J (3.4), r tractive constraints; N, N_dot : (n, 2) and (3.7).
    M : (n, n) = Jᵀ M̂ J; C : (n, n) = Jᵀ (M̂ J̇ + Ĉ J) (3.6).
    Mr : (2, 2) [kg m²] = Nᵀ M N; Cr : (2, 2) = Nᵀ (M Ṅ + C N); Cr_eta : (2,) [N m] = Cr η (3.8).
    B : (n, s) = Jᵀ B̂; Br : (2, s) = Nᵀ B (3.8), s inputs.
    """

    q: np.ndarray
    eta: np.ndarray
    q_dot: np.ndarray
    qhat: np.ndarray
    qhat_dot: np.ndarray
    J: np.ndarray
    J_dot: np.ndarray
    A: np.ndarray
    N: np.ndarray
    N_dot: np.ndarray
    M: np.ndarray
    C: np.ndarray
    Mr: np.ndarray
    Cr: np.ndarray
    Cr_eta: np.ndarray
    B: np.ndarray
    Br: np.ndarray


def reduced_terms(p: RoverParams, coords: Coordinates, q: np.ndarray, eta: np.ndarray,
                  B_hat: np.ndarray) -> dict[str, np.ndarray]:
    """The fields of :class:`ReducedModel` at (q, η) on ``coords``, by the matrix definitions of §3.2.

    ``B_hat`` : (11, s) input matrix (:func:`rovertrac.model.full.input_matrix`).
    """
    q = np.array(q, dtype=float).reshape(coords.n)
    eta = np.array(eta, dtype=float).reshape(2)
    N = coords.null_basis(p, q)
    qd = N @ eta  # (3.6)
    J = coords.jacobian(p, q)
    Jd = coords.jacobian_dot(p, q, qd)
    qh = coords.inclusion(p, q)
    qhd = J @ qd  # (3.5)
    Nd = coords.null_basis_dot(p, q, qd)
    M, C, Mr, Cr, B, Br = restrict(p, qh, qhd, J, Jd, N, Nd, B_hat)  # (3.6), (3.8)
    A = constraint_matrix(p, qh)[coords.rows] @ J  # (3.4): E Â J, E keeping ``rows``
    terms = dict(q=q, eta=eta, q_dot=qd, qhat=qh, qhat_dot=qhd, J=J, J_dot=Jd, A=A, N=N, N_dot=Nd, M=M, C=C,
                 Mr=Mr, Cr=Cr, Cr_eta=Cr @ eta, B=B, Br=Br)
    return {k: readonly(v) for k, v in terms.items()}
