"""Output-tracking laws of thesis Ch. 4 and Ch. 5: PID, optimal PID (OPID), optimal robust
sliding mode (ORS).

Sign conventions (thesis (4.10)-(4.14), (3.30))
------------------------------------------------
* The tracking error is ``e = y - y_d`` [m] (2,), ``y`` the look-ahead output (3.46).
* After input-output linearisation (3.23) the nominal error dynamics is the double integrator
  ``ë = v`` with ``v := u - ÿ_d`` [m/s^2]; the uncertain one is (4.13)
  ``ë = Λ⁻¹ (v + σ_e)``, ``Λ = I + F Mr⁻¹ ΔMr F⁻¹``.
* Every law here returns ``v = v_eq + v_s`` split into its two parts (4.14); the controller
  forms ``u = ÿ_d + v_eq + v_s`` and feeds ``u`` to (3.23).
* ``v_eq = -(K_I ∫e + K_p e + K_d ė)`` (4.23): positive gains stabilise.
* The sliding variable is ``s = ė + K_d e + K_p ∫e + K_I ∫∫e`` (4.26); ``v_s = -β sat(s/κ)``
  (4.39), componentwise, so ``v_s`` pushes ``s`` towards 0.

Gains
-----
* ``pid``: the Ch. 5 PID, ``K_p = 48, K_I = 64, K_d = 12`` (Table 5.1; triple pole at -4 rad/s).
* ``opid`` and ``ors``: the optimal gains (4.24) of the finite-horizon LQR with split boundary
  values (Problem 4.1, Appendix B), :func:`optimal_manifold_gains`.

Everything is a pure function of (law, state, inputs); :class:`TrackingLaw` and
:class:`LawState` are frozen. ``TrackingLaw.step`` works on plain floats: the gains are 2x2, and
each line writes out in components the equation it cites.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Sequence

import numpy as np

from rovertrac.params import RoverParams

__all__ = [
    "lqr_hamiltonian_matrix",
    "OptimalManifold",
    "solve_optimal_manifold",
    "optimal_manifold_gains",
    "det_BLf12",
    "LawState",
    "TrackingLaw",
    "LAW_KINDS",
]

LAW_KINDS = ("pid", "opid", "ors")
_SQRT2 = math.sqrt(2.0)


def _weight(W: Sequence[float] | np.ndarray, name: str) -> np.ndarray:
    """A 2x2 symmetric positive definite weight from a (2,) diagonal or a (2, 2) matrix."""
    W = np.array(W, dtype=float)
    if W.shape == (2,):
        W = np.diag(W)
    if W.shape != (2, 2) or not np.all(np.isfinite(W)):
        raise ValueError(f"{name}: needs a (2,) diagonal or a (2, 2) matrix of finite numbers, got shape {W.shape}")
    if not np.allclose(W, W.T, rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(W).max()))):
        raise ValueError(f"{name}: must be symmetric")
    if np.linalg.eigvalsh(W).min() <= 0.0:
        raise ValueError(f"{name}: must be positive definite")
    return W


def lqr_hamiltonian_matrix(Kv: Sequence[float] | np.ndarray, Ke: Sequence[float] | np.ndarray) -> np.ndarray:
    """The constant matrix A_L (12 x 12) of the state/co-state equations (4.20), Appendix B.

    State ``x_ep = [y_e; p]`` with ``y_e = [∫e; e; ė]`` (4.15) and the co-state ``p`` (6,).
    With ``A = A_c³``, ``B = B_c³`` (chain of three integrators, 2 channels) and
    ``Q = blkdiag(0, K_e, 0)``: ``ẏ_e = A y_e - B K_v⁻¹ Bᵀ p`` (4.15), (4.19) and
    ``ṗ = -Q y_e - Aᵀ p`` (4.18). For diagonal ``K_v``, ``K_e`` this is exactly the
    element list of Appendix B (checked in tests/test_control_law.py).

    Parameters
    ----------
    Kv, Ke : (2,) diagonal or (2, 2) symmetric positive definite weights of (4.16).
    """
    Kv = _weight(Kv, "Kv")
    Ke = _weight(Ke, "Ke")
    A = np.zeros((6, 6))
    A[0:2, 2:4] = np.eye(2)  # d/dt ∫e = e
    A[2:4, 4:6] = np.eye(2)  # d/dt e = ė
    B = np.zeros((6, 2))
    B[4:6, :] = np.eye(2)  # d/dt ė = v_eq
    Q = np.zeros((6, 6))
    Q[2:4, 2:4] = Ke  # (4.16): only e is weighted
    AL = np.zeros((12, 12))
    AL[:6, :6] = A
    AL[:6, 6:] = -B @ np.linalg.solve(Kv, B.T)  # (4.19) substituted in (4.15)
    AL[6:, :6] = -Q  # (4.18)
    AL[6:, 6:] = -A.T  # (4.18)
    return AL


@dataclass(frozen=True, eq=False)
class OptimalManifold:
    """Solution of Problem 4.1 (finite-horizon LQR with ``y_e(t_f) = 0``).

    Attributes
    ----------
    AL : (12, 12) A_L of (4.20).
    BLf : (12, 12) state transition matrix ``exp(A_L t_f)`` (4.21)-(4.22).
    gains : (2, 6) ``[K_I K_p K_d]`` of (4.24), columns ordered like ``y_e = [∫e; e; ė]``.
    det_BLf12 : det of the upper-right 6x6 block of BLf (Appendix B).
    tf : [s] convergence time.
    """

    AL: np.ndarray
    BLf: np.ndarray
    gains: np.ndarray
    det_BLf12: float
    tf: float
    Kv: np.ndarray = field(repr=False)

    @property
    def K_I(self) -> np.ndarray:
        return self.gains[:, 0:2].copy()

    @property
    def K_p(self) -> np.ndarray:
        return self.gains[:, 2:4].copy()

    @property
    def K_d(self) -> np.ndarray:
        return self.gains[:, 4:6].copy()

    def costate0(self, ye0: np.ndarray) -> np.ndarray:
        """Initial co-state ``p(0) = -B_Lf12⁻¹ B_Lf11 y_e(0)`` that meets ``y_e(t_f) = 0`` (4.21)-(4.22)."""
        ye0 = np.asarray(ye0, dtype=float)
        return -np.linalg.solve(self.BLf[:6, 6:], self.BLf[:6, :6] @ ye0)

    def open_loop(self, ye0: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The optimal (time-varying) solution of Problem 4.1 from ``y_e(0) = ye0``.

        Parameters
        ----------
        ye0 : (6,) initial ``[∫e; e; ė]``.
        t : (k,) times [s] in ``[0, t_f]``.

        Returns
        -------
        ye : (k, 6) optimal error state ``y_e*(t)`` (``y_e*(t_f) = 0``).
        v : (k, 2) optimal input ``v_eq*(t) = -K_v⁻¹ [0 I] p*(t)`` (4.19) [m/s^2].
        """
        ye0 = np.asarray(ye0, dtype=float)
        x0 = np.concatenate([ye0, self.costate0(ye0)])
        t = np.atleast_1d(np.asarray(t, dtype=float))
        import scipy.linalg  # only here and for short horizons: start-up needs no SciPy

        X = np.array([scipy.linalg.expm(self.AL * tk) @ x0 for tk in t])  # (4.21)
        v = -np.linalg.solve(self.Kv, X[:, 10:12].T).T  # (4.19)
        return X[:, :6], v


