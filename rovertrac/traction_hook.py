"""The traction stage of one control step (thesis Ch. 5 and Ch. 6, Prop. 6.1).

The tracking law on Q1 gives τ∥ (5.8). This module, on the traction model Q2, estimates the
tractive forces λ (5.14), the normal forces n (5.15) and the required wrench h (5.23);
optionally observes a rear lateral disturbance (6.3)-(6.12); and adds W τa in ker(Br2)
chosen by an allocator (:mod:`rovertrac.distribution`). Prop. 6.1 (ker Br2 ⊆ ker Br1)
guarantees that W τa leaves the tracking unchanged.

API used by :mod:`rovertrac.controller`::

    cfg = TractionConfig.from_params(params, allocator="optimal", observer=True, tau_max=...)
    ts = traction_initial_state(params, cfg)
    tau7, trec, ts = traction_step(params, cfg, ts, meas, tau_par7, dt)

``trec`` (dict) keys — thesis orders unless the name ends in ``_wheels`` (FL..RR); the arrays
are read-only views into one buffer made fresh for each step, laid out by
:data:`TRACTION_RECORD` (a :class:`~rovertrac.record_layout.RecordLayout`, as the controller's record):

* ``tau7`` (7,) applied torque [N m] = ``tau_par7`` + ``tau_null``; ``tau_par7`` (7,);
  ``tau_null`` (7,) = W τa; ``tau_a`` (5,); ``tau_wheels`` (6,), ``tau_steer_p`` [N m];
* ``lambda_hat`` (8,) [N] λ at τ (5.14)/(6.11), order [front lat, centre lat, long FL..RR];
  ``lambda_wheels`` (6, 2) [long, lat] per wheel (lateral split per Assumption 5.8);
* ``n_hat`` (6,) [N] normal forces in wheel order FL..RR; ``n_hat_thesis`` (6,) in (5.72) order;
* ``h`` (3,) [N, N, N m] required wrench at the CoM, body frame (5.23)/(6.12);
* ``g_body`` (3,) [m/s²] gravity in body axes the estimates used ((S1)-(S4) of
  :mod:`rovertrac.estimation`; (0, 0, −gu) with ``estimator_form="thesis-flat"``);
* ``d_hat`` (2,) [m/s²] observed output disturbance (6.5) (zeros without observer);
  ``varpi_hat`` [N] rear lateral force (6.10); ``pd_guard`` bool (Remark 6.2 active);
* ``ratios`` (8,) λ_i / (μ_i n'_i) signed, n' = Ln n with the physical lateral rows (an axle's
  λ against N_L + N_R: the per-wheel ratio of Assumption 5.8, :data:`rovertrac.estimation.LN_MATRIX`);
  ``ratios_wheels`` (6, 2) [long, lat] per wheel (the axle's lateral ratio on both wheels);
  ``peak_ratio`` max |ratio|;
* ``decision`` (dict): allocator, mode, killed (wheel names), fallback, ranks, iterations, cost;
  also flattened as ``mode``, ``killed``, ``fallback``, ``ranks``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from operator import itemgetter
from typing import NamedTuple

import numpy as np

from rovertrac import adaptive
from rovertrac.distribution import METHODS, AllocationOptions, AllocationProblem, Decision, allocate
from rovertrac.distribution_fast import allocate_optimal_fast
from rovertrac.estimation import ScalarKinematics, TractionEstimator, gravity_in_body, upsilon_t
from rovertrac.force_sensing import (ESTIMATORS, SENSOR_ESTIMATORS, SensingOptions, SensingState, corrected_parts,
                                     sensing_initial_state, sensing_update, wheel_estimates)
from rovertrac.measurement import Measurement
from rovertrac.observer import (ObserverState, disturbance_magnitude, observer_initial_state, observer_step,
                                observer_step_filtered_scalar)
from rovertrac.params import RoverParams
from rovertrac.record_layout import LazyRecord, RecordLayout
from rovertrac.wheels import LN_MATRIX, N_OF_WHEEL, TAU7_OF_WHEEL, WHEELS

ESTIMATOR_FORMS = ESTIMATORS  # "attitude", "thesis-flat" and the sensor estimators of rovertrac.force_sensing

__all__ = ["ESTIMATOR_FORMS", "TRACTION_RECORD", "TractionConfig", "TractionState", "traction_initial_state", "traction_step",
           "traction_record", "allocation_problem", "ratios_to_wheels"]


@dataclass(frozen=True)
class TractionConfig:
    """Configuration of the traction stage (frozen).

    allocator : one of :data:`rovertrac.distribution.METHODS`.
    observer : run the disturbance observer (6.3)-(6.12).
    options : :class:`~rovertrac.distribution.AllocationOptions` (thresholds, τ_max).
    Ko : [1/s] observer gain (6.4), from ``params.control.Ko``.
    pd_sv_tol : [m/s² per N] singular-value floor of Pd (Remark 6.2). 1e-5: below it a 1 N
        force moves the output by less than 1e-5 m/s², and ϖ̂ would amplify d̂'s error by
        more than 1e5.
    observer_form : "lagged-input" (default): d̂ = ho − lag(v), the input passed through the
        same first-order lag that (6.3)-(6.4) put on ë, so that d̂ = lag(d) exactly on the
        nominal model; "thesis": d̂ = ho − v (6.5) as printed, whose neglected Ko⁻¹ ḣo
        (Prop. 6.2's proof) is ≈ v̇/Ko: with Ko = 10 and a PID start transient ~0.4 m/s²,
        i.e. hundreds of N of phantom ϖ̂ (tests/test_observer.py::test_thesis_form_lags_a_changing_input).
    upsilon : υ of (5.46), from ``params.control.upsilon``; f_diag : (8,) friction f (5.78).
    estimator : the fast estimator (:class:`~rovertrac.estimation.TractionEstimator`) of the
        parameter set; f_array : (8,) read-only copy of f_diag; ups_t : (2,) Υt (5.76).
    estimator_form : "attitude" (default): the slope-aware estimates of
        :mod:`rovertrac.estimation` ((S1)-(S4): gravity in body axes from the measured
        ``Measurement.roll_pitch`` in (5.14) and (5.15)); "thesis-flat": the thesis' level ground
        (the same numbers when roll = pitch = 0 and zcm = 0); "wheel-dynamics", "suspension",
        "fused": the attitude model's force parts with the wheel-level estimates of
        :mod:`rovertrac.force_sensing` in place of λ0 (longitudinal; fused: and lateral) and n0
        (:func:`~rovertrac.force_sensing.corrected_parts`), so the ratios, the optimum and every
        allocator's problem take them; the model's sensitivities to τa stay.
    sensing : :class:`~rovertrac.force_sensing.SensingOptions` of the sensor estimators.
    structured : True (default): ``pinv`` and ``optimal`` run on the estimator's scalar force
        terms (:mod:`rovertrac.distribution_fast`; the optimum equals the matrix reference to
        rounding, tests/test_distribution_fast.py) and fall back to the matrix problem where
        its structural check fails; False: always the matrix problem
        (:func:`rovertrac.distribution.allocate`). The other allocators always use the matrices.
    """

    allocator: str = "pinv"
    observer: bool = False
    options: AllocationOptions = field(default_factory=AllocationOptions)
    Ko: float = 10.0
    pd_sv_tol: float = 1e-5
    observer_form: str = "lagged-input"
    upsilon: float = 2.0
    f_diag: tuple[float, ...] = (1.2, 1.2, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6)
    estimator: TractionEstimator | None = None
    f_array: np.ndarray = field(default_factory=lambda: np.array([1.2, 1.2, 0.6, 0.6, 0.6, 0.6, 0.6, 0.6]))
    ups_t: np.ndarray = field(default_factory=lambda: np.zeros(2))
    structured: bool = True
    estimator_form: str = "attitude"
    sensing: SensingOptions = field(default_factory=SensingOptions)
    adapt: adaptive.AdaptConfig | None = None  # friction-aware / fault-tolerant allocation (rovertrac.adaptive); None: off
    _ups: tuple = field(init=False, repr=False, compare=False, default=(0.0, 0.0))  # ups_t as floats

    def __post_init__(self) -> None:
        object.__setattr__(self, "_ups", (float(self.ups_t[0]), float(self.ups_t[1])))
        if self.allocator not in METHODS:
            raise ValueError(f"traction.allocator: unknown {self.allocator!r} (known: {', '.join(METHODS)})")
        if not (math.isfinite(self.Ko) and self.Ko > 0):
            raise ValueError(f"traction.Ko: must be > 0, got {self.Ko!r}")
        if self.observer_form not in ("lagged-input", "thesis"):
            raise ValueError(f"traction.observer_form: 'lagged-input' or 'thesis', got {self.observer_form!r}")
        if self.estimator_form not in ESTIMATOR_FORMS:
            raise ValueError(f"controller.estimator: must be one of {', '.join(ESTIMATOR_FORMS)}, got {self.estimator_form!r}")
        if not (self.pd_sv_tol >= 0):
            raise ValueError(f"traction.pd_sv_tol: must be >= 0, got {self.pd_sv_tol!r}")

    @classmethod
    def from_params(cls, params: RoverParams, allocator: str = "pinv", observer: bool = False,
                    **options) -> "TractionConfig":
        """Build from a parameter set; ``options`` are fields of AllocationOptions
        (steer_threshold, eps_fight, svd_rtol, svd_atol, n_floor, tau_max, ...) or the
        ``pd_sv_tol`` / ``Ko`` / ``observer_form`` / ``structured`` / ``estimator_form`` fields of this class."""
        top = {k: options.pop(k) for k in ("pd_sv_tol", "Ko", "observer_form", "structured", "estimator_form",
                                           "sensing", "adapt") if k in options}
        options = dict(options)
        opt = AllocationOptions(**options)
        f_diag = tuple(float(x) for x in np.diag(params.friction.f_matrix()))
        f_arr = np.array(f_diag)
        f_arr.setflags(write=False)
        return cls(allocator=allocator, observer=bool(observer), options=opt, Ko=float(top.get("Ko", params.control.Ko)),
                   pd_sv_tol=float(top.get("pd_sv_tol", 1e-5)), observer_form=str(top.get("observer_form", "lagged-input")),
                   upsilon=float(params.control.upsilon),
                   f_diag=f_diag, estimator=TractionEstimator.from_params(params), f_array=f_arr,
                   ups_t=upsilon_t(params), structured=bool(top.get("structured", True)),
                   estimator_form=str(top.get("estimator_form", "attitude")),
                   sensing=top.get("sensing") or SensingOptions(), adapt=top.get("adapt"))


class TractionState(NamedTuple):
    """Immutable state of the traction stage: the observer state and the last d̂ [m/s²], ϖ̂ [N]."""

    obs: ObserverState
    d_hat: tuple = (0.0, 0.0)
    varpi_hat: float = 0.0
    steps: int = 0
    sens: SensingState | None = None  # the sensor estimators' filters (rovertrac.force_sensing)
    adapt: adaptive.AdaptState | None = None  # rovertrac.adaptive (TractionConfig.adapt set)


def traction_initial_state(params: RoverParams, cfg: TractionConfig) -> TractionState:
    """Observer not started, d̂ = 0."""
    return TractionState(obs=observer_initial_state(), d_hat=(0.0, 0.0), varpi_hat=0.0, steps=0,
                         adapt=adaptive.adapt_initial_state() if cfg.adapt is not None else None)


# Wheel order FL..RR of τ7 and of n (5.72), as index tuples for the scalar hot path.
_TAU7_W = tuple(int(i) for i in TAU7_OF_WHEEL)
_N_W = tuple(int(i) for i in N_OF_WHEEL)
# n' = Ln n (5.73) row by row, λ order: (j0, w0, j1, w1) with n'_i = w0 n_j0 + w1 n_j1 (j1 = -1: one term),
# the nonzero entries of LN_MATRIX (tests/test_traction_hook.py::test_record_adds_up compares the ratios).
_LN_TERMS = tuple(tuple(x for j in np.flatnonzero(row) for x in (int(j), float(row[j]))) for row in LN_MATRIX)
_LN_TERMS = tuple(t if len(t) == 4 else t + (-1, 0.0) for t in _LN_TERMS)
assert all(len(t) == 4 for t in _LN_TERMS)
# the orders traction_step writes out
assert _TAU7_W == (5, 0, 1, 2, 3, 4) and _N_W == (4, 5, 0, 1, 2, 3)
assert _LN_TERMS == ((4, 1.0, 5, 1.0), (0, 1.0, 1, 1.0), (4, 1.0, -1, 0.0), (5, 1.0, -1, 0.0), (0, 1.0, -1, 0.0),
                     (1, 1.0, -1, 0.0), (2, 1.0, -1, 0.0), (3, 1.0, -1, 0.0))


_PINV_DECISION = Decision("pinv", "pinv")  # what allocate_pinv decides
_NAN6, _NAN8 = (math.nan,) * 6, (math.nan,) * 8  # σ of the model's estimates: none
_NAN6_RO, _NAN8_RO = np.array(_NAN6), np.array(_NAN8)
_NAN6_RO.setflags(write=False)
_NAN8_RO.setflags(write=False)

_in_wheel_order_tau7 = itemgetter(*_TAU7_W)  # τ7 -> τ of FL..RR
_in_wheel_order_n = itemgetter(*_N_W)  # n (5.72) -> n of FL..RR

_TAU7_LABELS = tuple(str(i) for i in range(7))  # τ7 order [τs τ1 τ2 τ3 τ4 τp τδp] (Remark 5.8)
_LAMBDA_LABELS = ("front_lat", "centre_lat", *WHEELS)  # λ order (5.14): lateral axle totals, then long per wheel
_WHEEL_LONG_LAT = tuple(f"{w}_{c}" for w in WHEELS for c in ("long", "lat"))
# The numeric record of traction_step, declared once: value order, slices and column names of its buffer.
TRACTION_RECORD = RecordLayout((
    ("tau7", _TAU7_LABELS), ("tau_par7", _TAU7_LABELS), ("tau_null", _TAU7_LABELS),  # τ, τ∥, W τa [N m]
    ("tau_a", tuple(str(i) for i in range(5))),  # τa, coordinates in ker Br2 (dim 5) [N m]
    ("tau_wheels", WHEELS),  # τ [N m]
    ("lambda_hat", _LAMBDA_LABELS), ("lambda_wheels", _WHEEL_LONG_LAT),  # λ [N]
    ("n_hat", WHEELS), ("n_hat_thesis", ("CL", "CR", "RL", "RR", "FL", "FR")),  # n [N], wheel and (5.72) order
    ("h", ("x", "y", "mz")),  # required wrench (5.23), body frame [N, N, N m]
    ("d_hat", ("x", "y")),  # d̂ (6.5) [m/s²], world frame
    ("ratios", _LAMBDA_LABELS), ("ratios_wheels", _WHEEL_LONG_LAT),  # λ / (μ n') (5.16), physical Ln
))


# the traction record's entries in order; the buffer's views made when read (traction_record)
_TREC_ORDER = ("tau7", "tau_par7", "tau_null", "tau_a", "tau_wheels", "tau_steer_p", "lambda_hat", "lambda_wheels",
               "n_hat", "n_hat_thesis", "h", "d_hat", "varpi_hat", "pd_guard", "ratios", "ratios_wheels", "n_sigma",
               "lambda_sigma", "peak_ratio", "g_body", "decision", "mode", "killed", "fallback", "ranks")
_TREC_LAZY = TRACTION_RECORD.lazy_spec({"lambda_wheels": (6, 2), "ratios_wheels": (6, 2)})
if not set(TRACTION_RECORD.names) <= set(_TREC_ORDER):  # pragma: no cover (the declarations above)
    raise RuntimeError("_TREC_ORDER misses an entry of TRACTION_RECORD")


def ratios_to_wheels(ratios: np.ndarray) -> np.ndarray:
    """(6, 2) [long, lat] per wheel FL..RR from the 8 tractive ratios (lateral ratio of the axle)."""
    r = np.asarray(ratios, float)
    out = np.zeros((6, 2))
    out[:, 0] = r[2:]
    out[0:2, 1] = r[0]
    out[2:4, 1] = r[1]
    return out


def _stacked_problem(cfg: TractionConfig, est: TractionEstimator, s, tau_par, varpi: float, g_body=None):
    """(P, z0, D): the allocation problem whose arrays are views of z0 = [τ∥; λ0; n0] (21,) and
    D = [W; Dl; Dn] (21, 5) (:meth:`~rovertrac.estimation.TractionEstimator.stacked_forces`)."""
    return _assembled_problem(cfg, s, est.stacked_forces(s, tau_par, varpi, g_body))  # (5.14)/(6.11), (5.23)/(6.12), (5.24), (5.15)


def _assembled_problem(cfg: TractionConfig, s, assembled):
    """(P, z0, D) from (z0, h, K, D) of :meth:`~rovertrac.estimation.TractionEstimator.assemble`."""
    z0, h, K, D = assembled
    P = AllocationProblem(tau_par=z0[:7], W=D[:7], lam0=z0[7:15], Dl=D[7:15], n0=z0[15:21], Dn=D[15:21], h=h, K=K,
                          f_diag=cfg.f_array, delta_p=s.dp, delta_s=s.ds, ups_t=cfg.ups_t, upsilon=cfg.upsilon)
    return P, z0, D


def allocation_problem(params: RoverParams, cfg: TractionConfig, q: np.ndarray, eta: np.ndarray,
                       tau_par7: np.ndarray, varpi: float = 0.0, g_body=None) -> AllocationProblem:
    """The allocation problem at a Q2 state (q (10,), η (2,)) for τ∥ (7,), a rear lateral
    force ϖ [N] and gravity in body axes g_body (3,) [m/s²] (None: level ground) (what
    :func:`traction_step` solves; for tests and benchmarks)."""
    est = cfg.estimator if cfg.estimator is not None else TractionEstimator(params)
    tau_par = np.array(tau_par7, dtype=float).reshape(7)
    s = est.kinematics(float(q[2]), float(q[9]), float(eta[0]), float(eta[1]))
    return _stacked_problem(cfg, est, s, tau_par, float(varpi), g_body)[0]


def traction_record(buf: np.ndarray, tau_steer_p: float, varpi: float, guard: bool, peak: float, g_body,
                    dec: Decision, sigma: tuple = (_NAN6, _NAN8)) -> dict:
    """The record of one traction step (module docstring) from its read-only
    :data:`TRACTION_RECORD` buffer ``buf``, the port steering torque [N m], ϖ̂ [N], the guard of
    Remark 6.2, the peak ratio, gravity in body axes (3,) [m/s²] and the allocator's decision.
    The buffer's entries are its views, made when first read (:class:`~rovertrac.record_layout.LazyRecord`)."""
    return LazyRecord.of({
        "tau_steer_p": tau_steer_p, "varpi_hat": varpi, "pd_guard": guard,
        # σ [N] of the sensor estimates (NaN: the model's, one shared read-only array each)
        "n_sigma": _NAN6_RO if sigma[0] is _NAN6 else np.array(sigma[0]),
        "lambda_sigma": _NAN8_RO if sigma[1] is _NAN8 else np.array(sigma[1]),
        "peak_ratio": peak, "g_body": np.array(g_body),
        "decision": dec.as_dict(), "mode": dec.mode, "killed": list(dec.killed), "fallback": dec.fallback,
        "ranks": dict(dec.ranks or {}),
    }, buf, _TREC_LAZY, _TREC_ORDER)


def traction_step(params: RoverParams, cfg: TractionConfig, tstate: TractionState, meas: Measurement,
                  tau_par7: np.ndarray, dt: float, *, e_dot: np.ndarray | None = None,
                  v: np.ndarray | None = None, kin: ScalarKinematics | None = None) -> tuple[np.ndarray, dict, TractionState]:
    """One traction step: estimates, observer, allocation.

    Parameters
    ----------
    params, cfg, tstate : parameters, configuration, state.
    meas : the measurement. The Q2 terms need only the measured yaw θ, the port steering angle
        δp and η = [ψ̇p, δ̇p] (positions and wheel angles enter no term).
    tau_par7 : (7,) [N m] τ∥ from the tracking law, τ7 order (Remark 5.8); an array, list or tuple.
    dt : [s] control period (observer integration).
    e_dot, v : optional (2,) output error rate [m/s] and tracking input v (4.14) [m/s²], the
        signals of (6.2)-(6.5). Without them the observer runs on the output itself
        (ẏ = F η, u = w + F μ(τ∥) (3.22)), which has the same d = ÿ − u = ë − v. See
        ``TractionConfig.observer_form`` for the two forms of (6.5).
    kin : optional state scalars already computed by the caller: exactly
        ``est.kinematics(meas.yaw, meas.steer_angle[0], meas.wheel_rate[0], meas.steer_rate[0])``
        of the configuration's estimator (the controller shares the ones of its linearisation).
        Without it they are computed here.

    Returns
    -------
    (tau7 (7,) [N m] (read-only, the record's ``tau7``), trec (dict, see module docstring), new TractionState)
    """
    if type(tau_par7) in (list, tuple) and len(tau_par7) == 7:  # copied on the way in (floats)
        tp = [float(x) for x in tau_par7]
    else:
        tp = np.asarray(tau_par7, dtype=float).reshape(7).tolist()
    est = cfg.estimator if cfg.estimator is not None else TractionEstimator(params)
    e0, e1 = float(meas.wheel_rate[0]), float(meas.steer_rate[0])
    s = est.kinematics(meas.yaw, float(meas.steer_angle[0]), e0, e1) if kin is None else kin

    g_body = None
    form = cfg.estimator_form
    if form != "thesis-flat":  # (S1)-(S4): gravity in body axes from the measured attitude
        roll, pitch = meas.roll_pitch.tolist()
        g_body = gravity_in_body(params.inertia.gu, roll, pitch)
    varpi = 0.0
    guard = False
    new_obs = tstate.obs
    dh0 = dh1 = 0.0
    if cfg.observer:
        if e_dot is None or v is None:
            mu0, mu1 = est.mu(s, tp, 0.0, g_body)  # (5.20), (S1)
            sig = (s.F00 * e0 + s.F01 * e1, s.F10 * e0 + s.F11 * e1)  # ẏ = F η (3.21)
            inp = (s.w_x + s.F00 * mu0 + s.F01 * mu1, s.w_y + s.F10 * mu0 + s.F11 * mu1)  # u = w + F μ (3.22)
        else:
            sig, inp = e_dot, v  # ė, v of (6.2)
        if cfg.observer_form == "thesis":
            d_hat, _, new_obs = observer_step(tstate.obs, sig, inp, cfg.Ko, dt)  # (6.3)-(6.5) literally
            dh0, dh1 = float(d_hat[0]), float(d_hat[1])
        else:  # (6.3)-(6.4), lagged input
            dh0, dh1, new_obs = observer_step_filtered_scalar(tstate.obs, float(sig[0]), float(sig[1]), float(inp[0]),
                                                              float(inp[1]), cfg.Ko, dt)
        varpi, guard = disturbance_magnitude(est.pd(s), (dh0, dh1), cfg.pd_sv_tol)  # (6.9)-(6.10), Remark 6.2
    fast = None
    sens, sig_n, sig_l = tstate.sens, _NAN6, _NAN8
    sensor = form in SENSOR_ESTIMATORS
    if sensor:  # the wheel-level estimates (rovertrac.force_sensing) replace the model's λ0 / n0
        sens = sensing_update(sens if sens is not None else sensing_initial_state(), meas, dt, cfg.sensing.T_s)
        we = wheel_estimates(params, cfg.sensing, sens, meas, dt)
    adapt = cfg.adapt  # rovertrac.adaptive: the matrix problem, then the adaptive allocation
    aextra = None
    if cfg.structured and adapt is None and cfg.allocator in ("pinv", "optimal"):
        fp = est.force_parts(s, tp, varpi, g_body)  # (5.14)/(6.11), (5.15), (5.23)/(6.12), (5.24), ker Br2, (S1)-(S4)
        if sensor:
            fp, sig_n, sig_l = corrected_parts(est, fp, s, form, we, sens, meas, cfg.sensing, dt, cfg.options.tau_max)
        if cfg.allocator == "pinv":  # τa = 0: λ = λ0, n = n0, W τa = 0
            fast = ([0.0] * 5, [0.0] * 7, [*fp.tau, *fp.lam0, *fp.n0], fp.h, _PINV_DECISION)
        else:
            res = allocate_optimal_fast(fp, cfg.f_diag, cfg._ups, cfg.upsilon,
                                        s.dp, s.ds, cfg.options)
            if res is not None:
                d, ta, dec = res
                fast = (ta, [*d, 0.0], est.forces_at(fp, d), fp.h, dec)
        if fast is None:  # the structural check failed: the matrix problem from the same parts
            P, z0, D = _assembled_problem(cfg, s, est.assemble(fp))
    elif sensor:
        fp, sig_n, sig_l = corrected_parts(est, est.force_parts(s, tp, varpi, g_body), s, form, we, sens, meas,
                                           cfg.sensing, dt, cfg.options.tau_max)
        P, z0, D = _assembled_problem(cfg, s, est.assemble(fp))
    else:
        P, z0, D = _stacked_problem(cfg, est, s, tp, varpi, g_body)
    if fast is not None:
        ta, tn, z, hh, dec = fast
    else:
        if adapt is not None:
            tau_a, dec, astate, aextra = adaptive.adapt_step(adapt, tstate.adapt, P, cfg.allocator, cfg.options, meas)
        else:
            tau_a, dec = allocate(P, cfg.allocator, cfg.options)
        hh = P.h.tolist()
        if cfg.allocator == "pinv" and adapt is None:  # τa = 0: λ = λ0, n = n0, W τa = 0
            ta, tn, z = [0.0] * P.dim, [0.0] * 7, z0.tolist()
        else:
            ta = tau_a.tolist()
            Dx = D @ tau_a  # [W τa; ∂λ τa; ∂n τa]
            tn, z = Dx[:7].tolist(), (z0 + Dx).tolist()  # z = [τ (5.8); λ (5.14); n (5.15)] at τ∥ + W τa
    t7, lam, n = z[:7], z[7:15], z[15:21]
    if cfg.allocator == "bounded" and dec.fallback == "saturated":
        tm = cfg.options.tau_max
        t7[:6] = np.clip(t7[:6], -tm, tm).tolist()
    # n' = Ln n (5.73) in the physical form (estimation.LN_MATRIX: an axle's lateral λ against
    # N_L + N_R, Assumption 5.8), floored at n_floor (np.maximum semantics: NaN stays NaN);
    # ratios λ_i / (f_i n'_i) (5.16), row by row as _LN_TERMS (checked at import)
    nf = cfg.options.n_floor
    fd = cfg.f_diag
    n0_, n1_, n2_, n3_, n4_, n5_ = n
    np0, np1 = n4_ + n5_, n0_ + n1_
    ratios = [lam[0] / (fd[0] * (nf if nf > np0 else np0)), lam[1] / (fd[1] * (nf if nf > np1 else np1)),
              lam[2] / (fd[2] * (nf if nf > n4_ else n4_)), lam[3] / (fd[3] * (nf if nf > n5_ else n5_)),
              lam[4] / (fd[4] * (nf if nf > n0_ else n0_)), lam[5] / (fd[5] * (nf if nf > n1_ else n1_)),
              lam[6] / (fd[6] * (nf if nf > n2_ else n2_)), lam[7] / (fd[7] * (nf if nf > n3_ else n3_))]
    peak = max(abs(ratios[0]), abs(ratios[1]), abs(ratios[2]), abs(ratios[3]), abs(ratios[4]), abs(ratios[5]),
               abs(ratios[6]), abs(ratios[7]))
    if peak != peak or not math.isfinite(sum(ratios)):  # NaN anywhere: as np.max
        peak = float(np.max(np.abs(np.array(ratios))))
    lF, lC = lam[0], lam[1]
    rF, rC = ratios[0], ratios[1]
    # one fresh read-only buffer in TRACTION_RECORD's order; the record's arrays are views into it
    tbuf = TRACTION_RECORD.buffer({
        "tau7": t7, "tau_par7": tp, "tau_null": tn, "tau_a": ta, "tau_wheels": _in_wheel_order_tau7(t7),
        "lambda_hat": lam,
        # per wheel [long, lat]: the axle's lateral λ halved on each wheel (Assumption 5.8), none at the rear
        "lambda_wheels": (lam[2], 0.5 * lF, lam[3], 0.5 * lF, lam[4], 0.5 * lC, lam[5], 0.5 * lC, lam[6], 0.0,
                          lam[7], 0.0),
        "n_hat": _in_wheel_order_n(n), "n_hat_thesis": n, "h": hh, "d_hat": (dh0, dh1), "ratios": ratios,
        # per wheel [long, lat]: the axle's lateral ratio on both of its wheels
        "ratios_wheels": (ratios[2], rF, ratios[3], rF, ratios[4], rC, ratios[5], rC, ratios[6], 0.0, ratios[7], 0.0),
    })
    trec = traction_record(tbuf, t7[6], float(varpi), bool(guard), peak,
                           g_body if g_body is not None else (0.0, 0.0, -params.inertia.gu), dec, (sig_n, sig_l))
    new_adapt = None
    if aextra is not None:
        trec.update(aextra)
        trec["null_residual"] = float(np.max(np.abs(s.Br(7) @ np.asarray(tn, float))))  # |Br2 W τa| (Prop. 6.1)
        new_adapt = adaptive.remember(astate, lam[2:], _in_wheel_order_n(n), _in_wheel_order_tau7(t7))
    new_state = TractionState(new_obs, (dh0, dh1), float(varpi), tstate.steps + 1, sens, new_adapt)
    return trec["tau7"], trec, new_state
