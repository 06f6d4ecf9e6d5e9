"""The ideal plant: the exact constrained rover dynamics, no slip by construction.

The state is ``x = (q̂ (11,), η (2,))`` with ``q̂̇ = N̂(q̂) η`` ((3.36); ``N̂`` depends on θ
and δp only) and η from the projected equations of motion (3.2) → (3.8)::

    N̂ᵀ M̂t N̂ η̇ = N̂ᵀ (B̂ τ + Q_ext − h − M̂t Ṅ̂ η),     h = Ĉ q̂̇ + Δh,

where ``M̂t = M̂ + ΔM̂`` and ``Δh``, ``Q_ext`` carry the Ch. 4 uncertainties (4.41)-(4.45)
(each switchable, :class:`IdealUncertainty`). Integrating q̂ (not q of Q1) keeps the
integration constants of the holonomic constraints (3.37)-(3.40) free, so any q̂0 that
satisfies Ackermann (3.34) is a valid start. Fixed-step RK4 at ``dt`` with the torque held.

Uncertainty model (amplitudes in :class:`rovertrac.params.Uncertainty`, Table 4.1). The
inertial forces of the added masses are derived exactly from their kinematics (point mass m
at a body-frame point r: generalised force ``m Jᵥᵀ a + ṁ Jᵥᵀ v``, Lagrange with the thesis'
time-varying masses), which departs from the printed (4.42)-(4.43) in three places:

* unbalanced port-centre wheel: mass ``mu(t)`` at body point ``(Ru cos ψ1, c, −Ru sin ψ1)``;
  the kinetic energy gives ΔM̂1,6 = −mu Ru cosθ sinψ1, ΔM̂2,6 = −mu Ru sinθ sinψ1 and
  ΔM̂3,6 = c mu Ru sinψ1 (printed: −mu Ru sinψ1, 0, c mu Ru cosθ sinψ1 — the cos θ sits in
  the wrong entry), plus the small moment-arm terms of the offset ``Ru cos ψ1``;
  gravity (4.44) ``−mu gu Ru cos ψ1`` on ψ1 as printed;
* payload ``ml`` at ``(xl(t), yl(t))`` with ``Izl(t)``: its relative velocity and
  acceleration in the body frame enter exactly (the print models them by ∂ΔM̂/∂ρ ρ̇ only);
* rear lateral friction: force ``−ϖr sgn(θ̇)`` along Ĵd (4.45), as printed (default); note
  that it pushes the rear axle the way it slides, ``rear_lateral_dissipative=True`` flips it.

tests/test_ideal_plant.py checks M̂t against the kinetic energy and the DAE residual.

Multipliers and forces (:meth:`IdealPlant.truth`): ``extra["lambda_hat"]`` (9,) are the
multipliers of Â (3.33) in its row order [Ackermann, lateral FL, lateral centre, long FL
FR CL CR RL RR], solved from the full 11-coordinate system (3.2) at the current state and
held torque: ``λ̂ = (Â Âᵀ)⁻¹ Â (M̂t q̂̈ + h − B̂ τ − Q_ext)``. A longitudinal multiplier is
the ground force on that wheel along its rolling direction [N] (row ``[cos, sin, arm, −Rw]``
is the virtual work of such a force at the contact point); the FL lateral multiplier is the
lateral force on FL. Splits (the rigid model is statically indeterminate there):

* the centre lateral multiplier (one constraint for both parallel centre wheels, Remark 3.6)
  is split equally between CL and CR;
* FR's lateral constraint is dependent (Remark 3.6) and not in Â, so FR's lateral force is
  reported as 0 (all front lateral force on FL, as Â implies);
* the rear wheels have no lateral constraint: their lateral force is the Ch. 4 friction
  disturbance (split equally), else 0.

Normal forces are not modelled by a planar plant: ``force_wheel[:, 2]`` is NaN.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from rovertrac.measurement import Measurement
from rovertrac.model import full
from rovertrac.model.kinematics import StateKernel
from rovertrac.params import RoverParams
from rovertrac.wheels import TAU8_OF_WHEEL
from sil.plants.truth import Truth

__all__ = ["IdealUncertainty", "IdealPlant", "uncertain_terms"]


@dataclass(frozen=True)
class IdealUncertainty:
    """Switches for the Ch. 4 effects (4.41)-(4.45); amplitudes come from ``params.uncertainty``."""

    payload: bool = False  # moving payload ml, (xl, yl)(t), Izl(t)
    unbalanced_wheel: bool = False  # mass mu(t) at radius Ru on the port centre wheel
    rear_lateral: bool = False  # lateral friction −ϖr sgn(θ̇) on the rear wheels (4.45)
    # The printed force −ϖr sgn(θ̇) along Ĵd (4.45) points the way the rear axle slides
    # (its lateral velocity is −L0 θ̇), so it injects power; True uses +ϖr sgn(θ̇), a force
    # that opposes the sliding (tests/test_ideal_plant.py::test_rear_lateral_friction_sign).
    rear_lateral_dissipative: bool = False
    # "kinematic": inertial forces of the added masses from their exact kinematics (default);
    # "printed": ΔM̂ exactly as printed in (4.42), with the forces of Lagrange's equations for
    # that ΔM̂ (dΔM̂/dt q̂̇ − ½ ∂(q̂̇ᵀ ΔM̂ q̂̇)/∂q̂, the ρ̇ terms of (4.43) included), a
    # sensitivity variant for comparing with the thesis' numbers.
    inertia_model: str = "kinematic"

    def __post_init__(self) -> None:
        if self.inertia_model not in ("kinematic", "printed"):
            raise ValueError(f"inertia_model: must be 'kinematic' or 'printed', got {self.inertia_model!r}")

    @classmethod
    def all(cls, **kw) -> "IdealUncertainty":
        """Every effect on (keyword overrides, e.g. ``inertia_model="printed"``)."""
        return cls(payload=True, unbalanced_wheel=True, rear_lateral=True, **kw)

    @property
    def any(self) -> bool:
        return self.payload or self.unbalanced_wheel or self.rear_lateral


def _unbalanced_mass(u, t: float) -> tuple[float, float]:
    """(mu, ṁu) [kg, kg/s] of the unbalanced port-centre wheel mass at t [s] (Table 4.1)."""
    return u.mu0 - u.mu_amp * math.cos(u.w_mu * t), u.mu_amp * u.w_mu * math.sin(u.w_mu * t)


def _payload_inertia(u, t: float) -> tuple[float, float]:
    """(Izl, İzl) [kg m², kg m²/s] of the moving payload at t [s] (Table 4.1)."""
    return u.Izl0 - u.Izl_amp * math.cos(u.w_Izl * t), u.Izl_amp * u.w_Izl * math.sin(u.w_Izl * t)


def _payload_position(u, t: float):
    """The payload's body-frame position (xl, yl) [m] at t [s] (Table 4.1) and its first two time
    derivatives, each an (x, y) pair."""
    w = u.w_payload
    cw, sw = math.cos(w * t), math.sin(w * t)
    r = (u.xl_amp * cw, u.yl_amp * sw)
    return r, (-u.xl_amp * w * sw, u.yl_amp * w * cw), (-w * w * r[0], -w * w * r[1])


def _point_mass(dM, dh, m, mdot, r, rd_t, rdd_t, jr, jrd_qd, th, thd, qd, col=None, z=None):
    """Add the generalised mass and bias of a point mass at body-frame point r(q̂, t) (in place).

    Parameters
    ----------
    dM : (11, 11), dh : (11,) accumulators.
    m, mdot : [kg], [kg/s] mass and its rate.
    r : (x, y) body-frame position [m]; rd_t, rdd_t : (x, y) its explicit-time velocity and
        acceleration (payload motion).
    col : index of the one coordinate (a wheel angle) that moves the point in the body, or None;
        jr : (x, y) ∂ṙ/∂q̂̇_col; jrd_qd : (x, y) (d/dt jr) q̂̇_col. So ṙ = jr q̂̇_col + rd_t and
        r̈ = jr q̂̈_col + jrd_qd + rdd_t.
    z : optional (jz, z̈ bias): vertical motion with ż = jz q̂̇_col.

    The inertial force ΔM q̂̈ + Δh = m Jᵥᵀ a + ṁ Jᵥᵀ v, with v = v_b + θ̇ R S r + R ṙ and
    a = a_b + θ̈ R S r − θ̇² R r + 2 θ̇ R S ṙ + R r̈ (S the 90° rotation).
    """
    c, s = math.cos(th), math.sin(th)
    rx, ry = r
    # columns of the velocity Jacobian (world frame): x → (1, 0), y → (0, 1), θ → R S r, col → R jr
    tx, ty = c * (-ry) - s * rx, s * (-ry) + c * rx
    qc = float(qd[col]) if col is not None else 0.0
    kx, ky = (c * jr[0] - s * jr[1], s * jr[0] + c * jr[1]) if col is not None else (0.0, 0.0)
    rdx, rdy = jr[0] * qc + rd_t[0], jr[1] * qc + rd_t[1]  # ṙ
    # bias acceleration (world): −θ̇² R r + 2 θ̇ R S ṙ + R (r̈_t + jrd_qd)
    bx, by = -thd * thd * rx - 2.0 * thd * rdy + rdd_t[0] + jrd_qd[0], -thd * thd * ry + 2.0 * thd * rdx + rdd_t[1] + jrd_qd[1]
    ax, ay = c * bx - s * by, s * bx + c * by
    # velocity (world) for the ṁ term
    vx = qd[0] + tx * qd[2] + c * rd_t[0] - s * rd_t[1] + kx * qc
    vy = qd[1] + ty * qd[2] + s * rd_t[0] + c * rd_t[1] + ky * qc
    fx, fy = m * ax + mdot * vx, m * ay + mdot * vy  # generalised through Jᵥᵀ
    dM[0, 0] += m
    dM[1, 1] += m
    dM[0, 2] += m * tx
    dM[2, 0] += m * tx
    dM[1, 2] += m * ty
    dM[2, 1] += m * ty
    dM[2, 2] += m * (tx * tx + ty * ty)
    dh[0] += fx
    dh[1] += fy
    dh[2] += tx * fx + ty * fy
    if col is not None:
        dM[0, col] += m * kx
        dM[col, 0] += m * kx
        dM[1, col] += m * ky
        dM[col, 1] += m * ky
        dM[2, col] += m * (tx * kx + ty * ky)
        dM[col, 2] += m * (tx * kx + ty * ky)
        dM[col, col] += m * (kx * kx + ky * ky)
        dh[col] += kx * fx + ky * fy
        if z is not None:
            jz, az_b = z
            dM[col, col] += m * jz * jz
            dh[col] += jz * (m * az_b + mdot * jz * qc)


def _printed_inertia(p: RoverParams, unc: IdealUncertainty, t: float, qhat: np.ndarray, qhat_dot: np.ndarray):
    """ΔM̂ of (4.42) as printed and the Lagrange force dΔM̂/dt q̂̇ − ½ ∂(q̂̇ᵀ ΔM̂ q̂̇)/∂q̂ (11,)."""
    u, c = p.uncertainty, p.geometry.c
    th, psi = float(qhat[2]), float(qhat[5])
    qd = qhat_dot
    thd, psid = float(qd[2]), float(qd[5])
    st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(psi), math.cos(psi)
    ml = mld = xl = xld = yl = yld = Iz = Izd = 0.0
    if unc.payload:
        ml = u.ml
        (xl, yl), (xld, yld), _ = _payload_position(u, t)
        Iz, Izd = _payload_inertia(u, t)
    mu = mud = Ru = 0.0
    if unc.unbalanced_wheel:
        mu, mud = _unbalanced_mass(u, t)
        Ru = u.Ru
    dM = np.zeros((11, 11))
    b, bd = c * mu + ml * yl, c * mud + ml * yld + mld * yl
    dM[0, 0] = dM[1, 1] = ml + mu  # (4.42)
    dM[0, 2] = dM[2, 0] = -ml * xl * st - b * ct
    dM[0, 5] = dM[5, 0] = -mu * Ru * sp
    dM[1, 2] = dM[2, 1] = ml * xl * ct - b * st
    dM[2, 2] = Iz + c * c * mu + ml * (xl * xl + yl * yl)
    dM[2, 5] = dM[5, 2] = c * mu * Ru * ct * sp
    dM[5, 5] = mu * Ru * Ru
    # time derivatives along the motion and the explicit time (ρ̇ terms of (4.43))
    D = np.zeros((11, 11))
    D[0, 0] = D[1, 1] = mud
    D[0, 2] = D[2, 0] = -ml * xld * st - ml * xl * ct * thd - bd * ct + b * st * thd
    D[0, 5] = D[5, 0] = -mud * Ru * sp - mu * Ru * cp * psid
    D[1, 2] = D[2, 1] = ml * xld * ct - ml * xl * st * thd - bd * st - b * ct * thd
    D[2, 2] = Izd + c * c * mud + 2.0 * ml * (xl * xld + yl * yld)
    D[2, 5] = D[5, 2] = c * Ru * (mud * ct * sp - mu * st * thd * sp + mu * ct * cp * psid)
    D[5, 5] = mud * Ru * Ru
    h = D @ qd
    x1, x2, x3, x6 = float(qd[0]), float(qd[1]), thd, psid
    dth = (2.0 * x1 * x3 * (-ml * xl * ct + b * st) + 2.0 * x2 * x3 * (-ml * xl * st - b * ct)
           + 2.0 * x3 * x6 * (-c * mu * Ru * st * sp))  # ∂(q̂̇ᵀ ΔM̂ q̂̇)/∂θ
    dpsi = 2.0 * x1 * x6 * (-mu * Ru * cp) + 2.0 * x3 * x6 * (c * mu * Ru * ct * cp)  # ∂/∂ψ1
    h[2] -= 0.5 * dth
    h[5] -= 0.5 * dpsi
    return dM, h


def uncertain_terms(p: RoverParams, unc: IdealUncertainty, t: float, qhat: np.ndarray, qhat_dot: np.ndarray):
    """(ΔM̂ (11, 11), Δh (11,), Q_ext (11,)) of the Ch. 4 uncertainties at time t [s].

    Inertial force of the added bodies: ΔM̂ q̂̈ + Δh; external generalised force Q_ext
    (gravity on the unbalanced mass (4.44), rear friction (4.45)).
    """
    u, g = p.uncertainty, p.geometry
    dM = np.zeros((11, 11))
    dh = np.zeros(11)
    Q = np.zeros(11)
    th, thd = float(qhat[2]), float(qhat_dot[2])
    if unc.inertia_model == "printed" and (unc.payload or unc.unbalanced_wheel):
        dM, dh = _printed_inertia(p, unc, t, qhat, qhat_dot)
        if unc.unbalanced_wheel:
            mu = _unbalanced_mass(u, t)[0]
            Q[5] += mu * p.inertia.gu * u.Ru * math.cos(float(qhat[5]))  # −Δĝ (4.44)
    elif unc.payload:
        r, rd, rdd = _payload_position(u, t)
        _point_mass(dM, dh, u.ml, 0.0, r, rd, rdd, (0.0, 0.0), (0.0, 0.0), th, thd, qhat_dot)
        Iz, Izd = _payload_inertia(u, t)
        dM[2, 2] += Iz
        dh[2] += Izd * thd  # d/dt(Izl θ̇) = Izl θ̈ + İzl θ̇ (Table 4.1 İzl)
    if unc.unbalanced_wheel and unc.inertia_model == "kinematic":
        mu, mud = _unbalanced_mass(u, t)
        psi, psid = float(qhat[5]), float(qhat_dot[5])
        sp, cp = math.sin(psi), math.cos(psi)
        Ru = u.Ru
        # body point (Ru cos ψ1, c, −Ru sin ψ1): ṙx = −Ru sin ψ1 ψ̇1, ż = −Ru cos ψ1 ψ̇1
        _point_mass(dM, dh, mu, mud, (Ru * cp, g.c), (0.0, 0.0), (0.0, 0.0), (-Ru * sp, 0.0),
                    (-Ru * cp * psid * psid, 0.0), th, thd, qhat_dot, col=5, z=(-Ru * cp, Ru * sp * psid * psid))
        Q[5] += mu * p.inertia.gu * Ru * cp  # −Δĝ (4.44)
    if unc.rear_lateral and thd != 0.0:
        force = -u.rear_lateral_N * math.copysign(1.0, thd)  # −ϖr sgn(θ̇) (4.45) as printed
        if unc.rear_lateral_dissipative:
            force = -force
        Q[0] += -math.sin(th) * force  # Ĵd (4.45)
        Q[1] += math.cos(th) * force
        Q[2] += -g.L0 * force
    return dM, dh, Q


class IdealPlant:
    """Exact constrained plant (plant contract of docs/architecture.md).

    Parameters
    ----------
    params : rover parameters.
    dt : [s] physics step (RK4, torque held over the step).
    n_inputs : 8 (Ch. 4: both steering torques act) or 7 (Remark 5.8: τ_steer[FR] is ignored;
        Ackermann holds exactly either way).
    uncertainty : which Ch. 4 effects act (default none).
    qhat0 : (11,) initial q̂ (3.32); default zeros. δs is set to fA(δp).
    eta0 : (2,) initial [ψ̇p, δ̇p] [rad/s]; default zeros.
    """

    def __init__(self, params: RoverParams, dt: float = 1e-3, n_inputs: int = 7,
                 uncertainty: IdealUncertainty = IdealUncertainty(), qhat0: np.ndarray | None = None,
                 eta0: np.ndarray | None = None) -> None:
        if n_inputs not in (7, 8):
            raise ValueError(f"n_inputs must be 7 or 8, got {n_inputs}")
        if not (dt > 0 and math.isfinite(dt)):
            raise ValueError(f"dt must be > 0, got {dt}")
        self.params = params
        self.dt = float(dt)
        self.n_inputs = int(n_inputs)
        self.uncertainty = uncertainty
        self._qhat0 = None if qhat0 is None else np.array(qhat0, dtype=float).reshape(11)
        self._eta0 = np.zeros(2) if eta0 is None else np.array(eta0, dtype=float).reshape(2)
        self._B = full.input_matrix(8)
        self._kernel = StateKernel(params)  # N̂ (3.36), Ṅ̂ η (3.7), Ĉ q̂̇ at a state
        self.reset()

    # ---- state ---------------------------------------------------------------------------
    def reset(self, qhat0: np.ndarray | None = None, eta0: np.ndarray | None = None) -> None:
        """Back to t = 0 at qhat0 (else the constructor's)."""
        q = self._qhat0 if qhat0 is None else np.array(qhat0, dtype=float).reshape(11)
        q = np.zeros(11) if q is None else q.copy()
        q[4] = self._kernel.ackermann(float(q[10]))[0]  # (3.34)
        self._q = q
        self._eta = (self._eta0 if eta0 is None else np.array(eta0, dtype=float).reshape(2)).copy()
        self.t = 0.0
        self._tau8 = np.zeros(8)
        self.steps = 0
        self._now_key = None  # the state of _now_val (_now): computed again when the state changes
        self._now_val = None
        self._terms_key = None  # the state of _terms_val (_state_now)
        self._terms_val = None
        self._step_forces: deque[np.ndarray] = deque(maxlen=4096)  # (6, 3) forces of each step since the last hold_truth()

    @property
    def qhat(self) -> np.ndarray:
        return self._q.copy()

    @property
    def eta(self) -> np.ndarray:
        return self._eta.copy()

    @property
    def qhat_dot(self) -> np.ndarray:
        return self._state(self._q, self._eta).null_hat() @ self._eta

    def kinetic_energy(self) -> float:
        """[J] of the nominal rover (body + wheels), ½ q̂̇ᵀ M̂ q̂̇."""
        return full.kinetic_energy(self.params, self._q, self.qhat_dot)

    # ---- dynamics ------------------------------------------------------------------------
    def _tau8_from(self, tau_wheels, tau_steer) -> np.ndarray:
        tw = np.asarray(tau_wheels, dtype=float).reshape(6)
        ts = np.asarray(tau_steer, dtype=float).reshape(2)
        tau8 = np.empty(8)
        tau8[TAU8_OF_WHEEL] = tw
        tau8[7] = ts[0]  # τδp (FL)
        tau8[1] = ts[1] if self.n_inputs == 8 else 0.0  # τδs (FR), only with 8 inputs
        return tau8

    def _state(self, qh: np.ndarray, eta: np.ndarray):
        """The kernel's terms at yaw q̂[2], δp = q̂[10] and η (rovertrac.model.kinematics)."""
        return self._kernel(float(qh[2]), float(qh[10]), float(eta[0]), float(eta[1]))

    def _terms(self, t: float, qh: np.ndarray, eta: np.ndarray):
        """The torque-free terms of :meth:`_accel` at a state: (N̂, Ṅ̂ η, q̂̇, M̂t, h, Q_ext or None,
        N̂ᵀ M̂t, N̂ᵀ M̂t N̂); the arrays are not written afterwards (shared through :meth:`_state_now`)."""
        p = self.params
        s = self._state(qh, eta)
        N, nu = s.null_hat(), s.null_hat_dot_eta()  # (3.36), (3.7)
        qd = N @ eta
        M = full.mass_matrix(p, s.th)
        h = np.zeros(11)
        h[0], h[1] = s.cq_x, s.cq_y  # Ĉ q̂̇ (Appendix A, corrected sign): only the base rows
        Qx = None
        if self.uncertainty.any:
            dM, dh, Qx = uncertain_terms(p, self.uncertainty, t, qh, qd)
            M = M + dM
            h = h + dh
        NtM = N.T @ M
        return N, nu, qd, M, h, Qx, NtM, NtM @ N

    def _accel(self, t: float, qh: np.ndarray, eta: np.ndarray, tau8: np.ndarray, terms=None):
        """(q̂̇, η̇, q̂̈, M̂t, h, Q) at a state (``terms``: its :meth:`_terms`, if already computed)."""
        N, nu, qd, M, h, Qx, NtM, Mr = self._terms(t, qh, eta) if terms is None else terms
        Q = self._B @ tau8
        if Qx is not None:
            Q = Q + Qx
        rhs = N.T @ (Q - h) - NtM @ nu
        a, b, c, d = Mr[0, 0], Mr[0, 1], Mr[1, 0], Mr[1, 1]
        det = a * d - b * c
        eta_dot = np.array([(d * rhs[0] - b * rhs[1]) / det, (-c * rhs[0] + a * rhs[1]) / det])  # (3.8) / (4.2)
        qdd = N @ eta_dot + nu  # (3.7)
        return qd, eta_dot, qdd, M, h, Q

    def _state_key(self) -> tuple:
        """The current state as the memos key it: time, q̂ and η by their bytes, the parameter set."""
        return (self.t, self._q.tobytes(), self._eta.tobytes(), id(self.params), id(self.uncertainty))

    def _state_now(self):
        """(:meth:`_terms`, Â, Â Âᵀ) at the current state, computed once per state: the step that
        starts from it and the readouts of it (at the held torque, :meth:`_now`) share them. The key
        is the state's bytes (a state set from outside is seen); the same numbers as without it."""
        key = self._state_key()
        if self._terms_key != key:
            A = full.constraint_matrix(self.params, self._q)
            self._terms_val = (self._terms(self.t, self._q, self._eta), A, A @ A.T)
            self._terms_key = key
        return self._terms_val

    def _now(self):
        """(``_accel`` at the current state and held torque, λ̂ there): the sensors, the truth, the
        multipliers and the DAE residual of one state all need them; computed once per state (the
        key is the state's bytes, so a state set from outside is seen), the same numbers."""
        key = (self._state_key(), self._tau8.tobytes())
        if self._now_key != key:
            terms, A, AAt = self._state_now()
            acc = self._accel(self.t, self._q, self._eta, self._tau8, terms)
            _, _, qdd, M, h, Q = acc
            self._now_val = (acc, A, np.linalg.solve(AAt, A @ (M @ qdd + h - Q)))  # (3.2)
            self._now_key = key
        return self._now_val

    def step(self, tau_wheels: np.ndarray, tau_steer: np.ndarray) -> None:
        """Advance one RK4 step of dt with the torques held. tau_wheels (6,) FL..RR [N m];
        tau_steer (2,) [FL, FR] [N m] (FR ignored with 7 inputs)."""
        tau8 = self._tau8_from(tau_wheels, tau_steer)
        self._tau8 = tau8
        dt, t, q, e = self.dt, self.t, self._q, self._eta
        f = self._accel
        terms, A, AAt = self._state_now()  # the start state's torque-free terms (the sensors' of it, if read)
        k1q, k1e, qdd1, M1, h1, Q1 = f(t, q, e, tau8, terms)
        lam = np.linalg.solve(AAt, A @ (M1 @ qdd1 + h1 - Q1))  # (3.2) at the step's start state and torque
        self._step_forces.append(self._wheel_forces(lam, float(k1q[2])))
        k2q, k2e, *_ = f(t + dt / 2, q + dt / 2 * k1q, e + dt / 2 * k1e, tau8)
        k3q, k3e, *_ = f(t + dt / 2, q + dt / 2 * k2q, e + dt / 2 * k2e, tau8)
        k4q, k4e, *_ = f(t + dt, q + dt * k3q, e + dt * k3e, tau8)
        q = q + dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q)
        q[4] = self._kernel.ackermann(float(q[10]))[0]  # keep (3.34) exact against round-off
        self._q = q
        self._eta = e + dt / 6.0 * (k1e + 2 * k2e + 2 * k3e + k4e)
        self.steps += 1
        self.t = self.steps * dt

    # ---- outputs -------------------------------------------------------------------------
    def sensors(self) -> Measurement:
        """A perfect Measurement of the current state (gyro = [0, 0, θ̇]; accel = specific
        force in the body frame, planar acceleration plus gu up)."""
        (qd, _, qdd, *_), _, _ = self._now()
        qd = qd.copy()  # handed out in the Measurement
        th = self._q[2]
        c, s = math.cos(th), math.sin(th)
        acc_body = np.array([c * qdd[0] + s * qdd[1], -s * qdd[0] + c * qdd[1], self.params.inertia.gu])
        susp, tw = self.suspension_model()
        return Measurement.from_qhat(self.t, self._q, qd, gyro=np.array([0.0, 0.0, qd[2]]), accel=acc_body,
                                     suspension=susp, suspension_rate=np.zeros(6), wheel_torque=tw)

    def suspension_model(self) -> tuple[np.ndarray, np.ndarray]:
        """(deflection (6,) [m], wheel torque (6,) [N m]) FL..RR of the plant's model: the planar
        plant has no suspension travel, so its springs are those of the quasi-static model (5.64)-
        (5.69): each carries the normal force (5.15) at the plant's true multipliers and held
        torque less the wheel's weight, d_i = (N_i − ww) / k_i; with no damper motion
        (``suspension_rate`` 0). The wheel torque is the held one (this plant has no motor limit)."""
        from rovertrac.estimation import normal_force_model, normal_forces, normal_to_wheels
        from rovertrac.wheels import wheels_to_tau7

        p = self.params
        if getattr(self, "_nfm", None) is None:
            self._nfm = normal_force_model(p)
        lam9 = self.multipliers()
        tw = self._tau8[TAU8_OF_WHEEL]
        n = normal_to_wheels(normal_forces(self._nfm, p, float(self._q[10]), lam9[1:9],
                                           wheels_to_tau7(tw, float(self._tau8[7]))))  # (5.15)
        return (n - p.inertia.ww) / p.suspension.stiffness6(), tw.copy()

    def multipliers(self) -> np.ndarray:
        """λ̂ (9,) in Â row order at the current state and held torque (see module docstring)."""
        return self._now()[2].copy()  # (3.2)

    def dae_residual(self) -> np.ndarray:
        """M̂t q̂̈ + h − B̂ τ − Q_ext − Âᵀ λ̂ (11,) [N, N m]: zero for the exact solution (3.2)."""
        (_, _, qdd, M, h, Q), A, lam = self._now()
        return M @ qdd + h - Q - A.T @ lam

    def _wheel_forces(self, lam: np.ndarray, thd: float) -> np.ndarray:
        """(6, 3) wheel forces [long, lat, normal] from the multipliers λ̂ (9,) (module docstring)."""
        F = np.zeros((6, 3))
        F[:, 2] = np.nan  # normal forces are not modelled by a planar plant
        F[:, 0] = lam[3:9]  # longitudinal: FL FR CL CR RL RR (Â rows 4-9)
        F[0, 1] = lam[1]  # lateral FL
        F[2, 1] = F[3, 1] = 0.5 * lam[2]  # centre lateral multiplier split equally
        if self.uncertainty.rear_lateral and thd != 0.0:
            sgn = -1.0 if self.uncertainty.rear_lateral_dissipative else 1.0
            F[4, 1] = F[5, 1] = 0.5 * sgn * (-self.params.uncertainty.rear_lateral_N * math.copysign(1.0, thd))
        return F

    def hold_truth(self, n_steps: int) -> Truth:
        """Truth aligned with the torque of the physics steps since the last call (one control hold).

        ``force_wheel`` is the force of the first of them, from λ̂ at the state that step started
        from (the state the controller measured) with the held torque; ``force_wheel_filtered``
        the mean over them (``extra["hold_steps"]``, ``hold_complete`` when it equals ``n_steps``).
        The rest is :meth:`truth` at the current state.
        """
        base = self.truth()
        seg = list(self._step_forces)[-int(n_steps):] if n_steps > 0 else []
        self._step_forces.clear()
        if not seg:
            return base
        inst, mean = seg[0], np.mean(seg, axis=0)
        extra = dict(base.extra, hold_steps=len(seg), hold_complete=len(seg) == int(n_steps))
        return Truth(t=self.t - len(seg) * self.dt, force_wheel=inst, force_wheel_filtered=mean, slip_vel=base.slip_vel,
                     in_contact=base.in_contact, base_pose=base.base_pose, extra=extra)

    def truth(self) -> Truth:
        """Per-wheel forces from λ̂ (module docstring) at the current state and held torque, slip velocities, pose."""
        p, q = self.params, self._q
        lam = self.multipliers()
        th, thd = q[2], self.qhat_dot[2]
        F = self._wheel_forces(lam, float(thd))
        slip = self._slip_velocities()
        pose = np.array([q[0], q[1], p.geometry.Rw, th])
        return Truth(t=self.t, force_wheel=F, force_wheel_filtered=F.copy(), slip_vel=slip,
                     in_contact=np.ones(6, dtype=bool), base_pose=pose,
                     extra={"lambda_hat": lam, "ackermann_torque": float(lam[0]), "qhat": q.copy(),
                            "eta": self._eta.copy(), "dae_residual_max": float(np.max(np.abs(self.dae_residual())))})

    def _slip_velocities(self) -> np.ndarray:
        """(6, 2) [m/s] contact-point velocity [long, lat] in each wheel's frame."""
        g = self.params.geometry
        q, qd = self._q, self.qhat_dot
        th = q[2]
        c, s = math.cos(th), math.sin(th)
        vbx, vby = c * qd[0] + s * qd[1], -s * qd[0] + c * qd[1]
        w = qd[2]
        xy = g.wheel_xy()
        steer = np.array([q[10], q[4], 0, 0, 0, 0])
        spin = qd[[9, 3, 5, 6, 7, 8]]
        out = np.zeros((6, 2))
        for i in range(6):
            vx, vy = vbx - w * xy[i, 1], vby + w * xy[i, 0]
            cd, sd = math.cos(steer[i]), math.sin(steer[i])
            out[i] = (cd * vx + sd * vy - g.Rw * spin[i], -sd * vx + cd * vy)
        return out