def solve_optimal_manifold(Kv: Sequence[float] | np.ndarray, Ke: Sequence[float] | np.ndarray, tf: float) -> OptimalManifold:
    """Solve Problem 4.1 by the state transition matrix (4.20)-(4.24).

    The gains are those of :func:`optimal_manifold_gains` (sound for any horizon). The
    transition matrix ``exp(A_L t_f)`` that the open-loop solution needs grows like
    ``exp(ω t_f / √2)`` (ω = the largest ``(Kv⁻¹Ke)^{1/4}``); beyond ``ω t_f = 20`` its blocks lose
    every digit of (4.22), so longer horizons are refused here with ``ValueError``.

    Parameters
    ----------
    Kv, Ke : (2,) diagonal or (2, 2) SPD weights of (4.16).
    tf : [s] the prescribed convergence time, > 0.
    """
    gains = optimal_manifold_gains(Kv, Ke, tf)
    Kvm = _weight(Kv, "Kv")
    Kem = _weight(Ke, "Ke")
    omega = float(np.max(np.abs(np.linalg.eigvals(np.linalg.solve(Kvm, Kem))))) ** 0.25
    if omega * tf > _T_OPEN_LOOP:
        raise ValueError(f"tf: the open-loop solution by exp(A_L t_f) (4.21) is ill-conditioned for ω t_f = "
                         f"{omega * tf:.3g} > {_T_OPEN_LOOP:g}; optimal_manifold_gains gives the gains for any t_f")
    import scipy.linalg

    AL = lqr_hamiltonian_matrix(Kvm, Kem)
    BLf = scipy.linalg.expm(AL * tf)  # (4.21), (4.22)
    det12 = float(np.linalg.det(BLf[:6, 6:]))
    return OptimalManifold(AL=AL, BLf=BLf, gains=gains, det_BLf12=det12, tf=float(tf), Kv=Kvm)


