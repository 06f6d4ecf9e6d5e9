"""Structural analysis of the rover model (thesis §3.4), computed numerically from the model.

Each function takes a :class:`~rovertrac.params.RoverParams`, so it can be rerun on a changed
parameter set:

* :func:`closure_rank`: rank of the involutive closure of ``D = im N̂`` (the thesis finds 7,
  i.e. 11 − 7 = 4 holonomic constraints: Ackermann (3.34) and (3.37)-(3.41), leaving 5
  completely nonholonomic ones). ``N̂`` is a basis of ker Â(q̂) computed from
  :func:`rovertrac.model.full.constraint_matrix`; Lie brackets are taken with exact
  (spectral) derivatives on a Chebyshev grid around the state.
* :func:`observability_codistribution`: the differentials of the output (3.46) and of its Lie
  derivatives along the Q1 state-space fields (3.9), by central finite differences; its kernel
  is the unobservable distribution (Prop. 3.6: ψs, ψp and ψ1 + ψ2).
* :func:`summary`: all of the above at random states of one parameter set, as a dict.
* :func:`zero_dynamics_rhs`, :func:`zero_dynamics_jacobian`,
  :func:`straight_line_zero_dynamics_eigenvalues`, :func:`simulate_zero_dynamics`: the
  tracking-error zero dynamics (3.56) of the observable internal states ``z = [θ, δp]``:
  stable when moving forward, unstable backward (Fig. 3.2, Assumption 3.8).

Ranks use the SVD with the tolerance stated in each function.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Callable

import numpy as np

from rovertrac.model.full import NQ_HAT, constraint_matrix
from rovertrac.model.output import decoupling_matrix, drift_w, look_ahead
from rovertrac.model.tracking import NQ, Q_DELTA_P, Q_PSI_1, Q_PSI_2, Q_PSI_P, Q_PSI_S, q1_dynamics
from rovertrac.params import RoverParams

__all__ = [
    "nhat_from_constraints",
    "ClosureResult",
    "closure_rank",
    "holonomic_covectors",
    "ObservabilityResult",
    "observability_codistribution",
    "unobservable_directions_thesis",
    "zero_dynamics_rhs",
    "zero_dynamics_jacobian",
    "straight_line_zero_dynamics_eigenvalues",
    "simulate_zero_dynamics",
    "summary",
]

# independent velocities of the basis: ψ̇p and δ̇p (η of §3.4)
_INDEP = (9, 10)
_DEP = tuple(j for j in range(NQ_HAT) if j not in _INDEP)


def nhat_from_constraints(p: RoverParams, qhat: np.ndarray) -> np.ndarray:
    """A smooth basis N̂ (11 x 2) of ker Â(q̂), from (3.33) only.

    Solves ``Â N̂ = 0`` with the rows of ψp and δp set to the identity, i.e. the columns are
    the velocity fields for ``η = [ψ̇p, δ̇p]`` (on Q1 this is (3.36)). Valid wherever the
    9 x 9 block of Â on the other coordinates is invertible (everywhere for this rover: the
    (xb, yb, θ) block of the FL lateral, centre lateral and FL longitudinal rows has det −L).
    """
    A = constraint_matrix(p, np.asarray(qhat, dtype=float))
    N = np.zeros((NQ_HAT, 2))
    N[list(_DEP)] = -np.linalg.solve(A[:, _DEP], A[:, _INDEP])
    N[list(_INDEP)] = np.eye(2)
    return N


# ---- involutive closure ------------------------------------------------------------------


def _cheb(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev differentiation matrix (n+1 x n+1) and points x_j = cos(π j / n) (Trefethen)."""
    x = np.cos(np.pi * np.arange(n + 1) / n)
    c = np.hstack([2.0, np.ones(n - 1), 2.0]) * (-1.0) ** np.arange(n + 1)
    X = np.tile(x, (n + 1, 1)).T
    dX = X - X.T
    D = np.outer(c, 1.0 / c) / (dX + np.eye(n + 1))
    D -= np.diag(D.sum(axis=1))
    return D, x


