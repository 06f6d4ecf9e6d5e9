"""Input-output linearisation of the tracking model Q1 (thesis (3.12), (3.23), (5.8)).

The chain of one control step::

    u (2,) [m/s²]  ──(3.23)──▶  μ = F⁻¹ (u − w)        (2,) [rad/s²]  desired η̇
                   ──(3.12)──▶  u_f = Cr η + Mr μ      (2,) [N m]     required Br τ
                   ──(5.8)───▶  τ∥ = Brᵀ (Br Brᵀ)⁻¹ u_f (s,) [N m]    minimum-norm torque

with s = 8 (Ch. 4, (3.35)) or s = 7 (Remark 5.8). τ∥ is the particular solution of (5.8)
with τa = 0; a distribution adds W τa in ker Br.

Two implementations give the same numbers:

* :func:`linearize` builds the matrices of :mod:`rovertrac.model.tracking` (the reference);
* :class:`FastLinearizer` evaluates closed forms of the 2x2 reduced quantities with scalar
  math (the controller's hot path). tests/test_linearize.py compares the two.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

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
    """Closed-form evaluation of :func:`linearize` (scalar math; same results to rounding).

    On Q1 (θ from (3.41), δs = fA(δp)) the basis N̂ = J N of ker Â has two columns,
    n = [a cθ, a sθ, (Rw/L) sδp, N̂4,1, 0, cδp, w2, cδp, w2, 1, 0] and
    e = [0 0 0 0 fA' 0 0 0 0 0 1] ((3.36), a = (Rw/L)(L cδp + c sδp), w2 = (2c/L) sδp + cδp).
    Then Mr = N̂ᵀ M̂ N̂, Cr η = N̂ᵀ (M̂ (dN̂/dt) η + Ĉ N̂ η) and Br = N̂ᵀ B̂ are expanded using
    the sparsity of M̂ (Appendix A; only the base block and the δ-yaw terms couple). Br Brᵀ
    is diagonal because the rows of Br have disjoint supports, so the pseudo-inverse (5.8) is
    a row scaling. Holds only constants of the parameters; immutable.
    """

    __slots__ = ("_p", "_n", "_L", "_c", "_Rw", "_l", "_k", "_mt", "_rx", "_ry", "_m33", "_Jwz", "_Jwy", "_r")

    def __init__(self, p: RoverParams, n_inputs: int = 7) -> None:
        if n_inputs not in (7, 8):
            raise ValueError(f"n_inputs must be 7 or 8, got {n_inputs}")
        g, m = p.geometry, p.inertia
        object.__setattr__(self, "_p", p)
        object.__setattr__(self, "_n", int(n_inputs))
        for k, v in (("_L", g.L), ("_c", g.c), ("_Rw", g.Rw), ("_l", g.l), ("_k", 2.0 * g.c / g.L),
                     ("_mt", m.mr + 6.0 * m.mw), ("_rx", 2.0 * m.mw * (g.L - g.L0) + m.mr * g.xcm),
                     ("_ry", m.mr * g.ycm),
                     ("_m33", 6.0 * (m.mw * g.c**2 + m.Jwz) + 2.0 * m.mw * (g.L**2 + g.L0**2)
                      + m.mr * (g.xcm**2 + g.ycm**2) + m.Jr),
                     ("_Jwz", m.Jwz), ("_Jwy", m.Jwy), ("_r", g.Rw / g.L)):
            object.__setattr__(self, k, float(v))

    def __setattr__(self, name, value):  # immutable
        raise AttributeError("FastLinearizer is immutable")

    @property
    def n_inputs(self) -> int:
        return self._n

    def __call__(self, th: float, dp: float, eta0: float, eta1: float, u0: float, u1: float):
        """Return (μ (2,), u_f (2,), τ∥ (s,), F, w, Mr, Cr_eta, Br) as numpy arrays.

        Parameters are scalars: θ [rad] (3.41), δp [rad], η = [ψ̇p, δ̇p] [rad/s], u [m/s²].
        """
        r = self.raw(th, dp, eta0, eta1, u0, u1)
        mu0, mu1, uf0, uf1, w0, w1, tau, F00, F01, F10, F11, Mr00, Mr01, Mr11, Cr0, Cr1, n41, w1c, w2c, dfa = r
        if self._n == 8:
            Br = np.array([[n41, 0.0, w1c, w2c, w1c, w2c, 1.0, 0.0], [0.0, dfa, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])
        else:
            Br = np.array([[n41, w1c, w2c, w1c, w2c, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])
        return (np.array([mu0, mu1]), np.array([uf0, uf1]), np.array(tau), np.array([[F00, F01], [F10, F11]]),
                np.array([w0, w1]), np.array([[Mr00, Mr01], [Mr01, Mr11]]), np.array([Cr0, Cr1]), Br)

    def raw(self, th: float, dp: float, eta0: float, eta1: float, u0: float, u1: float) -> tuple:
        """Scalar version of :meth:`__call__` (the hot path).

        Returns
        -------
        (μ0, μ1, u_f0, u_f1, w0, w1, τ∥ (list of s floats, thesis order), F00, F01, F10, F11,
        Mr00, Mr01, Mr11, Crη0, Crη1, N̂4,1, cos δp, (2c/L) sin δp + cos δp, fA'(δp)).
        """
        L, c, l, k, r = self._L, self._c, self._l, self._k, self._r
        sp, cp = math.sin(dp), math.cos(dp)
        st, ct = math.sin(th), math.cos(th)
        # Ackermann (3.34) and derivatives (as in rovertrac.model.full.ackermann)
        ds = math.atan2(sp, cp + k * sp)
        D = 1.0 + k * (2.0 * sp * cp) + k * k * sp * sp
        dfa = 1.0 / D
        dD = 2.0 * k * (cp * cp - sp * sp) + k * k * (2.0 * sp * cp)
        d2fa = -dD / (D * D)
        ss, cs = math.sin(ds), math.cos(ds)
        # Column n of N̂ = J N[:,0]: base [a ct, a st, θ'] and wheel rates (3.36)
        a = r * (L * cp + c * sp)
        da = r * (-L * sp + c * cp)
        thp = r * sp  # θ̇ / ψ̇p
        dthp = r * cp
        n41 = sp * (k * cs + ss) + cp * cs
        dn41 = cp * (k * cs + ss) + sp * (-k * ss + cs) * dfa - sp * cs - cp * ss * dfa
        w1 = cp  # ψ1, ψ3
        w2 = k * sp + cp  # ψ2, ψ4
        dw1 = -sp
        dw2 = k * cp - sp
        thd = thp * eta0  # θ̇
        # M̂ entries that couple (Appendix A)
        mt, m33, Jwz, Jwy = self._mt, self._m33, self._Jwz, self._Jwy
        m13 = -self._rx * st - self._ry * ct
        m23 = self._rx * ct - self._ry * st
        dm13 = -self._rx * ct + self._ry * st  # ∂/∂θ
        dm23 = -self._rx * st - self._ry * ct
        bx, by = a * ct, a * st  # n[0], n[1]
        # Mr = N̂ᵀ M̂ N̂, N̂ = [n, e], e = fA' e_δs + e_δp
        Mr00 = (mt * (bx * bx + by * by) + 2.0 * thp * (m13 * bx + m23 * by) + m33 * thp * thp
                + Jwy * (n41 * n41 + 2.0 * w1 * w1 + 2.0 * w2 * w2 + 1.0))
        Mr01 = Jwz * thp * (dfa + 1.0)
        Mr11 = Jwz * (dfa * dfa + 1.0)
        # dN̂/dt η = ν (11,), only nonzero entries
        dpd = eta1
        nu_x = (da * dpd * ct - a * st * thd) * eta0
        nu_y = (da * dpd * st + a * ct * thd) * eta0
        nu_th = dthp * dpd * eta0
        nu_s = dn41 * dpd * eta0
        nu_ds = d2fa * dpd * dpd  # J̇ column δp: fA'' δ̇p · δ̇p
        nu_1 = dw1 * dpd * eta0
        nu_2 = dw2 * dpd * eta0
        # q̂̇ and Ĉ q̂̇ (Appendix A with the corrected sign): Ĉ q̂̇ = θ̇ ∂M̂/∂θ q̂̇ − ½ e3 q̂̇ᵀ ∂M̂/∂θ q̂̇
        # ∂M̂/∂θ has entries (1,3),(3,1): dm13 and (2,3),(3,2): dm23
        cq_x = thd * dm13 * thd
        cq_y = thd * dm23 * thd
        # yaw row: θ̇ (dm13 ẋ + dm23 ẏ) − ½ · 2 θ̇ (dm13 ẋ + dm23 ẏ) = 0 identically
        # h = M̂ ν + Ĉ q̂̇ (11,), then Cr η = N̂ᵀ h
        h_x = mt * nu_x + m13 * nu_th + cq_x
        h_y = mt * nu_y + m23 * nu_th + cq_y
        h_th = m13 * nu_x + m23 * nu_y + m33 * nu_th + Jwz * nu_ds
        h_ds = Jwz * (nu_th + nu_ds)
        h_dp = Jwz * nu_th
        Cr0 = bx * h_x + by * h_y + thp * h_th + Jwy * (n41 * nu_s + 2.0 * w1 * nu_1 + 2.0 * w2 * nu_2)
        Cr1 = dfa * h_ds + h_dp
        # F (3.47) and w = Ḟ η (3.20)
        ph = th + dp
        sa, ca = math.sin(ph), math.cos(ph)
        F00 = r * (L * ca - l * sa * sp)
        F01 = -l * sa
        F10 = r * (L * sa + l * ca * sp)
        F11 = l * ca
        phd = thd + dpd
        Fd00 = r * (-L * sa * phd - l * (ca * phd * sp + sa * cp * dpd))
        Fd01 = -l * ca * phd
        Fd10 = r * (L * ca * phd + l * (-sa * phd * sp + ca * cp * dpd))
        Fd11 = -l * sa * phd
        w0 = Fd00 * eta0 + Fd01 * eta1
        w1_ = Fd10 * eta0 + Fd11 * eta1
        return self._tail(u0, u1, F00, F01, F10, F11, Mr00, Mr01, Mr11, Cr0, Cr1, w0, w1_, n41, w1, w2, dfa)

    def _tail(self, u0, u1, F00, F01, F10, F11, Mr00, Mr01, Mr11, Cr0, Cr1, w0, w1_, n41, w1, w2, dfa) -> tuple:
        """u → μ (3.23) → u_f (3.12) → τ∥ (5.8) from the state scalars; the tuple of :meth:`raw`."""
        det = F00 * F11 - F01 * F10
        r0, r1 = u0 - w0, u1 - w1_
        mu0 = (F11 * r0 - F01 * r1) / det  # (3.23)
        mu1 = (-F10 * r0 + F00 * r1) / det
        uf0 = Cr0 + Mr00 * mu0 + Mr01 * mu1  # (3.12)
        uf1 = Cr1 + Mr01 * mu0 + Mr11 * mu1
        # Br = N̂ᵀ B̂ (3.8): row 0 = wheel-rate coefficients, row 1 = steering coefficients.
        # Br Brᵀ is diagonal (the rows have disjoint supports): τ∥ = Brᵀ diag(1/g) u_f (5.8)
        a0 = uf0 / (n41 * n41 + 2.0 * w1 * w1 + 2.0 * w2 * w2 + 1.0)
        if self._n == 8:  # τ8 = [τs τδs τ1 τ2 τ3 τ4 τp τδp] (3.35)
            a1 = uf1 / (dfa * dfa + 1.0)
            tau = [n41 * a0, dfa * a1, w1 * a0, w2 * a0, w1 * a0, w2 * a0, a0, a1]
        else:  # τ7 = [τs τ1 τ2 τ3 τ4 τp τδp] (Remark 5.8)
            tau = [n41 * a0, w1 * a0, w2 * a0, w1 * a0, w2 * a0, a0, uf1]
        return (mu0, mu1, uf0, uf1, w0, w1_, tau, F00, F01, F10, F11, Mr00, Mr01, Mr11, Cr0, Cr1, n41, w1, w2, dfa)

    def shares_constants(self, est) -> bool:
        """True if ``est`` (a :class:`~rovertrac.estimation.TractionEstimator`) holds exactly the
        constants of this linearizer, so that :meth:`from_kinematics` of its kinematics equals
        :meth:`raw` bit for bit."""
        L, L0, c, Rw, l, k, r, mt, rx, ry, m33, Jwz, Jwy, xc, yc = est._c
        return (self._L, self._c, self._Rw, self._l, self._k, self._r, self._mt, self._rx, self._ry, self._m33,
                self._Jwz, self._Jwy) == (L, c, Rw, l, k, r, mt, rx, ry, m33, Jwz, Jwy)

    def from_kinematics(self, s, u0: float, u1: float) -> tuple:
        """:meth:`raw` from already computed state scalars ``s``
        (:meth:`rovertrac.estimation.TractionEstimator.kinematics` at the same θ, δp, η, by an
        estimator for which :meth:`shares_constants` holds): the same tuple, bit for bit
        (tests/test_perf_paths.py), without evaluating the state terms a second time.

        Mr, F and w = Ḟ η are taken as they are (the same expressions as in :meth:`raw`); Cr η
        row 1 is re-associated as in :meth:`raw` (the estimator groups its factors differently).
        """
        Jwz = self._Jwz
        F00, F01, F10, F11 = s.F00, s.F01, s.F10, s.F11
        Mr00, Mr01, Mr11 = s.Mr00, s.Mr01, s.Mr11
        n41, w1, w2, dfa = s.n41, s.w1, s.w2, s.dfa
        Cr0 = s.Cr0
        Cr1 = dfa * (Jwz * (s.nu_th + s.nu_ds)) + Jwz * s.nu_th  # as h_ds, h_dp of raw
        w0, w1_ = s.w0, s.w1o
        return self._tail(u0, u1, F00, F01, F10, F11, Mr00, Mr01, Mr11, Cr0, Cr1, w0, w1_, n41, w1, w2, dfa)