_T_OPEN_LOOP = 20.0  # ω t_f up to which exp(A_L t_f) keeps (4.22) to better than ~1e-4


# ---- gains for any horizon -----------------------------------------------------------------
#
# Problem 4.1 decouples into two scalar problems and, by a change of time unit, into ONE
# dimensionless problem:
#
# * channels: with g = U' Kv^{1/2} e (U the eigenvectors of M = Kv^{-1/2} Ke Kv^{-1/2},
#   eigenvalues q_i) and v = Kv^{-1/2} U w, the cost (4.16) becomes sum_i (q_i g_i^2 + w_i^2):
#   two independent triple-integrator problems [∫g_i, g_i, ġ_i] with y_e(t_f) = 0;
# * time: with s = ω t, ω = q^{1/4}, the problem of weight q and horizon t_f is the unit
#   problem (q = 1) over T = ω t_f, and its gains are (ω³ k̂_I(T), ω² k̂_p(T), ω k̂_d(T)).
#
# k̂(T) of the unit problem is computed by one of two exact formulas:
#
# * T <= _T_DIRECT: the thesis' transition matrix (4.21)-(4.24) in the time unit T (horizon 1,
#   weight T^4): every entry of exp(A_L) is O(1), no cancellation;
# * T > _T_DIRECT: the difference from the infinite-horizon solution. P∞ = diag(0, P2) solves
#   the algebraic Riccati equation (P2 = [[√2, 1], [1, √2]]: K∞ = [0, 1, √2]; ∫e is not
#   weighted, so it stays at 0); D = P(0) - P∞ obeys -Ḋ = Acl'D + D Acl - D W D and
#   E = D⁻¹ the linear Lyapunov equation Ė = Acl E + E Acl' - W, E(t_f) = 0 (the fixed end
#   point y_e(t_f) = 0 is P(t_f) = ∞), so D = exp(Acl' T) G(T)⁻¹ exp(Acl T) with the
#   Gramian G(T) = ∫_0^T exp(Acl u) W exp(Acl' u) du. Acl = A - W P∞ has the simple eigenvalue
#   0 (∫e) and the stable pair -1/√2 ± i/√2; with the modes split, exp(Acl T) stays bounded and
#   G(T) grows linearly: nothing overflows for any finite T, and P(0) -> P∞ (algebraically, as
#   1/T, through the ∫e mode).
#
# Both are exact; they agree to ~1e-12 where they meet (tests/test_control_law.py).

