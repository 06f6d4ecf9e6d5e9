"""Restriction of the 11-coordinate dynamics to a sub-manifold and to the constraint distribution (§3.2).

Given an inclusion map ι: Q → Q̂ with Jacobian J (and J̇), and a basis N of the admissible
velocities on Q (and Ṅ), the equations of motion (3.2) become (3.6) on Q and (3.8) on the
state space X ⊂ TQ. Both the tracking model Q1 (:mod:`rovertrac.model.tracking`) and the
traction model Q2 (:mod:`rovertrac.model.traction`) use this one implementation.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from rovertrac.model.full import coriolis_matrix, mass_matrix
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
