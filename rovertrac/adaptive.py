"""Allocation that adapts to the ground and to a failed wheel (beyond the thesis, Ch. 5-6).

The thesis' optimum (§5.3) assumes one known friction coefficient under every wheel and six
working motors. This module, called by :mod:`rovertrac.traction_hook` when
``TractionConfig.adapt`` is set, changes only the null-space part of the torque (Prop. 6.1:
ker Br2 ⊆ ker Br1, so the tracking is untouched) in three ways:

1. **Per-wheel friction estimates** μ̂_i (:func:`friction_update`), online from what the
   controller has: the traction layer's estimated longitudinal force λ̂_i and normal force n̂_i
   of the hold just ended (whichever estimator ``controller.estimator`` chose) and the measured
   wheel slip (:func:`wheel_slip`: the wheel's rim speed Rw ω_i against the body velocity at
   the wheel along its heading). Method: *breakaway (peak) detection* with a rising lower bound
   (the Coulomb case of the friction-potential estimators reviewed by F. Gustafsson,
   "Slip-based tire-road friction estimation", Automatica 33(6), 1997, which estimate μ from
   the slip-force relation; on rigid ground that relation is a step at μ, so only the peak can
   be seen):

   * a hold in which the wheel does not slip (|slip| ≤ ``slip_threshold``) proves μ_i ≥ ρ_i,
     ρ_i = |λ̂_i| / n̂_i (the utilisation it carried): the lower bound μ_lo,i rises to ρ_i;
   * slip for ``slip_confirm`` holds in a row is a breakaway: μ̂_i is set to the ratio ρ_i of
     the hold in which the slip began (a Coulomb wheel slips when ρ reaches μ), confidence 1;
   * before any breakaway μ̂_i = max(μ_nominal,i, μ_lo,i) (the prior, raised by what was
     proved), confidence μ_lo,i / μ̂_i (the share of μ̂ that observation has confirmed).
     After one, a larger ratio held without slip raises μ̂_i again (the ground may change).

   What it can observe: μ_long,i at a breakaway, and a lower bound otherwise; only as well as
   λ̂ and n̂ are estimated (their error enters ρ one for one). What it cannot: μ below a ratio
   that was never reached (no slip, no information: Coulomb friction has no slope below the
   limit), the lateral coefficient (the lateral μ of an axle is scaled with its wheels'
   longitudinal estimates, an isotropic-ground assumption), and ground that changes faster
   than the wheel slips.

2. **A friction-aware optimum** (:func:`friction_diag`): the allocator's friction f (5.78) per
   tractive force is the friction used for that wheel (``controller.friction``: ``nominal`` =
   the rover set's, ``estimated`` = μ̂, ``true`` = the ground's, an oracle), so that each
   wheel's tractive ratio in the cost (5.27)/(5.46), in the physical Ln and in ``minimax`` /
   ``bounded`` / ``ratio-nlp`` is scaled by its own μ_i. Lateral entries: the axle's f times
   the mean of its two wheels' μ_used/μ_nominal.

3. **Fault-tolerant distribution** (:func:`allocate_tolerant`): a wheel whose motor is known
   or detected to be dead or locked has its τ7 row fixed at 0, i.e. its column removed from
   the input map: τ = τ∥ + W τa with e_jᵀ τ = 0 gives τa = a0 + Z x (a0 = (W_J)⁺ (−τ∥_J),
   Z an orthonormal basis of ker W_J), and the allocator runs on the reduced problem in x
   (dim 5 − k). A torque-limited wheel is pinned at ± its limit where the allocation exceeds
   it (``bounded`` with a finite ``tau_max`` takes per-wheel limits directly). If W_J has lower rank than the rows to fix
   (the tracking itself needs that wheel) the status is ``rank``; if the allocation, with the
   friction used, needs a tractive ratio above 1 it is ``friction``: events, not errors.

4. **A fault detector** (:func:`detector_update`) from the wheel-dynamics residual: the spin
   balance Jwy ω̇_i = τ_i − Rw F_i says which delivered torques the measured wheel
   acceleration ω̇_i (a finite difference of the wheel rate over a control period) and the
   tractive force F_i allow. Without a torque sensor F_i's magnitude is not known well enough
   to be a bound (on a bouncing wheel the true load spikes to 15× n̂), but Coulomb friction
   opposes the slip: a spinning wheel (slip > 0) has F ≥ 0, so its delivered torque is at least
   Jwy ω̇; a skidding one (slip < 0) has F ≤ 0, so at most Jwy ω̇. The residual is the
   commanded torque's distance from that half-line: r_i = max(0, Jwy ω̇_i − τ_i) spinning,
   max(0, τ_i − Jwy ω̇_i) skidding, 0 rolling (a rolling wheel's F can be anything the ground
   gives: no information). With a delivered-torque reading on the measurement
   (``Measurement.wheel_torque``, when the plant has one) the implied torque is that reading,
   and r_i = |τ_cmd − τ_meas| in every state. r_i > ``det_threshold`` for ``det_confirm``
   control steps in a row latches the fault. A locked wheel skids while commanded forward:
   r = τ_cmd (and at the instant of locking r ≈ Jwy ω/h). A dead wheel that rolls without slip
   is consistent with every command: without a torque reading it is not observable
   (docs/results.md reports this); nor is a torque limit on a rolling wheel.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, NamedTuple

import numpy as np

from rovertrac.distribution import AllocationProblem, Decision, allocate, utilisation
from rovertrac.wheels import TAU7_OF_WHEEL, WHEELS

__all__ = ["FRICTION_MODES", "FAULT_MODES", "FAULT_KINDS", "WheelFault", "AdaptConfig", "AdaptState",
           "adapt_initial_state", "wheel_slip", "friction_update", "friction_used", "friction_diag",
           "detector_update", "reduce_problem", "allocate_tolerant", "adapt_step", "remember", "drive_rate", "STATUS_CODES"]

FRICTION_MODES = ("nominal", "estimated", "true")
FAULT_MODES = ("ignored", "known", "detected")
FAULT_KINDS = ("dead", "locked", "torque_limit")
STATUS_CODES = {"ok": 0, "rank": 1, "friction": 2}  # ft_status column
_ROW = tuple(int(i) for i in TAU7_OF_WHEEL)  # τ7 row of each wheel FL..RR


@dataclass(frozen=True)
class WheelFault:
    """A wheel-motor fault the controller is told of (``controller.faults: known``)."""

    wheel: int  # FL..RR index
    kind: str  # dead | locked | torque_limit
    from_s: float  # [s]
    value: float | None = None  # [N m] torque_limit

    def __post_init__(self) -> None:
        if self.kind not in FAULT_KINDS:
            raise ValueError(f"fault kind: one of {', '.join(FAULT_KINDS)}, got {self.kind!r}")
        if not (0 <= self.wheel < 6):
            raise ValueError(f"fault wheel: an index 0..5 (FL..RR), got {self.wheel!r}")
        if self.kind == "torque_limit" and not (self.value is not None and self.value > 0):
            raise ValueError("fault torque_limit: needs a value > 0 [N m]")


@dataclass(frozen=True)
class AdaptConfig:
    """What the adaptive allocation does (module docstring). Thresholds are stated, not tuned:

    slip_threshold : [m/s] |Rw ω − v_wheel| above which a wheel slips (the SIL's slip-event
        threshold, output.slip_threshold_mps, 0.02 m/s).
    slip_confirm : control steps of slip in a row that make a breakaway (3: 30 ms at 100 Hz, so
        that one noisy sample is not one).
    det_threshold : [N m] residual that counts: 2 N m, 1 % of the 200 N m of a wheel motor's
        range in the shipped runs (a margin for the finite difference of ω across a change of
        slip state within a hold, not fitted to any run).
    det_confirm : control steps above it in a row that latch a fault (3: 30 ms at 100 Hz).
    """

    friction: str = "nominal"
    faults: str = "ignored"
    known: tuple = ()  # WheelFault, for faults == "known"
    mu_nominal: tuple = (0.6,) * 6  # the rover set's mu_long FL..RR
    mu_true: tuple | None = None  # the ground's mu_long FL..RR (friction == "true")
    wheel_xy: tuple = ()  # (6, 2) wheel centres in the body frame [m] (params.geometry.wheel_xy)
    Rw: float = 0.2  # [m]
    Jwy: float = 1.0  # [kg m²]
    dt: float = 0.01  # [s] control period
    n_floor: float = 1.0  # [N]
    slip_threshold: float = 0.02
    slip_confirm: int = 3
    det_threshold: float = 2.0
    det_confirm: int = 3

    def __post_init__(self) -> None:
        if self.friction not in FRICTION_MODES:
            raise ValueError(f"controller.friction: one of {', '.join(FRICTION_MODES)}, got {self.friction!r}")
        if self.faults not in FAULT_MODES:
            raise ValueError(f"controller.faults: one of {', '.join(FAULT_MODES)}, got {self.faults!r}")
        if self.friction == "true" and (self.mu_true is None or len(self.mu_true) != 6):
            raise ValueError("controller.friction: 'true' needs the ground's friction per wheel (mu_true)")
        if len(self.wheel_xy) != 6:
            raise ValueError("AdaptConfig.wheel_xy: needs the 6 wheel positions")

    @property
    def active(self) -> bool:
        return self.friction != "nominal" or self.faults != "ignored"

    @classmethod
    def from_params(cls, params, dt: float, **kw) -> "AdaptConfig":
        g = params.geometry
        return cls(mu_nominal=tuple(params.friction.mu_long), wheel_xy=tuple(map(tuple, g.wheel_xy().tolist())),
                   Rw=g.Rw, Jwy=params.inertia.Jwy, dt=dt, **kw)


class AdaptState(NamedTuple):
    """Per-wheel state (tuples of 6, FL..RR) of the estimates and the detector."""

    mu_lo: tuple = (0.0,) * 6  # proved lower bound of μ
    mu_brk: tuple = (math.nan,) * 6  # μ at the last breakaway (NaN: none yet)
    slip_n: tuple = (0,) * 6  # holds of slip in a row
    rho_onset: tuple = (math.nan,) * 6  # ratio of the hold in which the current slip began
    lam: tuple = (math.nan,) * 6  # λ̂ long of the last step [N]
    n: tuple = (math.nan,) * 6  # n̂ of the last step [N]
    tau: tuple = (math.nan,) * 6  # commanded wheel torque of the last step [N m]
    omega: tuple = (math.nan,) * 6  # wheel rate at the last step [rad/s]
    det_n: tuple = (0,) * 6  # steps of residual above the threshold in a row
    det_t: tuple = (math.nan,) * 6  # time the detector latched a fault [s] (NaN: none)


def adapt_initial_state() -> AdaptState:
    return AdaptState()


def wheel_slip(cfg: AdaptConfig, meas) -> tuple:
    """(6,) [m/s] slip velocity Rw ω_i − v_i of each wheel: rim speed against the body's velocity
    at the wheel centre along the wheel's heading (θ + δ for the steered front wheels), from the
    measured base velocity, yaw and yaw rate (rigid body: v_i = v_b + ω × r_i). Positive: spinning."""
    th = float(meas.yaw)
    ct, st = math.cos(th), math.sin(th)
    vx, vy = (float(x) for x in meas.base_vel_xy)
    r = float(meas.yaw_rate)
    om = [float(x) for x in meas.wheel_rate]
    d0, d1 = (float(x) for x in meas.steer_angle)
    out = []
    for i, (x, y) in enumerate(cfg.wheel_xy):
        px, py = ct * x - st * y, st * x + ct * y
        wx, wy = vx - r * py, vy + r * px
        h = th + (d0 if i == 0 else d1 if i == 1 else 0.0)
        out.append(cfg.Rw * om[i] - (math.cos(h) * wx + math.sin(h) * wy))
    return tuple(out)


def friction_update(cfg: AdaptConfig, st: AdaptState, slip: tuple) -> tuple[AdaptState, tuple, tuple]:
    """One update of μ̂ from the last step's λ̂, n̂ (in ``st``) and the slip measured after its hold.
    Returns (state, μ̂ (6,), confidence (6,))."""
    thr = cfg.slip_threshold
    lo, brk, sn, ons = list(st.mu_lo), list(st.mu_brk), list(st.slip_n), list(st.rho_onset)
    for i in range(6):
        lam, n = st.lam[i], st.n[i]
        if not (math.isfinite(lam) and math.isfinite(n)):
            continue
        rho = abs(lam) / max(n, cfg.n_floor)
        if abs(slip[i]) <= thr:
            sn[i] = 0
            lo[i] = max(lo[i], rho)
            if math.isfinite(brk[i]) and rho > brk[i]:
                brk[i] = rho  # held more than the last breakaway without slipping
        else:
            if sn[i] == 0:
                ons[i] = rho
            sn[i] += 1
            if sn[i] == cfg.slip_confirm:
                brk[i] = ons[i]
                lo[i] = min(lo[i], ons[i])
    mu, conf = [], []
    for i in range(6):
        if math.isfinite(brk[i]):
            mu.append(brk[i])
            conf.append(1.0)
        else:
            m = max(cfg.mu_nominal[i], lo[i])
            mu.append(m)
            conf.append(lo[i] / m if m > 0 else 0.0)
    return st._replace(mu_lo=tuple(lo), mu_brk=tuple(brk), slip_n=tuple(sn), rho_onset=tuple(ons)), tuple(mu), tuple(conf)


def friction_used(cfg: AdaptConfig, mu_hat: tuple) -> tuple:
    """μ_long FL..RR the allocator uses (``controller.friction``)."""
    if cfg.friction == "estimated":
        return tuple(mu_hat)
    if cfg.friction == "true":
        return tuple(cfg.mu_true)
    return tuple(cfg.mu_nominal)


def friction_diag(f_nominal: np.ndarray, mu_nominal: tuple, mu_used: tuple) -> np.ndarray:
    """f (8,) (5.78) for per-wheel μ_used: longitudinal entries scaled by μ_used/μ_nominal per
    wheel, an axle's lateral entry by the mean of its two wheels' factors."""
    k = [u / m for u, m in zip(mu_used, mu_nominal)]
    f = np.array(f_nominal, float)
    f[0] *= 0.5 * (k[0] + k[1])
    f[1] *= 0.5 * (k[2] + k[3])
    f[2:] *= k
    return f


def detector_update(cfg: AdaptConfig, st: AdaptState, t: float, omega: tuple, slip: tuple,
                    tau_meas: tuple | None = None) -> tuple[AdaptState, tuple]:
    """One step of the wheel-dynamics residual detector (module docstring, item 4). Uses the
    last step's commanded torque, λ̂ and n̂ (in ``st``) and the wheel rates now. Returns
    (state, residual (6,) [N m]); ``state.det_t`` holds the latch times."""
    res, dn, dt_ = [], list(st.det_n), list(st.det_t)
    J, h = cfg.Jwy, cfg.dt
    for i in range(6):
        tau, w0 = st.tau[i], st.omega[i]
        if not (math.isfinite(tau) and math.isfinite(w0)):
            res.append(0.0)
            continue
        if tau_meas is not None:
            r = abs(tau - tau_meas[i])
        else:
            jw = J * (omega[i] - w0) / h  # Jwy ω̇ over the hold
            if slip[i] > cfg.slip_threshold:  # spinning: F ≥ 0, τ ≥ Jwy ω̇
                r = max(0.0, jw - tau)
            elif slip[i] < -cfg.slip_threshold:  # skidding: F ≤ 0, τ ≤ Jwy ω̇
                r = max(0.0, tau - jw)
            else:
                r = 0.0
        res.append(r)
        if r > cfg.det_threshold:
            dn[i] += 1
            if dn[i] >= cfg.det_confirm and not math.isfinite(dt_[i]):
                dt_[i] = t
        else:
            dn[i] = 0
    return st._replace(det_n=tuple(dn), det_t=tuple(dt_)), tuple(res)


def reduce_problem(P: AllocationProblem, rows: list[int], values: list[float], tol: float = 1e-9):
    """The allocation problem with the τ7 entries ``rows`` fixed at ``values`` [N m]:
    (P', a0 (5,), Z (5, m), ok). τa = a0 + Z x for the reduced unknown x (m = 5 − rank);
    ``ok`` False when the rows cannot all be fixed in ker Br2 (rank: the tracking needs them)."""
    W = P.W
    A = W[rows]
    b = np.array(values, float) - P.tau_par[rows]
    U, sv, Vt = np.linalg.svd(A)
    r = int(np.sum(sv > tol * max(1.0, float(sv[0]) if sv.size else 1.0)))
    a0 = Vt[:r].T @ ((U[:, :r].T @ b) / sv[:r])
    ok = r == len(rows) or float(np.max(np.abs(A @ a0 - b), initial=0.0)) <= 1e-9 * (1.0 + float(np.max(np.abs(b))))
    Z = Vt[r:].T
    Pr = P._replace(tau_par=P.tau_par + W @ a0, W=W @ Z, lam0=P.lam0 + P.Dl @ a0, Dl=P.Dl @ Z,
                    n0=P.n0 + P.Dn @ a0, Dn=P.Dn @ Z)
    return Pr, a0, Z, ok


def allocate_tolerant(P: AllocationProblem, allocator: str, opt, removed: tuple, limits: dict) -> tuple:
    """τa (5,), Decision, status for the problem with the wheels ``removed`` (FL..RR indices: τ = 0)
    and the per-wheel ``limits`` {wheel: [N m]} (module docstring, item 3)."""
    fixed = {w: 0.0 for w in removed}
    lim_rows = None
    if limits and allocator == "bounded" and math.isfinite(opt.tau_max):  # else: pinned like the others
        lr = [opt.tau_max] * 6
        for w, v in limits.items():
            lr[_ROW[w]] = min(lr[_ROW[w]], float(v))
        lim_rows = tuple(lr)
    status = "ok"
    for _ in range(7):
        if not fixed:
            o = opt if lim_rows is None else replace(opt, tau_max_rows=lim_rows)
            x, dec = allocate(P, allocator, o)
            ta = x
        else:
            ws = sorted(fixed)
            Pr, a0, Z, ok = reduce_problem(P, [_ROW[w] for w in ws], [fixed[w] for w in ws])
            if not ok:  # the tracking needs these wheels: say so, and allocate as without the faults
                o = opt if lim_rows is None else replace(opt, tau_max_rows=lim_rows)
                x, dec = allocate(P, allocator, o)
                return x, dec, "rank"
            o = replace(opt, fixed_wheels=tuple(ws), **({} if lim_rows is None else {"tau_max_rows": lim_rows}))
            if Z.shape[1] == 0:
                x, dec = np.zeros(0), Decision(allocator, "pinv", fallback="no-null-space")
            else:
                x, dec = allocate(Pr, allocator, o)
            ta = a0 + Z @ x
        tau = P.tau(ta)
        over = [w for w, v in limits.items() if w not in fixed and abs(tau[_ROW[w]]) > float(v) * (1.0 + 1e-12)]
        if not over:
            break
        for w in over:  # pin at the limit the allocation exceeded, and allocate again
            fixed[w] = math.copysign(float(limits[w]), tau[_ROW[w]])
    return ta, dec, status


def adapt_step(cfg: AdaptConfig, st: AdaptState, P: AllocationProblem, allocator: str, opt, meas):
    """The adaptive allocation of one traction step: (τa (5,), Decision, state, record extras).
    ``P`` is the traction layer's problem at τ∥ with its estimates; the caller hands the
    step's λ̂, n̂ and torques back through :func:`remember` once they are known."""
    t = float(meas.t)
    slip = wheel_slip(cfg, meas)
    omega = tuple(float(x) for x in meas.wheel_rate)
    st, mu_hat, conf = friction_update(cfg, st, slip)
    tau_meas = getattr(meas, "wheel_torque", None)
    tau_meas = None if tau_meas is None else tuple(float(x) for x in tau_meas)
    if cfg.faults == "detected":
        st, resid = detector_update(cfg, st, t, omega, slip, tau_meas)
    else:
        resid = (0.0,) * 6
    removed, limits = [], {}
    if cfg.faults == "known":
        for f in cfg.known:
            if t >= f.from_s - 1e-9:
                if f.kind == "torque_limit":
                    limits[f.wheel] = f.value
                else:
                    removed.append(f.wheel)
    elif cfg.faults == "detected":
        removed = [i for i in range(6) if math.isfinite(st.det_t[i])]
    mu_used = friction_used(cfg, mu_hat)
    Pu = P._replace(f_diag=friction_diag(P.f_diag, cfg.mu_nominal, mu_used)) if cfg.friction != "nominal" else P
    ta, dec, status = allocate_tolerant(Pu, allocator, opt, tuple(removed), limits)
    if status == "ok" and float(np.max(utilisation(Pu, ta, opt.n_floor))) > 1.0:
        status = "friction"  # the remaining wheels cannot carry the demand with the friction used
    flags = [0.0] * 6
    for w in removed:
        flags[w] = 1.0
    for w in limits:
        flags[w] = 2.0
    extra = {"mu_hat": np.array(mu_hat), "mu_conf": np.array(conf), "mu_used": np.array(mu_used),
             "slip_meas": np.array(slip), "ft_removed": np.array(flags), "ft_status": float(STATUS_CODES[status]),
             "det_residual": np.array(resid),
             "det_flag": np.array([1.0 if math.isfinite(x) else 0.0 for x in st.det_t])}
    return ta, dec, st._replace(omega=omega), extra


def drive_rate(cfg: AdaptConfig, st: AdaptState | None, meas, e0: float) -> float:
    """ψ̇p [rad/s] for the tracking law. The thesis' drive coordinate is the port front wheel's
    spin (η = [ψ̇p, δ̇p], (3.36)); a locked FL wheel (known, or any FL fault the detector latched:
    a detected wheel skids) no longer measures it, and ψ̇p is then taken from the measured body
    velocity by rows 1-2 of (3.36): ẋb = a cos θ ψ̇p, ẏb = a sin θ ψ̇p, a = (Rw/L)(L cos δp +
    c sin δp). Otherwise the measured ``e0``."""
    t = float(meas.t)
    bad = any(f.wheel == 0 and f.kind == "locked" and t >= f.from_s - 1e-9 for f in cfg.known) \
        if cfg.faults == "known" else (cfg.faults == "detected" and st is not None and math.isfinite(st.det_t[0]))
    if not bad:
        return e0
    L, c = cfg.wheel_xy[0][0], cfg.wheel_xy[0][1]
    dp = float(meas.steer_angle[0])
    a = cfg.Rw / L * (L * math.cos(dp) + c * math.sin(dp))  # (3.36)
    th = float(meas.yaw)
    vx, vy = (float(x) for x in meas.base_vel_xy)
    return (math.cos(th) * vx + math.sin(th) * vy) / a


def remember(st: AdaptState, lam_wheels, n_wheels, tau_wheels) -> AdaptState:
    """The step's λ̂ long, n̂ and commanded wheel torques (FL..RR), for the next step's updates."""
    return st._replace(lam=tuple(float(x) for x in lam_wheels), n=tuple(float(x) for x in n_wheels),
                       tau=tuple(float(x) for x in tau_wheels))