_T_DIRECT = 4.0  # dimensionless horizon ω t_f below which the transition-matrix formula is used
_A3 = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]])  # [∫e, e, ė] chain (4.15)
_B3 = np.array([0.0, 0.0, 1.0])
_P_INF = np.array([[0.0, 0.0, 0.0], [0.0, _SQRT2, 1.0], [0.0, 1.0, _SQRT2]])  # ARE, unit problem
_ACL = _A3 - np.outer(_B3, _P_INF[2])  # A - B K∞, K∞ = [0, 1, √2]
_A2CL = _ACL[1:, 1:]  # the stable (e, ė) block
_X = np.linalg.solve(_A2CL.T, np.array([1.0, 0.0]))  # X A2cl = [1 0]: splits the ∫e mode off
_TM = np.eye(3)
_TM[0, 1:] = _X  # Acl = TM diag(0, A2cl) TM⁻¹
_TM_INV = np.eye(3)
_TM_INV[0, 1:] = -_X
_W_MODAL = _TM_INV @ np.outer(_B3, _B3) @ _TM_INV.T  # W = B B' in the modal coordinates
# A2cl L + L A2cl' + Wss = 0: the exact solution is I/(2√2); these are the bits of
# scipy.linalg.solve_continuous_lyapunov(_A2CL, -_W_MODAL[1:, 1:]) (Bartels-Stewart), which the gains were
# always computed with, written out so that importing the law needs no SciPy (start-up, issue 22);
# tests/test_control_law.py::test_lyapunov_constant_is_scipys_solution checks them bit for bit
_LYAP = np.array([[0.3535533905932739, -1.6258839764163448e-17], [0.0, 0.35355339059327373]])


def _exp_a2cl(T: float) -> np.ndarray:
    """exp(A2cl T) in closed form (eigenvalues α ± iβ, α = -β = -1/√2); underflows cleanly to 0."""
    a = -1.0 / _SQRT2
    b = 1.0 / _SQRT2
    decay = math.exp(a * T)
    if decay == 0.0:
        return np.zeros((2, 2))
    return decay * (math.cos(b * T) * np.eye(2) + (math.sin(b * T) / b) * (_A2CL - a * np.eye(2)))


def _unit_gains_direct(T: float) -> np.ndarray:
    """k̂(T) by the transition matrix (4.21)-(4.24) of the unit problem, in the time unit T."""
    H = np.zeros((6, 6))
    H[:3, :3] = _A3
    H[:3, 3:] = -np.outer(_B3, _B3)  # (4.19) in (4.15)
    H[4, 1] = -(T ** 4)  # -Q: weight T^4 on e over the unit horizon (4.18)
    H[3:, 3:] = -_A3.T
    import scipy.linalg  # short horizons only

    Phi = scipy.linalg.expm(H)
    P = -np.linalg.solve(Phi[:3, 3:], Phi[:3, :3])  # p(0) = P y_e(0), (4.22)
    k = P[2]  # K = R⁻¹ B' P, R = 1
    with np.errstate(over="ignore", divide="ignore", invalid="ignore"):  # overflow is refused by the caller
        return np.array([k[0] / T ** 3, k[1] / T ** 2, k[2] / T])