@dataclass(frozen=True, eq=False)
class ClosureResult:
    """Involutive closure of D = im N̂ at one state.

    Attributes
    ----------
    rank : rank of the closure at the state (thesis: 7).
    rank_by_depth : ranks after brackets of depth 0 (D itself), 1, 2, ...
    singular_values : singular values of the final field matrix (11 x k), descending.
    basis : (11, rank) orthonormal basis of the closure at the state.
    annihilator : (11, 11 - rank) orthonormal basis of its annihilator (the holonomic covectors).
    active : the q̂ indices the fields depend on (numerically detected).
    tol : relative SVD tolerance used (σ > tol σ_max).
    """

    rank: int
    rank_by_depth: tuple[int, ...]
    singular_values: np.ndarray
    basis: np.ndarray
    annihilator: np.ndarray
    active: tuple[int, ...]
    tol: float


def closure_rank(
    p: RoverParams,
    qhat: np.ndarray,
    max_depth: int = 4,
    n_cheb: int = 12,
    radius: float = 0.3,
    tol: float = 1e-6,
) -> ClosureResult:
    """Rank of the involutive closure of ``im N̂`` at ``qhat`` (§3.4, "equal to seven").

    The fields X1, X2 (columns of :func:`nhat_from_constraints`) are sampled on a tensor
    Chebyshev grid of ``n_cheb + 1`` points per coordinate over ``±radius`` around ``qhat``
    in the coordinates they depend on (detected by perturbing each coordinate of Â). Lie
    brackets ``[X, Y] = (∂Y/∂q) X − (∂X/∂q) Y`` are evaluated pseudo-spectrally (exact
    derivatives of the interpolant, error ~1e-10 at depth 4 for the thesis sets), and
    brackets of the generators with the previous level are added up to ``max_depth``
    (Jacobi's identity makes these span the Lie algebra).

    Rank: number of singular values of the stacked fields at ``qhat`` above
    ``tol * σ_max``; with the defaults the genuine directions are above 1e-3 σ_max and the
    round-off below 1e-10 σ_max, see ``singular_values``.

    Parameters
    ----------
    p : parameter set. qhat : (11,) state.
    max_depth : deepest bracket level. n_cheb : polynomial degree per axis.
    radius : [rad or m] half-width of the sampling box. tol : relative SVD tolerance.
    """
    q0 = np.array(qhat, dtype=float)
    A0 = constraint_matrix(p, q0)
    active = tuple(j for j in range(NQ_HAT) if np.any(constraint_matrix(p, q0 + 1e-3 * np.eye(NQ_HAT)[j]) != A0))
    D, x = _cheb(n_cheb)
    n = n_cheb + 1
    m = len(active)
    shape = (n,) * m
    G = np.empty(shape + (NQ_HAT, 2))
    for idx in np.ndindex(*shape):
        q = q0.copy()
        for a, j in enumerate(active):
            q[j] += radius * x[idx[a]]
        G[idx] = nhat_from_constraints(p, q)

    def deriv(F: np.ndarray, a: int) -> np.ndarray:
        return np.moveaxis(np.tensordot(D, F, axes=(1, a)), 0, a) / radius

    def bracket(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
        out = np.zeros_like(X)
        for a, j in enumerate(active):
            out += X[..., j, None] * deriv(Y, a) - Y[..., j, None] * deriv(X, a)
        return out

    centre = tuple(int(np.argmin(np.abs(x))) for _ in active)
    if any(abs(x[c]) > 1e-12 for c in centre):
        raise ValueError("n_cheb must be even so that the grid contains the state itself")

    def rank_of(fields: list[np.ndarray]) -> tuple[int, np.ndarray, np.ndarray]:
        M = np.array([f[centre] for f in fields]).T  # (11, k)
        U, s, _ = np.linalg.svd(M)
        r = int(np.sum(s > tol * s[0]))
        return r, s, U

    gens = [G[..., 0], G[..., 1]]
    fields = list(gens)
    ranks = [rank_of(fields)[0]]
    front = list(gens)
    for depth in range(1, max_depth + 1):
        if depth == 1:
            front = [bracket(gens[0], gens[1])]
        else:
            front = [bracket(g, f) for g in gens for f in front]
        fields += front
        ranks.append(rank_of(fields)[0])
    r, s, U = rank_of(fields)
    return ClosureResult(rank=r, rank_by_depth=tuple(ranks), singular_values=s, basis=U[:, :r].copy(),
                         annihilator=U[:, r:].copy(), active=active, tol=tol)


def holonomic_covectors(p: RoverParams, qhat: np.ndarray) -> np.ndarray:
    """(4, 11) differentials of the thesis' holonomic constraints at q̂:
    ``δs − fA(δp)`` (3.34), ``θ − Rw/(2c)(ψ2 − ψ1)``, ``ψ1 − ψ3``, ``ψ2 − ψ4`` (3.41)."""
    from rovertrac.model.full import ackermann

    g = p.geometry
    W = np.zeros((4, NQ_HAT))
    W[0, 4], W[0, 10] = 1.0, -ackermann(p, float(qhat[10]))[1]  # (3.34)
    W[1, 2], W[1, 6], W[1, 5] = 1.0, -g.Rw / (2 * g.c), g.Rw / (2 * g.c)  # (3.41)
    W[2, 5], W[2, 7] = 1.0, -1.0  # (3.41)
    W[3, 6], W[3, 8] = 1.0, -1.0  # (3.41)
    return W


# ---- observability (Prop. 3.6) ------------------------------------------------------------


def unobservable_directions_thesis() -> np.ndarray:
    """(9, 3) the columns of S0⊥ (3.52) in x = [q, η]: ψ1 + ψ2, ψp, ψs."""
    S = np.zeros((NQ + 2, 3))
    S[Q_PSI_1, 0] = S[Q_PSI_2, 0] = 1.0  # (3.52) row 1
    S[Q_PSI_P, 1] = 1.0  # (3.52) row 2
    S[Q_PSI_S, 2] = 1.0  # (3.52) row 3
    return S


@dataclass(frozen=True, eq=False)
class ObservabilityResult:
    """Observability co-distribution at one state x = [q (7), η (2)].

    Attributes
    ----------
    rank : rank of the co-distribution (thesis: 6 at moving states, maximum).
    codistribution : (k, 9) the differentials (rows) of the functions listed in ``names``.
    names : the function behind each row.
    kernel : (9, 9 - rank) orthonormal basis of the unobservable distribution at x.
    singular_values : of ``codistribution`` (row-normalised), descending.
    tol : relative SVD tolerance.
    """

    rank: int
    codistribution: np.ndarray
    names: tuple[str, ...]
    kernel: np.ndarray
    singular_values: np.ndarray
    tol: float

    def annihilates(self, directions: np.ndarray, atol: float = 1e-6) -> bool:
        """True if every column of ``directions`` (9, j) lies in the kernel (relative to its norm)."""
        V = np.asarray(directions, dtype=float)
        Vn = V / np.linalg.norm(V, axis=0)
        Cn = self.codistribution / np.maximum(np.linalg.norm(self.codistribution, axis=1, keepdims=True), 1e-300)
        return bool(np.abs(Cn @ Vn).max() < atol)


def _lie_functions(p: RoverParams, x: np.ndarray, n_inputs: int, include_inputs: bool) -> tuple[np.ndarray, list[str]]:
    """Values of y, L_f y, L_f² y (and L_g L_f y) at x for the Q1 system (3.9)."""
    q, eta = x[:NQ], x[NQ:]
    dyn = q1_dynamics(p, q, eta, n_inputs)
    F = decoupling_matrix(p, q)
    y = look_ahead(p, q)  # (3.46)
    lf = F @ eta  # L_f y = (∂h/∂q) N η (3.19)
    eta_dot0 = -np.linalg.solve(dyn.Mr, dyn.Cr_eta)  # drift of (3.9): η̇ = −Mr⁻¹ Cr η
    lf2 = drift_w(p, q, eta) + F @ eta_dot0  # L_f² y (3.20) at τ = 0
    vals = [y, lf, lf2]
    names = ["y1", "y2", "Lf y1", "Lf y2", "Lf2 y1", "Lf2 y2"]
    if include_inputs:
        lglf = F @ np.linalg.solve(dyn.Mr, dyn.Br)  # L_g L_f y (2 x s), G = [0; Mr⁻¹ Br] (3.9)
        vals.append(lglf.ravel())
        names += [f"Lg{j} Lf y{i + 1}" for i in range(2) for j in range(dyn.Br.shape[1])]
    return np.concatenate(vals), names


def observability_codistribution(
    p: RoverParams,
    q: np.ndarray,
    eta: np.ndarray,
    n_inputs: int = 8,
    include_inputs: bool = True,
    h: float = 1e-6,
    tol: float = 1e-7,
) -> ObservabilityResult:
    """The observability co-distribution of the output (3.46) for the Q1 system (3.9) at (q, η).

    Rows are the differentials, by central finite differences of step ``h``, of ``y``,
    ``L_f y``, ``L_f² y`` and (``include_inputs``) ``L_{g_j} L_f y`` for every input field
    ``g_j`` (columns of ``G = [0; Mr⁻¹ Br]``). These functions depend only on xb, yb, θ, δp
    and η, so deeper derivatives add no new direction (the rank already reaches that bound
    at moving states). Rank: singular values of the row-normalised matrix above ``tol``.

    The thesis (Prop. 3.6) finds rank 6 at moving states and 4 at rest; at rest the drift-only
    co-distribution (``include_inputs=False``) has rank 4, while the input fields add dθ and
    dδp through ``F Mr⁻¹ Br`` (tests/test_analysis.py shows both).

    Parameters
    ----------
    p : parameters. q : (7,) Q1 coordinates. eta : (2,) [ψ̇p, δ̇p] [rad/s].
    n_inputs : 8 (Ch. 4, (3.35)) or 7 (Remark 5.8).
    """
    x0 = np.concatenate([np.asarray(q, float).reshape(NQ), np.asarray(eta, float).reshape(2)])
    f0, names = _lie_functions(p, x0, n_inputs, include_inputs)
    C = np.empty((f0.size, x0.size))
    for j in range(x0.size):
        step = h * max(1.0, abs(x0[j]))
        xp, xm = x0.copy(), x0.copy()
        xp[j] += step
        xm[j] -= step
        C[:, j] = (_lie_functions(p, xp, n_inputs, include_inputs)[0] - _lie_functions(p, xm, n_inputs, include_inputs)[0]) / (2 * step)
    norms = np.linalg.norm(C, axis=1, keepdims=True)
    keep = norms[:, 0] > 1e-9 * max(1.0, float(norms.max()))  # identically-zero rows carry no direction
    Cn = C[keep] / norms[keep]
    _, s, Vt = np.linalg.svd(Cn)
    r = int(np.sum(s > tol * s[0])) if s.size else 0
    return ObservabilityResult(rank=r, codistribution=C, names=tuple(names), kernel=Vt[r:].T.copy(), singular_values=s, tol=tol)


# ---- tracking-error zero dynamics (3.56) --------------------------------------------------


def _q_of(p: RoverParams, theta: float, delta_p: float) -> np.ndarray:
    """A Q1 configuration with yaw θ (3.41) and steering δp (other coordinates 0)."""
    g = p.geometry
    half = g.c / g.Rw * theta
    q = np.zeros(NQ)
    q[Q_PSI_1], q[Q_PSI_2], q[Q_DELTA_P] = -half, half, delta_p
    return q


def zero_dynamics_rhs(p: RoverParams, z: np.ndarray, yd_dot: np.ndarray) -> np.ndarray:
    """ż (2,) of the observable internal states ``z = [θ, δp]`` with the output held on its
    desired trajectory (ẏ = ẏ_d): ``ż = N^o(δp) F⁻¹(θ, δp) ẏ_d`` (3.54)-(3.56), with
    ``N^o = [[Rw sin δp / L, 0], [0, 1]]`` (3.55), i.e. ``θ̇ = (Rw/L) sin δp η1``, ``δ̇p = η2``
    for ``η = F⁻¹ ẏ_d``."""
    g = p.geometry
    th, dp = float(z[0]), float(z[1])
    eta = np.linalg.solve(decoupling_matrix(p, _q_of(p, th, dp)), np.asarray(yd_dot, dtype=float))
    return np.array([g.Rw / g.L * math.sin(dp) * eta[0], eta[1]])  # (3.54), (3.55)


def zero_dynamics_jacobian(p: RoverParams, z_d: np.ndarray, yd_dot: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """∂ż/∂z (2 x 2) of :func:`zero_dynamics_rhs` at the desired ``z_d`` (central differences):
    the linearised tracking-error zero dynamics ``ż_e = A z_e`` of (3.56)."""
    z_d = np.asarray(z_d, dtype=float)
    A = np.empty((2, 2))
    for j in range(2):
        dz = np.zeros(2)
        dz[j] = h
        A[:, j] = (zero_dynamics_rhs(p, z_d + dz, yd_dot) - zero_dynamics_rhs(p, z_d - dz, yd_dot)) / (2 * h)
    return A


def straight_line_zero_dynamics_eigenvalues(p: RoverParams, speed_mps: float, heading_rad: float = 0.0) -> np.ndarray:
    """Eigenvalues [1/s] of the linearised (3.56) on a straight line at constant ``speed_mps``
    (negative = backward) along ``heading_rad``: z_d = [heading, 0], ẏ_d = speed [cos, sin].
    All real parts < 0 forward, one > 0 backward (Fig. 3.2)."""
    yd = speed_mps * np.array([math.cos(heading_rad), math.sin(heading_rad)])
    return np.linalg.eigvals(zero_dynamics_jacobian(p, np.array([heading_rad, 0.0]), yd))


def simulate_zero_dynamics(
    p: RoverParams,
    z0: np.ndarray,
    yd_dot_of_t: Callable[[float], np.ndarray],
    t_end_s: float,
    dt_s: float = 0.01,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate the nonlinear zero dynamics (3.56) by RK4: the output follows ``ẏ_d(t)`` exactly
    and ``z = [θ, δp]`` evolves freely from ``z0``.

    Returns
    -------
    t : (k,) [s]; z : (k, 2) [rad].
    """
    n = int(math.ceil(t_end_s / dt_s))
    ts = np.linspace(0.0, n * dt_s, n + 1)
    Z = np.empty((n + 1, 2))
    z = np.array(z0, dtype=float)
    Z[0] = z
    for k in range(n):
        t, h = ts[k], dt_s
        k1 = zero_dynamics_rhs(p, z, yd_dot_of_t(t))
        k2 = zero_dynamics_rhs(p, z + 0.5 * h * k1, yd_dot_of_t(t + 0.5 * h))
        k3 = zero_dynamics_rhs(p, z + 0.5 * h * k2, yd_dot_of_t(t + 0.5 * h))
        k4 = zero_dynamics_rhs(p, z + h * k3, yd_dot_of_t(t + h))
        z = z + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        Z[k + 1] = z
    return ts, Z



def summary(p: RoverParams, n_states: int = 3, seed: int = 0, speed_mps: float = 1.0) -> dict:
    """The §3.4 structure of parameter set ``p`` at ``n_states`` random states (deterministic in ``seed``).

    Returns
    -------
    dict with ``closure_ranks`` (list of int; thesis 7), ``nonholonomic_constraints``
    (9 − (11 − rank)), ``observability_ranks`` at moving states (thesis 6),
    ``thesis_directions_unobservable`` (bool, Prop. 3.6), ``observability_rank_at_rest_drift``
    (thesis 4), ``zero_dynamics_eig_forward`` / ``_backward`` [1/s] on a straight line at
    ``±speed_mps`` (closed form ``-v/l``, ``-v/L``).
    """
    from rovertrac.model.tracking import inclusion

    rng = np.random.default_rng(seed)
    closure, obs, unobs = [], [], True
    rest = None
    for _ in range(n_states):
        q = rng.uniform(-3.0, 3.0, size=NQ)
        q[Q_DELTA_P] = rng.uniform(-0.6, 0.6)
        eta = np.array([rng.uniform(1.0, 10.0), rng.uniform(-0.3, 0.3)])
        closure.append(closure_rank(p, inclusion(p, q)).rank)
        o = observability_codistribution(p, q, eta)
        obs.append(o.rank)
        unobs = unobs and o.annihilates(unobservable_directions_thesis())
        if rest is None:
            rest = observability_codistribution(p, q, np.zeros(2), include_inputs=False).rank
    fwd = straight_line_zero_dynamics_eigenvalues(p, speed_mps)
    bwd = straight_line_zero_dynamics_eigenvalues(p, -speed_mps)
    return {
        "closure_ranks": closure,
        "nonholonomic_constraints": [9 - (NQ_HAT - r) for r in closure],
        "observability_ranks": obs,
        "thesis_directions_unobservable": bool(unobs),
        "observability_rank_at_rest_drift": rest,
        "zero_dynamics_eig_forward": sorted(fwd.real.tolist()),
        "zero_dynamics_eig_backward": sorted(bwd.real.tolist()),
    }
