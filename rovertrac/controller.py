"""One control step: Measurement → torques + a record of every term (docs/architecture.md).

The step (thesis §3.3.2, Ch. 4, Ch. 5)::

    meas ─▶ (q, η) of Q1 ─▶ y (3.46), ẏ = F η (3.47) ─▶ e = y − y_d, ė = ẏ − ẏ_d
         ─▶ v_eq, v_s of the tracking law (4.14) ─▶ u = ÿ_d + v_eq + v_s (3.30)
         ─▶ μ (3.23) ─▶ u_f (3.12) ─▶ τ∥ = Br⁺ u_f (5.8)
         ─▶ τ = τ∥ + W τa (traction hook, 7 inputs) ─▶ wheel order FL..RR

Usage::

    ctrl = Controller(params, ControllerConfig(tracking="ors", n_inputs=8), trajectory)
    state = ctrl.initial_state(meas0)
    state, out = ctrl.step(state, meas)

``trajectory`` is any object with ``sample(t) -> (y_d, ẏ_d, ÿ_d)`` (each (2,), world frame
[m], [m/s], [m/s²]), e.g. from :mod:`rovertrac.trajectory`.

Record keys (``out.record``; the arrays are read-only views into one buffer made fresh for
each step, laid out by :attr:`Controller.record_layout` (:func:`record_layout`); thesis order
where noted):

=============  ======================================================================
``t``          [s] measurement time
``q``, ``eta`` (7,) Q1 coordinates, (2,) quasi-velocities [ψ̇p, δ̇p] [rad/s]
``y``          (2,) [m] look-ahead output (3.46); ``y_dot`` (2,) [m/s] = F η
``y_d``        (2,) [m]; ``yd_dot`` (2,) [m/s]; ``yd_ddot`` (2,) [m/s²] desired output
``e``          (2,) [m] y − y_d; ``e_dot`` (2,) [m/s]
``v_eq``       (2,) [m/s²] (4.23); ``v_s`` (2,) [m/s²] (4.39), zeros except ORS
``v``          (2,) = v_eq + v_s (4.14); ``u`` (2,) = ÿ_d + v (3.30)
``w``          (2,) [m/s²] (3.20); ``mu`` (2,) [rad/s²] (3.23); ``u_f`` (2,) [N m] (3.12)
``tau_par``    (s,) [N m] thesis order, minimum-norm torque (5.8)
``tau_null``   (s,) [N m] thesis order, tau − tau_par: W τa of the distribution (zeros without the hook)
``tau``        (s,) [N m] thesis order (τ7 Remark 5.8 or τ8 (3.35))
``tau_wheels`` (6,) [N m] FL..RR; ``tau_steer`` (2,) [N m] [FL, FR]
``traction``   dict returned by the traction hook (7 inputs), else absent
``saturated``  1.0 if a wheel torque was clipped to ``config.wheel_torque_limit`` this step, else 0.0
=============  ======================================================================

Actuator limits (not in the thesis, which leaves torque saturation to future work, §5.6):
with ``config.wheel_torque_limit`` set, each wheel torque is clipped to ± the limit (the
motor's peak torque; ``tau_wheels`` is what the motors give, ``tau`` the unclipped demand), and
in a step that clips the integrals of the tracking law are held (conditional-integration
anti-windup), so that a wheel that has lost traction does not wind the law up without bound.

θ of Q1 comes from the measured yaw by default (``theta_source``, see
:func:`rovertrac.model.tracking.q1_state_from_measurement`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from rovertrac import adaptive, ccontrol, traction_hook
from rovertrac.linearize import FastLinearizer, linearize
from rovertrac.measurement import Measurement
from rovertrac.model.kinematics import KernelConstants, spins_at_yaw, yaw_of_spins
from rovertrac.model.output import decoupling_matrix, look_ahead
from rovertrac.model.tracking import q1_state_from_measurement
from rovertrac.params import RoverParams
from rovertrac.record_layout import LazyRecord, RecordLayout
from rovertrac.control_law import LawState, TrackingLaw
from rovertrac.wheels import TAU7_OF_WHEEL, TAU8_OF_WHEEL, WHEELS

_TAU7_OF_WHEEL = tuple(int(i) for i in TAU7_OF_WHEEL)
_TAU8_OF_WHEEL = tuple(int(i) for i in TAU8_OF_WHEEL)

__all__ = ["Trajectory", "ControllerConfig", "ControllerState", "ControlOutput", "Controller", "RecordLayout",
           "record_layout"]

_XY = ("x", "y")  # world-frame components of the output terms
_ETA = ("psi_p", "delta_p")  # components along η = [ψ̇p, δ̇p]: η itself, μ = η̇ (3.23), u_f (3.12)


def _record_fields(n_inputs: int) -> tuple[tuple[str, tuple[str, ...]], ...]:
    """The numeric entries of the Record in buffer order: (name, labels), width = len(labels)."""
    thesis = tuple(str(i) for i in range(n_inputs))  # τ7 (Remark 5.8) or τ8 (3.35) order
    return (("q", ("xb", "yb", "psi_s", "psi_1", "psi_2", "psi_p", "delta_p")), ("eta", _ETA),
            ("y", _XY), ("y_dot", _XY), ("y_d", _XY), ("yd_dot", _XY), ("yd_ddot", _XY), ("e", _XY), ("e_dot", _XY),
            ("v_eq", _XY), ("v_s", _XY), ("v", _XY), ("u", _XY), ("w", _XY), ("mu", _ETA), ("u_f", _ETA),
            ("tau_wheels", WHEELS), ("tau_steer", ("FL", "FR")), ("tau_par", thesis), ("tau_null", thesis), ("tau", thesis))


def record_layout(n_inputs: int) -> RecordLayout:
    """The Record layout of a controller with ``n_inputs`` (7 or 8) torques."""
    return RecordLayout(_record_fields(n_inputs))


class Trajectory(Protocol):
    """What the controller needs of a reference: (y_d, ẏ_d, ÿ_d) (2,) each at t [s]. An
    optional ``sample_scalars(t)`` returning the same six numbers as floats is used if present
    (:class:`rovertrac.trajectory.Trajectory` has it)."""

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def _sampler(traj):
    """t -> six floats (y_d, ẏ_d, ÿ_d) of a Trajectory."""
    fn = getattr(traj, "sample_scalars", None)
    if callable(fn):
        return fn

    def six(t):
        a, b, c = traj.sample(t)
        return (*np.asarray(a, float).tolist(), *np.asarray(b, float).tolist(), *np.asarray(c, float).tolist())
    return six


@dataclass(frozen=True)
class ControllerConfig:
    """What the controller does.

    Attributes
    ----------
    tracking : "pid" | "opid" | "ors" (Ch. 4 / Ch. 5 laws, :mod:`rovertrac.control_law`).
    distribution : torque distribution; "pinv" = minimum norm (5.8). Others are allocator
        names of :mod:`rovertrac.traction_hook` (7 inputs only).
    observer : disturbance observer of Ch. 6 (7 inputs, traction hook).
    n_inputs : 8 (Ch. 4: both steering torques, (3.35)) or 7 (Remark 5.8: port steering only).
    dt : [s] control period; the integral terms of the law advance by dt per step.
    theta_source : "yaw" (measured body yaw) or "wheels" ((3.41) from wheel angles).
    fast : closed-form linearisation (True) or the matrix reference (False); same numbers.
    start_on_manifold : None = the law's default (Remark 4.4 for opid/ors).
    traction_options : dict or (name, value) pairs passed on to
        ``rovertrac.traction_hook.TractionConfig.from_params`` (7 inputs).
    wheel_torque_limit : [N m] peak torque of each wheel motor, or None (no limit): the wheel
        torques are clipped to ± this and the law's integrals are held in a step that clips
        (module docstring).
    estimator : force estimates of the traction stage (7 inputs): "attitude" (default; the
        measured ``roll_pitch`` puts gravity along the body axes into (5.14) and (5.15), the
        slope terms (S1)-(S4) of :mod:`rovertrac.estimation`, beyond the thesis) or
        "thesis-flat" (the thesis' level ground). Equal on level ground with zcm = 0.
        "wheel-dynamics", "suspension", "fused": the wheel-level estimators of
        :mod:`rovertrac.force_sensing` (on the attitude model; the C core runs them too,
        tests/test_ccontrol_fused.py).
    compiled : run the numeric part of the step in the C core (:mod:`rovertrac.ccontrol`) where
        it applies (7 inputs, pinv or optimal, θ from the yaw, no adaptive allocation; a C
        compiler; ``ROVERTRAC_NO_C`` not set), else and per step wherever the core refuses, the Python reference; the same
        numbers (tests/test_ccontrol.py). ``Controller.compiled_reason`` says why not.
    """

    tracking: str = "ors"
    distribution: str = "pinv"
    observer: bool = False
    n_inputs: int = 7
    dt: float = 1e-3
    theta_source: str = "yaw"
    fast: bool = True
    start_on_manifold: bool | None = None
    traction_options: tuple = ()  # extra (name, value) pairs for TractionConfig.from_params (e.g. tau_max)
    wheel_torque_limit: float | None = None
    estimator: str = "attitude"
    compiled: bool = True

    def __post_init__(self) -> None:
        from rovertrac.force_sensing import ESTIMATORS

        if self.estimator not in ESTIMATORS:
            raise ValueError(f"estimator: must be one of {', '.join(ESTIMATORS)}, got {self.estimator!r}")
        if self.wheel_torque_limit is not None and not (math.isfinite(self.wheel_torque_limit) and self.wheel_torque_limit > 0):
            raise ValueError(f"wheel_torque_limit: must be > 0 N m or None, got {self.wheel_torque_limit!r}")
        if isinstance(self.traction_options, dict):
            object.__setattr__(self, "traction_options", tuple(sorted(self.traction_options.items())))
        if self.tracking not in ("pid", "opid", "ors"):
            raise ValueError(f"tracking: unknown law {self.tracking!r} (known: pid, opid, ors)")
        if self.n_inputs not in (7, 8):
            raise ValueError(f"n_inputs: must be 7 or 8, got {self.n_inputs!r}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt: must be > 0, got {self.dt!r}")
        if self.theta_source not in ("yaw", "wheels"):
            raise ValueError(f"theta_source: must be 'yaw' or 'wheels', got {self.theta_source!r}")
        if self.n_inputs == 8 and (self.distribution != "pinv" or self.observer):
            raise ValueError("n_inputs=8 (Ch. 4) supports distribution='pinv' without observer only")


@dataclass(frozen=True)
class ControllerState:
    """Immutable controller state: law integrals, traction state, step count."""

    law: LawState
    traction: Any = None
    k: int = 0

    @classmethod
    def _of(cls, law: LawState, traction: Any, k: int) -> "ControllerState":
        """The same state as ``ControllerState(law, traction, k)``, its fields stored directly
        (the C core's per-step constructor; the frozen ``__init__`` sets each through
        ``object.__setattr__``)."""
        o = _new(cls)
        d = o.__dict__
        d["law"], d["traction"], d["k"] = law, traction, k
        return o


@dataclass(frozen=True)
class ControlOutput:
    """Torques in SIL order and the record of the step (see module docstring)."""

    tau_wheels: np.ndarray  # (6,) [N m] FL FR CL CR RL RR
    tau_steer: np.ndarray  # (2,) [N m] [FL, FR]
    record: dict = field(default_factory=dict)

    @classmethod
    def _of(cls, tau_wheels: np.ndarray, tau_steer: np.ndarray, record: dict) -> "ControlOutput":
        """The same output as ``ControlOutput(tau_wheels, tau_steer, record)`` (as ControllerState._of)."""
        o = _new(cls)
        d = o.__dict__
        d["tau_wheels"], d["tau_steer"], d["record"] = tau_wheels, tau_steer, record
        return o


_new = object.__new__


@dataclass(frozen=True, eq=False)
class Controller:
    """Composes one control step (module docstring). Frozen; holds no mutable state."""

    params: RoverParams
    config: ControllerConfig
    trajectory: Trajectory
    law: TrackingLaw = field(init=False, repr=False)
    _lin: FastLinearizer = field(init=False, repr=False)
    _traction: Any = field(init=False, repr=False)
    _tcfg: Any = field(init=False, repr=False)
    record_layout: RecordLayout = field(init=False, repr=False)
    _kernel: Any = field(init=False, repr=False)  # StateKernel of params (rovertrac.model.kinematics)
    _share: bool = field(init=False, repr=False)  # hand the step's StateScalars to the traction hook
    _theta: tuple = field(init=False, repr=False)  # (c/Rw, Rw/(2c)) of (3.41)
    _sample6: Any = field(init=False, repr=False)  # t -> (y_d, ẏ_d, ÿ_d) as six floats
    _ccore: Any = field(init=False, repr=False)  # rovertrac.ccontrol.CCore, or None
    compiled_reason: str | None = field(init=False, repr=False)  # why the C core is not used (None: it is)

    def __post_init__(self) -> None:
        cfg = self.config
        object.__setattr__(self, "law", TrackingLaw.from_params(self.params, cfg.tracking, cfg.start_on_manifold))
        object.__setattr__(self, "_lin", FastLinearizer(self.params, cfg.n_inputs))
        mod = traction_hook if cfg.n_inputs == 7 else None  # the traction hook (Prop. 6.1), τ7 only
        tcfg = None
        if mod is not None:
            topts = dict(cfg.traction_options)
            topts.setdefault("estimator_form", cfg.estimator)
            tcfg = mod.TractionConfig.from_params(self.params, allocator=cfg.distribution, observer=cfg.observer,
                                                  **topts)
        object.__setattr__(self, "_traction", mod)
        object.__setattr__(self, "_tcfg", tcfg)
        # The traction hook reads the state terms at θ = the measured yaw: the step's kernel
        # result is handed on when θ is the yaw and the estimator has the same constants.
        est = getattr(tcfg, "estimator", None)
        share = (cfg.theta_source == "yaw" and est is not None
                 and (est.p is self.params or KernelConstants.from_params(est.p) == self._lin.kernel.const))
        object.__setattr__(self, "_share", bool(share))
        object.__setattr__(self, "_kernel", self._lin.kernel)
        rl = record_layout(cfg.n_inputs)
        object.__setattr__(self, "record_layout", rl)
        # the Record's keys in order; the buffer's entries are views made when read (LazyRecord)
        object.__setattr__(self, "_rec_lazy", rl.lazy_spec())
        object.__setattr__(self, "_rec_order", (*(("traction",) if self._traction is not None else ()), "t",
                                                *rl.names, "saturated"))
        g = self.params.geometry
        object.__setattr__(self, "_theta", (g.c / g.Rw, g.Rw / (2.0 * g.c)))
        object.__setattr__(self, "_sample6", _sampler(self.trajectory))
        core, why = ccontrol.core_for(self, ControllerState, ControlOutput)
        object.__setattr__(self, "_ccore", core)
        object.__setattr__(self, "compiled_reason", why)

    def __reduce__(self):
        """Pickled as its inputs: the copy builds its own law, kernel and C core."""
        return (type(self), (self.params, self.config, self.trajectory))

    # ---- pieces ------------------------------------------------------------------------
    def _output(self, meas: Measurement):
        """(q, η, y, ẏ) from a measurement."""
        q, eta = q1_state_from_measurement(self.params, meas, self.config.theta_source)
        return q, eta, look_ahead(self.params, q), decoupling_matrix(self.params, q) @ eta

    def initial_state(self, meas0: Measurement) -> ControllerState:
        """State at the first sample: law integrals (Remark 4.4 for opid/ors) and traction."""
        _, _, y, yd = self._output(meas0)
        y_d, yd_dot, _ = self.trajectory.sample(meas0.t)
        lstate = self.law.initial_state(y - np.asarray(y_d, float), yd - np.asarray(yd_dot, float))
        tstate = None
        if self._traction is not None:
            tstate = self._traction.traction_initial_state(self.params, self._tcfg)
        return ControllerState(law=lstate, traction=tstate, k=0)

    @property
    def compiled(self) -> bool:
        """Whether :meth:`step` runs the C core (:mod:`rovertrac.ccontrol`) first."""
        return self._ccore is not None

    def step(self, state: ControllerState, meas: Measurement) -> tuple[ControllerState, ControlOutput]:
        """One control step at ``meas.t`` (module docstring); returns the next state and output.

        The C core (``config.compiled``, :mod:`rovertrac.ccontrol`) computes it where it applies;
        otherwise, and in any step the core refuses, :meth:`_step_reference` does.
        """
        core = self._ccore
        if core is not None:
            res = core.step(state, meas)
            if res is not None:
                return res
        return self._step_reference(state, meas)

    def _step_reference(self, state: ControllerState, meas: Measurement) -> tuple[ControllerState, ControlOutput]:
        """The step in Python, the reference of the C core (tests/test_ccontrol.py).

        The state terms come once from the kernel (:mod:`rovertrac.model.kinematics`), the
        chain (3.23) → (3.12) → (5.8) from :meth:`~rovertrac.linearize.FastLinearizer.from_state`;
        ``config.fast=False`` runs the matrix reference :func:`~rovertrac.linearize.linearize`
        for that chain instead (tests/test_controller.py checks that both give the same torques).
        """
        cfg = self.config
        wa = meas.wheel_angle.tolist()
        psi1, psi2 = wa[2], wa[3]
        c_Rw, Rw_2c = self._theta
        if cfg.theta_source == "yaw":  # as rovertrac.model.tracking.q1_state_from_measurement
            th = float(meas.yaw)
            psi1, psi2 = spins_at_yaw(c_Rw, psi1, psi2, th)  # ψ1, ψ2 shifted so that (3.41) gives the yaw
        else:
            th = yaw_of_spins(Rw_2c, psi1, psi2)  # (3.41)
        dp = meas.steer_angle.item(0)
        e0, e1 = meas.wheel_rate.item(0), meas.steer_rate.item(0)  # η = [ψ̇p, δ̇p]
        if self._tcfg is not None and self._tcfg.adapt is not None:  # a locked FL wheel: ψ̇p from the body (rovertrac.adaptive)
            e0 = adaptive.drive_rate(self._tcfg.adapt, state.traction.adapt, meas, e0)
        xb, yb = meas.base_xy.tolist()
        s = self._kernel(th, dp, e0, e1)  # fA, N̂, Mr, Cr η, F, ẏ, w at this state
        y0, y1 = self._kernel.look_ahead(s, xb, yb)  # y (3.46)
        yd0, yd1, yv_d0, yv_d1, ya_d0, ya_d1 = self._sample6(meas.t)
        ee = (y0 - yd0, y1 - yd1)  # e = y − y_d
        ed = (s.ydot_x - yv_d0, s.ydot_y - yv_d1)  # ė = F η − ẏ_d (3.21)
        lnext, ve0, ve1, vs0, vs1 = self.law.step_scalars(state.law, ee[0], ee[1], ed[0], ed[1], cfg.dt)
        v0, v1 = ve0 + vs0, ve1 + vs1  # (4.14)
        u0, u1 = ya_d0 + v0, ya_d1 + v1  # (3.30): v = u − ÿ_d
        if cfg.fast:  # μ (3.23), u_f (3.12), τ∥ (5.8) from the kernel's terms
            mu0, mu1, uf0, uf1, tau_par = self._lin.from_state(s, u0, u1)
            w0, w1 = s.w_x, s.w_y
        else:  # the matrix reference
            q = np.array([xb, yb, wa[1], psi1, psi2, wa[0], dp])
            lt = linearize(self.params, q, np.array([e0, e1]), np.array([u0, u1]), cfg.n_inputs)
            mu0, mu1, uf0, uf1, w0, w1 = (*lt.mu.tolist(), *lt.u_f.tolist(), *lt.w.tolist())
            tau_par = lt.tau_par.tolist()
        ns = cfg.n_inputs
        rec: dict[str, Any] = {}  # the Record's values that are not the buffer's
        tnext = state.traction
        if self._traction is not None:
            tau7, trec, tnext = self._traction.traction_step(self.params, self._tcfg, state.traction, meas,
                                                              tau_par, cfg.dt, e_dot=ed, v=(v0, v1),
                                                              kin=s if self._share else None)
            tau = tau7.tolist() if type(tau7) is np.ndarray and tau7.shape == (ns,) else \
                np.asarray(tau7, dtype=float).reshape(ns).tolist()
            rec["traction"] = trec
        else:
            tau = tau_par
        if ns == 8:
            wheels = [tau[i] for i in _TAU8_OF_WHEEL]
            steer = [tau[7], tau[1]]
        else:
            wheels = [tau[i] for i in _TAU7_OF_WHEEL]
            steer = [tau[6], 0.0]
        sat = 0.0
        lim = cfg.wheel_torque_limit
        if lim is not None and max(abs(x) for x in wheels) > lim:  # motor saturation; anti-windup: hold the integrals
            wheels = [min(lim, max(-lim, x)) for x in wheels]
            lnext, sat = state.law, 1.0
        # One fresh read-only buffer per step in the order of record_layout; the Record's arrays view it.
        buf = self.record_layout.buffer({
            "q": (xb, yb, wa[1], psi1, psi2, wa[0], dp), "eta": (e0, e1), "y": (y0, y1),
            "y_dot": (s.ydot_x, s.ydot_y), "y_d": (yd0, yd1), "yd_dot": (yv_d0, yv_d1), "yd_ddot": (ya_d0, ya_d1),
            "e": ee, "e_dot": ed, "v": (v0, v1), "u": (u0, u1), "w": (w0, w1), "mu": (mu0, mu1), "u_f": (uf0, uf1),
            "tau_wheels": wheels, "tau_steer": steer, "tau_par": tau_par,
            "tau_null": [a - b for a, b in zip(tau, tau_par)],  # W τa
            "tau": tau, "v_eq": (ve0, ve1), "v_s": (vs0, vs1)})
        rec["t"] = meas.t
        rec["saturated"] = sat
        rec = LazyRecord.of(rec, buf, self._rec_lazy, self._rec_order)
        return (ControllerState(law=lnext, traction=tnext, k=state.k + 1),
                ControlOutput(tau_wheels=rec["tau_wheels"], tau_steer=rec["tau_steer"], record=rec))