def _unit_gains_stable(T: float) -> np.ndarray:
    """k̂(T) = B'(P∞ + exp(Acl' T) G(T)⁻¹ exp(Acl T)) of the unit problem (see above)."""
    E = _exp_a2cl(T)
    G = np.empty((3, 3))
    G[0, 0] = T * _W_MODAL[0, 0]  # the ∫e mode: exp(0 u) = 1
    # ∫_0^T exp(A2cl u) du = A2cl⁻¹ (exp(A2cl T) - I)
    G[1:, 0] = np.linalg.solve(_A2CL, (E - np.eye(2)) @ _W_MODAL[1:, 0])
    G[0, 1:] = G[1:, 0]
    G[1:, 1:] = _LYAP - E @ _LYAP @ E.T
    eT = np.zeros((3, 3))
    eT[0, 0] = 1.0
    eT[1:, 1:] = E
    expA = _TM @ eT @ _TM_INV  # exp(Acl T), bounded for every T
    D = expA.T @ np.linalg.solve(_TM @ G @ _TM.T, expA)
    D = 0.5 * (D + D.T)
    return (_P_INF + D)[2]


def _unit_gains(T: float) -> np.ndarray:
    """(k̂_I, k̂_p, k̂_d) of the unit problem (q = r = 1) over the horizon T > 0."""
    return _unit_gains_direct(T) if T <= _T_DIRECT else _unit_gains_stable(T)


def optimal_manifold_gains(Kv: Sequence[float] | np.ndarray, Ke: Sequence[float] | np.ndarray, tf: float) -> np.ndarray:
    """``[K_I K_p K_d]`` (2, 6) of (4.24) for any finite ``t_f > 0``.

    For ``K_v = K_e = I``, ``t_f = 10 s``: ``diag 0.138973, 1.196069, 1.552854`` (the thesis
    prints the truncated 0.14, 1.19, 1.55); as ``t_f`` grows the gains tend to the
    infinite-horizon LQR gains of the (e, ė) problem, ``K_I -> 0``,
    ``K_p -> Kv^{-1/2} M^{1/2} Kv^{1/2}``, ``K_d -> √2 Kv^{-1/2} M^{1/4} Kv^{1/2}``,
    ``M = Kv^{-1/2} Ke Kv^{-1/2}`` (for ``K_v = K_e = I``: 0, 1, √2). Computed stably for every horizon (the comment above);
    raises ``ValueError`` if ``t_f`` is not a finite number > 0 or so short that the gains
    overflow.
    """
    if isinstance(tf, bool) or not isinstance(tf, (int, float, np.integer, np.floating)) or not (math.isfinite(tf) and tf > 0.0):
        raise ValueError(f"tf: must be a finite number > 0, got {tf!r}")
    Kvm = _weight(Kv, "Kv")
    Kem = _weight(Ke, "Ke")
    dv, V = np.linalg.eigh(Kvm)
    half = V @ np.diag(np.sqrt(dv)) @ V.T  # Kv^{1/2}
    ihalf = V @ np.diag(1.0 / np.sqrt(dv)) @ V.T  # Kv^{-1/2}
    M = ihalf @ Kem @ ihalf
    q, U = np.linalg.eigh(0.5 * (M + M.T))
    k = np.zeros((3, 2))
    for i, qi in enumerate(q):
        w = qi ** 0.25
        T = w * float(tf)
        if not (math.isfinite(T) and T > 0.0):
            raise ValueError(f"tf: {tf!r} s is outside the range the gains can be computed for (ω t_f = {T!r})")
        kh = _unit_gains(T)
        k[:, i] = (w ** 3 * kh[0], w ** 2 * kh[1], w * kh[2])
    with np.errstate(over="ignore", invalid="ignore"):
        blocks = [ihalf @ U @ np.diag(k[j]) @ U.T @ half for j in range(3)]
        gains = np.hstack(blocks)
    if not np.all(np.isfinite(gains)):
        raise ValueError(f"tf: {tf!r} s is too short: the gains of (4.24) overflow")
    return gains


def det_BLf12(Kv: Sequence[float] | np.ndarray, Ke: Sequence[float] | np.ndarray, tf: float) -> float:
    """det of the block B_Lf12 of (4.22); about 1.547e12 for ``K_v = K_e = I``, ``t_f = 10 s`` (Appendix B)."""
    return solve_optimal_manifold(Kv, Ke, tf).det_BLf12


