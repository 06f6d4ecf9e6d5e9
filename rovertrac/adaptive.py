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
   * **track sharing** (``AdaptConfig.share_track``, on by default): a breakaway is also the
     prior of every wheel in the same *track*, the wheels whose treads overlap across the body
     (|y_i − y_j| < the wheel width: FL CL RL, FR CR RR), because in straight driving the
     centre and rear wheels roll over the ground the front wheel rolled over. Each wheel's
     μ̂ is then max(the track's most recent breakaway, the ratios it has held since): a
     friction map along each track held forward (zero-order hold) from the last point a wheel
     broke away at. The front wheel leads, so what its followers learn is the ground *behind*
     it: the prior says "the ground ahead is like the ground just behind". It is an assumption
     of ground that changes slowly along the track (over the 1.5 m from the front to the rear
     axle), not a measurement; no source is claimed for it beyond the breakaway method above.
     Wrong where μ changes along the track before a follower breaks away there, and where the
     tracks part (off-tracking in a turn, l²/(2R) = 1.5²/(2R) m between front and rear, below
     the 0.15 m tread for turn radii above 7.5 m). A shared breakaway is capped at the nominal
     (it never lifts a prior above it) and never holds a wheel below what it proves afterwards,
     so where it is wrong it under-uses a wheel until that wheel holds more.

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
   A guard (``AdaptConfig.peak_guard``, beyond the thesis): the thesis' fighting projection
   (5.34)-(5.41) kills the forces whose contribution to the demand is below ε; at a zero
   crossing of the longitudinal demand it usually kills five of six and falls back to τa = 0
   (Remark 5.5), but on a step where two wheels' contributions pass ε it kills four and keeps
   those two pushing against each other (split-mu, ``estimated``, 5.33 s: FL −9.8 N m, RR
   +9.8 N m at a demand of 0.012 N, FL at 0.85 of its true μ for one control step). With
   per-wheel friction in use, a straight-stage allocation of the optimum in which a wheel's
   longitudinal force opposes the demand h1 (the stage's own assumption Ξf = sign(h1) I,
   (5.28)) with a utilisation above the largest of τa = 0 (the pinv, always admissible) is
   replaced by τa = 0. ``nominal`` friction never takes the guard (today's optimum, bit for bit).

3. **Fault-tolerant distribution** (:func:`allocate_tolerant`): a wheel whose motor is known
   or detected to be dead or locked has its τ7 row fixed at 0, i.e. its column removed from
   the input map: τ = τ∥ + W τa with e_jᵀ τ = 0 gives τa = a0 + Z x (a0 = (W_J)⁺ (−τ∥_J),
   Z an orthonormal basis of ker W_J), and the allocator runs on the reduced problem in x
   (dim 5 − k). A torque-limited wheel is pinned at ± its limit where the allocation exceeds
   it (``bounded`` with a finite ``tau_max`` takes per-wheel limits directly). If W_J has lower rank than the rows to fix
   (the tracking itself needs that wheel) the status is ``rank``; if the allocation, with the
   friction used, needs a tractive ratio above 1 it is ``friction``: events, not errors.

4. **A fault detector** (:func:`detector_update`), two residuals; r_i = the larger; r_i >
   ``det_threshold`` for ``det_confirm`` control steps in a row latches the fault.

   * the **motor residual** r_act,i = |sat(τ_cmd,i) − τ_meas,i|: the commanded torque (clipped
     at the motors' known limit ``tau_limit``) against the delivered one of the same hold, as
     the current sensor reads it (``Measurement.wheel_torque``; with a sensing delay of d
     control periods the command of d periods earlier). It depends on no ground, slip or
     force estimate, so a slipping, airborne or sinking wheel is not a fault; it sees a
     ``dead`` motor (τ_meas = 0) and a ``torque_limit`` (|τ_meas| = the limit) whenever the
     command is above the threshold, rolling or not, and in this plant a ``locked`` wheel (the
     motor delivers nothing, sil/plants/faults.py).
   * the **wheel-dynamics residual** for a wheel that is held (a seized gearbox behind a motor
     that still draws the commanded current, which r_act cannot see): the spin balance Jwy
     dω_abs/dt = τ − Rw F_i with ω_abs the inertial spin (the relative rate plus the chassis'
     rate about the axle, from the gyro, so that a pitching chassis does not spin the wheel),
     τ the delivered torque (τ_meas, else the command). It is used only where the sign of F is
     certain on any ground and the fault's signature is: a *held wheel*, its joint's rim speed
     Rw ω_i within ``slip_threshold`` of 0 while the ground moves past it (slip and ground
     speed beyond the threshold), where Coulomb friction and the Bekker–Wong shear both drag
     the rim toward rolling, so sgn(v)(τ − Jwy ω̇_abs) = sgn(v) Rw F ≤ 0; r_dyn,i = max(0,
     sgn(v)(τ − Jwy ω̇_abs)). A locked wheel under a forward torque skids with ω̇ = 0: r_dyn =
     τ. Any other wheel gives no dynamics residual (a rolling wheel's F can be anything the
     ground gives; near zero slip soil resists with F > 0 even while skidding slightly; and a
     first version that took every skid with the rim below half the ground speed latched a
     healthy wheel in the last steps of a diverging run, lunar-soil-straight's optimum, where a
     runaway torque of 1e6 N m spun the chassis and the measured body velocity was garbage).

   Without a torque reading (``tau_meas`` None) only r_dyn runs, with the commanded torque: a
   dead wheel that rolls without slip is then not observable, nor is a torque limit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import NamedTuple

import numpy as np

from rovertrac.distribution import AllocationProblem, Decision, allocate, utilisation
from rovertrac.wheels import TAU7_OF_WHEEL

__all__ = ["FRICTION_MODES", "FAULT_MODES", "FAULT_KINDS", "WheelFault", "AdaptConfig", "AdaptState",
           "adapt_initial_state", "wheel_slip", "friction_update", "friction_used", "friction_diag",
           "detector_update", "inertial_spin", "reduce_problem", "allocate_tolerant", "adapt_step", "remember", "drive_rate", "STATUS_CODES"]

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
    share_track : a breakaway is the prior of the wheels in the same track (module docstring,
        item 1); False: each wheel learns only from its own breakaways (the first method).
    wheel_width : [m] tread width, the overlap that makes two wheels one track.
    tau_limit : [N m] the wheel motors' peak torque the controller clips to (None: none).
    delay_steps : control periods by which the measurement lags (``sensing.delay_s``): the
        motor residual compares the reading with the command of that many periods earlier.
    peak_guard : with ``friction`` estimated or true and no fault, a straight-stage optimum with
        a wheel pushing against the demand above the largest utilisation of τa = 0 falls back
        to τa = 0 (Decision.fallback "peak-guard", module docstring item 2).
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
    share_track: bool = True
    wheel_width: float = 0.15
    tau_limit: float | None = None
    delay_steps: int = 0
    peak_guard: bool = True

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
                   Rw=g.Rw, Jwy=params.inertia.Jwy, dt=dt, wheel_width=g.wheel_width, **kw)

    def tracks(self) -> tuple:
        """(6,) tuples: the wheels in each wheel's track (treads overlapping across the body;
        the wheel itself only without ``share_track``)."""
        if not self.share_track:
            return tuple((i,) for i in range(6))
        y = [p[1] for p in self.wheel_xy]
        return tuple(tuple(j for j in range(6) if abs(y[j] - y[i]) < self.wheel_width) for i in range(6))


class AdaptState(NamedTuple):
    """Per-wheel state (tuples of 6, FL..RR) of the estimates and the detector."""

    mu_lo: tuple = (0.0,) * 6  # proved lower bound of μ
    mu_brk: tuple = (math.nan,) * 6  # μ at the last breakaway in the wheel's track (NaN: none yet)
    brk_own: tuple = (False,) * 6  # that breakaway was the wheel's own
    slip_n: tuple = (0,) * 6  # holds of slip in a row
    rho_onset: tuple = (math.nan,) * 6  # ratio of the hold in which the current slip began
    lam: tuple = (math.nan,) * 6  # λ̂ long of the last step [N]
    n: tuple = (math.nan,) * 6  # n̂ of the last step [N]
    tau: tuple = (math.nan,) * 6  # commanded wheel torque of the last step [N m]
    omega: tuple = (math.nan,) * 6  # inertial wheel spin at the last step [rad/s] (relative rate + chassis rate about the axle)
    tau_hist: tuple = ()  # commanded wheel torques of the last delay_steps + 1 steps, oldest first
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
    lo, brk, own = list(st.mu_lo), list(st.mu_brk), list(st.brk_own)
    sn, ons = list(st.slip_n), list(st.rho_onset)
    tracks = cfg.tracks()
    for i in range(6):
        lam, n = st.lam[i], st.n[i]
        if not (math.isfinite(lam) and math.isfinite(n)):
            continue
        rho = abs(lam) / max(n, cfg.n_floor)
        if abs(slip[i]) <= thr:
            sn[i] = 0
            lo[i] = max(lo[i], rho)  # held without slip: μ_i ≥ ρ_i
        else:
            if sn[i] == 0:
                ons[i] = rho
            sn[i] += 1
            if sn[i] == cfg.slip_confirm:  # breakaway at the onset's ratio: the prior of its track
                for j in tracks[i]:
                    # another wheel's breakaway is capped at the nominal
                    b = ons[i] if j == i else min(ons[i], cfg.mu_nominal[j])
                    brk[j] = b
                    own[j] = j == i
                    lo[j] = min(lo[j], b)  # proofs from before it are of other ground
    mu, conf = [], []
    for i in range(6):
        m = max(brk[i], lo[i]) if math.isfinite(brk[i]) else max(cfg.mu_nominal[i], lo[i])
        mu.append(m)
        conf.append(1.0 if (own[i] and math.isfinite(brk[i])) else (lo[i] / m if m > 0 else 0.0))
    return st._replace(mu_lo=tuple(lo), mu_brk=tuple(brk), brk_own=tuple(own), slip_n=tuple(sn),
                       rho_onset=tuple(ons)), tuple(mu), tuple(conf)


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
                    tau_meas: tuple | None = None, tau_cmd: tuple | None = None,
                    rim: tuple | None = None) -> tuple[AdaptState, tuple]:
    """One step of the fault detector (module docstring, item 4): the motor residual
    |sat(τ_cmd) − τ_meas| when ``tau_meas`` (the delivered torques) is given, and the
    wheel-dynamics residual of a held wheel. ``omega``: the inertial wheel spins now
    (the last step's are in ``st``); ``tau_cmd``: the commands the reading belongs to (default
    the last step's, ``st.tau``; None entries skip the motor residual); ``rim``: the rim speeds
    Rw ω_i of the joint rates that ``slip`` was taken with (default Rw ``omega``). Returns (state,
    residual (6,) [N m]); ``state.det_t`` holds the latch times."""
    res, dn, dt_ = [], list(st.det_n), list(st.det_t)
    J, h, Rw, thr = cfg.Jwy, cfg.dt, cfg.Rw, cfg.slip_threshold
    lim = cfg.tau_limit
    cmd = st.tau if tau_cmd is None else tau_cmd
    for i in range(6):
        tau, w0 = st.tau[i], st.omega[i]
        r = 0.0
        if tau_meas is not None and cmd is not None and math.isfinite(cmd[i]):
            c = cmd[i] if lim is None else min(lim, max(-lim, cmd[i]))
            r = abs(c - tau_meas[i])  # the motor residual
        if math.isfinite(tau) and math.isfinite(w0):
            td = (cmd[i] if cmd is not None else tau) if tau_meas is None else tau_meas[i]  # delivered over the hold
            if tau_meas is None and lim is not None:
                td = min(lim, max(-lim, td))
            rs = Rw * omega[i] if rim is None else rim[i]  # rim speed of the slip's definition [m/s]
            v = rs - slip[i]  # the wheel's ground speed along its heading [m/s]
            if math.isfinite(td) and abs(slip[i]) > thr and abs(v) > thr and abs(rs) <= thr:
                # a held wheel (its joint does not turn) with the ground moving past it: the
                # ground drags the rim toward rolling, sgn(v) Rw F ≤ 0
                jw = J * (omega[i] - w0) / h  # Jwy ω̇_abs over the hold
                r = max(r, math.copysign(1.0, v) * (td - jw))
        res.append(r)
        if r > cfg.det_threshold:
            dn[i] += 1
            if dn[i] >= cfg.det_confirm and not math.isfinite(dt_[i]):
                dt_[i] = t
        else:
            dn[i] = 0
    return st._replace(det_n=tuple(dn), det_t=tuple(dt_)), tuple(res)


def inertial_spin(meas) -> tuple:
    """(6,) [rad/s] each wheel's spin in inertial space about its axle: the measured rate
    relative to the chassis plus the chassis' angular rate (the body-frame gyro) about the
    axle, the body y axis turned by the steering δ for the front wheels."""
    om = [float(x) for x in meas.wheel_rate]
    gx, gy = float(meas.gyro[0]), float(meas.gyro[1])
    d0, d1 = (float(x) for x in meas.steer_angle)
    out = []
    for i in range(6):
        d = d0 if i == 0 else d1 if i == 1 else 0.0
        out.append(om[i] + gy * math.cos(d) - gx * math.sin(d))
    return tuple(out)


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
    omega = inertial_spin(meas)
    st, mu_hat, conf = friction_update(cfg, st, slip)
    if cfg.faults == "detected":
        tau_meas = getattr(meas, "wheel_torque", None)
        tau_meas = None if tau_meas is None else tuple(float(x) for x in tau_meas)
        hist = (*st.tau_hist, st.tau)[-(cfg.delay_steps + 1):]  # the reading is of the command d periods back
        st = st._replace(tau_hist=hist)
        cmd = hist[0] if len(hist) == cfg.delay_steps + 1 else (math.nan,) * 6
        rim = tuple(cfg.Rw * float(x) for x in meas.wheel_rate)
        st, resid = detector_update(cfg, st, t, omega, slip, tau_meas, cmd, rim)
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
    if (cfg.friction != "nominal" and cfg.peak_guard and not removed and not limits and allocator == "optimal"
            and dec.mode == "straight" and dec.fallback is None):
        # the straight stage assumes every longitudinal force has the demand's sign (Ξf = sign(h1) I,
        # (5.28)); a wheel pushed against it above the largest utilisation of τa = 0 (always
        # admissible, Prop. 6.1) is a fighting pair the ε test (5.36) let through: τa = 0
        z = np.zeros(P.dim)
        u, u0 = utilisation(Pu, ta, opt.n_floor), float(np.max(utilisation(Pu, z, opt.n_floor)))
        lam, h1 = Pu.lam(ta), float(P.h[0])
        if any(lam[2 + i] * h1 < 0.0 and u[2 + i] > u0 * (1.0 + 1e-9) + 1e-12 for i in range(6)):
            ta, dec = z, dec._replace(fallback="peak-guard")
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
