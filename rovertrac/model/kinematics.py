"""The state kernel: the scalars of one rover state that a control step needs, once.

At yaw θ, port steering angle δp and quasi-velocities η = [ψ̇p, δ̇p] (the state of the
reduced models of §3.4 and §5.4; positions and wheel angles enter none of these terms)
:class:`StateKernel` evaluates, from closed forms of the matrix definitions:

* the Ackermann angle δs = fA(δp) (3.34) and its derivatives fA', fA'';
* the first column n of N̂ (3.36), (5.63) (wheel-spin ratios ψ̇/ψ̇p, θ̇/ψ̇p, the base
  velocity) and Ṅ̂ η (3.7) (the second column is fA' e_δs + e_δp, constant in time up to fA');
* the reduced model (3.8): Mr = N̂ᵀ M̂ N̂, Cr η = N̂ᵀ (M̂ Ṅ̂ η + Ĉ q̂̇), and Br = N̂ᵀ B̂, whose
  rows are [n41, n_left, n_right, n_left, n_right, 1, 0] (wheel spins) and e_δp (Remark 5.8);
* the output terms: F (3.47), ẏ = F η (3.21) and w = Ḟ η (3.20).

The result is a frozen :class:`StateScalars` (a NamedTuple of floats), computed once per
control step and read by the linearisation (:class:`rovertrac.linearize.FastLinearizer`), the
controller step, the estimator (:meth:`rovertrac.estimation.TractionEstimator.kinematics` is this
kernel; the controller hands its result on to the traction hook) and the ideal plant. The
matrix modules (:mod:`rovertrac.model.full`, :mod:`~rovertrac.model.tracking`,
:mod:`~rovertrac.model.traction`, :mod:`~rovertrac.model.output`) stay the readable
transcription of the thesis and the oracle: tests/test_kinematics.py compares the kernel's
terms with them on random states, the time derivatives (Ṅ̂ η, ẏ, w, fA', fA'') also with
finite differences along the motion.

Conventions: Q1/Q2 index maps in :mod:`rovertrac.wheels`; on Q1 θ follows (3.41), on Q2 it
is a coordinate; both give the same scalars at the same (θ, δp, η).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from rovertrac.model.full import _mass_terms, ackermann_terms
from rovertrac.params import RoverParams

__all__ = ["yaw_of_spins", "spins_at_yaw", "drive_speed", "fr_spin_ratio", "fr_spin_ratio_at", "drive_column",
           "KernelConstants", "StateScalars", "StateKernel"]


def yaw_of_spins(Rw_2c: float, psi1: float, psi2: float) -> float:
    """Yaw θ [rad] from the centre wheel spins ψ1 (CL), ψ2 (CR) [rad]: θ = Rw/(2c) (ψ2 − ψ1)
    (3.41), with ``Rw_2c`` = Rw/(2c) held by the caller."""
    return Rw_2c * (psi2 - psi1)  # (3.41)


def spins_at_yaw(c_Rw: float, psi1: float, psi2: float, yaw: float) -> tuple[float, float]:
    """(ψ1, ψ2) [rad] shifted symmetrically about their mean so that (3.41) gives ``yaw`` [rad]:
    ψ2 − ψ1 = 2c/Rw θ, with ``c_Rw`` = c/Rw held by the caller."""
    mean, half = 0.5 * (psi1 + psi2), c_Rw * yaw  # (3.41) solved for ψ2 − ψ1, halved
    return mean - half, mean + half


def drive_speed(r: float, L: float, c: float, sp: float, cp: float) -> tuple[float, float]:
    """(a, ∂a/∂δp) [m]: the base speed per unit ψ̇p of rows 1-2 of (3.36)/(3.45),
    a = (Rw/L)(L cos δp + c sin δp), with ``r`` = Rw/L and ``sp, cp`` = sin, cos δp."""
    return r * (L * cp + c * sp), r * (-L * sp + c * cp)  # (3.36)


def fr_spin_ratio(k: float, sp: float, cp: float, ss: float, cs: float, dfa: float) -> tuple[float, float]:
    """(N̂4,1, ∂N̂4,1/∂δp): ψ̇s/ψ̇p of (3.36) (= N4,1 of (5.63)) and its derivative in δp.

    ``sp, cp`` = sin, cos δp; ``ss, cs`` = sin, cos δs with δs = fA(δp); ``dfa`` = fA'(δp).
    """
    n41 = sp * (k * cs + ss) + cp * cs  # N̂4,1 (3.36)
    dn41 = cp * (k * cs + ss) + sp * (-k * ss + cs) * dfa - sp * cs - cp * ss * dfa
    return n41, dn41


def fr_spin_ratio_at(p: RoverParams, dp: float) -> tuple[float, float]:
    """:func:`fr_spin_ratio` at δp [rad] of the parameter set ``p`` (the matrix models' entry)."""
    k = 2.0 * p.geometry.c / p.geometry.L
    sp, cp = math.sin(dp), math.cos(dp)
    ds, dfa, _ = ackermann_terms(k, sp, cp)
    return fr_spin_ratio(k, sp, cp, math.sin(ds), math.cos(ds), dfa)



def drive_column(p: RoverParams, th: float, dp: float, thd: float = 0.0, dpd: float = 0.0
                 ) -> tuple[tuple[float, float, float, float, float], tuple[float, float, float, float, float]]:
    """The ψ̇p column of N that Q1 (3.45) and Q2 (5.63) share, and its rate along (θ̇, δ̇p).

    Returns ``(values, rates)``, each ``(ẋb, ẏb, ψ̇s, ψ̇1 = ψ̇3, ψ̇2 = ψ̇4)`` per unit ψ̇p:
    ẋb = a cos θ, ẏb = a sin θ with a = Rw/L (L cos δp + c sin δp), ψ̇s = n41 (the starboard
    front spin ratio), ψ̇1 = cos δp, ψ̇2 = 2c/L sin δp + cos δp (matrix models' entry).
    """
    g = p.geometry
    L, c = g.L, g.c
    sp, cp = math.sin(dp), math.cos(dp)
    st, ct = math.sin(th), math.cos(th)
    a, da = drive_speed(g.Rw / L, L, c, sp, cp)
    n41, dn41 = fr_spin_ratio_at(p, dp)
    values = (a * ct, a * st, n41, cp, 2.0 * c / L * sp + cp)
    rates = (da * dpd * ct - a * st * thd, da * dpd * st + a * ct * thd, dn41 * dpd, -sp * dpd,
             (2.0 * c / L * cp - sp) * dpd)
    return values, rates

class KernelConstants(NamedTuple):
    """Per-parameter constants of the kernel [m, kg, kg m, kg m²] (Appendix A)."""

    L: float  # front axle to centre axle
    L0: float  # centre axle to rear axle
    c: float  # half track
    Rw: float  # wheel radius
    l: float  # look-ahead distance of the output (3.46)
    k: float  # 2c/L (3.34)
    r: float  # Rw/L
    mt: float  # total mass, M̂1,1 = M̂2,2
    rx: float  # first moment of mass along body x
    ry: float  # first moment of mass along body y
    m33: float  # M̂3,3
    Jwz: float  # wheel inertia about the steering axis
    Jwy: float  # wheel inertia about the spin axis

    @classmethod
    def from_params(cls, p: RoverParams) -> "KernelConstants":
        g, m = p.geometry, p.inertia
        mt, rx, ry, m33 = _mass_terms(p)
        return cls(*(float(v) for v in (g.L, g.L0, g.c, g.Rw, g.l, 2.0 * g.c / g.L, g.Rw / g.L, mt, rx, ry, m33,
                                         m.Jwz, m.Jwy)))


class StateScalars(NamedTuple):
    """The kernel's terms at one (θ, δp, η) as floats (module docstring).

    θ, δp, δs [rad] with their sines/cosines (st, ct, sp, cp, ss, cs) and sa, ca of θ + δp;
    e0, e1 : η = [ψ̇p, δ̇p] [rad/s]; dfa : fA' (3.34).
    N̂ first column (3.36): a = (Rw/L)(L cδp + c sδp) (base speed / ψ̇p [m]), thp = θ̇/ψ̇p =
    (Rw/L) sδp, n41 = ψ̇s/ψ̇p (FR), n_left = ψ̇1/ψ̇p = ψ̇3/ψ̇p (CL, RL), n_right = ψ̇2/ψ̇p = ψ̇4/ψ̇p
    (CR, RR); these with 1 (FL) are the wheel-spin row of Br.
    Ṅ̂ η (3.7), entries in q̂ order: nu_x, nu_y [m/s²], nu_th, nu_s, nu_ds, nu_1 (= ψ3),
    nu_2 (= ψ4) [rad/s²].
    m13, m23 : M̂1,3, M̂2,3 [kg m]; cq_x, cq_y : Ĉ q̂̇ [N] (its other entries are 0).
    Mr00, Mr01, Mr11 [kg m²] and Cr0, Cr1 (= Cr η) [N m] of (3.8).
    F00..F11 (3.47); ydot_x, ydot_y = F η [m/s] (3.21); w_x, w_y = Ḟ η [m/s²] (3.20), world frame.
    """

    th: float
    st: float
    ct: float
    dp: float
    sp: float
    cp: float
    ds: float
    ss: float
    cs: float
    e0: float
    e1: float
    n41: float
    n_left: float
    n_right: float
    dfa: float
    a: float
    thp: float
    nu_x: float
    nu_y: float
    nu_th: float
    nu_s: float
    nu_ds: float
    nu_1: float
    nu_2: float
    m13: float
    m23: float
    cq_x: float
    cq_y: float
    Mr00: float
    Mr01: float
    Mr11: float
    Cr0: float
    Cr1: float
    sa: float
    ca: float
    F00: float
    F01: float
    F10: float
    F11: float
    ydot_x: float
    ydot_y: float
    w_x: float
    w_y: float

    @classmethod
    def from_state(cls, p: RoverParams, theta: float, delta_p: float, eta) -> "StateScalars":
        """The kernel at yaw ``theta`` [rad], ``delta_p`` [rad], ``eta`` = (ψ̇p, δ̇p) [rad/s]."""
        return StateKernel(p)(float(theta), float(delta_p), float(eta[0]), float(eta[1]))

    # ---- the same terms as arrays (for tests and readers; the hot path uses the floats) ----
    def Mr(self) -> np.ndarray:
        """(2, 2) [kg m²] (3.8)."""
        return np.array([[self.Mr00, self.Mr01], [self.Mr01, self.Mr11]])

    def Cr_eta(self) -> np.ndarray:
        """(2,) [N m] Cr η (3.8)."""
        return np.array([self.Cr0, self.Cr1])

    def Br(self, n_inputs: int = 7) -> np.ndarray:
        """(2, s) = N̂ᵀ B̂ (3.8): τ8 (3.35) or τ7 (Remark 5.8) columns."""
        n41, nl, nr = self.n41, self.n_left, self.n_right
        if n_inputs == 8:
            return np.array([[n41, 0.0, nl, nr, nl, nr, 1.0, 0.0], [0.0, self.dfa, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])
        if n_inputs == 7:
            return np.array([[n41, nl, nr, nl, nr, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]])
        raise ValueError(f"n_inputs must be 7 or 8, got {n_inputs}")

    def F(self) -> np.ndarray:
        """(2, 2) decoupling matrix (3.47)."""
        return np.array([[self.F00, self.F01], [self.F10, self.F11]])

    def w(self) -> np.ndarray:
        """(2,) [m/s²] drift w = Ḟ η (3.20), world frame."""
        return np.array([self.w_x, self.w_y])

    def null_hat(self) -> np.ndarray:
        """N̂ (11, 2) (3.36) in q̂ order, columns [n, fA' e_δs + e_δp]."""
        nl, nr = self.n_left, self.n_right
        N = np.zeros((11, 2))
        N[:, 0] = (self.a * self.ct, self.a * self.st, self.thp, self.n41, 0.0, nl, nr, nl, nr, 1.0, 0.0)  # (3.36)
        N[4, 1] = self.dfa
        N[10, 1] = 1.0
        return N

    def null_hat_dot_eta(self) -> np.ndarray:
        """Ṅ̂ η (11,) (3.7) in q̂ order."""
        return np.array([self.nu_x, self.nu_y, self.nu_th, self.nu_s, self.nu_ds, self.nu_1, self.nu_2, self.nu_1,
                         self.nu_2, 0.0, 0.0])


_new_scalars = tuple.__new__


class StateKernel:
    """Evaluates :class:`StateScalars` for one parameter set (constants held; immutable).

    ``kernel(θ, δp, ψ̇p, δ̇p)`` with floats [rad], [rad/s]. M̂ enters through its nonzero
    couplings only (Appendix A: the base block, the yaw row and the steering inertia Jwz);
    Ĉ with the sign of Lagrange's equations (thesis-errata item 2, tests/test_model_full.py).
    """

    __slots__ = ("const",)

    def __init__(self, p: RoverParams) -> None:
        object.__setattr__(self, "const", KernelConstants.from_params(p))

    def __setattr__(self, name, value):
        raise AttributeError("StateKernel is immutable")

    def ackermann(self, dp: float) -> tuple[float, float, float]:
        """(fA, fA', fA'') at δp [rad] (3.34)."""
        return ackermann_terms(self.const.k, math.sin(dp), math.cos(dp))

    def look_ahead(self, s: StateScalars, xb: float, yb: float) -> tuple[float, float]:
        """y (3.46) [m], world frame, of the body origin (xb, yb) at the state ``s``."""
        L, c, l = self.const.L, self.const.c, self.const.l
        return (xb + L * s.ct - c * s.st + l * s.ca,  # (3.46)
                yb + L * s.st + c * s.ct + l * s.sa)

    def __call__(self, th: float, dp: float, e0: float, e1: float) -> StateScalars:
        L, L0, c, Rw, l, k, r, mt, rx, ry, m33, Jwz, Jwy = self.const
        sp, cp = math.sin(dp), math.cos(dp)
        st, ct = math.sin(th), math.cos(th)
        ds, dfa, d2fa = ackermann_terms(k, sp, cp)  # (3.34)
        ss, cs = math.sin(ds), math.cos(ds)
        # first column of N̂ (3.36) and its δp-derivatives
        a, da = drive_speed(r, L, c, sp, cp)
        thp = r * sp
        n41, dn41 = fr_spin_ratio(k, sp, cp, ss, cs, dfa)
        n_left, n_right = cp, k * sp + cp
        thd = thp * e0  # θ̇
        # M̂ couplings (Appendix A)
        m13 = -rx * st - ry * ct
        m23 = rx * ct - ry * st
        bx, by = a * ct, a * st  # base velocity / ψ̇p
        Mr00 = (mt * (bx * bx + by * by) + 2.0 * thp * (m13 * bx + m23 * by) + m33 * thp * thp
                + Jwy * (n41 * n41 + 2.0 * n_left * n_left + 2.0 * n_right * n_right + 1.0))  # Mr = N̂ᵀ M̂ N̂ (3.8)
        Mr01 = Jwz * thp * (dfa + 1.0)
        Mr11 = Jwz * (dfa * dfa + 1.0)
        # Ṅ̂ η (3.7); the δs entry is J̇ of the inclusion: fA'' δ̇p²
        nu_x = (da * e1 * ct - a * st * thd) * e0
        nu_y = (da * e1 * st + a * ct * thd) * e0
        nu_th = r * cp * e1 * e0
        nu_s = dn41 * e1 * e0
        nu_ds = d2fa * e1 * e1
        nu_1 = -sp * e1 * e0
        nu_2 = (k * cp - sp) * e1 * e0
        # Ĉ q̂̇ = θ̇ ∂M̂/∂θ q̂̇ − ½ e3 q̂̇ᵀ ∂M̂/∂θ q̂̇ (Appendix A, corrected sign): base rows only,
        # the yaw entry cancels
        cq_x = thd * (-rx * ct + ry * st) * thd
        cq_y = thd * (-rx * st - ry * ct) * thd
        # Cr η = N̂ᵀ h with h = M̂ Ṅ̂ η + Ĉ q̂̇ (3.8)
        h_x = mt * nu_x + m13 * nu_th + cq_x
        h_y = mt * nu_y + m23 * nu_th + cq_y
        h_th = m13 * nu_x + m23 * nu_y + m33 * nu_th + Jwz * nu_ds
        h_ds = Jwz * (nu_th + nu_ds)
        h_dp = Jwz * nu_th
        Cr0 = bx * h_x + by * h_y + thp * h_th + Jwy * (n41 * nu_s + 2.0 * n_left * nu_1 + 2.0 * n_right * nu_2)
        Cr1 = dfa * h_ds + h_dp
        # F (3.47), ẏ = F η (3.21), w = Ḟ η (3.20)
        ph = th + dp
        sa, ca = math.sin(ph), math.cos(ph)
        F00 = r * (L * ca - l * sa * sp)
        F01 = -l * sa
        F10 = r * (L * sa + l * ca * sp)
        F11 = l * ca
        phd = thd + e1  # θ̇ + δ̇p
        w_x = r * (-L * sa * phd - l * (ca * phd * sp + sa * cp * e1)) * e0 + (-l * ca * phd) * e1
        w_y = r * (L * ca * phd + l * (-sa * phd * sp + ca * cp * e1)) * e0 + (-l * sa * phd) * e1
        return _new_scalars(StateScalars, (th, st, ct, dp, sp, cp, ds, ss, cs, e0, e1, n41, n_left, n_right, dfa, a,
                                           thp, nu_x, nu_y, nu_th, nu_s, nu_ds, nu_1, nu_2, m13, m23, cq_x, cq_y,
                                           Mr00, Mr01, Mr11, Cr0, Cr1, sa, ca, F00, F01, F10, F11,
                                           F00 * e0 + F01 * e1, F10 * e0 + F11 * e1, w_x, w_y))