# ---- the laws ------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class LawState:
    """Integral terms of a tracking law at the current sample time (frozen).

    Attributes
    ----------
    int_e : (2,) tuple ``∫e dt`` [m s].
    int2_e : (2,) tuple ``∫∫e dt dt`` [m s^2].
    """

    int_e: tuple[float, float]
    int2_e: tuple[float, float]

    def as_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """(∫e, ∫∫e) as new (2,) arrays."""
        return np.array(self.int_e), np.array(self.int2_e)


def _m2(M: np.ndarray) -> tuple[float, float, float, float]:
    M = np.asarray(M, dtype=float)
    return (float(M[0, 0]), float(M[0, 1]), float(M[1, 0]), float(M[1, 1]))


@dataclass(frozen=True, eq=False)
class TrackingLaw:
    """One output-tracking law: ``pid``, ``opid`` or ``ors``.

    Build it with :meth:`from_params`. Gains are stored as 2x2 row-major float tuples.

    Attributes
    ----------
    kind : "pid" | "opid" | "ors".
    KI, Kp, Kd : 2x2 gains (row-major tuples) of ``v_eq = -(K_I ∫e + K_p e + K_d ė)`` (4.23).
    eps1, eps2 : uncertainty bounds ε1 < 1/(1+√2) (Assumption 4.4), ε2 (Assumption 4.5).
    beta0 : [m/s^2] β0 > 0 of (4.29).
    kappa : boundary-layer width κ > 0 of (4.39) [m/s] (the unit of s).
    start_on_manifold : if True, :meth:`initial_state` sets ``∫e(0)`` so that ``s(0) = 0``
        (Remark 4.4). The thesis uses it for both OPID and ORS runs (§4.5.1).
    """

    kind: str
    KI: tuple[float, float, float, float]
    Kp: tuple[float, float, float, float]
    Kd: tuple[float, float, float, float]
    eps1: float = 0.0
    eps2: float = 0.0
    beta0: float = 0.0
    kappa: float = 1.0
    start_on_manifold: bool = False

    def __post_init__(self) -> None:
        if self.kind not in LAW_KINDS:
            raise ValueError(f"kind: unknown tracking law {self.kind!r} (known: {', '.join(LAW_KINDS)})")
        for n in ("KI", "Kp", "Kd"):
            object.__setattr__(self, n, _m2(np.reshape(np.asarray(getattr(self, n), dtype=float), (2, 2))))
        if self.kind == "ors":
            if not (0.0 <= self.eps1 < 1.0 / (1.0 + _SQRT2)):
                raise ValueError(f"eps1: ORS needs 0 <= eps1 < 1/(1+sqrt 2) (Assumption 4.4), got {self.eps1}")
            if not (self.eps2 >= 0.0 and self.beta0 > 0.0 and self.kappa > 0.0):
                raise ValueError("eps2 >= 0, beta0 > 0 and kappa > 0 are required for ORS ((4.29), (4.39))")
        if self.start_on_manifold:
            kp = self.Kp
            if abs(kp[0] * kp[3] - kp[1] * kp[2]) <= 1e-12:
                raise ValueError("Kp: must be invertible to start on the manifold (Remark 4.4)")

    # -- construction -----------------------------------------------------------------
    @classmethod
    def from_params(
        cls,
        params: RoverParams,
        kind: Literal["pid", "opid", "ors"],
        start_on_manifold: bool | None = None,
    ) -> "TrackingLaw":
        """The law of ``kind`` with the gains of ``params.control``.

        Parameters
        ----------
        params : the parameter set; uses ``control.{Kp, KI, Kd}`` (pid) or
            ``control.{Kv, Ke, tf}`` (opid, ors, via (4.24)) and
            ``control.{eps1, eps2, beta0, kappa}`` (ors).
        kind : "pid" | "opid" | "ors".
        start_on_manifold : default False for pid, True for opid and ors (Remark 4.4, §4.5.1).
        """
        c = params.control
        if kind not in LAW_KINDS:
            raise ValueError(f"kind: unknown tracking law {kind!r} (known: {', '.join(LAW_KINDS)})")
        if start_on_manifold is None:
            start_on_manifold = kind != "pid"
        if kind == "pid":
            eye = np.eye(2)
            return cls(kind="pid", KI=c.KI * eye, Kp=c.Kp * eye, Kd=c.Kd * eye, start_on_manifold=start_on_manifold)
        K = optimal_manifold_gains(c.Kv, c.Ke, c.tf)  # (4.24)
        return cls(
            kind=kind,
            KI=K[:, 0:2],
            Kp=K[:, 2:4],
            Kd=K[:, 4:6],
            eps1=c.eps1,
            eps2=c.eps2,
            beta0=c.beta0,
            kappa=c.kappa,
            start_on_manifold=start_on_manifold,
        )

    @property
    def gains(self) -> np.ndarray:
        """(2, 6) ``[K_I K_p K_d]``."""
        return np.hstack([np.reshape(self.KI, (2, 2)), np.reshape(self.Kp, (2, 2)), np.reshape(self.Kd, (2, 2))])

    # -- state ------------------------------------------------------------------------
    def initial_state(self, e0: np.ndarray, e_dot0: np.ndarray) -> LawState:
        """Integral terms at the start.

        With ``start_on_manifold`` (Remark 4.4): ``∫∫e(0) = 0`` and
        ``∫e(0) = -K_p⁻¹ (ė(0) + K_d e(0))`` so that ``s(0) = 0`` in (4.26). Otherwise both are 0.

        Parameters
        ----------
        e0 : (2,) [m] initial ``y - y_d``. e_dot0 : (2,) [m/s] its rate.
        """
        e1, e2 = float(e0[0]), float(e0[1])
        d1, d2 = float(e_dot0[0]), float(e_dot0[1])
        if not self.start_on_manifold:
            return LawState((0.0, 0.0), (0.0, 0.0))
        kd, kp = self.Kd, self.Kp
        r1 = -(d1 + kd[0] * e1 + kd[1] * e2)  # Kp ∫e = -(ė + Kd e), (4.26) with s = 0
        r2 = -(d2 + kd[2] * e1 + kd[3] * e2)
        det = kp[0] * kp[3] - kp[1] * kp[2]
        i1 = (kp[3] * r1 - kp[1] * r2) / det
        i2 = (-kp[2] * r1 + kp[0] * r2) / det
        return LawState((i1, i2), (0.0, 0.0))

    def sliding_variable(self, lstate: LawState, e: np.ndarray, e_dot: np.ndarray) -> np.ndarray:
        """``s = ė + K_d e + K_p ∫e + K_I ∫∫e`` (4.26), (2,) [m/s]."""
        return np.array(self._s(lstate, float(e[0]), float(e[1]), float(e_dot[0]), float(e_dot[1])))

    def _s(self, ls: LawState, e1: float, e2: float, d1: float, d2: float) -> tuple[float, float]:
        kd, kp, ki = self.Kd, self.Kp, self.KI
        a1, a2 = ls.int_e
        b1, b2 = ls.int2_e
        s1 = d1 + kd[0] * e1 + kd[1] * e2 + kp[0] * a1 + kp[1] * a2 + ki[0] * b1 + ki[1] * b2  # (4.26)
        s2 = d2 + kd[2] * e1 + kd[3] * e2 + kp[2] * a1 + kp[3] * a2 + ki[2] * b1 + ki[3] * b2
        return s1, s2

    def beta(self, v_eq: np.ndarray) -> float:
        """Switching gain β (4.46) for a given ``v_eq`` (2,): ``α/(1 - √2 k0) + β0`` [m/s^2].

        ``α = ((√2 + ε1)(‖v_eq‖ + ε2) + ‖v_eq‖)/(1 - ε1)`` (4.27), ``k0 = ε1/(1 - ε1)`` (4.28);
        ‖·‖ is the Euclidean (Frobenius) norm, the one for which ‖I₂‖ = √2 as used in the
        proof of Theorem 4.1 (Remark 4.1's "square" would break property (i) there).
        """
        v0, v1 = float(v_eq[0]), float(v_eq[1])
        return self._beta(math.sqrt(v0 * v0 + v1 * v1))

    def _beta(self, nv: float) -> float:
        e1 = self.eps1
        alpha = ((_SQRT2 + e1) * (nv + self.eps2) + nv) / (1.0 - e1)  # (4.27)
        k0 = e1 / (1.0 - e1)  # (4.28)
        return alpha / (1.0 - _SQRT2 * k0) + self.beta0  # (4.46), equality in (4.29)

    def step(self, lstate: LawState, e: np.ndarray, e_dot: np.ndarray, dt: float) -> tuple[LawState, np.ndarray, np.ndarray]:
        """One control step.

        Uses the integral terms held in ``lstate`` (values at the current sample), then advances
        them over ``dt`` with ``e`` held constant (exact for a zero-order hold):
        ``∫∫e += dt ∫e + dt²/2 e``, ``∫e += dt e``.

        Parameters
        ----------
        lstate : current integral terms.
        e : (2,) [m] ``y - y_d``. e_dot : (2,) [m/s] ``ẏ - ẏ_d``.
        dt : [s] time to the next call (> 0).

        Returns
        -------
        lstate : the integral terms at the next sample.
        v_eq : (2,) [m/s^2] (4.23).
        v_s : (2,) [m/s^2] (4.39) for ORS, zeros otherwise. ``v = v_eq + v_s`` (4.14).
        """
        e1, e2 = np.asarray(e, dtype=float).tolist()
        d1, d2 = np.asarray(e_dot, dtype=float).tolist()
        nxt, ve1, ve2, vs1, vs2 = self.step_scalars(lstate, e1, e2, d1, d2, dt)
        return nxt, np.array((ve1, ve2)), np.array((vs1, vs2))

    def step_scalars(self, lstate: LawState, e1: float, e2: float, d1: float, d2: float,
                     dt: float) -> tuple[LawState, float, float, float, float]:
        """:meth:`step` on plain floats (the control loop's hot path): e = (e1, e2) [m],
        ė = (d1, d2) [m/s]; returns (next state, v_eq x, v_eq y, v_s x, v_s y [m/s²])."""
        a1, a2 = lstate.int_e
        b1, b2 = lstate.int2_e
        ki, kp, kd = self.KI, self.Kp, self.Kd
        ve1 = -(ki[0] * a1 + ki[1] * a2 + kp[0] * e1 + kp[1] * e2 + kd[0] * d1 + kd[1] * d2)  # (4.23)
        ve2 = -(ki[2] * a1 + ki[3] * a2 + kp[2] * e1 + kp[3] * e2 + kd[2] * d1 + kd[3] * d2)
        if self.kind == "ors":
            s1, s2 = self._s(lstate, e1, e2, d1, d2)  # (4.26)
            beta = self._beta(math.sqrt(ve1 * ve1 + ve2 * ve2))  # (4.46), ‖v_eq‖ written out as in the C core
            k = self.kappa
            vs1 = -beta * (s1 / k if -k < s1 < k else (1.0 if s1 >= k else -1.0))  # (4.39)
            vs2 = -beta * (s2 / k if -k < s2 < k else (1.0 if s2 >= k else -1.0))
        else:
            vs1 = vs2 = 0.0
        h = float(dt)
        nxt = LawState((a1 + h * e1, a2 + h * e2), (b1 + h * a1 + 0.5 * h * h * e1, b2 + h * a2 + 0.5 * h * h * e2))
        return nxt, ve1, ve2, vs1, vs2
